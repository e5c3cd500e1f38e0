//! The capture scheduler: budgets hold, no needed face starves, `OnChange` and `Once` render
//! what they promise, unseen faces are skipped, and bounces stay deterministic.
//!
//! What the tests check:
//! - 12 probes under a budget of 8 faces for 240 frames: never over budget (counted on the
//!   cameras too), every needed face within the documented bound;
//! - `OnChange`: nothing renders once converged; a moved box re-captures only the probe within
//!   reach, showing the box where it now is in that frame; a new sky re-captures both;
//! - `Once`: `ProbeReady` on the predicted frame, then not one texel changes;
//! - a flat mirror's face behind it is never rendered (and black); where views do not tell which
//!   faces are sampled — an orthographic camera, a `ProbeLight` on the probe — that face renders
//!   (and shows the sky); faces larger than the whole texel budget render one per frame, alone;
//! - spawn-order independence of the cubemaps and images of two facing mirrors under a budget
//!   tighter than their need;
//! - `AutoResolution` taking the predicted size (`π·D/8` from the projected box) as the camera
//!   comes near and goes away, with not one black pixel on the sphere through each change under
//!   a budget of one face per frame;
//! - bad budgets, `Interval(0)` and `min > max` falling back;
//! - 1,000 spawn/resize/despawn cycles under a budget, each set of views rendering once (views,
//!   images, materials, GPU objects at baseline, resident memory flat);
//! - a NaN written into a cubemap gone within one frame (reads of non-finite texels are black, so
//!   nothing spreads);
//! - ignored by default (`cargo test --all-features --test render -- --ignored`): two facing
//!   perfect mirrors for 10,000 frames never brighter than the sky.

use bevy::ecs::message::Messages;
use bevy::prelude::*;
use bevy_prism::cubemap;
use bevy_prism::headless::HeadlessRenderer;
use bevy_prism::internal::DEMAND_GAIN;
use bevy_prism::prelude::*;
use bevy_prism::{ProbeFaceCamera, ProbeSchedule, ProbeStats};

use crate::common::*;

fn stats(r: &HeadlessRenderer) -> ProbeStats {
    r.world().resource::<ProbeStats>().clone()
}

fn schedule(r: &HeadlessRenderer, probe: Entity) -> ProbeSchedule {
    r.world().get::<ProbeSchedule>(probe).unwrap().clone()
}

fn active_face_cameras(r: &mut HeadlessRenderer) -> u32 {
    let mut q = r.world_mut().query_filtered::<&Camera, With<ProbeFaceCamera>>();
    q.iter(r.world()).filter(|c| c.is_active).count() as u32
}

fn renders(r: &HeadlessRenderer, probe: Entity) -> bool {
    schedule(r, probe).rendering.iter().any(|&f| f)
}

/// A ring of `n` small mirror spheres with probes, seen by one camera.
fn mirror_ring(r: &mut HeadlessRenderer, n: usize, resolution: u32) -> Vec<Entity> {
    let sphere = mesh(r, Sphere::new(0.2).mesh().uv(16, 8));
    let material = refractive(r, RefractiveMaterial::mirror());
    (0..n)
        .map(|i| {
            let a = i as f32 / n as f32 * core::f32::consts::TAU;
            r.world_mut()
                .spawn((
                    sphere.clone(),
                    material.clone(),
                    ReflectionProbe { resolution, ..default() },
                    Transform::from_xyz(1.5 * a.cos(), 0.0, 1.5 * a.sin()),
                ))
                .id()
        })
        .collect()
}

