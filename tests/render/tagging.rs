//! Tag an entity and it works: automatic probes, and glass from glTF files.
//!
//! What the tests check: a glass sphere with no probe gets one at its centre and refracts as
//! the optics module predicts; automatic probes sit at their objects' bounds' centre, go when
//! the material or the object goes, give way to a probe of your own, are not made for a
//! material with its own cubemap or while `AutoProbes` is off; a glTF sphere whose material
//! uses `KHR_materials_transmission`, `_ior`, `_volume` and `_dispersion` loads as a
//! `RefractiveMaterial` with those values and renders the absorption (Beer–Lambert over the
//! predicted path) and the bending (IOR and dispersion) the optics module predicts, each
//! against the same sphere without that effect.

use std::path::{Path, PathBuf};

use bevy::mesh::{Indices, VertexAttributeValues};
use bevy::prelude::*;
use bevy_prism::headless::HeadlessRenderer;
use bevy_prism::prelude::*;
use bevy_prism::{ProbeSampler, optics};

use crate::common::*;

const EYE: Vec3 = Vec3::new(0.0, 0.0, 4.0);

/// Automatic probes of one face size, so the image does not depend on the object's size on
/// screen.
fn fixed_size(r: &mut HeadlessRenderer, size: u32) {
    r.world_mut()
        .insert_resource(AutoProbes { resolution: AutoResolution { min: size, max: size }, ..default() });
}

fn auto_probes(r: &mut HeadlessRenderer) -> Vec<(Entity, Vec3, Entity)> {
    let world = r.world_mut();
    let mut q = world.query::<(Entity, &AutoProbe, &GlobalTransform, &ChildOf)>();
    q.iter(world).map(|(e, _, t, c)| (e, t.translation(), c.parent())).collect()
}

/// A glass sphere with no probe gets one at its centre, and shows the quadrants behind it
/// refracted as predicted (the same test as `refraction::absorption_follows_beer_lambert`'s
/// clear sphere, with no probe spawned).
#[test]
fn glass_without_a_probe_gets_one_and_refracts() {
    let backdrop = Backdrop::quadrants(6.0, 20.0);
    let mut r = renderer();
    fixed_size(&mut r, 128);
    backdrop.spawn(&mut r);
    let material = centre_lookup(RefractiveMaterial { abbe: f32::INFINITY, ..RefractiveMaterial::glass() });
    let optics = material.optics();
    let (m, mat) = (mesh(&mut r, sphere(1.0)), refractive(&mut r, material));
    let glass = r.world_mut().spawn((m, mat, Transform::IDENTITY)).id();
    let camera = spawn_camera(&mut r, EYE, Vec3::ZERO);
    settle_shaders(&mut r, 20);
    r.step(2);
    let probes = auto_probes(&mut r);
    assert_eq!(probes.len(), 1, "one automatic probe: {probes:?}");
    let (probe, centre, parent) = probes[0];
    assert_eq!((parent, centre), (glass, Vec3::ZERO));
    assert_eq!(r.world().get::<ProbeSampler>(glass).map(|s| s.probe), Some(probe));
    let view = r.read_main_view().unwrap();
    dump("auto-probe-glass", &view);
    let air = RefractiveMaterial { ior: 1.0, ..RefractiveMaterial::glass() }.optics();
    assert_matches_effect(
        &view,
        predict_sphere(&backdrop, &optics, &camera, Vec3::ZERO, 1.0),
        predict_sphere(&backdrop, &air, &camera, Vec3::ZERO, 1.0),
        0.03,
        2.0,
        100,
    );
}

/// A sphere mesh whose vertices are centred at `offset` from its entity's origin.
fn offset_sphere(offset: Vec3) -> Mesh {
    sphere(0.5).translated_by(offset)
}

