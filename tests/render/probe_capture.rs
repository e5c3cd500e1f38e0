//! What probes capture, and what mirrors show of it.
//!
//! What the tests check:
//! - a red cube in every probe face and in the mirror sphere's reflection (per pixel), and the
//!   colour and orientation of all six faces;
//! - the scene skybox in the captures;
//! - a directional light lighting a capture (Lambert's `albedo·E/π` at the camera's exposure),
//!   and a point light lighting a capture with the plugin's CPU light clustering and with Bevy's
//!   GPU clustering (`albedo·Φ/(4π d²)/π` with Bevy's range falloff);
//! - a shadowed sun's shadow in the captures of a probe with `shadows`, and none (the floor lit
//!   as Lambert predicts) in those of a probe without;
//! - self-exclusion, a moved probe, one probe shared by two objects (`UseProbe`);
//! - the nested-reflection sequence of two facing mirrors and its independence of spawn order;
//! - capture shading: captures draw the simplified copies, other views the materials, and
//!   `CaptureShading::Full` the materials everywhere.

use bevy::prelude::*;
use bevy_prism::cubemap::{face_direction, face_uv};
use bevy_prism::optics;
use bevy_prism::prelude::*;

use crate::common::*;

const RED: Vec3 = Vec3::new(1.0, 0.0, 0.0);

/// A red cube beside a mirror sphere: the probe's +X face shows the cube where its silhouette
/// projects, and the sphere in the main view shows red exactly where the mirror reflection of
/// the cube (looked up from the probe centre) is predicted, sky elsewhere. The cube is off every
/// axis, so a flipped or mirrored lookup shows up. The main view sees the cubemap of the frame
/// it renders: the first capture frame already shows the cube.
#[test]
fn mirror_sphere_reflects_red_cube() {
    let mut r = renderer();
    // In front of the sphere and to the right, just outside the main view: a large reflection.
    let (cube_center, half) = (Vec3::new(2.3, 0.5, 2.0), 0.6);
    spawn_box(&mut r, cube_center, 2.0 * half, RED);
    let sphere_mesh = mesh(&mut r, sphere(1.0));
    let mirror = refractive(&mut r, RefractiveMaterial::mirror());
    let probe = r
        .world_mut()
        .spawn((sphere_mesh, mirror, ReflectionProbe { resolution: 64, ..default() }, Transform::IDENTITY))
        .id();
    let eye = Vec3::new(0.0, 0.0, 5.0);
    let camera = spawn_camera(&mut r, eye, Vec3::ZERO);
    warm_up(&mut r);
    r.step(1);
    assert!(r.exit_requested().is_none(), "render error");

    // Every face, texel by texel: red where the ray from the probe centre hits the cube.
    let mut red_texels = 0;
    for f in 0..6 {
        let face = r.read_probe_face(probe, f).unwrap();
        assert_eq!(face.non_finite_count(), 0);
        let size = face.width;
        let predict = |x: u32, y: u32| {
            let (u, v) = ((x as f32 + 0.5) / size as f32, (y as f32 + 0.5) / size as f32);
            let dir = face_direction(f, u, v).normalize();
            Some(if hit_box(Vec3::ZERO, dir, cube_center, half) { RED } else { SKY })
        };
        let (compared, bad) = compare_robust(&face, predict, 0.02);
        assert!(
            bad.is_empty(),
            "face {f}: {} of {compared} texels differ, e.g. {:?}",
            bad.len(),
            &bad[..bad.len().min(5)]
        );
        red_texels += face.pixels.iter().filter(|p| near(rgb(**p), RED, 0.02)).count();
    }
    assert!(red_texels >= 20, "the cube is missing from the cubemap ({red_texels} texels)");

    // Main view: per-pixel prediction.
    let view = r.read_main_view().unwrap();
    let predict = |x, y| {
        let dir = pixel_ray(&camera, x, y, VIEW);
        let Some(t) = hit_sphere(eye, dir, Vec3::ZERO, 1.0) else { return Some(SKY) };
        let n = (eye + dir * t).normalize();
        let reflected = optics::reflect(dir, n);
        Some(if hit_box(Vec3::ZERO, reflected, cube_center, half) { RED } else { SKY })
    };
    let (compared, bad) = compare_robust(&view, predict, 0.05);
    assert!(compared > (VIEW * VIEW * 8 / 10) as usize, "too few pixels compared: {compared}");
    // The sphere's polygonal silhouette and interpolated normals allow a few stray pixels.
    assert!(
        bad.len() * 100 <= compared,
        "{} of {compared} pixels differ, e.g. {:?}",
        bad.len(),
        &bad[..bad.len().min(5)]
    );
    // The core of the reflection (red all around, whatever a 2-pixel shift) must be red.
    let core: Vec<(u32, u32)> = (0..VIEW * VIEW)
        .map(|i| (i % VIEW, i / VIEW))
        .filter(|&(x, y)| x >= 2 && y >= 2 && x < VIEW - 2 && y < VIEW - 2)
        .filter(|&(x, y)| envelope(&predict, x, y) == Some((RED, RED)))
        .collect();
    assert!(core.len() >= 3, "the scene should show a large reflection ({} core pixels)", core.len());
    for &(x, y) in &core {
        assert!(
            near(rgb(view.get(x, y)), RED, 0.05),
            "({x}, {y}) should reflect the cube: {}",
            view.get(x, y)
        );
    }
}

