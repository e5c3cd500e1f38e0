//! Baked probes: a converged cubemap written to KTX2 and loaded back (`BakeProbe`,
//! `BakedCubemap`).
//!
//! What the tests check: a probe among six coloured boxes bakes to KTX2, Bevy's loader reads it
//! back equal to the live faces texel for texel, and loaded into a scene without the boxes a
//! mirror shows the six colours where predicted while the probe captures nothing; a bake of an
//! `EveryFrame` probe whose mirror is hidden, started after six boxes were placed around it,
//! writes the boxes (not the sky its faces last showed), also under a budget of 2 faces with the
//! size changed in the same frame; a missing and a corrupt file leave the probe capturing live
//! (the mirror shows the live scene).

use std::path::{Path, PathBuf};

use bevy::prelude::*;
use bevy_prism::cubemap::face_direction;
use bevy_prism::headless::HeadlessRenderer;
use bevy_prism::optics;
use bevy_prism::prelude::*;
use bevy_prism::{BakeProbe, ProbeBaked};
use bevy_prism::{BakedCubemap, ProbeSchedule};

use crate::common::*;

const BOX_DISTANCE: f32 = 4.0;
const BOX_HALF: f32 = 1.2;
const EYE: Vec3 = Vec3::new(0.0, 0.0, 5.0);

