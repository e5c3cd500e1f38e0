//! Memory: a static scene with refractive objects and probes, and spawn/resize/despawn churn,
//! keep resident memory, GPU objects and asset counts flat, and re-prepare no material.
//!
//! Resident memory is the figure a user sees; the GPU-object counts (wgpu-core's live
//! buffers, textures, views, bind groups, samplers, pipelines) and the preparation counts are
//! exact proxies that show a leak or a per-frame rebuild without noise. The bound on resident
//! growth, 16 kB per frame (or cycle), is far below what issue 14 measured (0.7–2.8 MB per
//! frame on lavapipe) and above the allocator's noise (≤ 7 kB per frame in
//! `examples/bench_memory`). It applies to the anonymous pages, where a heap or GPU-memory
//! leak lands ([`ResidentMemory`]); the file-backed pages of the test binary's code are
//! reported beside it. Counting all pages, `static_scene_keeps_memory_flat` failed CI twice
//! (16.5 and 26.4 kB per frame) on builds whose standalone runs grew 0.0–0.4 kB per frame,
//! also after the tests before it in one process. Counting anonymous pages, it failed a third
//! (2026-12-21: 25.9 kB per frame over 150 frames; first half 20.6, second half 0.0, one step
//! of 2.6 MB): a one-off step, not a leak. A steady leak's least-squares slope does not depend
//! on how many frames are sampled; a single step's falls as one over their number (at most
//! 1.5 · step / n, a step in the middle), so the static scene is sampled over 400 frames, where
//! that step gives 9.7 kB per frame and a 16 kB-per-frame leak still fails.
//!
//! What the tests check: a static scene with refractive objects and probes (anonymous resident
//! memory flat within 16 kB/frame over 400 frames, GPU objects and asset counts unchanged, zero
//! material or image re-preparations), and probe-object churn, each probe's views rendering
//! before they are replaced (every count back to baseline, resident memory flat). With the old
//! uniform branch put back in the shader, the static test fails (measured: 10.9 MB per frame).

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use bevy::pbr::MeshMaterial3d;
use bevy::prelude::*;
use bevy::render::erased_render_asset::ExtractedAssets as ExtractedMaterials;
use bevy::render::render_asset::{ExtractedAssets, RenderAssets};
use bevy::render::texture::GpuImage;
use bevy::render::{Render, RenderApp, RenderSystems};
use bevy_prism::headless::{GpuObjectCounts, HeadlessRenderer, ResidentMemory};
use bevy_prism::optics::DispersionSampling;
use bevy_prism::prelude::*;
use bevy_prism::{ProbeFaceCamera, ProbeStats};

use crate::common::*;

/// Largest resident-memory growth accepted, in bytes per frame or cycle.
pub const MAX_GROWTH: f64 = 16e3;

/// Materials and images prepared for the GPU (added or re-prepared), counted in the render
/// world as they are extracted.
#[derive(Clone, Default)]
struct Preparations {
    materials: Arc<AtomicUsize>,
    images: Arc<AtomicUsize>,
}

impl Preparations {
    fn install(r: &mut HeadlessRenderer) -> Self {
        let counts = Self::default();
        let (materials, images) = (counts.materials.clone(), counts.images.clone());
        r.app_mut().sub_app_mut(RenderApp).add_systems(
            Render,
            (move |m: Res<ExtractedMaterials<MeshMaterial3d<RefractiveMaterial>>>,
                   i: Res<ExtractedAssets<GpuImage>>| {
                materials.fetch_add(m.extracted.len(), Ordering::Relaxed);
                images.fetch_add(i.extracted.len(), Ordering::Relaxed);
            })
            .in_set(RenderSystems::ExtractCommands),
        );
        counts
    }

    fn get(&self) -> (usize, usize) {
        (self.materials.load(Ordering::Relaxed), self.images.load(Ordering::Relaxed))
    }
}

