//! Puts a [`SceneFile`] on a [`HeadlessRenderer`] with a [`Method`], renders it, and times it.
//!
//! Calibration, so that a pixel means the same in bevy_prism and Mitsuba: the camera's
//! exposure is 1 (`ev100 = −log2 1.2`), the skybox brightness is the environment's intensity,
//! emissive objects are unlit `StandardMaterial`s whose base colour is their radiance, and the
//! view target is linear `Rgba16Float` without tone mapping or MSAA.

use core::time::Duration;
use std::path::{Path, PathBuf};
use std::time::Instant;

use bevy::asset::{LoadState, RenderAssetUsages};
use bevy::camera::Exposure;
use bevy::core_pipeline::Skybox;
use bevy::gltf::GltfAssetLabel;
use bevy::image::{CompressedImageFormats, ImageSampler, ImageType};
use bevy::mesh::{Indices, PrimitiveTopology};
use bevy::prelude::*;

use super::method::{Dispersion, Method, Technique};
use super::scene::{Environment, MaterialDesc, Object, SceneFile, Shape, checker_tiles};
use crate::headless::{HeadlessRenderer, LinearImage};
use crate::light::environment_light;
use crate::probe::{CaptureBudget, ProbeStats, ProbeUpdate};
use crate::skybox::equirect_to_cubemap;
use crate::{ReflectionProbe, RefractiveMaterial};

/// Face size of the environment cubemap (a 512×256 HDRI has 128 texels per 90° at the equator).
pub const SKY_FACE_SIZE: u32 = 256;

/// Exposure value that makes Bevy's camera exposure exactly 1.
pub fn unit_exposure() -> Exposure {
    Exposure { ev100: -1.2f32.log2() }
}

/// A scene on a renderer.
pub struct Staged {
    /// The renderer.
    pub renderer: HeadlessRenderer,
    /// Probes, one per mirror or dielectric (none for [`Technique::Standard`]).
    pub probes: Vec<Entity>,
    /// The camera.
    pub camera: Entity,
}

/// What one rendering of a scene produced.
#[derive(Clone, Debug)]
pub struct Rendered {
    /// The linear image.
    pub image: LinearImage,
    /// Median frame time with the probes updating, in ms.
    pub frame_ms: f64,
    /// Median frame time of the same scene with the probes paused, same run, in ms.
    pub frame_ms_probes_off: f64,
    /// Capture faces rendered per frame.
    pub faces_per_frame: u32,
    /// The adapter.
    pub adapter: String,
}

/// Loads the equirectangular HDRI at `path` (clamped to `[0, clamp]`) as an `Rgba32Float` image.
pub fn load_hdri(path: &Path, clamp: Option<f32>) -> Result<Image, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("exr").to_string();
    let mut image = Image::from_buffer(
        &bytes,
        ImageType::Extension(&ext),
        CompressedImageFormats::NONE,
        false,
        ImageSampler::Default,
        RenderAssetUsages::default(),
    )
    .map_err(|e| format!("cannot decode {}: {e}", path.display()))?;
    if let (Some(max), Some(data)) = (clamp, image.data.as_mut()) {
        for chunk in data.chunks_exact_mut(16) {
            for c in chunk[..12].chunks_exact_mut(4) {
                let v = f32::from_le_bytes(c.try_into().unwrap());
                c.copy_from_slice(&v.min(max).to_le_bytes());
            }
        }
    }
    Ok(image)
}

/// Spawns `scene` with `method` on a new renderer whose asset server reads `assets`, the
/// folder scene paths are relative to. Probes start paused: [`render`] starts them once everything has loaded.
pub fn stage(scene: &SceneFile, method: &Method, assets: &Path) -> Result<Staged, String> {
    let cam = &scene.camera;
    let mut r = HeadlessRenderer::with_asset_folder(cam.width, cam.height, assets);
    // The environment (sky or env light) is the only light, as in the path tracer.
    r.world_mut().insert_resource(GlobalAmbientLight::NONE);
    r.world_mut().insert_resource(method.capture_shading);
    r.world_mut().insert_resource(method.light_clustering);
    // Every due face every frame, as the seed's method: the chart compares materials and
    // lookups on converged images; budgets are measured by `examples/bench_budget`.
    r.world_mut().insert_resource(CaptureBudget::UNLIMITED);
    let camera = spawn_camera(&mut r, scene);
    apply_environment(r.world_mut(), camera, &scene.environment, method, assets)?;
    let mut probes = Vec::new();
    for (i, object) in scene.objects.iter().enumerate() {
        probes.extend(spawn_object(r.world_mut(), i, object, method));
    }
    Ok(Staged { renderer: r, probes, camera })
}