/// Twelve probes (72 faces) under a budget of 8 faces for 240 frames: no frame renders more
/// than 8 faces (counted on the cameras too), every frame uses the whole budget, and every
/// needed face refreshes within the documented bound `⌈(1 + K) · n / B⌉ + 1`.
#[test]
fn budget_holds_and_no_needed_face_starves() {
    let mut r = renderer();
    r.world_mut().insert_resource(CaptureBudget { faces_per_frame: 8, ..default() });
    spawn_box(&mut r, Vec3::ZERO, 0.4, Vec3::X);
    let probes = mirror_ring(&mut r, 12, 8);
    spawn_camera(&mut r, Vec3::new(0.0, 2.0, 5.0), Vec3::ZERO);
    let mut worst = 0;
    let mut bound = 0;
    for frame in 0..240 {
        r.step(1);
        let s = stats(&r);
        assert!(s.faces_rendered <= 8, "frame {frame}: {} faces", s.faces_rendered);
        assert_eq!(active_face_cameras(&mut r), s.faces_rendered, "frame {frame}");
        assert_eq!(s.faces_rendered, 8.min(s.faces_due), "frame {frame}: the budget is used");
        bound = ((1.0 + DEMAND_GAIN) * s.faces_due as f32 / 8.0).ceil() as u32 + 1;
        if frame as u32 > bound {
            for &p in &probes {
                let stale = schedule(&r, p).staleness();
                let stale =
                    stale.unwrap_or_else(|| panic!("frame {frame}: probe {p} has a face never captured"));
                worst = worst.max(stale);
                assert!(stale <= bound, "frame {frame}: probe {p} is {stale} frames stale (bound {bound})");
            }
        }
    }
    assert!(worst > 1, "the budget must have made faces wait (worst {worst}, bound {bound})");
}

/// Two mirror spheres 10 apart, each probe's far plane 3, a red box next to A.
fn two_islands(r: &mut HeadlessRenderer) -> ([Entity; 2], Entity) {
    let sphere = mesh(r, sphere(0.5));
    let material = refractive(r, RefractiveMaterial::mirror());
    let probe = ReflectionProbe { resolution: 16, far: 3.0, update: ProbeUpdate::OnChange, ..default() };
    let spawn = |r: &mut HeadlessRenderer, x: f32| {
        r.world_mut()
            .spawn((sphere.clone(), material.clone(), probe.clone(), Transform::from_xyz(x, 0.0, 0.0)))
            .id()
    };
    let (a, b) = (spawn(r, -5.0), spawn(r, 5.0));
    let red = spawn_box(r, Vec3::new(-3.0, 0.0, 0.0), 0.8, Vec3::X);
    spawn_camera(r, Vec3::new(0.0, 1.0, 12.0), Vec3::ZERO);
    ([a, b], red)
}

/// The colour probe `probe` sees in world direction `dir` (centre of the texel).
fn seen(r: &mut HeadlessRenderer, probe: Entity, dir: Vec3) -> Vec3 {
    let (face, u, v) = cubemap::face_uv(dir);
    rgb(r.read_probe_face(probe, face).unwrap().sample_uv(u, v))
}

/// `OnChange`: a static scene renders no face once converged; moving the box re-captures the
/// probe that sees it (and not the other) in the same frame, with the box where it now is;
/// changing the sky re-captures both.
#[test]
fn on_change_follows_what_changed() {
    let mut r = renderer();
    every_face_every_frame(&mut r);
    let ([a, b], red) = two_islands(&mut r);
    settle_shaders(&mut r, 20);
    r.step(5);
    assert_eq!(stats(&r).faces_rendered, 0, "converged: nothing renders");
    assert!(near(seen(&mut r, a, Vec3::X), Vec3::X, 0.05), "A sees the box on +X");
    assert!(near(seen(&mut r, a, Vec3::Z), SKY, 0.02), "and the sky on +Z");

    // The box moves to A's +Z side: A re-captures in that frame, B does not.
    r.world_mut().get_mut::<Transform>(red).unwrap().translation = Vec3::new(-5.0, 0.0, 2.0);
    r.step(1);
    assert!(renders(&r, a) && !renders(&r, b), "only A sees the box");
    assert!(near(seen(&mut r, a, Vec3::Z), Vec3::X, 0.05), "A sees the box on +Z in the same frame");
    assert!(near(seen(&mut r, a, Vec3::X), SKY, 0.02), "and no longer on +X");
    r.step(3);
    assert_eq!(stats(&r).faces_rendered, 0, "converged again");

    // A new sky: both re-capture.
    let sky = Vec3::new(0.5, 0.1, 0.3);
    r.world_mut().insert_resource(ClearColor(Color::linear_rgb(sky.x, sky.y, sky.z)));
    r.step(1);
    assert!(renders(&r, a) && renders(&r, b), "a sky change re-captures every probe");
    assert!(near(seen(&mut r, b, Vec3::Y), sky, 0.02), "B shows the new sky");
    r.step(3);
    assert_eq!(stats(&r).faces_rendered, 0, "converged again");
}