/// Where automatic probes go and when they go away: at the bounds' centre (not the entity's
/// origin); removed with the material, with the entity, for a probe of your own (on the entity
/// or through `UseProbe`); none for a material with its own cubemap or while `AutoProbes` is off.
#[test]
fn automatic_probes_follow_their_objects() {
    let mut r = renderer();
    fixed_size(&mut r, 8);
    let offset = Vec3::new(0.5, 0.25, 0.0);
    let m = mesh(&mut r, offset_sphere(offset));
    let mirror = refractive(&mut r, RefractiveMaterial::mirror());
    let at = |x: f32| Transform::from_xyz(x, 0.0, 0.0);
    let a = r.world_mut().spawn((m.clone(), mirror.clone(), at(-2.0))).id();
    let b = r.world_mut().spawn((m.clone(), mirror.clone(), at(0.0))).id();
    let c = r.world_mut().spawn((m.clone(), mirror.clone(), at(2.0))).id();
    let cube = solid_cube(&AXIS_COLORS, 4);
    let own = r.world_mut().resource_mut::<Assets<Image>>().add(cube);
    let with_own =
        refractive(&mut r, RefractiveMaterial { environment: Some(own), ..RefractiveMaterial::mirror() });
    let d = r.world_mut().spawn((m.clone(), with_own, at(4.0))).id();
    spawn_camera(&mut r, Vec3::new(0.0, 0.0, 8.0), Vec3::ZERO);
    settle_shaders(&mut r, 10);
    r.step(2);
    let probes = auto_probes(&mut r);
    assert_eq!(probes.len(), 3, "a, b and c get one each, d none: {probes:?}");
    for (object, x) in [(a, -2.0), (b, 0.0), (c, 2.0)] {
        let (_, centre, _) = probes.iter().find(|p| p.2 == object).copied().expect("its probe");
        assert!(centre.distance(Vec3::new(x, 0.0, 0.0) + offset) < 1e-4, "{object}'s probe at {centre}");
    }
    assert!(r.world().get::<ProbeSampler>(d).is_none(), "its own cubemap: no probe");
    // Probes like any other: counted, scheduled, and their settings are yours.
    assert_eq!(r.world().resource::<bevy_prism::ProbeStats>().probes, 3);
    let paused = probes[0].0;
    r.world_mut().get_mut::<ReflectionProbe>(paused).unwrap().update = ProbeUpdate::Paused;
    r.step(2);
    assert_eq!(r.world().get::<ReflectionProbe>(paused).unwrap().update, ProbeUpdate::Paused, "kept");
    assert_eq!(r.world().get::<bevy_prism::ProbeSchedule>(paused).unwrap().rendering, [false; 6]);
    let others = probes[1..]
        .iter()
        .filter(|p| r.world().get::<bevy_prism::ProbeSchedule>(p.0).unwrap().rendering.contains(&true));
    assert_eq!(others.count(), 2, "the other two still render");

    // The material goes: its probe goes. The entity goes: its probe goes with it.
    r.world_mut().entity_mut(a).remove::<MeshMaterial3d<RefractiveMaterial>>();
    r.world_mut().entity_mut(b).despawn();
    r.step(2);
    let probes = auto_probes(&mut r);
    assert_eq!(probes.iter().map(|p| p.2).collect::<Vec<_>>(), vec![c], "{probes:?}");

    // A probe of your own takes over.
    r.world_mut().entity_mut(c).insert(ReflectionProbe { resolution: 8, ..default() });
    r.step(2);
    assert!(auto_probes(&mut r).is_empty());
    assert_eq!(r.world().get::<ProbeSampler>(c).map(|s| s.probe), Some(c));
    let user =
        r.world_mut().spawn((ReflectionProbe { resolution: 8, ..default() }, Transform::IDENTITY)).id();
    let e = r.world_mut().spawn((m.clone(), mirror.clone(), UseProbe(user), at(-4.0))).id();
    r.step(2);
    assert!(auto_probes(&mut r).is_empty());
    assert_eq!(r.world().get::<ProbeSampler>(e).map(|s| s.probe), Some(user));

    // Off: the automatic ones go, new objects get none.
    r.world_mut().resource_mut::<AutoProbes>().enabled = false;
    r.world_mut().entity_mut(e).remove::<UseProbe>();
    r.step(2);
    assert!(auto_probes(&mut r).is_empty());
    r.world_mut().resource_mut::<AutoProbes>().enabled = true;
    r.step(2);
    assert_eq!(auto_probes(&mut r).iter().map(|p| p.2).collect::<Vec<_>>(), vec![e]);
    assert!(r.exit_requested().is_none());
}