/// How resident memory grew over `samples`, taken every `every` frames or cycles: the
/// least-squares slope of its anonymous part per frame or cycle (what leak tests bound: see
/// [`ResidentMemory`]), and a report for failure messages that tells a steady leak (both
/// halves grow) from a one-off step, with the file-backed part beside it.
pub fn growth(samples: &[ResidentMemory], every: f64) -> (f64, String) {
    let anonymous: Vec<u64> = samples.iter().map(|s| s.anonymous).collect();
    let file: Vec<u64> = samples.iter().map(|s| s.file).collect();
    let (first, second) = anonymous.split_at(anonymous.len() / 2);
    let step = anonymous.windows(2).map(|w| w[1] as i64 - w[0] as i64).max().unwrap_or(0);
    let growth = slope(&anonymous) / every;
    let report = format!(
        "anonymous {:.1} kB per step (halves {:.1}, {:.1}; largest single step {} kB), file-backed {:.1} kB per step, over {} samples",
        growth / 1e3,
        slope(first) / every / 1e3,
        slope(second) / every / 1e3,
        step / 1000,
        slope(&file) / every / 1e3,
        samples.len()
    );
    (growth, report)
}

/// Least-squares slope of `samples` per step.
pub fn slope(samples: &[u64]) -> f64 {
    let n = samples.len() as f64;
    let mx = (n - 1.0) / 2.0;
    let my = samples.iter().map(|&s| s as f64).sum::<f64>() / n;
    let (num, den) = samples.iter().enumerate().fold((0.0, 0.0), |(a, b), (i, &s)| {
        let dx = i as f64 - mx;
        (a + dx * (s as f64 - my), b + dx * dx)
    });
    num / den
}

/// One churn cycle (three frames): a mirror sphere with a 4² probe appears, its probe's
/// resolution changes to 8² or 16², and it is despawned.
pub fn churn_cycle(
    r: &mut HeadlessRenderer,
    sphere: &Mesh3d,
    mirror: &MeshMaterial3d<RefractiveMaterial>,
    i: u32,
) {
    let e = r
        .world_mut()
        .spawn((
            sphere.clone(),
            mirror.clone(),
            ReflectionProbe { resolution: 4, ..default() },
            Transform::from_xyz(0.0, 0.0, (i % 3) as f32 * 0.1),
        ))
        .id();
    // Views render from the frame after they are built: each set renders once.
    r.step(2);
    r.world_mut().get_mut::<ReflectionProbe>(e).unwrap().resolution = 8 << (i % 2);
    r.step(2);
    r.world_mut().despawn(e);
    r.step(1);
}

/// Counts a user would watch: capture cameras, image and material assets, GPU images.
pub fn counts(r: &mut HeadlessRenderer) -> [usize; 5] {
    let views = r.world_mut().query::<&ProbeFaceCamera>().iter(r.world()).count();
    let planar_views = r.world_mut().query::<&PlanarViewCamera>().iter(r.world()).count();
    let images = r.world().resource::<Assets<Image>>().len();
    let materials = r.world().resource::<Assets<RefractiveMaterial>>().len();
    let gpu_images = r.render_world().unwrap().resource::<RenderAssets<GpuImage>>().iter().count();
    [views, planar_views, images, materials, gpu_images]
}

/// A mirror sphere, a dispersive glass sphere (spectral, 3 samples) and an absorbing water
/// cube, each with an 8² probe, over an unlit floor: every shader variant of the material is
/// drawn in the main view and in the other objects' captures. Stepped 400 frames after
/// warm-up, nothing grows and nothing is prepared again.
#[test]
fn static_scene_keeps_memory_flat() {
    let mut r = renderer();
    every_face_every_frame(&mut r);
    let prepared = Preparations::install(&mut r);
    spawn_box(&mut r, Vec3::new(0.0, -1.5, 0.0), 2.0, Vec3::new(0.8, 0.3, 0.1));
    let sphere = mesh(&mut r, sphere(0.5));
    let cube = mesh(&mut r, Cuboid::from_length(0.8));
    let materials = [
        RefractiveMaterial::mirror(),
        RefractiveMaterial {
            abbe: 20.0,
            dispersion: DispersionSampling::Spectral(3),
            ..RefractiveMaterial::glass()
        },
        RefractiveMaterial {
            attenuation_color: Color::linear_rgb(0.2, 0.6, 0.9),
            attenuation_distance: 0.5,
            ..RefractiveMaterial::water()
        },
    ];
    for (i, m) in materials.into_iter().enumerate() {
        let material = refractive(&mut r, m);
        let shape = if i == 2 { cube.clone() } else { sphere.clone() };
        r.world_mut().spawn((
            shape,
            material,
            ReflectionProbe { resolution: 8, ..default() },
            Transform::from_xyz(i as f32 * 1.3 - 1.3, 0.0, 0.0),
        ));
    }
    spawn_camera(&mut r, Vec3::new(0.0, 1.0, 4.0), Vec3::ZERO);
    settle_shaders(&mut r, 20);
    r.step(30);

    let (gpu, before, prepared_before) = (GpuObjectCounts::of(&r), counts(&mut r), prepared.get());
    let mut modified = 0;
    let mut samples = Vec::new();
    for _ in 0..400 {
        r.step(1);
        samples.push(ResidentMemory::now());
        let events = r.world().resource::<Messages<AssetEvent<RefractiveMaterial>>>();
        modified += events
            .iter_current_update_messages()
            .filter(|e| matches!(e, AssetEvent::Added { .. } | AssetEvent::Modified { .. }))
            .count();
    }
    let (growth, report) = growth(&samples, 1.0);
    assert!(r.exit_requested().is_none());
    assert!(growth <= MAX_GROWTH, "resident memory grows per frame: {report}");
    assert_eq!(GpuObjectCounts::of(&r), gpu, "GPU objects changed");
    assert_eq!(counts(&mut r), before, "views, images, materials or GPU images changed");
    assert_eq!(prepared.get(), prepared_before, "(materials, images) prepared again in a static scene");
    assert_eq!(modified, 0, "material asset events in a static scene");
}