/// `Once`: every face renders `bounces` times, so `ProbeReady` comes on the probe's
/// `bounces`-th frame of capture; after it the cubemap never changes, whatever moves.
#[test]
fn once_is_ready_after_its_bounces_and_then_frozen() {
    let mut r = renderer();
    r.world_mut().insert_resource(CaptureBudget { bounces: 4, ..default() });
    let red = spawn_box(&mut r, Vec3::new(2.0, 0.0, 0.0), 0.8, Vec3::X);
    spawn_camera(&mut r, Vec3::new(0.0, 1.0, 5.0), Vec3::ZERO);
    settle_shaders(&mut r, 10);
    let probe = r
        .world_mut()
        .spawn((
            ReflectionProbe { resolution: 16, update: ProbeUpdate::Once, ..default() },
            Transform::IDENTITY,
        ))
        .id();
    // The entity event reaches an observer of the probe, beside the message.
    let observed = std::sync::Arc::new(std::sync::atomic::AtomicU32::new(0));
    let seen = observed.clone();
    r.world_mut().entity_mut(probe).observe(move |ready: On<ProbeReady>| {
        assert_eq!(ready.probe, ready.event_target());
        seen.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    });
    let mut cursor = r.world().resource::<Messages<ProbeReady>>().get_cursor();
    let mut ready_at = None;
    let mut first_capture = None;
    for frame in 1..=10 {
        r.step(1);
        if first_capture.is_none() && renders(&r, probe) {
            first_capture = Some(frame);
        }
        let messages = r.world().resource::<Messages<ProbeReady>>();
        for m in cursor.read(messages) {
            assert_eq!(m.probe, probe);
            assert!(ready_at.is_none(), "ProbeReady comes once");
            ready_at = Some(frame);
            assert_eq!(observed.load(std::sync::atomic::Ordering::Relaxed), 1, "observed with the message");
        }
    }
    let first = first_capture.expect("the probe captured");
    assert_eq!(ready_at, Some(first + 3), "ready on the 4th frame of capture");
    let before: Vec<_> = (0..6).map(|f| r.read_probe_face(probe, f).unwrap()).collect();
    assert!(near(rgb(before[0].sample_uv(0.5, 0.5)), Vec3::X, 0.05), "it captured the box on +X");
    r.world_mut().get_mut::<Transform>(red).unwrap().translation = Vec3::new(0.0, 0.0, 2.0);
    r.step(3);
    assert_eq!(stats(&r).faces_rendered, 0);
    for (f, image) in before.iter().enumerate() {
        assert!(r.read_probe_face(probe, f).unwrap() == *image, "face {f} changed after ProbeReady");
    }
}

/// A flat 1 × 1 mirror at the origin facing +Z, with its own 16² probe.
fn flat_mirror(r: &mut HeadlessRenderer) -> Entity {
    let plane = mesh(r, Plane3d::new(Vec3::Z, Vec2::splat(0.5)));
    let material = refractive(r, RefractiveMaterial::mirror());
    let probe = ReflectionProbe { resolution: 16, ..default() };
    // On its cubemap: these tests are about which of its probe's faces render.
    let cubemap = PlanarReflection { mode: PlanarMode::Cubemap, ..default() };
    r.world_mut().spawn((plane, material, probe, cubemap, Transform::IDENTITY)).id()
}

/// One camera, one flat mirror facing it: the face behind the mirror is sampled by no pixel,
/// so it is never rendered (it stays black), while the faces in front are.
#[test]
fn faces_no_view_samples_are_not_rendered() {
    let mut r = renderer();
    let probe = flat_mirror(&mut r);
    spawn_camera(&mut r, Vec3::new(0.5, 0.3, 4.0), Vec3::ZERO);
    settle_shaders(&mut r, 10);
    r.step(3);
    let behind = cubemap::face_uv(Vec3::NEG_Z).0;
    let front = cubemap::face_uv(Vec3::Z).0;
    let s = schedule(&r, probe);
    assert!(!s.needed(behind) && s.age[behind].is_none(), "the face behind never rendered: {s:?}");
    assert!(s.needed(front) && s.age[front] == Some(0), "the face in front renders every frame: {s:?}");
    assert!(stats(&r).faces_unseen >= 1);
    assert_eq!(rgb(r.read_probe_face(probe, behind).unwrap().sample_uv(0.5, 0.5)), Vec3::ZERO);
    assert!(near(rgb(r.read_probe_face(probe, front).unwrap().sample_uv(0.5, 0.5)), SKY, 0.02));
}

