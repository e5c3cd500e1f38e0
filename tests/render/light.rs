//! Probes lighting Bevy's `StandardMaterial` (`ProbeLight`).
//!
//! What the tests check: a metallic `StandardMaterial` sphere with roughness 0 lit by its probe
//! shows the predicted mirror reflection and the `RefractiveMaterial::mirror()` image of the same
//! probe within 0.03 on average (measured: 0.0005); roughness 0.5 blurs it (pixels of a pure
//! colour 99 % → 45 %) and keeps the mean within 15 %; the filter runs exactly on the frames after
//! the cubemap was rewritten, counted frame by frame through `EveryFrame`, `OnChange` convergence
//! (none after), a moved object (shown where predicted after its recapture) and a budget of 2
//! faces per frame (one pass per refreshed cubemap, every third frame); bad settings light
//! nothing and break nothing. Lavapipe has no texture binding arrays, so these run the
//! `LightVolume::Cameras` fallback.

use bevy::prelude::*;
use bevy_prism::LightStats;
use bevy_prism::headless::{HeadlessRenderer, LinearImage};
use bevy_prism::optics;
use bevy_prism::prelude::*;
use bevy_prism::{ProbeSchedule, ProbeStats};

use crate::common::*;

const RED: Vec3 = Vec3::new(1.0, 0.0, 0.0);
const EYE: Vec3 = Vec3::new(0.0, 0.0, 3.2);
const HALF: f32 = 1.2;
const CUBE: Vec3 = Vec3::new(2.2, 0.5, 2.2);

/// A unit sphere at the origin carrying a probe, a red cube beside it, the camera at `EYE`.
/// `material` is either a [`RefractiveMaterial`] mirror or a metallic `StandardMaterial`
/// (then the probe also gets a [`ProbeLight`]).
enum Surface {
    Mirror,
    Metal { roughness: f32 },
}

fn scene(surface: Surface, update: ProbeUpdate) -> (HeadlessRenderer, Entity, Entity, Transform) {
    let mut r = renderer();
    let cube = spawn_box(&mut r, CUBE, 2.0 * HALF, RED);
    let sphere_mesh = mesh(&mut r, sphere(1.0));
    let probe = ReflectionProbe { resolution: 64, update, ..default() };
    let entity = match surface {
        Surface::Mirror => {
            let mirror = refractive(&mut r, centre_lookup(RefractiveMaterial::mirror()));
            r.world_mut().spawn((sphere_mesh, mirror, probe, Transform::IDENTITY)).id()
        }
        Surface::Metal { roughness } => {
            let metal = StandardMaterial {
                base_color: Color::WHITE,
                metallic: 1.0,
                perceptual_roughness: roughness,
                ..default()
            };
            let metal = MeshMaterial3d(r.world_mut().resource_mut::<Assets<StandardMaterial>>().add(metal));
            let light = ProbeLight { volume: LightVolume::Cube(8.0), ..default() };
            r.world_mut().spawn((sphere_mesh, metal, probe, light, Transform::IDENTITY)).id()
        }
    };
    let camera = spawn_camera(&mut r, EYE, Vec3::ZERO);
    (r, entity, cube, camera)
}

/// What a mirror sphere shows at pixel `(x, y)`: red where the reflected ray, looked up from the
/// probe centre, hits the cube at `cube_center`, sky elsewhere; `None` off the sphere.
fn predict_mirror(camera: &Transform, cube_center: Vec3) -> impl Fn(u32, u32) -> Option<Vec3> + '_ {
    move |x, y| {
        let dir = pixel_ray(camera, x, y, VIEW);
        let t = hit_sphere(EYE, dir, Vec3::ZERO, 1.0)?;
        let reflected = optics::reflect(dir, (EYE + dir * t).normalize());
        Some(if hit_box(Vec3::ZERO, reflected, cube_center, HALF) { RED } else { SKY })
    }
}

/// Pixels well inside the sphere's silhouette (the polygonal rim differs between materials).
fn sphere_pixels(camera: &Transform) -> Vec<(u32, u32)> {
    (0..VIEW * VIEW)
        .map(|i| (i % VIEW, i / VIEW))
        .filter(|&(x, y)| {
            let dir = pixel_ray(camera, x, y, VIEW);
            hit_sphere(EYE, dir, Vec3::ZERO, 0.95).is_some()
        })
        .collect()
}