/// Odd cases a game makes: an object Bevy computes no bounds for (`NoFrustumCulling`) gets a
/// probe from its mesh's bounds; one scaled to zero gets none until it has a size (and never a
/// NaN position); a probe detached from its object is replaced, not left capturing.
#[test]
fn automatic_probes_handle_odd_objects() {
    let mut r = renderer();
    fixed_size(&mut r, 4);
    let m = mesh(&mut r, offset_sphere(Vec3::new(0.0, 0.5, 0.0)));
    let mirror = refractive(&mut r, RefractiveMaterial::mirror());
    let unbounded = r
        .world_mut()
        .spawn((
            m.clone(),
            mirror.clone(),
            bevy::camera::visibility::NoFrustumCulling,
            Transform::from_xyz(-1.0, 0.0, 0.0),
        ))
        .id();
    let popping = r
        .world_mut()
        .spawn((m.clone(), mirror.clone(), Transform::from_xyz(1.0, 0.0, 0.0).with_scale(Vec3::ZERO)))
        .id();
    spawn_camera(&mut r, Vec3::new(0.0, 0.0, 6.0), Vec3::ZERO);
    settle_shaders(&mut r, 10);
    r.step(2);
    let probes = auto_probes(&mut r);
    assert_eq!(probes.iter().map(|p| p.2).collect::<Vec<_>>(), vec![unbounded], "{probes:?}");
    assert!(probes[0].1.distance(Vec3::new(-1.0, 0.5, 0.0)) < 1e-4, "at its mesh's centre: {probes:?}");

    r.world_mut().get_mut::<Transform>(popping).unwrap().scale = Vec3::ONE;
    r.step(2);
    let probes = auto_probes(&mut r);
    let grown = probes.iter().find(|p| p.2 == popping).expect("a probe once it has a size");
    assert!(grown.1.distance(Vec3::new(1.0, 0.5, 0.0)) < 1e-4, "{probes:?}");

    let detached = probes.iter().find(|p| p.2 == unbounded).unwrap().0;
    r.world_mut().entity_mut(detached).remove::<ChildOf>();
    r.step(2);
    assert!(r.world().get_entity(detached).is_err(), "the detached probe is despawned");
    let probes = auto_probes(&mut r);
    assert_eq!(probes.len(), 2, "and replaced: {probes:?}");
    assert!(probes.iter().all(|p| p.1.is_finite()));
    assert!(r.exit_requested().is_none());
}

/// Automatic probes take their size from the screen: a glass ball's twice a mirror ball's of
/// the same size (its lens magnifies what stands near it), both from `π·D/8`.
#[test]
fn glass_probes_get_twice_the_mirror_size() {
    let mut r = HeadlessRenderer::new(400, 400);
    let m = mesh(&mut r, sphere(0.5));
    let (g, s) =
        (refractive(&mut r, RefractiveMaterial::glass()), refractive(&mut r, RefractiveMaterial::mirror()));
    let glass = r.world_mut().spawn((m.clone(), g, Transform::from_xyz(-1.0, 0.0, 0.0))).id();
    let mirror = r.world_mut().spawn((m, s, Transform::from_xyz(1.0, 0.0, 0.0))).id();
    let main = r.main_camera();
    r.world_mut().spawn((main, Transform::from_xyz(0.0, 0.0, 6.0).looking_at(Vec3::ZERO, Vec3::Y)));
    settle_shaders(&mut r, 10);
    r.step(6);
    let size_of = |r: &mut HeadlessRenderer, object: Entity| {
        let probe = auto_probes(r).into_iter().find(|p| p.2 == object).unwrap().0;
        r.world().get::<bevy_prism::ProbeCubemap>(probe).unwrap().resolution
    };
    let (g, m) = (size_of(&mut r, glass), size_of(&mut r, mirror));
    // The ball is about 83 pixels across: π·83/8 = 33 → 64 for the mirror, 128 for the glass.
    assert_eq!((g, m), (128, 64));
}