/// The flat mirror of the test above with a view that does not say which faces it samples:
/// an orthographic camera (the demand model knows perspective views only), or a `ProbeLight`
/// on the probe (filtered from the whole cubemap, whatever the camera sees): then the face
/// behind the mirror renders too (and shows the sky).
#[test]
fn faces_render_where_the_views_do_not_tell() {
    for case in ["orthographic", "probe light"] {
        let mut r = renderer();
        // Every face every frame: no frame short of faces after a filter pass.
        r.world_mut().insert_resource(CaptureBudget { faces_per_filter: 0, ..default() });
        let probe = flat_mirror(&mut r);
        let eye = Transform::from_xyz(0.5, 0.3, 4.0).looking_at(Vec3::ZERO, Vec3::Y);
        let projection = match case {
            "orthographic" => Projection::Orthographic(OrthographicProjection {
                scaling_mode: bevy::camera::ScalingMode::FixedVertical { viewport_height: 2.0 },
                ..OrthographicProjection::default_3d()
            }),
            _ => {
                r.world_mut().entity_mut(probe).insert(ProbeLight::default());
                Projection::Perspective(PerspectiveProjection { fov: FOV, ..default() })
            }
        };
        let camera = r.main_camera();
        r.world_mut().spawn((camera, projection, eye));
        settle_shaders(&mut r, 10);
        r.step(3);
        let behind = cubemap::face_uv(Vec3::NEG_Z).0;
        let s = schedule(&r, probe);
        assert!(s.needed(behind) && s.age[behind] == Some(0), "{case}: the face behind renders: {s:?}");
        let seen = rgb(r.read_probe_face(probe, behind).unwrap().sample_uv(0.5, 0.5));
        assert!(near(seen, SKY, 0.02), "{case}: the face behind shows {seen}, not the sky");
    }
}

/// A probe whose faces (32² = 1024 texels) are larger than the whole texel budget (256)
/// renders one face per frame, alone, instead of never (it was black before 2026-12-21).
#[test]
fn faces_larger_than_the_texel_budget_render_alone() {
    let mut r = renderer();
    r.world_mut().insert_resource(CaptureBudget { texels_per_frame: 256, ..default() });
    let probe = mirror_ring(&mut r, 1, 32)[0];
    spawn_camera(&mut r, Vec3::new(0.0, 1.0, 4.0), Vec3::new(1.5, 0.0, 0.0));
    settle_shaders(&mut r, 10);
    let mut faces_rendered = 0;
    for _ in 0..12 {
        r.step(1);
        let rendering = schedule(&r, probe).rendering.iter().filter(|&&f| f).count();
        assert!(rendering <= 1, "{rendering} faces in one frame");
        assert!(active_face_cameras(&mut r) <= 1);
        faces_rendered += rendering;
    }
    let s = schedule(&r, probe);
    assert!(faces_rendered >= 6, "{faces_rendered} faces rendered in 12 frames: {s:?}");
    assert!(s.captures.iter().all(|&c| c >= 1), "every face rendered: {s:?}");
}

/// Facing mirrors under a budget of 3 faces (fewer than they need): the faces taken each
/// frame, and so the cubemaps and every image, do not depend on the spawn order, and the
/// nested reflections still build up.
#[test]
fn budgeted_bounces_do_not_depend_on_spawn_order() {
    let run = |swap: bool| {
        let (mut r, [a, _]) = crate::probe_capture::facing_mirrors(swap);
        r.world_mut().insert_resource(CaptureBudget { faces_per_frame: 3, ..default() });
        warm_up(&mut r);
        (0..8)
            .map(|_| {
                r.step(1);
                assert!(stats(&r).faces_due > 3, "the budget is tighter than the scene's need");
                (r.read_main_view().unwrap(), r.read_probe_face(a, 0).unwrap())
            })
            .collect::<Vec<_>>()
    };
    let (a, b) = (run(false), run(true));
    for (t, (a, b)) in a.iter().zip(&b).enumerate() {
        assert!(a.0 == b.0 && a.1 == b.1, "frame {}: spawn order changed the image", t + 1);
    }
    let lum = |i: &bevy_prism::headless::LinearImage| {
        bevy_prism::optics::luminance(rgb(i.mean_uv(0.2, 0.2, 0.8, 0.8)))
    };
    assert!(lum(&a[7].1) > lum(&a[1].1), "the reflections build up under the budget");
}