/// Six coloured boxes on ±X ±Y ±Z and two markers per face (one towards the face's "up", one
/// towards its "right") land on the predicted face and texel: every face is in Bevy's order and
/// the right way up (not mirrored, not rotated).
#[test]
fn every_face_has_bevy_orientation() {
    let mut r = renderer();
    let up_marker = Vec3::new(1.0, 1.0, 0.0);
    let right_marker = Vec3::new(0.0, 1.0, 1.0);
    let mut objects = Vec::new();
    for face in 0..6 {
        let axis = face_direction(face, 0.5, 0.5).normalize();
        let up = (face_direction(face, 0.5, 0.0) - axis).normalize();
        let right = (face_direction(face, 1.0, 0.5) - axis).normalize();
        objects.push((axis * 4.0, 1.0, AXIS_COLORS[face]));
        objects.push((axis * 4.0 + up * 1.6, 0.6, up_marker));
        objects.push((axis * 4.0 + right * 1.6, 0.6, right_marker));
    }
    for (center, size, color) in &objects {
        spawn_box(&mut r, *center, *size, *color);
    }
    let probe = r.world_mut().spawn(ReflectionProbe { resolution: 64, ..default() }).id();
    warm_up(&mut r);
    r.step(1);

    let faces: Vec<_> = (0..6).map(|f| r.read_probe_face(probe, f).unwrap()).collect();
    for (center, _, color) in &objects {
        let (face, u, v) = face_uv(*center);
        let got = rgb(faces[face].sample_uv(u, v));
        assert!(
            near(got, *color, 0.02),
            "object at {center} should be {color} at face {face} ({u:.3}, {v:.3}), got {got}"
        );
    }
    // And the face corners see sky between the objects.
    for (f, face) in faces.iter().enumerate() {
        let got = rgb(face.sample_uv(0.03, 0.97));
        assert!(near(got, SKY, 0.02), "face {f} corner: {got}");
    }
}

/// The probe's own mesh (a child, so descendants count) is hidden from its own capture, which
/// shows what is behind it, while another probe nearby captures that mesh.
#[test]
fn probe_excludes_its_own_meshes() {
    let mut r = renderer();
    every_face_every_frame(&mut r);
    let green = Vec3::new(0.0, 1.0, 0.0);
    spawn_box(&mut r, Vec3::new(5.0, 0.0, 0.0), 2.0, green);
    let own = spawn_box(&mut r, Vec3::new(2.0, 0.0, 0.0), 1.0, RED);
    let probe = r
        .world_mut()
        .spawn((ReflectionProbe { resolution: 32, ..default() }, Transform::IDENTITY))
        .add_child(own)
        .id();
    let other = r
        .world_mut()
        .spawn((ReflectionProbe { resolution: 32, ..default() }, Transform::from_xyz(0.0, 0.0, 0.5)))
        .id();
    warm_up(&mut r);
    r.step(1);

    let own_face = r.read_probe_face(probe, 0).unwrap();
    let behind = rgb(own_face.sample_uv(0.5, 0.5));
    assert!(near(behind, green, 0.02), "own probe should see through its mesh: {behind}");
    let (face, u, v) = face_uv(Vec3::new(2.0, 0.0, -0.5));
    let seen = rgb(r.read_probe_face(other, face).unwrap().sample_uv(u, v));
    assert!(near(seen, RED, 0.02), "another probe must capture the mesh: {seen}");
}