/// A binary glTF (`.glb`) of `mesh` (positions, normals, UVs, indices) drawn with the material
/// whose JSON is `material` (extensions named in it are listed as used).
pub fn glb(mesh: &Mesh, material: &str, extensions: &[&str]) -> Vec<u8> {
    let floats = |a| match mesh.attribute(a) {
        Some(VertexAttributeValues::Float32x3(v)) => v.iter().flatten().copied().collect::<Vec<f32>>(),
        Some(VertexAttributeValues::Float32x2(v)) => v.iter().flatten().copied().collect(),
        _ => panic!("mesh without {a:?}"),
    };
    let (positions, normals, uvs) =
        (floats(Mesh::ATTRIBUTE_POSITION), floats(Mesh::ATTRIBUTE_NORMAL), floats(Mesh::ATTRIBUTE_UV_0));
    let indices: Vec<u32> = match mesh.indices() {
        Some(Indices::U32(i)) => i.clone(),
        Some(Indices::U16(i)) => i.iter().map(|&i| i as u32).collect(),
        None => panic!("mesh without indices"),
    };
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for p in positions.chunks(3) {
        (lo, hi) = (lo.min(Vec3::from_slice(p)), hi.max(Vec3::from_slice(p)));
    }
    let mut bin: Vec<u8> = Vec::new();
    let mut views = Vec::new();
    for bytes in [
        bytemuck_f32(&positions),
        bytemuck_f32(&normals),
        bytemuck_f32(&uvs),
        indices.iter().flat_map(|i| i.to_le_bytes()).collect(),
    ] {
        views.push(format!(r#"{{"buffer":0,"byteOffset":{},"byteLength":{}}}"#, bin.len(), bytes.len()));
        bin.extend(bytes);
    }
    let n = positions.len() / 3;
    let json = format!(
        r#"{{"asset":{{"version":"2.0"}},"extensionsUsed":[{}],"scene":0,"scenes":[{{"nodes":[0]}}],
        "nodes":[{{"mesh":0}}],
        "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0,"NORMAL":1,"TEXCOORD_0":2}},"indices":3,"material":0}}]}}],
        "materials":[{material}],
        "buffers":[{{"byteLength":{}}}],
        "bufferViews":[{}],
        "accessors":[
          {{"bufferView":0,"componentType":5126,"count":{n},"type":"VEC3","min":[{},{},{}],"max":[{},{},{}]}},
          {{"bufferView":1,"componentType":5126,"count":{n},"type":"VEC3"}},
          {{"bufferView":2,"componentType":5126,"count":{n},"type":"VEC2"}},
          {{"bufferView":3,"componentType":5125,"count":{},"type":"SCALAR"}}]}}"#,
        extensions.iter().map(|e| format!("\"{e}\"")).collect::<Vec<_>>().join(","),
        bin.len(),
        views.join(","),
        lo.x,
        lo.y,
        lo.z,
        hi.x,
        hi.y,
        hi.z,
        indices.len(),
    );
    let mut json = json.into_bytes();
    while json.len() % 4 != 0 {
        json.push(b' ');
    }
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((json.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(json);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(bin);
    out
}

fn bytemuck_f32(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|f| f.to_le_bytes()).collect()
}

/// A folder of glTF files for one test.
pub fn gltf_folder(name: &str, files: &[(&str, Vec<u8>)]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("bevy_prism-gltf-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (file, bytes) in files {
        std::fs::write(dir.join(file), bytes).unwrap();
    }
    dir
}

/// Spawns scene 0 of `file`.
pub fn spawn_gltf(r: &mut HeadlessRenderer, file: &str, transform: Transform) -> Entity {
    let scene =
        r.world().resource::<AssetServer>().load(GltfAssetLabel::Scene(0).from_asset(file.to_string()));
    r.world_mut().spawn((WorldAssetRoot(scene), transform)).id()
}

/// The entities drawn with a `RefractiveMaterial` that are not the plugin's hidden capture
/// copies of one (children of such an entity).
fn refractive_entities(world: &mut World) -> Vec<(Entity, Handle<RefractiveMaterial>)> {
    let mut q = world.query::<(Entity, &MeshMaterial3d<RefractiveMaterial>, Option<&ChildOf>)>();
    let all: Vec<_> = q.iter(world).map(|(e, m, p)| (e, m.0.clone(), p.map(|p| p.parent()))).collect();
    all.iter()
        .filter(|(_, _, parent)| !parent.is_some_and(|p| all.iter().any(|(e, ..)| *e == p)))
        .map(|(e, m, _)| (*e, m.clone()))
        .collect()
}

/// The refractive material a loaded scene's mesh entity draws with, once it has spawned.
fn loaded_material(r: &mut HeadlessRenderer, frames: u32) -> (Entity, RefractiveMaterial) {
    for _ in 0..frames {
        r.step(1);
        let found = refractive_entities(r.world_mut()).into_iter().next();
        if let Some((e, handle)) = found
            && let Some(m) = r.world().resource::<Assets<RefractiveMaterial>>().get(&handle)
        {
            return (e, m.clone());
        }
    }
    panic!("no RefractiveMaterial after {frames} frames");
}

/// A glass sphere from a glTF file, rendered in front of the quadrants; the material it
/// loaded as (looking up from the centre, as the prediction does).
fn gltf_sphere(
    name: &str,
    material: &str,
    extensions: &[&str],
    backdrop: &Backdrop,
) -> (HeadlessRenderer, Transform, RefractiveMaterial) {
    let dir = gltf_folder(name, &[("sphere.glb", glb(&sphere(1.0), material, extensions))]);
    let mut r = renderer_in(&dir);
    fixed_size(&mut r, 128);
    backdrop.spawn(&mut r);
    spawn_gltf(&mut r, "sphere.glb", Transform::IDENTITY);
    let camera = spawn_camera(&mut r, EYE, Vec3::ZERO);
    let (entity, loaded) = loaded_material(&mut r, 200);
    let handle = r.world().get::<MeshMaterial3d<RefractiveMaterial>>(entity).unwrap().0.clone();
    let mut materials = r.world_mut().resource_mut::<Assets<RefractiveMaterial>>();
    materials.get_mut(&handle).unwrap().lookup = CubeLookup::Centre;
    settle_shaders(&mut r, 30);
    r.step(2);
    assert!(r.exit_requested().is_none(), "render error");
    assert!(r.world().get::<MeshMaterial3d<StandardMaterial>>(entity).is_none(), "Bevy's material replaced");
    assert_eq!(auto_probes(&mut r).len(), 1, "the glTF glass got a probe");
    (r, camera, loaded)
}

fn renderer_in(dir: &Path) -> HeadlessRenderer {
    let mut r = HeadlessRenderer::with_asset_folder(VIEW, VIEW, dir);
    r.world_mut().insert_resource(ClearColor(Color::linear_rgb(SKY.x, SKY.y, SKY.z)));
    r.world_mut().insert_resource(GlobalAmbientLight::NONE);
    r
}

/// `KHR_materials_volume`: a sphere that keeps 30 % of green after 1 unit darkens the green
/// behind it by Beer–Lambert over the refracted path through it, as predicted.
#[test]
fn gltf_volume_absorbs_by_beer_lambert() {
    let material = r#"{"pbrMetallicRoughness":{"roughnessFactor":0.0,"metallicFactor":0.0},
        "extensions":{"KHR_materials_transmission":{"transmissionFactor":1.0},
                      "KHR_materials_volume":{"thicknessFactor":2.0,"attenuationDistance":1.0,"attenuationColor":[1.0,0.3,1.0]}}}"#;
    let backdrop = Backdrop::quadrants(6.0, 20.0);
    let (mut r, camera, loaded) =
        gltf_sphere("volume", material, &["KHR_materials_transmission", "KHR_materials_volume"], &backdrop);
    let expected = RefractiveMaterial {
        ior: 1.5,
        abbe: f32::INFINITY,
        attenuation_color: Color::linear_rgb(1.0, 0.3, 1.0),
        attenuation_distance: 1.0,
        thickness: 2.0,
        ..RefractiveMaterial::glass()
    };
    assert_eq!(
        (loaded.ior, loaded.abbe, loaded.attenuation_distance, loaded.thickness, loaded.reflectance),
        (1.5, f32::INFINITY, 1.0, 2.0, 0.0)
    );
    assert_eq!(loaded.attenuation_color.to_linear(), expected.attenuation_color.to_linear());
    let view = r.read_main_view().unwrap();
    dump("gltf-volume", &view);
    let clear = RefractiveMaterial { attenuation_distance: f32::INFINITY, ..expected.clone() };
    assert_matches_effect(
        &view,
        predict_sphere(&backdrop, &expected.optics(), &camera, Vec3::ZERO, 1.0),
        predict_sphere(&backdrop, &clear.optics(), &camera, Vec3::ZERO, 1.0),
        0.03,
        2.0,
        100,
    );
    assert!((optics::beer_lambert(Vec3::new(1.0, 0.3, 1.0), 1.0, 2.0).y - 0.09).abs() < 1e-5);
}

