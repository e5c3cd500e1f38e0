//! Memory benchmark: resident memory growth per frame and per churn cycle, and the render
//! world's GPU-object counts, for the scenes of issue 14 and the showcase.
//!
//! ```text
//! cargo run --all-features --example bench_memory -- [--frames 400] [--showcase-frames 1000]
//!     [--warmup 20] [--cycles 300] [--only NAME] [--csv FILE]
//! ```
//!
//! Each row builds a fresh headless app, steps `warmup` frames, then `frames` more (or `cycles`
//! spawn/resize/despawn cycles), sampling resident memory (all pages, `headless::resident_bytes`) after each. The
//! growth per frame is the least-squares slope of those samples, which is robust to the
//! allocator's step-wise growth; the peak is the largest sample. GPU objects are wgpu-core's
//! live buffers, textures, texture views, bind groups and samplers.
//!
//! The `bare-*` rows are minimal custom materials that tell Bevy's share of a leak from the
//! crate's and the driver's: Bevy's default fragment shader with one uniform, with a 2D
//! texture, with a cube texture; and `bare-branch`, the minimal reproduction of the Mesa
//! lavapipe 22.x leak of issue 14: a fragment shader whose control flow depends on a uniform
//! (lavapipe inlines the uniform's value into a fresh copy of the shader at every draw and
//! keeps every copy).

mod common;

use std::time::Instant;

use bevy::mesh::MeshVertexBufferLayoutRef;
use bevy::pbr::{MaterialPipeline, MaterialPipelineKey};
use bevy::prelude::*;
use bevy::render::render_resource::{AsBindGroup, RenderPipelineDescriptor, SpecializedMeshPipelineError};
use bevy::shader::ShaderRef;
use bevy_prism::headless::HeadlessRenderer;
use bevy_prism::headless::{GpuObjectCounts, resident_bytes};
use bevy_prism::prelude::*;
use clap::Parser;
use common::{cli, showcase};

/// Resident memory growth per frame and per churn cycle, and GPU-object counts.
#[derive(Parser, Debug, Clone)]
struct Args {
    /// Measured frames per scene row
    #[arg(long, default_value_t = 400, value_parser = clap::value_parser!(u32).range(2..))]
    frames: u32,
    /// Measured frames of the showcase row
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u32).range(2..))]
    showcase_frames: u32,
    /// Frames (or cycles) before measuring
    #[arg(long, default_value_t = 20)]
    warmup: u32,
    /// Measured spawn/resize/despawn cycles per churn row
    #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u32).range(2..))]
    cycles: u32,
    /// Only the rows whose name contains this
    #[arg(long)]
    only: Option<String>,
    /// CSV to write
    #[arg(long)]
    csv: Option<String>,
}

/// A minimal custom material with one uniform.
#[derive(Asset, AsBindGroup, TypePath, Clone)]
struct BareMaterial {
    #[uniform(0)]
    color: LinearRgba,
}

impl Material for BareMaterial {}

/// A minimal custom material with a 2D texture.
#[derive(Asset, AsBindGroup, TypePath, Clone)]
struct Bare2dMaterial {
    #[uniform(0)]
    color: LinearRgba,
    #[texture(1)]
    #[sampler(2)]
    texture: Option<Handle<Image>>,
}

impl Material for Bare2dMaterial {}

/// A minimal custom material with a cube texture and no culling, like `RefractiveMaterial`.
#[derive(Asset, AsBindGroup, TypePath, Clone)]
struct BareCubeMaterial {
    #[uniform(0)]
    color: LinearRgba,
    #[texture(1, dimension = "cube")]
    #[sampler(2)]
    texture: Option<Handle<Image>>,
}

impl Material for BareCubeMaterial {
    fn specialize(
        _: &MaterialPipeline,
        descriptor: &mut RenderPipelineDescriptor,
        _: &MeshVertexBufferLayoutRef,
        _: MaterialPipelineKey<Self>,
    ) -> Result<(), SpecializedMeshPipelineError> {
        descriptor.primitive.cull_mode = None;
        Ok(())
    }
}