/// Moving a probe: its next capture is taken from the new position.
#[test]
fn moved_probe_captures_from_new_position() {
    let mut r = renderer();
    let cube = Vec3::new(3.0, 0.0, 0.0);
    spawn_box(&mut r, cube, 1.0, RED);
    let probe =
        r.world_mut().spawn((ReflectionProbe { resolution: 32, ..default() }, Transform::IDENTITY)).id();
    warm_up(&mut r);
    r.step(1);
    assert!(near(rgb(r.read_probe_face(probe, 0).unwrap().sample_uv(0.5, 0.5)), RED, 0.02));

    let new_position = Vec3::new(0.0, 0.0, 6.0);
    r.world_mut().get_mut::<Transform>(probe).unwrap().translation = new_position;
    r.step(1);
    let (face, u, v) = face_uv(cube - new_position);
    assert_eq!(face, 4, "the cube is now in front of the probe (world -Z: the +Z face)");
    let got = rgb(r.read_probe_face(probe, face).unwrap().sample_uv(u, v));
    assert!(near(got, RED, 0.02), "cube from the new position: {got}");
    let old = rgb(r.read_probe_face(probe, 0).unwrap().sample_uv(0.5, 0.5));
    assert!(near(old, SKY, 0.02), "+X face from the new position is sky: {old}");
}

/// Spawns two facing square mirrors, 2 apart and 4 wide, each with a probe at its centre, in
/// the given order; returns the renderer and the two probe entities. From either probe the other
/// mirror fills the whole face looking at it, so every bounce stays on the mirrors.
pub fn facing_mirrors(swap: bool) -> (bevy_prism::headless::HeadlessRenderer, [Entity; 2]) {
    let mut r = renderer();
    every_face_every_frame(&mut r);
    let mut ids = [Entity::PLACEHOLDER; 2];
    let order: [usize; 2] = if swap { [1, 0] } else { [0, 1] };
    for i in order {
        let (x, normal) = if i == 0 { (-1.0, Dir3::X) } else { (1.0, Dir3::NEG_X) };
        let plane = mesh(&mut r, Plane3d::new(*normal, Vec2::splat(2.0)));
        let material = refractive(&mut r, facing_material());
        ids[i] = r
            .world_mut()
            .spawn((
                plane,
                material,
                ReflectionProbe { resolution: 32, ..default() },
                // On their cubemaps: the bounce rule of probes is what these tests watch.
                PlanarReflection { mode: PlanarMode::Cubemap, ..default() },
                Transform::from_xyz(x, 0.0, 0.0),
            ))
            .id();
    }
    spawn_camera(&mut r, Vec3::new(0.0, 3.0, 6.0), Vec3::ZERO);
    (r, ids)
}

const MIX: f32 = 0.3;
const TINT: f32 = 0.8;
const BASE: Vec3 = Vec3::new(1.0, 0.6, 0.2);

fn facing_material() -> RefractiveMaterial {
    RefractiveMaterial {
        tint: Color::linear_rgb(TINT, TINT, TINT),
        base_color: Color::linear_rgb(BASE.x, BASE.y, BASE.z),
        base_color_mix: MIX,
        // The bounce rule under test assumes each mirror sees the other whole: the lookup
        // from the centre (a search would let oblique rays escape past the edges).
        lookup: bevy_prism::optics::CubeLookup::Centre,
        ..RefractiveMaterial::mirror()
    }
}