/// `KHR_materials_ior` and `KHR_materials_dispersion`: a flint-like sphere (n = 1.7, V = 20)
/// bends the edge of a white half-plane and splits it as predicted, against a BK7-like one (n = 1.5,
/// no dispersion).
#[test]
fn gltf_ior_and_dispersion_bend_as_predicted() {
    let material = r#"{"pbrMetallicRoughness":{"roughnessFactor":0.0,"metallicFactor":0.0},
        "extensions":{"KHR_materials_transmission":{"transmissionFactor":1.0},
                      "KHR_materials_ior":{"ior":1.7},"KHR_materials_dispersion":{"dispersion":1.0}}}"#;
    // A white half-plane whose edge the sphere images: the IOR moves the edge, dispersion
    // splits it into colours.
    let backdrop = Backdrop {
        distance: 6.0,
        rects: vec![(Vec2::new(-30.0, -30.0), Vec2::new(0.6, 30.0), Vec3::ONE)],
        sky: Vec3::splat(0.05),
    };
    let (mut r, camera, loaded) = gltf_sphere(
        "ior",
        material,
        &["KHR_materials_transmission", "KHR_materials_ior", "KHR_materials_dispersion"],
        &backdrop,
    );
    assert_eq!((loaded.ior, loaded.abbe), (1.7, 20.0));
    let expected = RefractiveMaterial { ior: 1.7, abbe: 20.0, ..RefractiveMaterial::glass() };
    let plain = RefractiveMaterial { ior: 1.5, abbe: f32::INFINITY, ..RefractiveMaterial::glass() };
    let view = r.read_main_view().unwrap();
    dump("gltf-ior", &view);
    assert_matches_effect(
        &view,
        predict_sphere(&backdrop, &expected.optics(), &camera, Vec3::ZERO, 1.0),
        predict_sphere(&backdrop, &plain.optics(), &camera, Vec3::ZERO, 1.0),
        0.04,
        2.0,
        100,
    );
}