fn folder(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("bevy_prism-bake-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn renderer_in(dir: &Path) -> HeadlessRenderer {
    let mut r = HeadlessRenderer::with_asset_folder(VIEW, VIEW, dir);
    r.world_mut().insert_resource(ClearColor(Color::linear_rgb(SKY.x, SKY.y, SKY.z)));
    r.world_mut().insert_resource(GlobalAmbientLight::NONE);
    r
}

/// The box colour a ray from the probe centre (the origin) sees, or the sky.
fn six_colours(dir: Vec3) -> Vec3 {
    for face in 0..6 {
        let centre = face_direction(face, 0.5, 0.5).normalize() * BOX_DISTANCE;
        if hit_box(Vec3::ZERO, dir, centre, BOX_HALF) {
            return AXIS_COLORS[face];
        }
    }
    SKY
}

/// Six boxes around the origin, one per face direction, coloured `AXIS_COLORS`.
fn six_boxes(r: &mut HeadlessRenderer) {
    for (face, color) in AXIS_COLORS.iter().enumerate() {
        let centre = face_direction(face, 0.5, 0.5).normalize() * BOX_DISTANCE;
        spawn_box(r, centre, 2.0 * BOX_HALF, *color);
    }
}

/// Steps until a bake reports (at most 30 frames), and returns the reports.
fn bake_reports(r: &mut HeadlessRenderer) -> Vec<ProbeBaked> {
    let mut reports = Vec::new();
    for _ in 0..30 {
        r.step(1);
        reports.extend(r.world_mut().resource_mut::<Messages<ProbeBaked>>().drain());
        if !reports.is_empty() {
            break;
        }
    }
    reports
}

/// A mirror sphere at the origin seen from `EYE`, reflecting `environment` by direction.
fn predict_mirror(
    camera: &Transform,
    environment: impl Fn(Vec3) -> Vec3,
) -> impl Fn(u32, u32) -> Option<Vec3> {
    let camera = *camera;
    move |x, y| {
        let dir = pixel_ray(&camera, x, y, VIEW);
        let t = hit_sphere(EYE, dir, Vec3::ZERO, 1.0)?;
        Some(environment(optics::reflect(dir, (EYE + dir * t).normalize())))
    }
}

fn spawn_mirror(r: &mut HeadlessRenderer, extra: impl Bundle) -> Entity {
    let m = mesh(r, sphere(1.0));
    let mirror = refractive(r, centre_lookup(RefractiveMaterial::mirror()));
    let probe = ReflectionProbe { resolution: 32, update: ProbeUpdate::Once, ..default() };
    r.world_mut().spawn((m, mirror, probe, Transform::IDENTITY, extra)).id()
}

/// A probe among six coloured boxes bakes to a KTX2 file that Bevy's loader reads back equal to
/// the live faces, texel for texel (both half floats: exactly); loaded into another scene with
/// no boxes, a mirror sphere shows the six colours where the geometry predicts (orientation
/// survives the round trip) and the probe captures nothing.
#[test]
fn baked_cubemap_round_trips() {
    let dir = folder("round-trip");
    let file = dir.join("six.ktx2");
    let _ = std::fs::remove_file(&file);

    let mut r = renderer_in(&dir);
    six_boxes(&mut r);
    let probe = spawn_mirror(&mut r, BakeProbe { path: file.clone() });
    let observed = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let seen = observed.clone();
    r.world_mut()
        .entity_mut(probe)
        .observe(move |baked: On<ProbeBaked>| seen.lock().unwrap().push(baked.clone()));
    spawn_camera(&mut r, EYE, Vec3::ZERO);
    let reports = bake_reports(&mut r);
    assert_eq!(reports.len(), 1, "one ProbeBaked message: {reports:?}");
    assert_eq!(reports[0], ProbeBaked { probe, path: file.clone(), result: Ok(32) });
    assert_eq!(*observed.lock().unwrap(), reports, "the entity event reaches the probe's observer");
    assert!(r.world().get::<BakeProbe>(probe).is_none(), "BakeProbe stays after the bake");

    let bytes = std::fs::read(&file).unwrap();
    let image = bevy_prism::internal::read_ktx2(&bytes).unwrap();
    assert_eq!(bevy_prism::internal::check_cubemap(&image), Ok(32));
    let data = image.data.unwrap();
    let half = |i: usize| half::f16::from_le_bytes([data[2 * i], data[2 * i + 1]]).to_f32();
    let mut differ = 0;
    for f in 0..6 {
        let face = r.read_probe_face(probe, f).unwrap();
        for (i, texel) in face.pixels.iter().enumerate() {
            let base = (f * 32 * 32 + i) * 4;
            let file_texel = Vec4::new(half(base), half(base + 1), half(base + 2), half(base + 3));
            differ += (file_texel != *texel) as usize;
        }
    }
    assert_eq!(differ, 0, "texels of the file differ from the live faces");

    // Loaded back, without the boxes.
    let mut r = renderer_in(&dir);
    let handle = r.world().resource::<AssetServer>().load("six.ktx2");
    let probe = spawn_mirror(&mut r, BakedCubemap(handle));
    let camera = spawn_camera(&mut r, EYE, Vec3::ZERO);
    settle_shaders(&mut r, 20);
    r.step(2);
    let view = r.read_main_view().unwrap();
    let (compared, bad) = compare_robust(&view, predict_mirror(&camera, six_colours), 0.05);
    assert!(compared > 1000, "too few pixels compared: {compared}");
    assert!(
        bad.len() * 50 <= compared,
        "{} of {compared} pixels differ, e.g. {:?}",
        bad.len(),
        &bad[..bad.len().min(5)]
    );
    for colour in AXIS_COLORS.iter().filter(|c| **c != AXIS_COLORS[5]) {
        // −Z is behind the sphere: not reflected towards the camera.
        let shown = view.pixels.iter().filter(|p| near(rgb(**p), *colour, 0.05)).count();
        assert!(shown >= 5, "colour {colour} missing from the reflection ({shown} pixels)");
    }
    let schedule = r.world().get::<ProbeSchedule>(probe).unwrap();
    assert_eq!(schedule.captures, [0; 6], "a baked probe captured");
}

/// A bake of an `EveryFrame` probe (the default) writes every face even where nothing on
/// screen samples it (its mirror is hidden, so the cameras need none of its faces): six
/// boxes placed around it after its first frames, then a `BakeProbe`, and the file holds the
/// boxes. The same under a budget of 2 faces per frame with the probe's size changed to 16²
/// in the same frame: the bake waits for the new cubemap and for every face to render. Before
/// 2026-12-21 the file held what the faces last rendered (the plain sky), and a probe whose
/// needed faces all render every frame never baked.
#[test]
fn a_probe_nothing_on_screen_samples_bakes_the_scene() {
    for (faces_per_frame, size) in [(6, 32), (2, 16)] {
        let dir = folder("unseen");
        let file = dir.join(format!("unseen-{size}.ktx2"));
        let _ = std::fs::remove_file(&file);
        let mut r = renderer_in(&dir);
        r.world_mut().insert_resource(CaptureBudget { faces_per_frame, ..default() });
        let m = mesh(&mut r, sphere(1.0));
        let mirror = refractive(&mut r, centre_lookup(RefractiveMaterial::mirror()));
        let probe = ReflectionProbe { resolution: 32, ..default() };
        let probe = r.world_mut().spawn((m, mirror, probe, Transform::IDENTITY, Visibility::Hidden)).id();
        spawn_camera(&mut r, EYE, Vec3::ZERO);
        settle_shaders(&mut r, 10);
        r.step(3);
        six_boxes(&mut r);
        let mut entity = r.world_mut().entity_mut(probe);
        entity.insert(BakeProbe { path: file.clone() });
        entity.get_mut::<ReflectionProbe>().unwrap().resolution = size;
        let reports = bake_reports(&mut r);
        assert_eq!(reports.len(), 1, "one ProbeBaked message: {reports:?}");
        assert_eq!(reports[0].result, Ok(size));
        let image = bevy_prism::internal::read_ktx2(&std::fs::read(&file).unwrap()).unwrap();
        let data = image.data.unwrap();
        let half = |i: usize| half::f16::from_le_bytes([data[2 * i], data[2 * i + 1]]).to_f32();
        let s = size as usize;
        for (face, colour) in AXIS_COLORS.iter().enumerate() {
            let base = (face * s * s + s / 2 * s + s / 2) * 4;
            let texel = Vec3::new(half(base), half(base + 1), half(base + 2));
            assert!(near(texel, *colour, 0.02), "{size}²: face {face} baked {texel}, not its box's {colour}");
        }
    }
}

/// A missing or corrupt baked file leaves the probe capturing live (the error names the probe
/// and path in the log): the mirror shows the live scene, nothing panics.
#[test]
fn missing_or_corrupt_baked_file_falls_back_to_live() {
    let dir = folder("bad");
    std::fs::write(dir.join("corrupt.ktx2"), b"not a ktx2 file").unwrap();
    let red = Vec3::new(1.0, 0.0, 0.0);
    let (cube, half) = (Vec3::new(2.3, 0.5, 2.0), 0.6);
    for name in ["missing.ktx2", "corrupt.ktx2"] {
        let mut r = renderer_in(&dir);
        spawn_box(&mut r, cube, 2.0 * half, red);
        let handle = r.world().resource::<AssetServer>().load(name);
        spawn_mirror(&mut r, BakedCubemap(handle));
        let camera = spawn_camera(&mut r, EYE, Vec3::ZERO);
        settle_shaders(&mut r, 20);
        r.step(4);
        assert!(r.exit_requested().is_none(), "{name}: render error");
        let view = r.read_main_view().unwrap();
        let predict = predict_mirror(&camera, |d| if hit_box(Vec3::ZERO, d, cube, half) { red } else { SKY });
        let (compared, bad) = compare_robust(&view, predict, 0.05);
        assert!(bad.len() * 50 <= compared, "{name}: {} of {compared} pixels differ", bad.len());
        let reds = view.pixels.iter().filter(|p| near(rgb(**p), red, 0.05)).count();
        assert!(reds >= 5, "{name}: the live cube is missing ({reds} pixels)");
    }
}