/// Two facing mirrors: each capture sees the other mirror as it was one frame earlier, so A's
/// face towards B follows `a_t = m·c + (1 − m)·k·b_{t−1}` (and by symmetry `b_t` likewise),
/// starting from black: after t frames, t nested reflections, converging to
/// `m·c / (1 − (1 − m)k)`.
/// Spawning the mirrors in the other order gives bit-identical images.
#[test]
fn facing_mirrors_bounce_one_level_per_frame() {
    let (mut r, [a, b]) = facing_mirrors(false);
    warm_up(&mut r);
    let k = (1.0 - MIX) * TINT;
    let mut predicted = Vec3::ZERO;
    let mut previous = 0.0;
    let mut frames = Vec::new();
    for t in 1..=10 {
        r.step(1);
        predicted = MIX * BASE + k * predicted;
        // A looks along +X at B (face 0); B looks along -X at A (face 1).
        let a_sees = rgb(r.read_probe_face(a, 0).unwrap().mean_uv(0.2, 0.2, 0.8, 0.8));
        let b_sees = rgb(r.read_probe_face(b, 1).unwrap().mean_uv(0.2, 0.2, 0.8, 0.8));
        assert!(near(a_sees, predicted, 0.01), "frame {t}: A sees {a_sees}, predicted {predicted}");
        assert!(near(b_sees, predicted, 0.01), "frame {t}: B sees {b_sees}, predicted {predicted}");
        let lum = optics::luminance(a_sees);
        assert!(lum > previous, "frame {t}: luminance must grow ({lum} after {previous})");
        previous = lum;
        frames.push(r.read_main_view().unwrap());
    }
    let limit = MIX * BASE / (1.0 - k);
    assert!(near(predicted, limit, 0.06), "converges towards {limit}");

    let (mut swapped, _) = facing_mirrors(true);
    warm_up(&mut swapped);
    for (t, expected) in frames.iter().enumerate() {
        swapped.step(1);
        let got = swapped.read_main_view().unwrap();
        assert!(got == *expected, "frame {}: spawn order changed the image", t + 1);
    }
}

/// The scene camera's `Skybox` shows in the captures, at Bevy's brightness × exposure, on the
/// same faces Bevy's own skybox shader samples: a skybox with one colour per face puts each
/// colour on the probe face of the same index.
#[test]
fn scene_skybox_shows_in_captures() {
    use bevy::asset::RenderAssetUsages;
    use bevy::camera::Exposure;
    use bevy::core_pipeline::Skybox;
    use bevy::render::render_resource::{
        Extent3d, TextureDimension, TextureFormat, TextureViewDescriptor, TextureViewDimension,
    };
    let colors: [[u8; 4]; 6] = [
        [255, 0, 0, 255],
        [0, 255, 0, 255],
        [0, 0, 255, 255],
        [255, 255, 0, 255],
        [255, 0, 255, 255],
        [0, 255, 255, 255],
    ];
    let data: Vec<u8> = colors.iter().flat_map(|c| c.repeat(4 * 4)).collect();
    let mut sky = Image::new(
        Extent3d { width: 4, height: 4, depth_or_array_layers: 6 },
        TextureDimension::D2,
        data,
        TextureFormat::Rgba8Unorm,
        RenderAssetUsages::default(),
    );
    sky.texture_view_descriptor =
        Some(TextureViewDescriptor { dimension: Some(TextureViewDimension::Cube), ..default() });
    let mut r = renderer();
    let sky = r.world_mut().resource_mut::<Assets<Image>>().add(sky);
    let probe = r.world_mut().spawn(ReflectionProbe { resolution: 32, ..default() }).id();
    let camera = r.main_camera();
    let brightness = 1000.0;
    r.world_mut().spawn((
        camera,
        Skybox { image: Some(sky), brightness, ..default() },
        Transform::from_xyz(0.0, 0.0, 5.0),
    ));
    warm_up(&mut r);
    r.step(1);
    let scale = brightness * Exposure::default().exposure();
    for (face, c) in colors.iter().enumerate() {
        let want = Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32) / 255.0 * scale;
        let got = rgb(r.read_probe_face(probe, face).unwrap().mean_uv(0.3, 0.3, 0.7, 0.7));
        assert!(near(got, want, 0.01), "face {face}: {got}, want {want}");
    }
}