/// Pixels of the gizmo colour (pure magenta, over a dark grey clear colour).
#[cfg(feature = "gizmos")]
fn magenta_pixels(r: &mut HeadlessRenderer) -> Vec<(u32, u32)> {
    let view = r.read_main_view().unwrap();
    let mut out = Vec::new();
    for y in 0..view.height {
        for x in 0..view.width {
            let p = rgb(view.get(x, y));
            if p.x > 0.3 && p.z > 0.3 && p.y < 0.15 {
                out.push((x, y));
            }
        }
    }
    out
}

/// `PrismGizmoPlugin` draws nothing by default, every probe with `draw_all`, and only the probe
/// with `ShowProbeGizmo` otherwise, where that probe projects.
#[cfg(feature = "gizmos")]
#[test]
fn probe_gizmos_show_the_probes_asked_for() {
    use bevy::gizmos::config::GizmoConfigStore;
    use bevy_prism::gizmos::{PrismGizmoPlugin, ProbeGizmoConfigGroup, ShowProbeGizmo};
    let mut r = HeadlessRenderer::with_setup(VIEW, VIEW, |app| {
        app.add_plugins(PrismGizmoPlugin);
    });
    r.world_mut().insert_resource(ClearColor(Color::linear_rgb(0.05, 0.05, 0.05)));
    let magenta = Color::linear_rgb(1.0, 0.0, 1.0);
    r.world_mut().resource_mut::<GizmoConfigStore>().config_mut::<ProbeGizmoConfigGroup>().1.color = magenta;
    let probe = |x: f32| {
        (
            ReflectionProbe { resolution: 4, near: 0.3, far: 0.6, ..default() },
            Transform::from_xyz(x, 0.0, 0.0),
        )
    };
    let left = r.world_mut().spawn(probe(-1.0)).id();
    r.world_mut().spawn(probe(1.0));
    let camera = spawn_camera(&mut r, Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO);
    settle_shaders(&mut r, 10);
    r.step(2);
    assert!(magenta_pixels(&mut r).is_empty(), "no gizmo by default");

    r.world_mut().resource_mut::<GizmoConfigStore>().config_mut::<ProbeGizmoConfigGroup>().1.draw_all = true;
    r.step(2);
    let all = magenta_pixels(&mut r);
    let half = VIEW as f32 / 2.0;
    let (lefts, rights) = (
        all.iter().filter(|p| (p.0 as f32) < half).count(),
        all.iter().filter(|p| p.0 as f32 >= half).count(),
    );
    assert!(lefts > 20 && rights > 20, "draw_all: {lefts} pixels left, {rights} right");

    r.world_mut().resource_mut::<GizmoConfigStore>().config_mut::<ProbeGizmoConfigGroup>().1.draw_all = false;
    r.world_mut().entity_mut(left).insert(ShowProbeGizmo::default());
    r.step(2);
    let one = magenta_pixels(&mut r);
    let centre = project(&camera, FOV, VIEW, VIEW, Vec3::new(-1.0, 0.0, 0.0));
    assert!(one.len() > 20, "ShowProbeGizmo: {} pixels", one.len());
    // The far sphere (0.6) projects within about 9 pixels of the centre here.
    let radius = 0.65 / (5.0 * (FOV / 2.0).tan()) * half;
    assert!(
        one.iter().all(|p| Vec2::new(p.0 as f32 + 0.5, p.1 as f32 + 0.5).distance(centre) <= radius + 1.5),
        "pixels away from the shown probe"
    );
}

