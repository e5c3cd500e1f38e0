//! Equirectangular skyboxes: the camera's sky, and so the probes' background.
//!
//! What the tests check: an axis-coded equirectangular sky lands on the right probe faces;
//! switching skies at runtime updates the probes; a uniform sky lights a matte sphere as Lambert
//! predicts (through the GPU filter); the shipped `sky.exr` loads with its 11 negative texels
//! clamped; a missing or a corrupt file keeps the scene running.

use bevy::camera::Exposure;
use bevy::prelude::*;
use bevy_prism::EquirectSkyboxCubemap;
use bevy_prism::prelude::*;

use crate::common::*;

/// The colour of the axis a direction is closest to (±X, ±Y, ±Z in cube face order).
fn axis_color(d: Vec3) -> Vec3 {
    const COLORS: [Vec3; 6] = [
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(0.0, 0.0, 1.0),
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(1.0, 0.0, 1.0),
        Vec3::new(0.0, 1.0, 1.0),
    ];
    let a = d.abs();
    let i = if a.x >= a.y && a.x >= a.z {
        if d.x > 0.0 { 0 } else { 1 }
    } else if a.y >= a.z {
        if d.y > 0.0 { 2 } else { 3 }
    } else if d.z > 0.0 {
        4
    } else {
        5
    };
    COLORS[i]
}

/// An equirectangular image coloured by the nearest world axis, with a few negative texels.
fn axis_coded_equirect() -> Image {
    let (w, h) = (128u32, 64u32);
    rgba32f(
        w,
        h,
        (0..w * h).map(|i| {
            let (x, y) = (i % w, i / w);
            let phi = ((x as f32 + 0.5) / w as f32 - 0.5) * 2.0 * core::f32::consts::PI;
            let theta = (y as f32 + 0.5) / h as f32 * core::f32::consts::PI;
            let d = Vec3::new(theta.sin() * phi.sin(), theta.cos(), -theta.sin() * phi.cos());
            if x == 5 && y < 3 { Vec3::splat(-4.0) } else { axis_color(d) }
        }),
    )
}

/// The camera's equirectangular sky becomes its `Skybox` and shows in a probe's faces on the
/// right faces: each face centre shows the colour of the world axis it looks along (so the
/// equirect mapping, the cube conversion and the capture agree), at brightness × exposure;
/// the negative texels were clamped and counted.
#[test]
fn equirect_sky_shows_in_probe_faces() {
    let mut r = renderer();
    let sky = r.world_mut().resource_mut::<Assets<Image>>().add(axis_coded_equirect());
    let probe = r.world_mut().spawn(ReflectionProbe { resolution: 32, ..default() }).id();
    let camera = r.main_camera();
    let brightness = 1000.0;
    let cam = r
        .world_mut()
        .spawn((
            camera,
            EquirectSkybox { image: sky, face_size: 64, brightness, environment_light: None },
            Transform::from_xyz(0.0, 0.0, 5.0),
        ))
        .id();
    warm_up(&mut r);
    r.step(1);
    let report = r.world().get::<EquirectSkyboxCubemap>(cam).expect("converted").report.clone();
    assert_eq!(report.clamped_texels, 3);
    let scale = brightness * Exposure::default().exposure();
    for face in 0..6 {
        let dir = bevy_prism::cubemap::face_direction(face, 0.5, 0.5);
        let want = axis_color(dir) * scale;
        let got = rgb(r.read_probe_face(probe, face).unwrap().mean_uv(0.35, 0.35, 0.65, 0.65));
        assert!(near(got, want, 0.02), "face {face} ({dir}): {got}, want {want}");
    }
    let view = r.read_main_view().unwrap();
    assert_eq!(bad_texels(&view), (0, 0));
}

/// Switching the sky at runtime: the probe shows the new sky on the next frames.
#[test]
fn switching_the_sky_updates_probes() {
    let mut r = renderer();
    let solid = |c: Vec3| rgba32f(8, 4, (0..8 * 4).map(|_| c));
    let (a, b) = (Vec3::new(0.2, 0.1, 0.0), Vec3::new(0.0, 0.3, 0.6));
    let (sky_a, sky_b) = {
        let mut images = r.world_mut().resource_mut::<Assets<Image>>();
        (images.add(solid(a)), images.add(solid(b)))
    };
    let probe = r.world_mut().spawn(ReflectionProbe { resolution: 16, ..default() }).id();
    let camera = r.main_camera();
    let cam =
        r.world_mut().spawn((camera, EquirectSkybox::new(sky_a), Transform::from_xyz(0.0, 0.0, 5.0))).id();
    warm_up(&mut r);
    r.step(1);
    let scale = 1000.0 * Exposure::default().exposure();
    let seen = |r: &mut bevy_prism::headless::HeadlessRenderer| {
        rgb(r.read_probe_face(probe, 2).unwrap().sample_uv(0.5, 0.5))
    };
    assert!(near(seen(&mut r), a * scale, 0.01));
    r.world_mut().get_mut::<EquirectSkybox>(cam).unwrap().image = sky_b;
    r.step(3);
    assert!(near(seen(&mut r), b * scale, 0.01), "{}", seen(&mut r));
}