/// Two mirror spheres sharing one material and one probe elsewhere (`UseProbe`) both reflect
/// that probe's view; the probe's `capture_layers` leave the spheres out of its captures while
/// a box on both layers is seen by the probe and the camera.
#[test]
fn use_probe_shares_one_probe_between_objects() {
    use bevy::camera::visibility::RenderLayers;
    let mut r = renderer();
    let (box_center, half) = (Vec3::new(0.0, 2.4, 0.5), 0.6);
    let b = spawn_box(&mut r, box_center, 2.0 * half, RED);
    r.world_mut().entity_mut(b).insert(RenderLayers::from_layers(&[0, 1]));
    let probe = r
        .world_mut()
        .spawn((
            ReflectionProbe { resolution: 64, capture_layers: Some(RenderLayers::layer(1)), ..default() },
            Transform::IDENTITY,
        ))
        .id();
    let sphere_mesh = mesh(&mut r, sphere(0.8));
    let mirror = refractive(&mut r, RefractiveMaterial::mirror());
    let centers = [Vec3::new(-1.3, 0.0, 0.0), Vec3::new(1.3, 0.0, 0.0)];
    for c in centers {
        r.world_mut().spawn((
            sphere_mesh.clone(),
            mirror.clone(),
            UseProbe(probe),
            Transform::from_translation(c),
        ));
    }
    let eye = Vec3::new(0.0, 0.0, 6.0);
    let camera = spawn_camera(&mut r, eye, Vec3::ZERO);
    warm_up(&mut r);
    r.step(1);
    let view = r.read_main_view().unwrap();
    let predict = |x, y| {
        let dir = pixel_ray(&camera, x, y, VIEW);
        if hit_box(eye, dir, box_center, half) {
            return None; // the box itself, seen directly
        }
        for c in centers {
            if let Some(t) = hit_sphere(eye, dir, c, 0.8) {
                let reflected = optics::reflect(dir, (eye + dir * t - c).normalize());
                return Some(if hit_box(Vec3::ZERO, reflected, box_center, half) { RED } else { SKY });
            }
        }
        Some(SKY)
    };
    let (compared, bad) = compare_robust(&view, predict, 0.05);
    let predicted_red = (0..VIEW * VIEW).filter(|i| predict(i % VIEW, i / VIEW) == Some(RED)).count();
    assert!(predicted_red >= 30, "{predicted_red}");
    assert!(
        bad.len() * 100 <= compared,
        "{} of {compared} differ: {:?}",
        bad.len(),
        &bad[..bad.len().min(5)]
    );
    // The material and the simplified copy captures draw (material::CaptureShading).
    assert_eq!(r.world().resource::<Assets<RefractiveMaterial>>().len(), 2, "no per-entity material copies");
}

/// A matte unit cube at x = 3 (its lit face 2.5 m from the origin) with no specular
/// (`reflectance: 0`); returns its albedo.
fn matte_box_on_x(r: &mut bevy_prism::headless::HeadlessRenderer) -> Vec3 {
    let albedo = Vec3::new(0.8, 0.5, 0.25);
    let m = mesh(r, Cuboid::from_length(1.0));
    let material = r.world_mut().resource_mut::<Assets<StandardMaterial>>().add(StandardMaterial {
        base_color: Color::linear_rgb(albedo.x, albedo.y, albedo.z),
        perceptual_roughness: 1.0,
        metallic: 0.0,
        reflectance: 0.0,
        ..default()
    });
    r.world_mut().spawn((m, MeshMaterial3d(material), Transform::from_xyz(3.0, 0.0, 0.0)));
    albedo
}

/// Lights light the captures: a matte white box facing a directional light that shines along
/// the probe's view shows Lambert's `albedo · E / π` at the camera's exposure (Bevy's Burley
/// diffuse equals Lambert at normal incidence; the dielectric specular is off with
/// `reflectance: 0`).
#[test]
fn lights_light_the_captures() {
    use bevy::camera::Exposure;
    let mut r = renderer();
    let albedo = matte_box_on_x(&mut r);
    let illuminance = 1000.0 * core::f32::consts::PI;
    r.world_mut().spawn((
        DirectionalLight { illuminance, shadow_maps_enabled: false, ..default() },
        Transform::IDENTITY.looking_to(Vec3::X, Vec3::Y),
    ));
    let probe = r.world_mut().spawn(ReflectionProbe { resolution: 32, ..default() }).id();
    spawn_camera(&mut r, Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO);
    warm_up(&mut r);
    r.step(1);
    let want = albedo * illuminance / core::f32::consts::PI * Exposure::default().exposure();
    let got = rgb(r.read_probe_face(probe, 0).unwrap().mean_uv(0.45, 0.45, 0.55, 0.55));
    assert!(near(got, want, 0.01), "lit face {got}, Lambert predicts {want}");
}