fn mean(image: &LinearImage, pixels: &[(u32, u32)]) -> Vec3 {
    pixels.iter().map(|&(x, y)| rgb(image.get(x, y))).sum::<Vec3>() / pixels.len() as f32
}

/// Fraction of `pixels` showing one of the scene's two pure colours (red or sky) within 0.05.
fn sharp_fraction(image: &LinearImage, pixels: &[(u32, u32)]) -> f32 {
    let sharp = pixels
        .iter()
        .filter(|&&(x, y)| {
            let c = rgb(image.get(x, y));
            near(c, RED, 0.05) || near(c, SKY, 0.05)
        })
        .count();
    sharp as f32 / pixels.len() as f32
}

fn render(surface: Surface) -> (LinearImage, Transform) {
    let (mut r, _, _, camera) = scene(surface, ProbeUpdate::EveryFrame);
    warm_up(&mut r);
    // Capture, filter (the frame after), shade.
    r.step(3);
    assert!(r.exit_requested().is_none(), "render error");
    (r.read_main_view().unwrap(), camera)
}

/// A metallic `StandardMaterial` sphere with roughness 0 lit by its probe shows the reflection a
/// `RefractiveMaterial::mirror()` shows with the same probe (both looked up by direction from
/// the probe centre): the predicted pixels, and the mirror's image within 0.03 on average. At
/// roughness 0.5 the reflection is blurred (far fewer pixels of a pure colour) but keeps its
/// mean.
#[test]
fn standard_material_reflects_the_probe() {
    let (metal, camera) = render(Surface::Metal { roughness: 0.0 });
    let (mirror, _) = render(Surface::Mirror);
    let (rough, _) = render(Surface::Metal { roughness: 0.5 });
    let cube_center = CUBE;
    let pixels = sphere_pixels(&camera);

    // Bevy clamps roughness to 0.089, which blurs edges by a texel or so: predicted pixels
    // within a 3-pixel displacement.
    let predict = predict_mirror(&camera, cube_center);
    let (compared, bad) = compare_within(&metal, &predict, 0.06, 3);
    assert!(compared > pixels.len() / 2, "too few pixels compared: {compared}");
    assert!(
        bad.len() * 50 <= compared,
        "{} of {compared} pixels of the metal sphere differ from the mirror prediction, e.g. {:?}",
        bad.len(),
        &bad[..bad.len().min(5)]
    );
    let red_core =
        pixels.iter().filter(|&&(x, y)| envelope_within(&predict, x, y, 3) == Some((RED, RED))).count();
    assert!(red_core >= 10, "the scene should show a large reflection ({red_core} core pixels)");

    let diff =
        pixels.iter().map(|&(x, y)| (rgb(metal.get(x, y)) - rgb(mirror.get(x, y))).abs()).sum::<Vec3>()
            / pixels.len() as f32;
    assert!(diff.max_element() < 0.03, "metal vs mirror: mean difference {diff}");

    let (sharp0, sharp5) = (sharp_fraction(&metal, &pixels), sharp_fraction(&rough, &pixels));
    let (mean0, mean5) = (mean(&metal, &pixels), mean(&rough, &pixels));
    println!("sharp {sharp0} -> {sharp5}, mean {mean0} -> {mean5}, metal-mirror {diff}");
    assert!(sharp0 > 0.85, "roughness 0 should be sharp: {sharp0}");
    assert!(sharp5 < 0.6 * sharp0, "roughness 0.5 should blur the reflection: {sharp5} vs {sharp0}");
    assert!(
        ((mean5 - mean0).abs() / mean0.max(Vec3::splat(0.05))).max_element() < 0.15,
        "roughness 0.5 should keep the mean: {mean5} vs {mean0}"
    );
}