fn spawn_camera(r: &mut HeadlessRenderer, scene: &SceneFile) -> Entity {
    let cam = &scene.camera;
    let bundle = r.main_camera();
    r.world_mut()
        .spawn((
            bundle,
            scene.camera_transform(),
            Projection::Perspective(PerspectiveProjection {
                fov: cam.fov_deg.to_radians(),
                aspect_ratio: cam.width as f32 / cam.height as f32,
                near: 0.01,
                ..default()
            }),
            unit_exposure(),
        ))
        .id()
}

/// A colour environment is the camera's clear colour; an HDRI its skybox (and, for Bevy's
/// own materials, its environment light).
fn apply_environment(
    world: &mut World,
    camera: Entity,
    environment: &Environment,
    method: &Method,
    assets: &Path,
) -> Result<(), String> {
    match environment {
        Environment::Color(c) => {
            world.entity_mut(camera).insert(Camera {
                clear_color: ClearColorConfig::Custom(LinearRgba::rgb(c[0], c[1], c[2]).into()),
                ..default()
            });
        }
        Environment::Hdri(h) => {
            let source = load_hdri(&assets.join(&h.file), h.clamp)?;
            let (cube, _) = equirect_to_cubemap(&source, SKY_FACE_SIZE)?;
            let rotation = Quat::from_rotation_y(h.rotation_deg.to_radians());
            let mut images = world.resource_mut::<Assets<Image>>();
            let cube = images.add(cube);
            let skybox = Skybox { image: Some(cube.clone()), brightness: h.intensity, rotation };
            if method.technique == Technique::Standard {
                // Filtered once on the GPU by Bevy's GGX filter (what `EquirectSkybox` does).
                let (light, filter) =
                    environment_light(&mut images, cube, SKY_FACE_SIZE, h.intensity, rotation)?;
                world.spawn(filter);
                world.entity_mut(camera).insert(light);
            }
            world.entity_mut(camera).insert(skybox);
        }
    }
    Ok(())
}

/// Spawns object `i` with the method's material; returns its probe, if it has one.
fn spawn_object(world: &mut World, i: usize, object: &Object, method: &Method) -> Option<Entity> {
    let transform = object.transform();
    if let MaterialDesc::Checker { a, b, tiles } = &object.material {
        let Shape::Plane { size } = object.shape else { unreachable!("checked by SceneFile::check") };
        for (quads, colour) in checker_tiles(size, *tiles).into_iter().zip([a, b]) {
            let mesh = world.resource_mut::<Assets<Mesh>>().add(quads_mesh(&quads));
            let material = world.resource_mut::<Assets<StandardMaterial>>().add(emissive(*colour));
            world.spawn((Mesh3d(mesh), MeshMaterial3d(material), transform));
        }
        return None;
    }
    let mesh = object_mesh(world, &object.shape);
    let id = world.spawn((Mesh3d(mesh), transform, Name::new(object.label(i)))).id();
    match (&object.material, method.technique) {
        (MaterialDesc::Emissive { color }, _) => {
            let material = world.resource_mut::<Assets<StandardMaterial>>().add(emissive(*color));
            world.entity_mut(id).insert(MeshMaterial3d(material));
            None
        }
        (MaterialDesc::Checker { .. }, _) => unreachable!("handled above"),
        (m, Technique::Prism) => {
            let material = world.resource_mut::<Assets<RefractiveMaterial>>().add(refractive(m, method));
            world.entity_mut(id).insert((
                MeshMaterial3d(material),
                probe(object, method),
                crate::PlanarReflection { mode: method.planar, resolution_scale: method.planar_scale },
            ));
            Some(id)
        }
        (m, Technique::Standard) => {
            let material = standard(m, &object.shape, transform.scale);
            let handle = world.resource_mut::<Assets<StandardMaterial>>().add(material);
            world.entity_mut(id).insert(MeshMaterial3d(handle));
            None
        }
        (m, Technique::StandardProbe) => {
            // The same probe as the default's, lighting the object's StandardMaterial.
            let material = standard(m, &object.shape, transform.scale);
            let handle = world.resource_mut::<Assets<StandardMaterial>>().add(material);
            world.entity_mut(id).insert((
                MeshMaterial3d(handle),
                probe(object, method),
                crate::ProbeLight { volume: crate::LightVolume::Cube(4.0), ..default() },
            ));
            Some(id)
        }
    }
}