/// Bad budgets and intervals fall back to sane values (with a warning) instead of stopping the
/// probes: a budget of 0 faces renders one face per frame, `Interval(0)` every frame, and an
/// `AutoResolution` with `min > max` uses the range between them (a mirror sphere filling much
/// of the view asks for more than 32: it gets 32).
#[test]
fn bad_budget_and_interval_fall_back() {
    let mut r = renderer();
    r.world_mut().insert_resource(CaptureBudget {
        faces_per_frame: 0,
        texels_per_frame: 0,
        bounces: 0,
        ..default()
    });
    let probe = r
        .world_mut()
        .spawn((
            ReflectionProbe { resolution: 8, update: ProbeUpdate::Interval(0), ..default() },
            Transform::IDENTITY,
        ))
        .id();
    let sphere = mesh(&mut r, sphere(1.0));
    let mirror = refractive(&mut r, RefractiveMaterial::mirror());
    let auto = r
        .world_mut()
        .spawn((
            sphere,
            mirror,
            ReflectionProbe { resolution: 8, ..default() },
            AutoResolution { min: 32, max: 8 },
            Transform::from_xyz(0.0, 0.0, 2.0),
        ))
        .id();
    spawn_camera(&mut r, Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO);
    r.step(1); // the views are built; they render from the next frame
    for _ in 0..12 {
        r.step(1);
        assert_eq!(stats(&r).faces_rendered, 1);
    }
    r.world_mut().insert_resource(CaptureBudget::UNLIMITED);
    r.step(3);
    assert!(schedule(&r, probe).rendering.iter().all(|&f| f), "Interval(0) acts as Interval(1)");
    assert_eq!(schedule(&r, probe).staleness(), Some(0));
    let size = r.world().get::<bevy_prism::ProbeCubemap>(auto).unwrap().resolution;
    assert_eq!(size, 32, "AutoResolution {{ min: 32, max: 8 }} acts as 8..=32");
}

/// Soak under a budget of 4 faces: 1,000 cycles of spawning a mirror sphere with a probe,
/// changing its resolution and despawning it, beside three live probes, leave capture views,
/// images, materials, GPU images and GPU objects at their baseline, and resident memory flat.
#[test]
fn budgeted_churn_returns_to_baseline() {
    use crate::memory::{MAX_GROWTH, churn_cycle, counts, growth};
    use bevy_prism::headless::{GpuObjectCounts, ResidentMemory};
    let mut r = renderer();
    r.world_mut().insert_resource(CaptureBudget { faces_per_frame: 4, ..default() });
    mirror_ring(&mut r, 3, 4);
    spawn_camera(&mut r, Vec3::new(0.0, 1.0, 5.0), Vec3::ZERO);
    let sphere = mesh(&mut r, sphere(0.3));
    let mirror = refractive(&mut r, RefractiveMaterial::mirror());
    let cycle = |r: &mut HeadlessRenderer, i: u32| churn_cycle(r, &sphere, &mirror, i);
    settle_shaders(&mut r, 20);
    for i in 0..10 {
        cycle(&mut r, i);
    }
    // GPU objects are counted with every face rendering: per-view buffers follow which views
    // were active last, which the budget otherwise varies.
    let snapshot = |r: &mut HeadlessRenderer| {
        r.world_mut().insert_resource(CaptureBudget::UNLIMITED);
        r.step(2);
        r.world_mut().insert_resource(CaptureBudget { faces_per_frame: 4, ..default() });
        (GpuObjectCounts::of(r), counts(r))
    };
    let (gpu, before) = snapshot(&mut r);
    let mut samples = Vec::new();
    for i in 0..1000 {
        cycle(&mut r, i);
        assert!(stats(&r).faces_rendered <= 4, "cycle {i}: over budget");
        if i % 10 == 0 {
            samples.push(ResidentMemory::now());
        }
    }
    let (growth, report) = growth(&samples, 10.0);
    assert!(r.exit_requested().is_none());
    assert!(growth <= MAX_GROWTH, "resident memory grows per cycle: {report}");
    let (after, counted) = snapshot(&mut r);
    assert_eq!(counted, before, "views, images, materials or GPU images left behind");
    let pairs = [
        (after.buffers, gpu.buffers),
        (after.textures, gpu.textures),
        (after.texture_views, gpu.texture_views),
        (after.bind_groups, gpu.bind_groups),
        (after.samplers, gpu.samplers),
        (after.render_pipelines, gpu.render_pipelines),
    ];
    assert!(pairs.iter().all(|(a, b)| a <= b), "GPU objects left behind: {after:?} after, {gpu:?} before");
}