/// A real HDRI through Bevy's EXR loader: it converts, and the loader reports the file's
/// negative texels (11 in sky.exr, as measured when the asset set was prepared).
#[test]
fn shipped_hdri_loads_and_is_clamped() {
    let mut r = renderer();
    let sky = r.world().resource::<AssetServer>().load::<Image>("hdri/sky.exr");
    let camera = r.main_camera();
    let cam = r.world_mut().spawn((camera, EquirectSkybox::new(sky), Transform::IDENTITY)).id();
    for _ in 0..200 {
        r.step(1);
        if r.world().get::<EquirectSkyboxCubemap>(cam).is_some() {
            break;
        }
    }
    let converted = r.world().get::<EquirectSkyboxCubemap>(cam).expect("sky.exr converted");
    assert_eq!(converted.report.clamped_texels, 11);
    r.step(1);
    let view = r.read_main_view().unwrap();
    assert_eq!(view.non_finite_count(), 0);
    assert!(view.pixels.iter().all(|p| p.truncate().min_element() >= 0.0));
}

/// Loads `path` as the camera's sky, expects the load to fail, and checks that the scene keeps
/// rendering: no error exit, no skybox, the probe shows the clear colour.
fn assert_bad_sky_keeps_scene_running(path: &str) {
    let mut r = renderer();
    let sky = r.world().resource::<AssetServer>().load::<Image>(path.to_string());
    let probe = r.world_mut().spawn(ReflectionProbe { resolution: 16, ..default() }).id();
    let camera = r.main_camera();
    let cam = r.world_mut().spawn((camera, EquirectSkybox::new(sky.clone()), Transform::IDENTITY)).id();
    settle_shaders(&mut r, 20);
    r.step(5);
    assert!(r.exit_requested().is_none());
    let state = r.world().resource::<AssetServer>().get_load_state(sky.id());
    assert!(matches!(state, Some(bevy::asset::LoadState::Failed(_))), "{path}: {state:?}");
    assert!(r.world().get::<EquirectSkyboxCubemap>(cam).is_none());
    assert!(r.world().get::<bevy::core_pipeline::Skybox>(cam).is_none());
    let face = r.read_probe_face(probe, 0).unwrap();
    assert!(near(rgb(face.sample_uv(0.5, 0.5)), SKY, 0.01));
}

/// A missing file: an error naming the path, and the scene keeps rendering.
#[test]
fn missing_hdri_keeps_the_scene_running() {
    assert_bad_sky_keeps_scene_running("hdri/does-not-exist.exr");
}

/// `environment_light`: the sky lights the scene. Under a uniform sky of radiance `L`, a matte
/// white sphere facing the camera shows Lambert's `albedo · L` at the camera's exposure.
#[test]
fn sky_lights_the_scene() {
    let mut r = renderer();
    let c = Vec3::new(0.5, 0.25, 1.0);
    let sky = rgba32f(32, 16, (0..32 * 16).map(|_| c));
    let sky = r.world_mut().resource_mut::<Assets<Image>>().add(sky);
    let albedo = 0.8;
    let m = mesh(&mut r, sphere(1.0));
    let material = r.world_mut().resource_mut::<Assets<StandardMaterial>>().add(StandardMaterial {
        base_color: Color::linear_rgb(albedo, albedo, albedo),
        perceptual_roughness: 1.0,
        reflectance: 0.0,
        ..default()
    });
    r.world_mut().spawn((m, MeshMaterial3d(material)));
    let camera = r.main_camera();
    let intensity = 1000.0;
    r.world_mut().spawn((
        camera,
        EquirectSkybox { environment_light: Some(intensity), face_size: 32, ..EquirectSkybox::new(sky) },
        Transform::from_xyz(0.0, 0.0, 4.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    settle_shaders(&mut r, 20);
    r.step(2);
    let view = r.read_main_view().unwrap();
    let want = albedo * c * intensity * Exposure::default().exposure();
    let got = rgb(view.get(VIEW / 2, VIEW / 2));
    assert!(
        (got - want).abs().max_element() < 0.05 * want.max_element(),
        "lit sphere {got}, Lambert predicts {want}"
    );
}

/// A corrupt file: the loader fails, an error names the path, and the scene keeps rendering.
#[test]
fn corrupt_hdri_keeps_the_scene_running() {
    assert_bad_sky_keeps_scene_running("tests/corrupt.exr");
}