/// The object's probe under `method` (paused until the stage runs it).
fn probe(object: &Object, method: &Method) -> ReflectionProbe {
    let desc = object.probe.clone().unwrap_or_default();
    ReflectionProbe {
        resolution: method.resolution.or(desc.resolution).unwrap_or(super::method::DEFAULT_RESOLUTION),
        near: method.near.or(desc.near).unwrap_or(ReflectionProbe::default().near),
        update: ProbeUpdate::Paused,
        ..default()
    }
}

fn object_mesh(world: &mut World, shape: &Shape) -> Handle<Mesh> {
    let mut meshes = world.resource_mut::<Assets<Mesh>>();
    match shape {
        Shape::Sphere { radius } => meshes.add(Sphere::new(*radius).mesh().uv(128, 64)),
        Shape::Box { size } => meshes.add(Cuboid::new(size[0], size[1], size[2])),
        Shape::Plane { size } => {
            meshes.add(Plane3d::new(Vec3::Y, Vec2::new(size[0] / 2.0, size[1] / 2.0)).mesh())
        }
        Shape::Mesh { file, mesh } => world.resource::<AssetServer>().load(
            GltfAssetLabel::Primitive { mesh: *mesh, primitive: 0 }.from_asset(file.replace('\\', "/")),
        ),
    }
}

fn emissive(c: [f32; 3]) -> StandardMaterial {
    StandardMaterial { base_color: LinearRgba::rgb(c[0], c[1], c[2]).into(), unlit: true, ..default() }
}

fn refractive(m: &MaterialDesc, method: &Method) -> RefractiveMaterial {
    let rgb = |c: &[f32; 3]| Color::from(LinearRgba::rgb(c[0], c[1], c[2]));
    match m {
        MaterialDesc::Mirror { tint, roughness } => {
            let mirror = RefractiveMaterial::mirror();
            RefractiveMaterial {
                tint: rgb(tint),
                roughness: *roughness,
                fresnel: method.fresnel,
                lookup: method.lookup.unwrap_or(mirror.lookup),
                trace_neighbour: method.neighbour,
                ..mirror
            }
        }
        MaterialDesc::Dielectric { ior, abbe, tint, roughness } => {
            let (abbe, dispersion) = match (abbe, method.dispersion) {
                (Some(v), Dispersion::On(sampling)) => (*v, sampling),
                _ => (f32::INFINITY, Default::default()),
            };
            let glass = RefractiveMaterial::glass();
            RefractiveMaterial {
                ior: *ior,
                abbe,
                dispersion,
                tint: rgb(tint),
                roughness: *roughness,
                fresnel: method.fresnel,
                lookup: method.lookup.unwrap_or(glass.lookup),
                exit: method.exit,
                internal_bounces: method.internal_bounces,
                ..glass
            }
        }
        _ => unreachable!("only optical materials"),
    }
}

/// The closest `StandardMaterial`: a metallic mirror, or clear specular transmission with the
/// reflectance of the IOR at normal incidence (`F0 = 0.16 · reflectance²` in Bevy).
fn standard(m: &MaterialDesc, shape: &Shape, scale: Vec3) -> StandardMaterial {
    let rgb = |c: &[f32; 3]| Color::from(LinearRgba::rgb(c[0], c[1], c[2]));
    match m {
        MaterialDesc::Mirror { tint, roughness } => StandardMaterial {
            base_color: rgb(tint),
            metallic: 1.0,
            perceptual_roughness: *roughness,
            ..default()
        },
        MaterialDesc::Dielectric { ior, tint, roughness, .. } => {
            let f0 = ((ior - 1.0) / (ior + 1.0)).powi(2);
            let thickness = match shape {
                Shape::Sphere { radius } => 2.0 * radius,
                Shape::Box { size } => size[0].min(size[1]).min(size[2]),
                _ => 1.0,
            } * scale.min_element();
            StandardMaterial {
                base_color: rgb(tint),
                metallic: 0.0,
                perceptual_roughness: *roughness,
                reflectance: (f0 / 0.16).sqrt().min(1.0),
                specular_transmission: 1.0,
                diffuse_transmission: 0.0,
                ior: *ior,
                thickness,
                ..default()
            }
        }
        _ => unreachable!("only optical materials"),
    }
}

