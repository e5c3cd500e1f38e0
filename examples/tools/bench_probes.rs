//! Probe cost benchmark: frame time with 0, 1 and 7 probes at several face resolutions, all
//! in one run on one adapter, the cost of one face capture relative to the main view, and the
//! texture memory per probe. Every face renders every frame (`CaptureBudget::UNLIMITED`): this
//! measures the cost of a face; `bench_budget` measures budgets. The 7-probe rows are also run
//! with `CaptureShading::Full` (captures draw the full material of the other mirrors), which
//! shows why a face costs more with 7 probes than with 1: each face of 7 draws 6 mirrors.
//!
//!
//! `--rough-pairs N` instead measures what roughness costs: a mirror and a glass sphere near
//! the camera under a sun with shadows, timed alternately at roughness 0 and 0.3 (N pairs, one run), with their probes
//! paused (the shading alone) and rendering every face every frame (the shading and one GGX
//! filter pass per probe per frame).
//!
//! ```text
//! cargo run --features headless --example bench_probes -- [--size 512] [--frames 15] [--resolutions 64,128,256]
//!     [--light-clustering cpu|gpu] [--rough-pairs 5] [--csv out.csv]
//! ```
//!
//! Times are medians of wall-clock frame times (simulation, rendering and waiting for the GPU)
//! after the pipelines have compiled. Absolute numbers depend on the machine; the ratios to the
//! no-probe frame, measured in the same run, are the figures to compare.

mod common;

use std::process::ExitCode;
use std::time::Instant;

use bevy::prelude::*;
use bevy_prism::CaptureShading;
use bevy_prism::eval::method::parse_light_clustering;
use bevy_prism::headless::HeadlessRenderer;
use bevy_prism::prelude::*;
use bevy_prism::{LightClustering, ProbeStats};
use clap::Parser;
use common::probe_scene as scene;

/// Frame time with 0, 1 and 7 probes at several face resolutions, in one run.
#[derive(Parser, Debug)]
struct Args {
    /// Main view size in pixels
    #[arg(long, default_value_t = 512, value_parser = clap::value_parser!(u32).range(1..))]
    size: u32,
    /// Timed frames per configuration (median)
    #[arg(long, default_value_t = 15, value_parser = clap::value_parser!(u32).range(1..))]
    frames: u32,
    /// Probe face resolutions, comma-separated
    #[arg(long, value_delimiter = ',', default_values_t = [64u32, 128, 256],
          value_parser = clap::value_parser!(u32).range(1..))]
    resolutions: Vec<u32>,
    /// How Bevy clusters lights: cpu (the plugin's default) or gpu (Bevy's GPU clusterer, five
    /// passes in every view)
    #[arg(long, default_value = "cpu", value_parser = ["cpu", "gpu"])]
    light_clustering: String,
    /// Measure rough against smooth materials instead, in this many alternating pairs
    #[arg(long)]
    rough_pairs: Option<u32>,
    /// CSV to write
    #[arg(long)]
    csv: Option<String>,
}

