//! Rough materials: a GGX lobe read from the probe's prefiltered cubemap, weighted by the
//! lobe's single-scattering albedo (`optics::rough`).
//!
//! What the tests check: in a uniform environment (a white furnace) a rough mirror and a rough
//! glass sphere show the environment times the albedo the CPU twin integrates; a rough
//! mirror's reflection of a black/white edge is blurred by the width the GGX lobe predicts
//! while a smooth one's stays sharp; only probes that rough materials read are filtered, and
//! only when their cubemap changes.

use bevy::prelude::*;
use bevy_prism::LightStats;
use bevy_prism::optics::{self, rough};
use bevy_prism::prelude::*;

use crate::common::*;

const EYE: Vec3 = Vec3::new(0.0, 0.0, 4.0);

/// A sphere of `material` (radius 1, its own probe) at the origin, seen from [`EYE`], in an
/// environment that is `grey` in every direction (the clear colour).
fn furnace(material: RefractiveMaterial, grey: f32) -> (bevy_prism::headless::HeadlessRenderer, Transform) {
    let mut r = renderer();
    r.world_mut().insert_resource(ClearColor(Color::linear_rgb(grey, grey, grey)));
    spawn_refractive_sphere(&mut r, Vec3::ZERO, 1.0, material, 64);
    let camera = spawn_camera(&mut r, EYE, Vec3::ZERO);
    settle_shaders(&mut r, 20);
    r.step(6);
    assert!(r.exit_requested().is_none(), "render error");
    (r, camera)
}

/// A white furnace: what a rough surface keeps of a uniform environment is the GGX lobe's
/// directional albedo (energy single scattering loses at high roughness is predicted, not
/// hidden), through one interface for the mirror and through the whole sphere for glass.
#[test]
fn rough_mirror_and_glass_in_a_furnace_keep_the_predicted_albedo() {
    let grey = 0.5;
    for material in [
        RefractiveMaterial { roughness: 0.7, ..RefractiveMaterial::mirror() },
        RefractiveMaterial { roughness: 0.5, abbe: f32::INFINITY, ..RefractiveMaterial::glass() },
    ] {
        let optics = material.optics();
        let (mut r, camera) = furnace(centre_lookup(material.clone()), grey);
        let view = r.read_main_view().unwrap();
        dump(&format!("furnace_{}", material.roughness), &view);
        assert_eq!(bad_texels(&view).0, 0);
        let predict = predict_sphere_in(|_, _| Vec3::splat(grey), &optics, &camera, Vec3::ZERO, 1.0);
        assert_matches(&view, &predict, 0.02, 2.0);
        // The prediction is the integral: the sphere's centre keeps E(1, α) of the light, less
        // than all of it (a shader that ignored the loss would show `grey`).
        let centre = rgb(view.get(VIEW / 2, VIEW / 2)).x;
        let kept = rough::albedo_integral(1.0, rough::alpha(material.roughness), 128);
        assert!(kept < 0.95, "{kept}");
        assert!((centre - grey * kept).abs() < 0.02, "centre {centre}, predicted {}", grey * kept);
    }
}

/// The sphere's middle row across an edge that runs down its middle: the mean absolute error
/// against `predict(pixel ray, hit point, normal)` on the middle third, and the widths (pixels
/// between 15 % and 85 % of `kept`, the albedo) of the prediction and of the render.
fn edge_profile(
    view: &bevy_prism::headless::LinearImage,
    camera: &Transform,
    kept: impl Fn(Vec3, Vec3) -> f32,
    predict: impl Fn(Vec3, Vec3, Vec3) -> f32,
) -> (f32, usize, usize) {
    let row = VIEW / 2;
    let (mut error, mut n, mut predicted_width, mut rendered_width) = (0.0, 0, 0, 0);
    for x in 0..VIEW {
        let dir = pixel_ray(camera, x, row, VIEW);
        let Some(t) = hit_sphere(EYE, dir, Vec3::ZERO, 1.0) else { continue };
        let p = EYE + t * dir;
        if p.x.abs() > 0.35 {
            continue;
        }
        let normal = p.normalize();
        let kept = kept(dir, normal);
        let predicted = kept * predict(dir, p, normal);
        let got = rgb(view.get(x, row)).x;
        error += (got - predicted).abs();
        n += 1;
        predicted_width += usize::from(predicted > 0.15 * kept && predicted < 0.85 * kept);
        rendered_width += usize::from(got > 0.15 * kept && got < 0.85 * kept);
    }
    assert!(n > 15, "{n} pixels across the edge");
    (error / n as f32, predicted_width, rendered_width)
}