/// Point lights light the captures, with the plugin's CPU light clustering (the default) and
/// with Bevy's GPU clustering kept (`LightClustering::Gpu`): a matte box face 2.5 m from a
/// point light at the probe's centre shows `albedo · (Φ / 4π) / d² / π` times Bevy's range
/// falloff `(1 − (d / range)⁴)²` at the camera's exposure (light and eye along the normal:
/// Burley diffuse is Lambert's there, and `reflectance: 0` has no specular). A light left out
/// of the captures' clusters would give black.
#[test]
fn point_lights_light_the_captures() {
    use bevy::camera::Exposure;
    use bevy::light::cluster::GlobalClusterSettings;
    use bevy_prism::LightClustering;
    for mode in [LightClustering::Cpu, LightClustering::Gpu] {
        let mut r = renderer();
        r.world_mut().insert_resource(mode);
        let albedo = matte_box_on_x(&mut r);
        let (lumens, range, d) = (60_000.0, 20.0, 2.5_f32);
        r.world_mut().spawn((
            PointLight { intensity: lumens, range, radius: 0.0, shadow_maps_enabled: false, ..default() },
            Transform::IDENTITY,
        ));
        let probe = r.world_mut().spawn(ReflectionProbe { resolution: 32, ..default() }).id();
        spawn_camera(&mut r, Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO);
        warm_up(&mut r);
        r.step(1);
        let gpu = r.world().resource::<GlobalClusterSettings>().gpu_clustering.is_some();
        assert_eq!(gpu, mode == LightClustering::Gpu, "{mode:?}: Bevy clusters on the GPU: {gpu}");
        let falloff = (1.0 - (d / range).powi(4)).powi(2);
        let pi = core::f32::consts::PI;
        let want = albedo * lumens / (4.0 * pi) / (d * d) * falloff / pi * Exposure::default().exposure();
        // The four centre texels, 2.5° off the normal (cos³ = 0.997).
        let got = rgb(r.read_probe_face(probe, 0).unwrap().mean_uv(0.48, 0.48, 0.52, 0.52));
        assert!(
            want.x > 0.15 && near(got, want, 0.01),
            "{mode:?}: lit face {got}, the point light predicts {want}"
        );
    }
}

/// Captures draw glass and mirrors with the simplified copy of their material (no internal
/// reflection; glass looks up by direction, mirrors search at most 4+2), every other view the
/// material itself; with `CaptureShading::Full` captures draw the materials as they are.
#[test]
fn captures_draw_simplified_materials() {
    use bevy::camera::visibility::VisibleEntities;
    use bevy_prism::ProbeFaceCamera;
    use bevy_prism::optics::CubeLookup;
    use bevy_prism::{CaptureShading, internal::CAPTURE_MIRROR_SEARCH};
    for shading in [CaptureShading::Simplified, CaptureShading::Full] {
        let mut r = renderer();
        every_face_every_frame(&mut r);
        r.world_mut().insert_resource(shading);
        let ball = mesh(&mut r, sphere(0.5));
        let glass =
            refractive(&mut r, RefractiveMaterial { internal_bounces: 3, ..RefractiveMaterial::glass() });
        let mirror = refractive(&mut r, RefractiveMaterial::mirror());
        let glass = r
            .world_mut()
            .spawn((
                ball.clone(),
                glass,
                ReflectionProbe { resolution: 32, ..default() },
                Transform::from_xyz(1.0, 0.0, 0.0),
            ))
            .id();
        let mirror = r
            .world_mut()
            .spawn((
                ball,
                mirror,
                ReflectionProbe { resolution: 32, ..default() },
                Transform::from_xyz(-1.0, 0.0, 0.0),
            ))
            .id();
        spawn_camera(&mut r, Vec3::new(0.0, 0.0, 4.0), Vec3::ZERO);
        warm_up(&mut r);
        r.step(2);
        // (entity, lookup, internal bounces) of every RefractiveMaterial a view draws.
        let world = r.world_mut();
        let mut views = world.query::<(Option<&ProbeFaceCamera>, &VisibleEntities, &Camera)>();
        let mut drawn = |capture: bool| {
            let mut out = Vec::new();
            for (face, visible, camera) in views.iter(world) {
                if face.is_some() != capture || !camera.is_active {
                    continue;
                }
                for e in visible.get(core::any::TypeId::of::<Mesh3d>()) {
                    if let Some(m) = world.get::<MeshMaterial3d<RefractiveMaterial>>(*e) {
                        let m = world.resource::<Assets<RefractiveMaterial>>().get(&m.0).unwrap();
                        out.push((*e, m.lookup, m.internal_bounces, m.reflectance >= 1.0));
                    }
                }
            }
            out
        };
        let main = drawn(false);
        let captures = drawn(true);
        let mut main_entities: Vec<_> = main.iter().map(|d| d.0).collect();
        main_entities.sort();
        let mut want = vec![glass, mirror];
        want.sort();
        assert_eq!(main_entities, want, "{shading:?}: the main view draws the objects themselves");
        let preset = |is_mirror: bool| if is_mirror { CubeLookup::mirror() } else { CubeLookup::default() };
        assert!(main.iter().all(|d| d.1 == preset(d.3)), "{main:?}");
        // Each probe sees the other object (its own is excluded).
        assert!(captures.iter().any(|d| d.3) && captures.iter().any(|d| !d.3), "{captures:?}");
        for (e, lookup, bounces, is_mirror) in captures {
            match shading {
                CaptureShading::Simplified => {
                    assert!(e != glass && e != mirror, "captures draw the twins, not {e}");
                    let want = if is_mirror { CAPTURE_MIRROR_SEARCH } else { CubeLookup::Centre };
                    assert_eq!((lookup, bounces), (want, 0));
                }
                CaptureShading::Full => {
                    assert!(e == glass || e == mirror, "captures draw the objects themselves, not {e}");
                    assert_eq!(lookup, preset(is_mirror));
                }
            }
        }
    }
}