fn quads_mesh(quads: &[[Vec3; 4]]) -> Mesh {
    let positions: Vec<[f32; 3]> = quads.iter().flat_map(|q| q.map(|v| v.to_array())).collect();
    let n = positions.len();
    let indices: Vec<u32> =
        (0..quads.len() as u32).flat_map(|q| [0, 1, 2, 0, 2, 3].map(|i| 4 * q + i)).collect();
    Mesh::new(PrimitiveTopology::TriangleList, RenderAssetUsages::default())
        .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, positions)
        .with_inserted_attribute(Mesh::ATTRIBUTE_NORMAL, vec![[0.0, 1.0, 0.0]; n])
        .with_inserted_attribute(Mesh::ATTRIBUTE_UV_0, vec![[0.0, 0.0]; n])
        .with_inserted_indices(Indices::U32(indices))
}

impl Staged {
    /// Steps until every mesh has loaded and every pipeline has compiled (at most `max_frames`);
    /// an error names a mesh that failed to load.
    pub fn wait_until_ready(&mut self, max_frames: u32) -> Result<(), String> {
        for _ in 0..max_frames {
            let world = self.renderer.world_mut();
            let mut waiting = false;
            let mut query = world.query::<(&Mesh3d, Option<&Name>)>();
            let world = &*world;
            let server = world.resource::<AssetServer>();
            for (mesh, name) in query.iter(world) {
                if let Some(LoadState::Failed(e)) = server.get_load_state(mesh.id()) {
                    let name = name.map_or("a mesh".into(), |n| n.to_string());
                    return Err(format!("{name}: cannot load its mesh: {e}"));
                }
                waiting |= world.resource::<Assets<Mesh>>().get(mesh.id()).is_none();
            }
            if !waiting {
                self.renderer.settle_shaders(120).map_err(|e| e.to_string())?;
                return Ok(());
            }
            self.renderer.step(1);
            std::thread::sleep(Duration::from_millis(2));
        }
        Err(format!("the scene's meshes did not load within {max_frames} frames"))
    }

    /// Steps (at most `max_frames`) until every rough material reads its probe's GGX-filtered
    /// chain rather than the cubemap's own mips (a new probe's chain arrives some frames after
    /// its first complete capture), then two more frames to draw with it. The chart scores the
    /// steady state; nothing is stepped for a scene without rough materials.
    pub fn wait_for_chains(&mut self, max_frames: u32) {
        let unbound = |world: &World| {
            world
                .resource::<Assets<RefractiveMaterial>>()
                .iter()
                .any(|(_, m)| m.is_rough() && m.binding.probe_slot.is_some() && m.binding.reads_box_mips())
        };
        if !self.renderer.world().resource::<Assets<RefractiveMaterial>>().iter().any(|(_, m)| m.is_rough()) {
            return;
        }
        let mut waited = 0;
        while waited < max_frames && unbound(self.renderer.world()) {
            self.renderer.step(1);
            waited += 1;
        }
        // The new binding reaches the render world's bind group a frame later.
        self.renderer.step(2);
    }

    /// Sets every probe's update mode.
    pub fn set_probes(&mut self, update: ProbeUpdate) {
        for &p in &self.probes.clone() {
            if let Some(mut probe) = self.renderer.world_mut().get_mut::<ReflectionProbe>(p) {
                probe.update = update;
            }
        }
    }

    /// Median wall-clock time of `frames` frames, in ms.
    pub fn time_frames(&mut self, frames: u32) -> f64 {
        let mut times: Vec<f64> = (0..frames.max(1))
            .map(|_| {
                let start = Instant::now();
                self.renderer.step(1);
                start.elapsed().as_secs_f64() * 1000.0
            })
            .collect();
        times.sort_by(f64::total_cmp);
        times[times.len() / 2]
    }
}