/// The albedo a mirror of `roughness` keeps for the eye ray `dir` at `normal`.
fn kept(roughness: f32) -> impl Fn(Vec3, Vec3) -> f32 {
    move |dir, normal| {
        if roughness > 0.0 {
            rough::albedo(rough::table(), roughness, (-dir.dot(normal)).clamp(0.0, 1.0))
        } else {
            1.0
        }
    }
}

/// The direction a mirror of GGX `alpha` reads for the eye ray `dir` at `normal`.
fn read_direction(dir: Vec3, normal: Vec3, alpha: f32) -> Vec3 {
    let mirrored = optics::reflect(dir, normal);
    if alpha > 0.0 { rough::dominant_direction(normal, mirrored, alpha) } else { mirrored }
}

/// A mirror sphere facing a wall whose right half is white (the sky black): the reflection of
/// the wall's edge runs down the sphere's middle. Smooth, it is a step one pixel wide; at
/// roughness 0.35 the GGX lobe spreads it, and the pixels across it follow the share of the
/// lobe that sees white (`rough::lobe_share`, the lobe Bevy's filter integrates) times the
/// albedo.
#[test]
fn rough_mirror_blurs_an_edge_by_the_predicted_width() {
    let wall = 6.0;
    let mut widths = Vec::new();
    for roughness in [0.0, 0.35] {
        let mut r = renderer();
        r.world_mut().insert_resource(ClearColor(Color::BLACK));
        let m = mesh(&mut r, Rectangle::new(40.0, 80.0));
        let white = unlit(&mut r, Vec3::ONE);
        // Facing the sphere (−z); its left edge at x = 0.
        r.world_mut().spawn((
            m,
            white,
            Transform::from_xyz(20.0, 0.0, wall).with_rotation(Quat::from_rotation_y(std::f32::consts::PI)),
        ));
        let material = RefractiveMaterial { roughness, ..RefractiveMaterial::mirror() };
        spawn_refractive_sphere(&mut r, Vec3::ZERO, 1.0, material, 128);
        let camera = spawn_camera(&mut r, EYE, Vec3::ZERO);
        settle_shaders(&mut r, 20);
        r.step(6);
        let view = r.read_main_view().unwrap();
        dump(&format!("rough_edge_{roughness}"), &view);
        let alpha = rough::alpha(roughness);
        let (error, predicted, rendered) = edge_profile(&view, &camera, kept(roughness), |dir, p, normal| {
            let read = read_direction(dir, normal, alpha);
            let hit = p + read * ((wall - p.z) / read.z);
            if alpha > 0.0 {
                rough::lobe_share(hit.normalize(), alpha, Vec3::X, 96)
            } else {
                f32::from(hit.x > 0.0)
            }
        });
        assert!(error < 0.06, "roughness {roughness}: mean error {error} across the edge");
        widths.push((predicted, rendered));
    }
    let ((_, sharp), (predicted, rendered)) = (widths[0], widths[1]);
    assert!(sharp <= 2, "the smooth mirror's edge is {sharp} px wide");
    assert!(predicted >= 4, "the predicted blur is only {predicted} px");
    let ratio = rendered as f32 / predicted as f32;
    assert!((0.6..=1.6).contains(&ratio), "blur {rendered} px, predicted {predicted} px");
}