/// The file Blender's own exporter wrote (`scripts/blender/glass_scene.py`): its glass loads as
/// glass with the IOR it set (`KHR_materials_ior`), its chrome as a mirror when asked, the
/// rest keeps Bevy's material, and each ball gets one automatic probe at its centre.
#[test]
fn blender_export_loads_glass_and_mirror() {
    let plugin = PrismPlugin { gltf: GltfMaterials { mirrors: true, ..default() }, ..default() };
    let mut r = HeadlessRenderer::with_plugin(VIEW, VIEW, plugin);
    spawn_gltf(&mut r, "models/glass_scene.glb", Transform::IDENTITY);
    spawn_camera(&mut r, Vec3::new(0.0, 1.4, 3.4), Vec3::new(0.0, 0.4, 0.0));
    loaded_material(&mut r, 300);
    r.step(3);
    let world = r.world_mut();
    let node_of = |world: &World, mesh: Entity| {
        let parent = world.get::<ChildOf>(mesh).unwrap().parent();
        world.get::<Name>(parent).unwrap().to_string()
    };
    let found: Vec<(String, RefractiveMaterial)> = refractive_entities(world)
        .into_iter()
        .map(|(e, m)| {
            (node_of(world, e), world.resource::<Assets<RefractiveMaterial>>().get(&m).unwrap().clone())
        })
        .collect();
    let mut names: Vec<&str> = found.iter().map(|(n, _)| n.as_str()).collect();
    names.sort();
    assert_eq!(names, ["ChromeBall", "GlassBall"]);
    for (name, m) in &found {
        match name.as_str() {
            "GlassBall" => {
                assert_eq!((m.reflectance, (m.ior * 1e4).round() / 1e4, m.roughness), (0.0, 1.45, 0.0))
            }
            _ => assert_eq!((m.reflectance, m.ior), (1.0, 1.0)),
        }
    }
    let standard = world.query::<&MeshMaterial3d<StandardMaterial>>().iter(world).count();
    assert_eq!(standard, 3, "the floor and the two boxes keep Bevy's material");
    let mut centres: Vec<Vec3> = auto_probes(&mut r).iter().map(|p| p.1).collect();
    centres.sort_by(|a, b| a.x.total_cmp(&b.x));
    assert_eq!(centres.len(), 2, "{centres:?}");
    for (c, want) in centres.iter().zip([Vec3::new(-0.7, 0.5, 0.0), Vec3::new(0.7, 0.5, 0.0)]) {
        assert!(c.distance(want) < 1e-3, "probe at {c}, ball at {want}");
    }
}