/// A minimal custom material whose fragment shader branches on a uniform.
#[derive(Asset, AsBindGroup, TypePath, Clone)]
struct BareBranchMaterial {
    #[uniform(0)]
    color: LinearRgba,
}

const BRANCH_SHADER: Handle<Shader> = bevy::asset::uuid_handle!("5b0b6f0e-1c53-4c39-9d0e-6a4c2e1f3b7a");

/// More than 100 SSA values, most of them behind a branch on a uniform that is not taken:
/// inlining the uniform removes more than half of the shader, so lavapipe keeps doing it.
const BRANCH_WGSL: &str = r"
#import bevy_pbr::forward_io::VertexOutput
struct Params { color: vec4<f32> }
@group(#{MATERIAL_BIND_GROUP}) @binding(0) var<uniform> params: Params;
@fragment
fn fragment(in: VertexOutput) -> @location(0) vec4<f32> {
    var c = params.color.rgb;
    if params.color.a < 0.5 {
        for (var i = 0u; i < 16u; i++) {
            let p = in.world_position.xyz * f32(i + 1u);
            c += sin(p) * cos(p.yzx) + exp(-abs(p.zxy)) * sqrt(abs(p));
        }
    }
    return vec4(c, 1.0);
}
";

impl Material for BareBranchMaterial {
    fn fragment_shader() -> ShaderRef {
        ShaderRef::Handle(BRANCH_SHADER)
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Surface {
    Standard,
    Mirror,
    Bare,
    Bare2d,
    BareCube,
    BareBranch,
}

/// Two planes facing each other 2 m apart, seen by a 32² camera (the scene of the issue).
fn planes(r: &mut HeadlessRenderer, surface: Surface, probe: Option<u32>) {
    let world = r.world_mut();
    let plane = world.resource_mut::<Assets<Mesh>>().add(Plane3d::new(Vec3::Z, Vec2::splat(1.0)).mesh());
    for (z, turn) in [(-1.0, 0.0), (1.0, std::f32::consts::PI)] {
        let t = Transform::from_xyz(0.0, 0.0, z).with_rotation(Quat::from_rotation_y(turn));
        let mut e = world.spawn((Mesh3d(plane.clone()), t));
        match surface {
            Surface::Standard => {
                let m = e.world_scope(|w| w.resource_mut::<Assets<StandardMaterial>>().add(Color::WHITE));
                e.insert(MeshMaterial3d(m));
            }
            Surface::Mirror => {
                let m = e.world_scope(|w| {
                    w.resource_mut::<Assets<RefractiveMaterial>>().add(RefractiveMaterial::mirror())
                });
                e.insert(MeshMaterial3d(m));
            }
            Surface::Bare => {
                let m = e.world_scope(|w| {
                    w.resource_mut::<Assets<BareMaterial>>().add(BareMaterial { color: LinearRgba::WHITE })
                });
                e.insert(MeshMaterial3d(m));
            }
            Surface::Bare2d => {
                let m = e.world_scope(|w| {
                    w.resource_mut::<Assets<Bare2dMaterial>>()
                        .add(Bare2dMaterial { color: LinearRgba::WHITE, texture: None })
                });
                e.insert(MeshMaterial3d(m));
            }
            Surface::BareCube => {
                let m = e.world_scope(|w| {
                    w.resource_mut::<Assets<BareCubeMaterial>>()
                        .add(BareCubeMaterial { color: LinearRgba::WHITE, texture: None })
                });
                e.insert(MeshMaterial3d(m));
            }
            Surface::BareBranch => {
                let m = e.world_scope(|w| {
                    w.resource_mut::<Assets<BareBranchMaterial>>()
                        .add(BareBranchMaterial { color: LinearRgba::WHITE })
                });
                e.insert(MeshMaterial3d(m));
            }
        }
        if let Some(resolution) = probe {
            e.insert(ReflectionProbe { resolution, ..default() });
        }
    }
    let camera = r.main_camera();
    r.world_mut()
        .spawn((camera, Transform::from_xyz(0.3, 0.2, 0.0).looking_at(Vec3::new(0.0, 0.0, -1.0), Vec3::Y)));
}

/// What one row measured.
struct Row {
    name: String,
    adapter: String,
    steps: u32,
    unit: &'static str,
    growth_bytes_per_step: f64,
    peak_bytes: u64,
    start_bytes: u64,
    gpu_before: GpuObjectCounts,
    gpu_after: GpuObjectCounts,
    ms_per_step: f64,
}

/// Least-squares slope of `samples` over their index.
fn slope(samples: &[u64]) -> f64 {
    let n = samples.len() as f64;
    let mean_x = (n - 1.0) / 2.0;
    let mean_y = samples.iter().map(|&s| s as f64).sum::<f64>() / n;
    let (mut num, mut den) = (0.0, 0.0);
    for (i, &s) in samples.iter().enumerate() {
        let dx = i as f64 - mean_x;
        num += dx * (s as f64 - mean_y);
        den += dx * dx;
    }
    if den > 0.0 { num / den } else { 0.0 }
}

fn measure(
    name: &str,
    unit: &'static str,
    steps: u32,
    warmup: u32,
    mut r: HeadlessRenderer,
    mut step: impl FnMut(&mut HeadlessRenderer, u32),
) -> Row {
    r.settle(30);
    for i in 0..warmup {
        step(&mut r, i);
    }
    let gpu_before = GpuObjectCounts::of(&r);
    let start_bytes = resident_bytes();
    let start = Instant::now();
    let mut samples = Vec::with_capacity(steps as usize);
    for i in 0..steps {
        step(&mut r, warmup + i);
        samples.push(resident_bytes());
    }
    let ms_per_step = start.elapsed().as_secs_f64() * 1000.0 / steps as f64;
    let row = Row {
        name: name.into(),
        adapter: r.adapter_name(),
        steps,
        unit,
        growth_bytes_per_step: slope(&samples),
        peak_bytes: samples.iter().copied().max().unwrap_or(0),
        start_bytes,
        gpu_before,
        gpu_after: GpuObjectCounts::of(&r),
        ms_per_step,
    };
    println!(
        "{:<40} {:>9.1} kB/{unit:<6} peak {:>7.1} MB  start {:>7.1} MB  {:>7.1} ms/{unit}  gpu {} -> {}",
        row.name,
        row.growth_bytes_per_step / 1e3,
        row.peak_bytes as f64 / 1e6,
        row.start_bytes as f64 / 1e6,
        row.ms_per_step,
        row.gpu_before,
        row.gpu_after
    );
    row
}

fn frames_row(args: &Args, name: &str, setup: impl FnOnce(&mut HeadlessRenderer)) -> Row {
    let mut r = HeadlessRenderer::with_setup(32, 32, |app| {
        app.add_plugins((
            MaterialPlugin::<BareMaterial>::default(),
            MaterialPlugin::<Bare2dMaterial>::default(),
            MaterialPlugin::<BareCubeMaterial>::default(),
            MaterialPlugin::<BareBranchMaterial>::default(),
        ));
        let shader = Shader::from_wgsl(BRANCH_WGSL, "bench_memory/branch.wgsl");
        let _ = app.world_mut().resource_mut::<Assets<Shader>>().insert(BRANCH_SHADER.id(), shader);
    });
    setup(&mut r);
    measure(name, "frame", args.frames, args.warmup, r, |r, _| r.step(1))
}

/// Spawn a mirror sphere with a probe, change its resolution, despawn it: one cycle.
fn churn_row(args: &Args, name: &str, with_mesh: bool) -> Row {
    let mut r = HeadlessRenderer::new(32, 32);
    let camera = r.main_camera();
    r.world_mut().spawn((camera, Transform::from_xyz(0.0, 0.0, 4.0)));
    let (mesh, material) = {
        let w = r.world_mut();
        let mesh = w.resource_mut::<Assets<Mesh>>().add(Sphere::new(0.5).mesh().uv(16, 8));
        let material = w.resource_mut::<Assets<RefractiveMaterial>>().add(RefractiveMaterial::mirror());
        (mesh, material)
    };
    measure(name, "cycle", args.cycles, args.warmup, r, move |r, i| {
        let mut e =
            r.world_mut().spawn((ReflectionProbe { resolution: 4, ..default() }, Transform::IDENTITY));
        if with_mesh {
            e.insert((Mesh3d(mesh.clone()), MeshMaterial3d(material.clone())));
        }
        let e = e.id();
        r.step(1);
        r.world_mut().get_mut::<ReflectionProbe>(e).unwrap().resolution = 8 << (i % 2);
        r.step(1);
        r.world_mut().despawn(e);
        r.step(1);
    })
}

/// The showcase at 256², its six 128² probes live, Suzanne turning.
fn showcase_row(args: &Args, name: &str) -> Row {
    let assets = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
    let mut r = HeadlessRenderer::with_asset_folder(256, 256, &assets);
    showcase::plugin(r.app_mut());
    showcase::spawn(r.world_mut(), 128);
    let camera = r.main_camera();
    r.world_mut().spawn((camera, showcase::camera_start()));
    measure(name, "frame", args.frames, args.warmup, r, |r, _| r.step(1))
}

fn main() -> std::process::ExitCode {
    cli::finish(run(Args::parse()))
}

fn run(args: Args) -> Result<(), String> {
    let wanted = |name: &str| args.only.as_deref().is_none_or(|o| name.contains(o));
    let mut rows = Vec::new();
    let plane_rows: [(&str, Surface, Option<u32>); 8] = [
        ("planes standard", Surface::Standard, None),
        ("planes standard + 4² probes", Surface::Standard, Some(4)),
        ("planes mirror", Surface::Mirror, None),
        ("planes mirror + 4² probes", Surface::Mirror, Some(4)),
        ("planes bare (uniform)", Surface::Bare, None),
        ("planes bare-2d (uniform, 2D texture)", Surface::Bare2d, None),
        ("planes bare-cube (uniform, cube texture)", Surface::BareCube, None),
        ("planes bare-branch (branch on a uniform)", Surface::BareBranch, None),
    ];
    for (name, surface, probe) in plane_rows {
        if wanted(name) {
            rows.push(frames_row(&args, name, |r| planes(r, surface, probe)));
        }
    }
    for (name, with_mesh) in [("churn bare probe", false), ("churn mirror sphere + probe", true)] {
        if wanted(name) {
            rows.push(churn_row(&args, name, with_mesh));
        }
    }
    if wanted("showcase") {
        let frames = args.showcase_frames;
        rows.push(showcase_row(&Args { frames, ..args.clone() }, "showcase 256², 128² probes"));
    }
    if let Some(row) = rows.first() {
        println!("adapter: {}", row.adapter);
    }
    if let Some(path) = &args.csv {
        let mut csv = String::from(
            "adapter,row,unit,steps,growth_bytes_per_step,peak_bytes,start_bytes,ms_per_step,gpu_objects_before,gpu_objects_after\n",
        );
        for r in &rows {
            csv += &format!(
                "{},{},{},{},{:.0},{},{},{:.2},{},{}\n",
                r.adapter,
                r.name,
                r.unit,
                r.steps,
                r.growth_bytes_per_step,
                r.peak_bytes,
                r.start_bytes,
                r.ms_per_step,
                r.gpu_before.total(),
                r.gpu_after.total()
            );
        }
        std::fs::write(path, csv).map_err(|e| format!("cannot write {path}: {e}"))?;
        println!("wrote {path}");
    }
    Ok(())
}