/// A rough mirror with a cubemap of your own (box-filtered mips, no probe and no GGX chain)
/// reads the mip level as wide as the lobe: its edge is blurred about as wide as the lobe
/// predicts (coarser: box texels, not the lobe's shape), not left sharp.
#[test]
fn a_rough_mirror_blurs_a_cubemap_of_its_own() {
    // White where the direction has x > 0: u in (0.5, 1) of the equirectangular image.
    let (w, h) = (256u32, 128u32);
    let source = rgba32f(w, h, (0..w * h).map(|i| Vec3::splat(if (i % w) >= w / 2 { 1.0 } else { 0.0 })));
    let (cube, _) = bevy_prism::equirect_to_cubemap(&source, 128).unwrap();
    let roughness = 0.35;
    let alpha = rough::alpha(roughness);
    let mut r = renderer();
    r.world_mut().insert_resource(ClearColor(Color::BLACK));
    let cube = r.world_mut().resource_mut::<Assets<Image>>().add(cube);
    let material = RefractiveMaterial { roughness, environment: Some(cube), ..RefractiveMaterial::mirror() };
    let (m, mat) = (mesh(&mut r, sphere(1.0)), refractive(&mut r, material));
    r.world_mut().spawn((m, mat, Transform::IDENTITY));
    let camera = spawn_camera(&mut r, EYE, Vec3::ZERO);
    settle_shaders(&mut r, 20);
    r.step(3);
    let view = r.read_main_view().unwrap();
    dump("rough_own_environment", &view);
    let (error, predicted, rendered) = edge_profile(&view, &camera, kept(roughness), |dir, _, normal| {
        rough::lobe_share(read_direction(dir, normal, alpha), alpha, Vec3::X, 96)
    });
    assert!(error < 0.1, "mean error {error} across the edge");
    let ratio = rendered as f32 / predicted as f32;
    assert!((0.5..=2.0).contains(&ratio), "blur {rendered} px, predicted {predicted} px");
}

/// Only a probe that a rough material reads is filtered (and lights nothing); the material
/// then reads the filtered chain, not the cubemap itself; a paused probe is not filtered again.
#[test]
fn only_probes_that_rough_materials_read_are_filtered() {
    for roughness in [0.0, 0.4] {
        let mut r = renderer();
        let backdrop = Backdrop::quadrants(6.0, 20.0);
        backdrop.spawn(&mut r);
        let probe = spawn_refractive_sphere(
            &mut r,
            Vec3::ZERO,
            1.0,
            RefractiveMaterial { roughness, ..RefractiveMaterial::mirror() },
            64,
        );
        spawn_camera(&mut r, EYE, Vec3::ZERO);
        settle_shaders(&mut r, 20);
        r.step(6);
        let stats = r.world().resource::<LightStats>().clone();
        let handle = r.world().get::<MeshMaterial3d<RefractiveMaterial>>(probe).unwrap().0.clone();
        let binding =
            r.world().resource::<Assets<RefractiveMaterial>>().get(&handle).unwrap().binding.clone();
        if roughness == 0.0 {
            assert_eq!((stats.rough_only, stats.filtered), (0, 0), "a smooth material costs no filtering");
            assert!(binding.rough_environment.is_none());
            continue;
        }
        assert_eq!((stats.lights, stats.rough_only), (0, 1));
        assert!(stats.filtered > 0, "{stats:?}");
        let chain = binding.rough_environment.expect("a rough material binds a chain");
        assert_ne!(
            Some(chain.id()),
            binding.environment.map(|e| e.id()),
            "still reading the unfiltered cubemap"
        );
        set_probe_updates(&mut r, ProbeUpdate::Paused);
        r.step(2);
        let before = r.world().resource::<LightStats>().filtered;
        r.step(4);
        assert_eq!(r.world().resource::<LightStats>().filtered, before, "a paused probe was filtered again");
    }
}

/// The point of the unit sphere at the origin whose normal is the half vector of the direction
/// to the light (`to_light`, or towards `light` when given) and the view from `eye`: where a
/// narrow GGX lobe's highlight peaks.
fn glint_point(eye: Vec3, to_light: impl Fn(Vec3) -> Vec3) -> Vec3 {
    let mut p = eye.normalize();
    for _ in 0..50 {
        p = ((eye - p).normalize() + to_light(p)).normalize();
    }
    p
}

