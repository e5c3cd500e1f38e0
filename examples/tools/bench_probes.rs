//! Probe cost benchmark: frame time with 0, 1 and 7 probes at several face resolutions, all
//! in one run on one adapter, the cost of one face capture relative to the main view, and the
//! texture memory per probe. Every face renders every frame (`CaptureBudget::UNLIMITED`): this
//! measures the cost of a face; `bench_budget` measures budgets. The 7-probe rows are also run
//! with `CaptureShading::Full` (captures draw the full material of the other mirrors), which
//! shows why a face costs more with 7 probes than with 1: each face of 7 draws 6 mirrors.
//!
//! ```text
//! cargo run --features headless --example bench_probes -- [--size 512] [--frames 15] [--resolutions 64,128,256]
//!     [--light-clustering cpu|gpu] [--csv out.csv]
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
    /// CSV to write
    #[arg(long)]
    csv: Option<String>,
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
    r.step(2);
    let mut times: Vec<f64> = (0..frames)
        .map(|_| {
            let start = Instant::now();
            r.step(1);
            start.elapsed().as_secs_f64() * 1000.0
        })
        .collect();
    times.sort_by(f64::total_cmp);
    let stats = r.world().resource::<ProbeStats>().clone();
    (
        Measurement {
            probes,
            shading,
            resolution,
            median_ms: times[times.len() / 2],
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