/// Filtering runs exactly on the frames after the probe's cubemap was rewritten: never while it
/// is paused, once per captured cubemap, never again once an `OnChange` probe has converged; a
/// moved object shows in the metal after its recapture; and under a budget that spreads the
/// faces over three frames, once per three frames (once per refreshed cubemap).
#[test]
fn filtering_runs_only_after_the_cubemap_changed() {
    let (mut r, probe, cube, camera) = scene(Surface::Metal { roughness: 0.0 }, ProbeUpdate::EveryFrame);
    // Filter passes outside the budget first: six faces every frame (the debt is checked below).
    r.world_mut().insert_resource(CaptureBudget { faces_per_filter: 0, ..default() });
    warm_up(&mut r);
    assert_eq!(r.world().resource::<LightStats>().filtered, 0, "a probe that never captured was filtered");

    // Frame t captures, frame t + 1 filters, and the main world counts the pass in frame t + 2
    // (from the render world's log): after each frame, the passes counted equal the frames
    // that captured, all but the last two. `step` checks that every frame.
    let mut captured: Vec<bool> = Vec::new();
    let mut step = |r: &mut HeadlessRenderer, frames: u32| {
        for _ in 0..frames {
            r.step(1);
            captured.push(r.world().get::<ProbeSchedule>(probe).unwrap().rendering.iter().any(|&x| x));
            let n = captured.len();
            let want = captured[..n.saturating_sub(2)].iter().filter(|&&c| c).count() as u64;
            let stats = r.world().resource::<LightStats>();
            assert_eq!(stats.filtered, want, "frame {n}: captured {captured:?}, {} passes", stats.filtered);
            let requested = n >= 2 && captured[n - 2];
            assert_eq!(stats.filtering, requested as u32, "frame {n}: captured {captured:?}");
        }
        captured.iter().filter(|&&c| c).count()
    };
    assert_eq!(step(&mut r, 4), 4, "an EveryFrame probe skipped a frame");

    // OnChange: the captures owed for the switch, then nothing.
    set_probe_updates(&mut r, ProbeUpdate::OnChange);
    let switched = step(&mut r, 6);
    assert_eq!(step(&mut r, 5), switched, "a converged OnChange probe captured again");
    let before = r.read_main_view().unwrap();

    // Move the cube: recaptured, refiltered, shown where predicted.
    let moved = Vec3::new(-2.2, -0.5, 2.2);
    r.world_mut().get_mut::<Transform>(cube).unwrap().translation = moved;
    assert!(step(&mut r, 4) > switched, "the move was not captured");
    let after = r.read_main_view().unwrap();
    let predict = predict_mirror(&camera, moved);
    let (compared, bad) = compare_within(&after, &predict, 0.06, 3);
    assert!(
        bad.len() * 50 <= compared,
        "{} of {compared} pixels differ after the move, e.g. {:?}",
        bad.len(),
        &bad[..bad.len().min(5)]
    );
    let changed = sphere_pixels(&camera)
        .iter()
        .filter(|&&(x, y)| (rgb(after.get(x, y)) - rgb(before.get(x, y))).abs().max_element() > 0.3)
        .count();
    assert!(changed >= 20, "the moved cube should change the reflection ({changed} pixels)");

    // Two faces per frame: a cubemap is refreshed every third frame, and filtered once each.
    // With each pass counted as two faces, the frame after the pass was seen to run (two after
    // its request) renders none: every fourth frame.
    set_probe_updates(&mut r, ProbeUpdate::EveryFrame);
    for (faces_per_filter, period) in [(0, 3), (2, 4)] {
        r.world_mut().insert_resource(CaptureBudget { faces_per_frame: 2, faces_per_filter, ..default() });
        let mut requests = Vec::new();
        let mut faces_after_request = Vec::new();
        for frame in 0..18 {
            r.step(1);
            let faces =
                r.world().get::<ProbeSchedule>(probe).unwrap().rendering.iter().filter(|&&x| x).count();
            assert!(faces <= 2, "frame {frame}: {faces} faces over a budget of 2");
            if requests.last().is_some_and(|&f| f + 2 == frame) {
                let paid = r.world().resource::<ProbeStats>().faces_for_filters;
                faces_after_request.push((faces, paid));
            }
            if r.world().resource::<LightStats>().filtering > 0 {
                requests.push(frame);
            }
        }
        // The first request may come early (the switch from the previous budget).
        let steady = &requests[1..];
        assert!(
            steady.len() >= 3,
            "faces_per_filter {faces_per_filter}: filter requests at frames {requests:?}"
        );
        assert!(
            steady.windows(2).all(|w| w[1] - w[0] == period),
            "faces_per_filter {faces_per_filter}: filter requests at frames {requests:?}, not every {period}"
        );
        let want = if faces_per_filter == 0 { (2, 0) } else { (0, 2) };
        assert!(
            faces_after_request[1..].iter().all(|&f| f == want),
            "faces_per_filter {faces_per_filter}: (faces, faces for filters) two frames after each request {faces_after_request:?}"
        );
    }

    // A new face size: the old maps stay lit until the new ones are filtered (no black frame),
    // then the new cubemap's reflection shows.
    r.world_mut().insert_resource(CaptureBudget::UNLIMITED);
    r.world_mut().get_mut::<ReflectionProbe>(probe).unwrap().resolution = 32;
    let pixels = sphere_pixels(&camera);
    for frame in 0..8 {
        r.step(1);
        let view = r.read_main_view().unwrap();
        let dark = pixels.iter().filter(|&&(x, y)| rgb(view.get(x, y)).max_element() < 0.05).count();
        assert_eq!(dark, 0, "frame {frame} after the resize: {dark} black pixels on the metal sphere");
    }
    assert_eq!(r.world().get::<ProbeCubemap>(probe).unwrap().resolution, 32);
    let view = r.read_main_view().unwrap();
    let (compared, bad) = compare_within(&view, &predict, 0.08, 3);
    assert!(bad.len() * 50 <= compared, "{} of {compared} pixels differ after the resize", bad.len());
}