/// A mirror sphere of `roughness` in a black world, lit by `light`, optionally behind a black
/// box above it in the light's way: the main view, the camera, and the sphere's brightest
/// pixel and its value.
fn lit_sphere(
    roughness: f32,
    light: impl Bundle,
    blocker: Option<Vec3>,
) -> (bevy_prism::headless::LinearImage, Transform, (u32, u32), f32) {
    let mut r = renderer();
    r.world_mut().insert_resource(ClearColor(Color::BLACK));
    r.world_mut().spawn(light);
    if let Some(at) = blocker {
        let m = mesh(&mut r, Cuboid::from_length(2.0));
        let black = unlit(&mut r, Vec3::ZERO);
        r.world_mut().spawn((m, black, Transform::from_translation(at)));
    }
    spawn_refractive_sphere(
        &mut r,
        Vec3::ZERO,
        1.0,
        RefractiveMaterial { roughness, ..RefractiveMaterial::mirror() },
        32,
    );
    let camera = spawn_camera(&mut r, EYE, Vec3::ZERO);
    settle_shaders(&mut r, 20);
    r.step(4);
    let view = r.read_main_view().unwrap();
    dump(&format!("glint_{roughness}_{}", blocker.is_some()), &view);
    assert_eq!(bad_texels(&view).0, 0);
    let mut best = ((0, 0), 0.0f32);
    for y in 0..VIEW {
        for x in 0..VIEW {
            let v = optics::luminance(rgb(view.get(x, y)));
            if hit_sphere(EYE, pixel_ray(&camera, x, y, VIEW), Vec3::ZERO, 1.0).is_some() && v > best.1 {
                best = ((x, y), v);
            }
        }
    }
    (view, camera, best.0, best.1)
}

/// A sun glints on a rough mirror where the half vector of the sun and the eye is the normal,
/// not on a smooth one (no highlight of a delta light, as in a path tracer), and not where a
/// box casts its shadow over the glint.
#[test]
fn a_sun_glints_on_a_rough_sphere_where_the_half_vector_says() {
    let to_sun = Vec3::new(-0.5, 1.0, 0.6).normalize();
    let sun = || {
        (
            DirectionalLight { illuminance: 10_000.0, shadow_maps_enabled: true, ..default() },
            Transform::IDENTITY.looking_to(-to_sun, Vec3::Y),
        )
    };
    let (_, camera, at, peak) = lit_sphere(0.3, sun(), None);
    let want = project(&camera, FOV, VIEW, VIEW, glint_point(EYE, |_| to_sun));
    let off = Vec2::new(at.0 as f32 + 0.5, at.1 as f32 + 0.5).distance(want);
    assert!(peak > 0.5, "the glint peaks at only {peak}");
    assert!(off < 3.0, "glint at {at:?}, the half vector puts it at {want}");
    let (_, _, _, smooth) = lit_sphere(0.0, sun(), None);
    assert!(smooth < 0.02, "a smooth mirror shows {smooth} of a delta light");
    let (_, _, _, shadowed) = lit_sphere(0.3, sun(), Some(to_sun * 3.2));
    assert!(shadowed < 0.1 * peak, "the shadowed glint keeps {shadowed} of {peak}");
}

/// A point light's highlight falls off with the inverse square of its distance from the glint
/// (Bevy's falloff, its range far beyond: `(1 − (d / range)⁴)²` differs from 1 by less than
/// 10⁻³ here), moved from 3 to 6 units from the sphere's centre along the same ray.
#[test]
fn a_point_lights_highlight_falls_off_with_distance() {
    let towards = Vec3::new(0.6, 0.8, 0.9).normalize();
    let peak = |d: f32| {
        let light = (
            PointLight {
                intensity: 4.0e6,
                range: 100.0,
                radius: 0.0,
                shadow_maps_enabled: false,
                ..default()
            },
            Transform::from_translation(towards * d),
        );
        let (_, camera, at, peak) = lit_sphere(0.3, light, None);
        let glint = glint_point(EYE, |p| (towards * d - p).normalize());
        let want = project(&camera, FOV, VIEW, VIEW, glint);
        let off = Vec2::new(at.0 as f32 + 0.5, at.1 as f32 + 0.5).distance(want);
        assert!(off < 3.0, "highlight at {at:?}, the half vector puts it at {want}");
        (peak, glint.distance(towards * d))
    };
    let ((near, d_near), (far, d_far)) = (peak(3.0), peak(6.0));
    let want = (d_far / d_near).powi(2);
    let ratio = near / far;
    assert!(
        near > 0.5 && (ratio / want - 1.0).abs() < 0.25,
        "peaks {near} and {far}: ratio {ratio}, predicted {want}"
    );
}