/// 100 cycles of spawning a mirror sphere with a probe, letting its views render, changing its
/// resolution (new views, which render too) and despawning it leave capture views, images,
/// materials, GPU images and GPU objects at their baseline, and resident memory flat. Without
/// `probe::render::stale_views` resident memory grew 23.5 kB per cycle here (Bevy's per-view
/// caches of the 12 dead views).
#[test]
fn probe_object_churn_returns_to_baseline() {
    let mut r = renderer();
    spawn_box(&mut r, Vec3::new(2.0, 0.0, 0.0), 1.0, Vec3::X);
    spawn_camera(&mut r, Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO);
    let sphere = mesh(&mut r, sphere(0.5));
    let mirror = refractive(&mut r, RefractiveMaterial::mirror());
    churn_returns_to_baseline(&mut r, 100, |r, i| churn_cycle(r, &sphere, &mirror, i));
}

/// 60 cycles of spawning a flat mirror (it gets a planar view at once) and despawning it leave
/// planar views, images, materials and GPU images at their baseline, and resident memory flat.
#[test]
fn planar_mirror_churn_returns_to_baseline() {
    let mut r = renderer();
    spawn_box(&mut r, Vec3::new(0.3, 0.0, 1.0), 0.5, Vec3::X);
    spawn_camera(&mut r, Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO);
    let square = mesh(&mut r, Rectangle::new(3.0, 3.0));
    let mirror = refractive(&mut r, RefractiveMaterial::mirror());
    churn_returns_to_baseline(&mut r, 60, |r, i| {
        let at = Transform::from_xyz(0.0, 0.0, -0.1 * (i % 3) as f32);
        let e = r.world_mut().spawn((square.clone(), mirror.clone(), at)).id();
        r.step(3);
        assert_eq!(r.world().resource::<ProbeStats>().planar_views, 1, "cycle {i}");
        r.world_mut().despawn(e);
        r.step(2);
    });
    assert_eq!(counts(&mut r)[1], 0, "planar views left behind");
}