/// Renders `scene` with `method`: waits for meshes and pipelines, lets the probes capture for
/// `method.bounces` frames, reads the image, then times `timed_frames` frames with the probes
/// updating and as many with them paused (after one warm-up frame each).
pub fn render(
    scene: &SceneFile,
    method: &Method,
    assets: &Path,
    timed_frames: u32,
) -> Result<Rendered, String> {
    let mut staged = stage(scene, method, assets)?;
    staged.wait_until_ready(600)?;
    staged.set_probes(ProbeUpdate::EveryFrame);
    staged.renderer.step(method.bounces);
    if method.bounces == 0 {
        staged.renderer.step(1);
    }
    staged.wait_for_chains(16);
    let image = staged.renderer.read_main_view().map_err(|e| e.to_string())?;
    let (frame_ms, frame_ms_probes_off, faces_per_frame) = if timed_frames > 0 {
        staged.renderer.step(1);
        let on = staged.time_frames(timed_frames);
        let faces = staged.renderer.world().resource::<ProbeStats>().faces_rendered;
        staged.set_probes(ProbeUpdate::Paused);
        staged.renderer.step(1);
        (on, staged.time_frames(timed_frames), faces)
    } else {
        (f64::NAN, f64::NAN, staged.renderer.world().resource::<ProbeStats>().faces_rendered)
    };
    if let Some(exit) = staged.renderer.exit_requested() {
        return Err(format!("the renderer stopped: {exit:?}"));
    }
    Ok(Rendered {
        image,
        frame_ms,
        frame_ms_probes_off,
        faces_per_frame,
        adapter: staged.renderer.adapter_name(),
    })
}

/// Which pixels see a mirror or a dielectric directly.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectMasks {
    /// Pixels that see a mirror.
    pub mirrors: Vec<bool>,
    /// Pixels that see a dielectric.
    pub dielectrics: Vec<bool>,
}

impl ObjectMasks {
    /// Pixels that see either.
    pub fn any(&self) -> Vec<bool> {
        self.mirrors.iter().zip(&self.dielectrics).map(|(m, d)| *m || *d).collect()
    }
}

/// The scene drawn with mirrors unlit red, dielectrics unlit green and everything else black.
pub fn object_masks(scene: &SceneFile, assets: &Path) -> Result<ObjectMasks, String> {
    let mut masked = scene.clone();
    masked.environment = Environment::Color([0.0; 3]);
    for o in &mut masked.objects {
        o.material = match o.material {
            MaterialDesc::Mirror { .. } => MaterialDesc::Emissive { color: [1.0, 0.0, 0.0] },
            MaterialDesc::Dielectric { .. } => MaterialDesc::Emissive { color: [0.0, 1.0, 0.0] },
            MaterialDesc::Checker { tiles, .. } => MaterialDesc::Checker { a: [0.0; 3], b: [0.0; 3], tiles },
            MaterialDesc::Emissive { .. } => MaterialDesc::Emissive { color: [0.0; 3] },
        };
    }
    let mut staged = stage(&masked, &Method::default(), assets)?;
    staged.wait_until_ready(600)?;
    staged.renderer.step(1);
    let image = staged.renderer.read_main_view().map_err(|e| e.to_string())?;
    Ok(ObjectMasks {
        mirrors: image.pixels.iter().map(|p| p.x > 0.5).collect(),
        dielectrics: image.pixels.iter().map(|p| p.y > 0.5).collect(),
    })
}

/// Median frame time of `scene` without the technique under test: every mirror and dielectric
/// drawn as a plain emissive surface (no probes), the rest as it is. The sweep divides each
/// method's frame time by it: what reflections and refractions cost in that scene.
pub fn baseline_frame_ms(scene: &SceneFile, assets: &Path, frames: u32) -> Result<f64, String> {
    let mut plain = scene.clone();
    for o in &mut plain.objects {
        if matches!(o.material, MaterialDesc::Mirror { .. } | MaterialDesc::Dielectric { .. }) {
            o.material = MaterialDesc::Emissive { color: [0.5; 3] };
        }
    }
    let mut staged = stage(&plain, &Method::default(), assets)?;
    staged.wait_until_ready(600)?;
    staged.renderer.step(2);
    Ok(staged.time_frames(frames))
}

/// A mask of the pixels that see a mirror or dielectric directly ([`object_masks`]).
pub fn object_mask(scene: &SceneFile, assets: &Path) -> Result<Vec<bool>, String> {
    object_masks(scene, assets).map(|m| m.any())
}

/// The crate's `assets/` folder (where the scene files and the files they name live).
pub fn default_assets_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets")
}