/// Bad settings switch the light off with a warning and break nothing: the probe's own
/// `RefractiveMaterial` object still shows its reflection.
#[test]
fn bad_probe_light_settings_light_nothing() {
    for bad in [
        ProbeLight { volume: LightVolume::Cube(0.0), ..default() },
        ProbeLight { volume: LightVolume::Cube(f32::NAN), ..default() },
        ProbeLight { intensity: -1.0, ..default() },
        ProbeLight { falloff: Vec3::splat(2.0), ..default() },
        ProbeLight { parallax: Some(Vec3::new(1.0, 0.0, 1.0)), ..default() },
    ] {
        assert!(bad.validate().is_err(), "{bad:?} should be refused");
    }
    let (mut r, probe, _, camera) = scene(Surface::Mirror, ProbeUpdate::EveryFrame);
    r.world_mut().entity_mut(probe).insert(ProbeLight { volume: LightVolume::Cube(-1.0), ..default() });
    // A metal sphere beside it, in the would-be volume: unlit (black) with the light off.
    let m = mesh(&mut r, sphere(0.3));
    let metal = StandardMaterial { metallic: 1.0, perceptual_roughness: 0.0, ..default() };
    let metal = MeshMaterial3d(r.world_mut().resource_mut::<Assets<StandardMaterial>>().add(metal));
    r.world_mut().spawn((m, metal, Transform::from_xyz(-0.7, 0.6, 1.0)));
    warm_up(&mut r);
    r.step(3);
    assert!(r.exit_requested().is_none(), "render error");
    assert_eq!(r.world().resource::<LightStats>().filtered, 0);
    let view = r.read_main_view().unwrap();
    let predict = predict_mirror(&camera, CUBE);
    let (compared, bad) = compare_within(
        &view,
        |x, y| {
            // Skip the small sphere's pixels and its (black) reflection in the mirror.
            let small = Vec3::new(-0.7, 0.6, 1.0);
            let dir = pixel_ray(&camera, x, y, VIEW);
            let t = hit_sphere(EYE, dir, Vec3::ZERO, 1.0);
            let reflected = t.map(|t| optics::reflect(dir, (EYE + dir * t).normalize()));
            let hides = hit_sphere(EYE, dir, small, 0.35).is_some()
                || reflected.is_some_and(|r| hit_sphere(Vec3::ZERO, r, small, 0.45).is_some());
            if hides { None } else { predict(x, y) }
        },
        0.06,
        2,
    );
    assert!(bad.len() * 50 <= compared, "{} of {compared} mirror pixels differ", bad.len());
    let (x, y) = (0..VIEW * VIEW)
        .map(|i| (i % VIEW, i / VIEW))
        .find(|&(x, y)| {
            hit_sphere(EYE, pixel_ray(&camera, x, y, VIEW), Vec3::new(-0.7, 0.6, 1.0), 0.2).is_some()
        })
        .unwrap();
    assert!(rgb(view.get(x, y)).max_element() < 0.02, "the metal sphere is lit: {}", view.get(x, y));
}