/// 100 cycles of spawning a glTF scene with a glass sphere (it loads as a `RefractiveMaterial`
/// and gets an automatic probe), letting it render and despawning it leave views, images,
/// materials, GPU images and GPU objects at their baseline, and resident memory flat.
#[cfg(feature = "gltf")]
#[test]
fn gltf_scene_with_automatic_probes_churn_returns_to_baseline() {
    use crate::tagging::{glb, gltf_folder, spawn_gltf};
    // Smooth, as Blender exports a plain glass (glTF's default roughness is 1: see
    // `probe_light_filtering_keeps_memory_flat` for what rough materials' filtering does).
    let glass = r#"{"pbrMetallicRoughness":{"roughnessFactor":0.0,"metallicFactor":0.0},
        "extensions":{"KHR_materials_transmission":{"transmissionFactor":1.0}}}"#;
    let file = glb(&Sphere::new(0.5).mesh().uv(16, 8), glass, &["KHR_materials_transmission"]);
    let dir = gltf_folder("churn", &[("glass.glb", file)]);
    let mut r = HeadlessRenderer::with_asset_folder(VIEW, VIEW, &dir);
    r.world_mut().insert_resource(AutoProbes { resolution: AutoResolution { min: 4, max: 4 }, ..default() });
    spawn_box(&mut r, Vec3::new(2.0, 0.0, 0.0), 1.0, Vec3::X);
    spawn_camera(&mut r, Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO);
    // Kept loaded: the cycles churn instances, not the file.
    let _scene = r
        .world()
        .resource::<AssetServer>()
        .load::<bevy::world_serialization::WorldAsset>(GltfAssetLabel::Scene(0).from_asset("glass.glb"));
    churn_returns_to_baseline(&mut r, 100, |r, i| {
        let root = spawn_gltf(r, "glass.glb", Transform::from_xyz(0.0, 0.0, (i % 3) as f32 * 0.1));
        let mut frames = 0;
        while r.world_mut().query::<&AutoProbe>().iter(r.world()).count() == 0 {
            r.step(1);
            frames += 1;
            assert!(frames < 300, "cycle {i}: the scene never got its probe");
        }
        r.step(2);
        r.world_mut().entity_mut(root).despawn();
        r.step(2);
        assert_eq!(r.world_mut().query::<&AutoProbe>().iter(r.world()).count(), 0, "cycle {i}");
    });
}

/// Runs `cycle` 10 times to warm up, then `cycles` times: views (capture and planar), images,
/// materials, GPU images and GPU objects end at the warmed-up baseline, and resident memory
/// stays flat over the cycles.
fn churn_returns_to_baseline(
    r: &mut HeadlessRenderer,
    cycles: u32,
    mut cycle: impl FnMut(&mut HeadlessRenderer, u32),
) {
    settle_shaders(r, 20);
    for i in 0..10 {
        cycle(r, i);
    }
    r.step(2);
    let (gpu, before) = (GpuObjectCounts::of(r), counts(r));
    let mut samples = Vec::new();
    for i in 0..cycles {
        cycle(r, i);
        samples.push(ResidentMemory::now());
    }
    r.step(2);
    let (growth, report) = growth(&samples, 1.0);
    // Shown with --nocapture: the figure behind a pass.
    println!("resident memory: {report}");
    assert!(r.exit_requested().is_none());
    assert_eq!(counts(r), before, "views, images, materials or GPU images left behind");
    assert_eq!(GpuObjectCounts::of(r), gpu, "GPU objects left behind");
    assert!(growth <= MAX_GROWTH, "resident memory grows per cycle: {report}");
}

/// A probe light whose cubemap changes every frame (a box moving beside it) is filtered every
/// frame (no budget); over 300 frames, counts and GPU objects stay at baseline and resident
/// memory stays flat. With Bevy 0.19.1's filter it grew by 29.9 kB per pass on llvmpipe (a fresh
/// uniform buffer, storage views and a dozen 1×1×6 placeholder textures per pass); the crate's
/// prefilter keeps its views, buffers and bind groups while the textures live.
#[test]
fn probe_light_filtering_keeps_memory_flat() {
    let mut r = renderer();
    r.world_mut().insert_resource(CaptureBudget::UNLIMITED);
    let moving = spawn_box(&mut r, Vec3::new(2.0, 0.0, 0.0), 1.0, Vec3::X);
    spawn_camera(&mut r, Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO);
    let ball = mesh(&mut r, sphere(0.5));
    let metal = StandardMaterial { metallic: 1.0, perceptual_roughness: 0.3, ..default() };
    let metal = r.world_mut().resource_mut::<Assets<StandardMaterial>>().add(metal);
    let probe = ReflectionProbe { resolution: 4, ..default() };
    r.world_mut().spawn((ball, MeshMaterial3d(metal), probe, ProbeLight::default(), Transform::IDENTITY));
    let before = r.world().resource::<bevy_prism::LightStats>().filtered;
    churn_returns_to_baseline(&mut r, 300, |r, i| {
        r.world_mut().get_mut::<Transform>(moving).unwrap().translation.y = (i % 7) as f32 * 0.1;
        r.step(1);
    });
    let passes = r.world().resource::<bevy_prism::LightStats>().filtered - before;
    assert!(passes >= 300, "filtered {passes} times");
}