/// Two facing perfect mirrors (reflectance 1, no tint) at 4² for 10,000 frames: the light
/// between them never exceeds the brightest thing they can see (the sky), and stays finite.
/// Slow (10 minutes on lavapipe, 2 cores):
/// `cargo test --all-features --test render -- --ignored facing_perfect_mirrors`.
#[test]
#[ignore]
fn facing_perfect_mirrors_stay_bounded() {
    let mut r = renderer();
    let mut probes = Vec::new();
    for (x, normal) in [(-1.0, Dir3::X), (1.0, Dir3::NEG_X)] {
        let plane = mesh(&mut r, Plane3d::new(*normal, Vec2::splat(2.0)));
        let material = refractive(&mut r, RefractiveMaterial::mirror());
        probes.push(
            r.world_mut()
                .spawn((
                    plane,
                    material,
                    ReflectionProbe { resolution: 4, ..default() },
                    PlanarReflection { mode: PlanarMode::Cubemap, ..default() },
                    Transform::from_xyz(x, 0.0, 0.0),
                ))
                .id(),
        );
    }
    spawn_camera(&mut r, Vec3::new(0.0, 3.0, 6.0), Vec3::ZERO);
    let brightest = SKY.max_element() + 1e-3;
    for block in 0..10 {
        r.step(1000);
        for &p in &probes {
            for face in 0..6 {
                let image = r.read_probe_face(p, face).unwrap();
                assert_eq!(
                    image.non_finite_count(),
                    0,
                    "frame {}: probe {p} face {face}",
                    (block + 1) * 1000
                );
                for y in 0..4 {
                    for x in 0..4 {
                        let c = rgb(image.get(x, y));
                        assert!(
                            c.max_element() <= brightest,
                            "frame {}: texel {c} above the sky",
                            (block + 1) * 1000
                        );
                    }
                }
            }
        }
    }
}

/// A NaN written into one face of probe A's cubemap (16² half floats) is gone within one
/// frame: B, which reflects A, reads it as black instead of spreading it, A's face renders
/// again, and no texel of either cubemap or of the main view is left non-finite.
#[test]
fn a_nan_in_a_cubemap_is_gone_within_a_frame() {
    use bevy::render::render_asset::RenderAssets;
    use bevy::render::render_resource::{
        Extent3d, Origin3d, TexelCopyBufferLayout, TexelCopyTextureInfo, TextureAspect,
    };
    use bevy::render::renderer::RenderQueue;
    use bevy::render::texture::GpuImage;
    let (mut r, [a, b]) = crate::probe_capture::facing_mirrors(false);
    warm_up(&mut r);
    r.step(3);
    let face = 0; // A's face towards B.
    let cube = r.world().get::<ProbeCubemap>(a).unwrap().image.id();
    let res = r.world().get::<ProbeCubemap>(a).unwrap().resolution;
    {
        let world = r.render_world().unwrap();
        let texture = &world.resource::<RenderAssets<GpuImage>>().get(cube).unwrap().texture;
        let nan = half::f16::NAN.to_bits().to_le_bytes();
        let bytes: Vec<u8> = (0..res * res * 4).flat_map(|_| nan).collect();
        world.resource::<RenderQueue>().write_texture(
            TexelCopyTextureInfo {
                texture,
                mip_level: 0,
                origin: Origin3d { x: 0, y: 0, z: face },
                aspect: TextureAspect::All,
            },
            &bytes,
            TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(res * 8), rows_per_image: Some(res) },
            Extent3d { width: res, height: res, depth_or_array_layers: 1 },
        );
    }
    r.step(1);
    for p in [a, b] {
        for f in 0..6 {
            let bad = r.read_probe_face(p, f).unwrap().non_finite_count();
            assert_eq!(bad, 0, "probe {p} face {f}: {bad} non-finite texels");
        }
    }
    assert_eq!(r.read_main_view().unwrap().non_finite_count(), 0);
}