/// `shadows: false` keeps a shadowed directional light's shadows out of a probe's captures:
/// under a blocker, a matte floor lit straight from above shows Lambert's `albedo · E / π` to
/// a probe without capture shadows and nothing (no ambient light) to one with them, while
/// both see the same lit floor away from the blocker.
#[test]
fn capture_shadows_can_be_turned_off() {
    use bevy::camera::Exposure;
    let mut r = renderer();
    let albedo = Vec3::new(0.8, 0.5, 0.25);
    let floor = mesh(&mut r, Cuboid::new(20.0, 0.1, 20.0));
    let matte = r.world_mut().resource_mut::<Assets<StandardMaterial>>().add(StandardMaterial {
        base_color: Color::linear_rgb(albedo.x, albedo.y, albedo.z),
        perceptual_roughness: 1.0,
        metallic: 0.0,
        reflectance: 0.0,
        ..default()
    });
    r.world_mut().spawn((floor, MeshMaterial3d(matte), Transform::from_xyz(0.0, -0.05, 0.0)));
    spawn_box(&mut r, Vec3::new(0.0, 1.5, 0.0), 1.0, Vec3::ONE);
    let illuminance = 1000.0 * core::f32::consts::PI;
    r.world_mut().spawn((
        DirectionalLight { illuminance, shadow_maps_enabled: true, ..default() },
        Transform::IDENTITY.looking_to(Vec3::NEG_Y, Vec3::Z),
    ));
    let probe = |r: &mut bevy_prism::headless::HeadlessRenderer, shadows, z| {
        r.world_mut()
            .spawn((
                ReflectionProbe { resolution: 32, shadows, ..default() },
                Transform::from_xyz(0.0, 0.5, z),
            ))
            .id()
    };
    let (shadowed, shadowless) = (probe(&mut r, true, 0.0), probe(&mut r, false, 0.05));
    spawn_camera(&mut r, Vec3::new(0.0, 3.0, 6.0), Vec3::ZERO);
    warm_up(&mut r);
    r.step(3);
    let lit = albedo * illuminance / core::f32::consts::PI * Exposure::default().exposure();
    // Straight down (face −Y, centre): the floor under the blocker.
    let below = |r: &mut bevy_prism::headless::HeadlessRenderer, p| {
        rgb(r.read_probe_face(p, 3).unwrap().mean_uv(0.45, 0.45, 0.55, 0.55))
    };
    // Down and out along +X, 2 m away: lit floor, the same for both (Burley's diffuse, not
    // Lambert's, at 76° from the normal).
    let aside = |r: &mut bevy_prism::headless::HeadlessRenderer, p| {
        let (face, u, v) = face_uv(Vec3::new(2.0, -0.5, 0.0).normalize());
        rgb(r.read_probe_face(p, face).unwrap().mean_uv(u - 0.02, v - 0.02, u + 0.02, v + 0.02))
    };
    let (a, b) = (below(&mut r, shadowed), below(&mut r, shadowless));
    assert!(a.max_element() < 0.01, "with capture shadows the floor under the blocker is dark: {a}");
    assert!(near(b, lit, 0.02), "without them it is lit: {b}, Lambert predicts {lit}");
    let (a, b) = (aside(&mut r, shadowed), aside(&mut r, shadowless));
    assert!(near(a, b, 0.01) && a.max_element() > 0.5 * lit.max_element(), "lit floor aside: {a} and {b}");
}