/// Median frame time (ms) of `frames` frames, after `warm` untimed ones.
fn median_frame(r: &mut HeadlessRenderer, warm: u32, frames: u32) -> f64 {
    r.step(warm);
    let mut times: Vec<f64> = (0..frames)
        .map(|_| {
            let start = Instant::now();
            r.step(1);
            start.elapsed().as_secs_f64() * 1000.0
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[times.len() / 2]
}

/// Rough (0.3) against smooth materials, alternating, with probes paused and every frame; one
/// CSV row per pair and mode.
fn rough_pairs(size: u32, frames: u32, pairs: u32, resolution: u32) -> (String, String) {
    let mut r = HeadlessRenderer::new(size, size);
    r.world_mut().insert_resource(CaptureBudget::UNLIMITED);
    scene::spawn(r.world_mut(), resolution, false);
    // A sun with shadows, as a game's first scene has: the rough variant's highlights read it.
    r.world_mut().spawn((
        DirectionalLight { illuminance: 10_000.0, shadow_maps_enabled: true, ..default() },
        Transform::IDENTITY.looking_to(Vec3::new(0.4, -1.0, -0.6), Vec3::Y),
    ));
    let mut materials = Vec::new();
    for (x, material) in [(-0.45, RefractiveMaterial::mirror()), (0.45, RefractiveMaterial::glass())] {
        let world = r.world_mut();
        let mesh = world.resource_mut::<Assets<Mesh>>().add(Sphere::new(0.4).mesh().uv(64, 32));
        let handle = world.resource_mut::<Assets<RefractiveMaterial>>().add(material);
        materials.push(handle.clone());
        world.spawn((
            Mesh3d(mesh),
            MeshMaterial3d(handle),
            ReflectionProbe { resolution, ..default() },
            Transform::from_xyz(x, 1.5, -0.5),
        ));
    }
    let camera = r.main_camera();
    r.world_mut()
        .spawn((camera, Transform::from_xyz(0.0, 1.6, 1.2).looking_at(Vec3::new(0.0, 1.5, -0.5), Vec3::Y)));
    let set = |r: &mut HeadlessRenderer, roughness: f32, update: ProbeUpdate| {
        let world = r.world_mut();
        for h in &materials {
            world.resource_mut::<Assets<RefractiveMaterial>>().get_mut(h).unwrap().roughness = roughness;
        }
        let mut q = world.query::<&mut ReflectionProbe>();
        for mut p in q.iter_mut(world) {
            p.update = update;
        }
    };
    // Compile both variants and fill both filters before timing.
    for roughness in [0.3, 0.0] {
        set(&mut r, roughness, ProbeUpdate::EveryFrame);
        r.settle(30);
        r.step(4);
    }
    let mut csv = String::new();
    let mut table = String::new();
    for (mode, update) in [("paused", ProbeUpdate::Paused), ("every_frame", ProbeUpdate::EveryFrame)] {
        let mut ratios = Vec::new();
        for pair in 0..pairs {
            set(&mut r, 0.0, update);
            let smooth = median_frame(&mut r, 4, frames);
            set(&mut r, 0.3, update);
            let rough = median_frame(&mut r, 4, frames);
            let filtered = r.world().resource::<bevy_prism::LightStats>().rough_only;
            ratios.push(rough / smooth);
            csv += &format!("{mode},{pair},{smooth:.3},{rough:.3},{:.4},{filtered}\n", rough / smooth);
        }
        ratios.sort_by(f64::total_cmp);
        table += &format!(
            "| {mode} | {pairs} | {:.3} | {:.3} | {:.3} |\n",
            ratios[0],
            ratios[ratios.len() / 2],
            ratios[ratios.len() - 1]
        );
    }
    (csv, table)
}

struct Measurement {
    probes: u32,
    shading: CaptureShading,
    resolution: u32,
    median_ms: f64,
    faces: u32,
    texture_bytes: u64,
}

fn measure(
    size: u32,
    frames: u32,
    probes: u32,
    resolution: u32,
    shading: CaptureShading,
    clustering: LightClustering,
) -> (Measurement, String) {
    let mut r = HeadlessRenderer::new(size, size);
    r.world_mut().insert_resource(CaptureBudget::UNLIMITED);
    r.world_mut().insert_resource(clustering);
    r.world_mut().insert_resource(shading);
    scene::spawn(r.world_mut(), resolution, false);
    let (sphere, mirror) = {
        let world = r.world_mut();
        let sphere = world.resource_mut::<Assets<Mesh>>().add(Sphere::new(0.3).mesh().uv(48, 24));
        let mirror = world.resource_mut::<Assets<RefractiveMaterial>>().add(RefractiveMaterial::mirror());
        (sphere, mirror)
    };
    for i in 0..probes {
        let x = (i as f32 - (probes as f32 - 1.0) / 2.0) * 0.7;
        r.world_mut().spawn((
            Mesh3d(sphere.clone()),
            MeshMaterial3d(mirror.clone()),
            ReflectionProbe { resolution, ..default() },
            Transform::from_xyz(x, 1.5, -0.5),
        ));
    }
    let camera = r.main_camera();
    r.world_mut().spawn((camera, scene::camera_transform()));
    r.settle(30);
    let median_ms = median_frame(&mut r, 2, frames);
    let stats = r.world().resource::<ProbeStats>().clone();
    (
        Measurement {
            probes,
            shading,
            resolution,
            median_ms,
            faces: stats.faces_rendered,
            texture_bytes: stats.texture_bytes,
        },
        r.adapter_name(),
    )
}

/// Bytes per texel of a capture view's own render textures: the HDR main texture pair
/// (`Rgba16Float`, 2 × 8 B) and the depth texture (`Depth32Float`, 4 B).
const VIEW_TEXTURE_BYTES_PER_TEXEL: u64 = 2 * 8 + 4;

fn main() -> ExitCode {
    let args = Args::parse();
    let simple = CaptureShading::Simplified;
    // The sweep's parser, so that both tools read the option alike.
    let clustering = match parse_light_clustering(&args.light_clustering) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::FAILURE;
        }
    };
    if let Some(pairs) = args.rough_pairs {
        let resolution = args.resolutions.first().copied().unwrap_or(64);
        let (rows, table) = rough_pairs(args.size, args.frames, pairs.max(1), resolution);
        let adapter = HeadlessRenderer::new(8, 8).adapter_name();
        println!("adapter: {adapter}");
        println!(
            "main view {0}x{0}, probes {resolution}², roughness 0.3 ÷ 0, {1} frames per median\n",
            args.size, args.frames
        );
        println!("| probes | pairs | min | median | max |\n|---|---:|---:|---:|---:|\n{table}");
        if let Some(path) = args.csv {
            let data = rows.lines().map(|l| format!("\"{adapter}\",{l}\n")).collect::<String>();
            let csv = format!("adapter,mode,pair,smooth_ms,rough_ms,ratio,rough_only_probes\n{data}");
            if let Err(e) = std::fs::write(&path, csv) {
                eprintln!("error: cannot write {path}: {e}");
                return ExitCode::FAILURE;
            }
            println!("wrote {path}");
        }
        return ExitCode::SUCCESS;
    }
    let (base, adapter) = measure(args.size, args.frames, 0, 0, simple, clustering);
    let mut rows = vec![base];
    for &res in &args.resolutions {
        for (probes, shading) in [(1, simple), (7, simple), (7, CaptureShading::Full)] {
            rows.push(measure(args.size, args.frames, probes, res, shading, clustering).0);
        }
    }
    let base_ms = rows[0].median_ms;
    println!("adapter: {adapter}");
    println!(
        "main view {0}x{0}, {1} timed frames per configuration (median), light clustering {clustering:?}\n",
        args.size, args.frames
    );
    println!(
        "| probes | capture shading | face res | faces/frame | frame ms | × no probes | one face ÷ main view | probe textures MiB/probe | + view targets MiB/probe |"
    );
    println!("|---:|---|---:|---:|---:|---:|---:|---:|---:|");
    let mut csv = String::from(
        "adapter,main_view,probes,capture_shading,face_resolution,faces_per_frame,median_frame_ms,ratio_to_no_probes,face_cost_over_main_view,probe_texture_bytes_per_probe,view_target_bytes_per_probe,light_clustering\n",
    );
    for m in &rows {
        let ratio = m.median_ms / base_ms;
        let face_cost = if m.faces > 0 { (m.median_ms - base_ms) / m.faces as f64 / base_ms } else { 0.0 };
        let per_probe = if m.probes > 0 { m.texture_bytes / m.probes as u64 } else { 0 };
        let views =
            if m.probes > 0 { 6 * (m.resolution as u64).pow(2) * VIEW_TEXTURE_BYTES_PER_TEXEL } else { 0 };
        let mib = |b: u64| b as f64 / (1024.0 * 1024.0);
        println!(
            "| {} | {:?} | {} | {} | {:.1} | {:.2} | {:.3} | {:.2} | {:.2} |",
            m.probes,
            m.shading,
            m.resolution,
            m.faces,
            m.median_ms,
            ratio,
            face_cost,
            mib(per_probe),
            mib(views)
        );
        csv += &format!(
            "\"{adapter}\",{},{},{:?},{},{},{:.3},{:.4},{:.5},{},{},{clustering:?}\n",
            args.size,
            m.probes,
            m.shading,
            m.resolution,
            m.faces,
            m.median_ms,
            ratio,
            face_cost,
            per_probe,
            views
        );
    }
    if let Some(path) = args.csv {
        if let Err(e) = std::fs::write(&path, csv) {
            eprintln!("error: cannot write {path}: {e}");
            return ExitCode::FAILURE;
        }
        println!("\nwrote {path}");
    }
    ExitCode::SUCCESS
}