/// Every pixel of the main view inside the disc of a sphere of `radius` at the origin.
fn disc_pixels(camera: &Transform, radius: f32) -> Vec<(u32, u32)> {
    let mut pixels = Vec::new();
    for y in 0..VIEW {
        for x in 0..VIEW {
            let ray = pixel_ray(camera, x, y, VIEW);
            // Inset by 2 % of the radius: silhouette pixels blend with the sky.
            if hit_sphere(camera.translation, ray, Vec3::ZERO, radius * 0.98).is_some() {
                pixels.push((x, y));
            }
        }
    }
    pixels
}

/// `AutoResolution`: a mirror sphere's probe takes the predicted size as the camera comes near
/// and goes away (π·D/8 rounded up to a power of two, D the projected extent of its box), and
/// through each change, under a budget of one face per frame shared with a second probe, the
/// sphere never shows a black pixel: the old cubemap stays bound until the new one holds
/// every face it needs.
#[test]
fn auto_resolution_follows_screen_size_without_flashing_black() {
    let mut r = renderer();
    r.world_mut().insert_resource(CaptureBudget { faces_per_frame: 1, ..default() });
    let sphere = mesh(&mut r, sphere(0.5));
    // Looked up by direction: a searched lookup takes the sky where a texel holds no distance,
    // which would hide a black face in this scene.
    let material = refractive(&mut r, centre_lookup(RefractiveMaterial::mirror()));
    let probe = r
        .world_mut()
        .spawn((
            sphere,
            material,
            ReflectionProbe { resolution: 16, ..default() },
            AutoResolution { min: 4, max: 64 },
            Transform::IDENTITY,
        ))
        .id();
    // A second probe, in view from afar only, competing for the one face per frame.
    let other = mesh(&mut r, crate::common::sphere(0.3));
    let other_material = refractive(&mut r, centre_lookup(RefractiveMaterial::mirror()));
    r.world_mut().spawn((
        other,
        other_material,
        ReflectionProbe { resolution: 8, ..default() },
        Transform::from_xyz(2.5, 0.0, 0.0),
    ));
    // The box's front face is d − 0.5 away and 1 wide: D = 1 / ((d − 0.5) · tan(fov/2)) · VIEW/2.
    let predict = |d: f32| {
        let extent = 1.0 / ((d - 0.5) * (FOV / 2.0).tan()) * VIEW as f32 / 2.0;
        ((extent * core::f32::consts::PI / 8.0).ceil() as u32).next_power_of_two().clamp(4, 64)
    };
    let (far, near_) = (10.0, 1.6);
    assert_eq!((predict(far), predict(near_)), (8, 64), "the scene spans the range");
    let mut camera = spawn_camera(&mut r, Vec3::new(0.0, 0.0, far), Vec3::ZERO);
    settle_shaders(&mut r, 20);
    r.step(24);
    let resolution = |r: &HeadlessRenderer| r.world().get::<ProbeCubemap>(probe).unwrap().resolution;
    assert_eq!(resolution(&r), predict(far), "far away");

    for d in [near_, far] {
        camera.translation = Vec3::new(0.0, 0.0, d);
        let mut q =
            r.world_mut().query_filtered::<&mut Transform, (With<Camera3d>, Without<ProbeFaceCamera>)>();
        for mut t in q.iter_mut(r.world_mut()) {
            *t = camera;
        }
        let pixels = disc_pixels(&camera, 0.5);
        let mut changed_at = None;
        for frame in 0..16 {
            r.step(1);
            let image = r.read_main_view().unwrap();
            let black = pixels.iter().filter(|&&(x, y)| rgb(image.get(x, y)).max_element() < 0.02).count();
            assert_eq!(black, 0, "d = {d}, frame {frame}: {black} of {} sphere pixels black", pixels.len());
            for &(x, y) in pixels.iter().step_by(7) {
                let got = rgb(image.get(x, y));
                assert!(
                    near(got, SKY, 0.05),
                    "d = {d}, frame {frame}, pixel ({x}, {y}): {got} is not the sky"
                );
            }
            if changed_at.is_none() && resolution(&r) == predict(d) {
                changed_at = Some(frame);
            }
        }
        assert!(changed_at.is_some(), "d = {d}: resolution {} instead of {}", resolution(&r), predict(d));
        // One frame to build the views, then at least one frame per needed face.
        let needed = (0..6).filter(|&f| schedule(&r, probe).needed(f)).count() as u32;
        assert!(
            changed_at.unwrap() > needed,
            "d = {d}: bound at frame {changed_at:?}, {needed} faces needed"
        );
    }
}
