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
//! `--passes N` instead splits a capture view's time (N probes, every face every frame) into the
//! main world, the render world's preparation and the passes, with everything, only the
//! `StandardMaterial` objects or nothing drawn, against the probes paused; `--filter-cost` times
//! one GGX filter pass in faces of its probe. The default mode also fits frame time against face
//! texels per probe count: the intercept per capture view is its fixed cost.
//!
//! ```text
//! cargo run --all-features --example bench_probes -- [--size 512] [--frames 15] [--resolutions 64,128,256]
//!     [--light-clustering cpu|gpu] [--rough-pairs 5] [--passes 7] [--filter-cost] [--csv out.csv]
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
    /// Measure what a GGX filter pass costs in faces instead (one probe per face resolution)
    #[arg(long)]
    filter_cost: bool,
    /// Attribute the frame instead: time per render pass and per frame stage, with no probe
    /// and with this many probes at each face resolution
    #[arg(long)]
    passes: Option<u32>,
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
    spawn_scene(&mut r, resolution);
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

/// The example scene on `r`, every face every frame, with no automatic probes: the scene's own
/// spheres stay without probes, so that a baseline has none.
fn spawn_scene(r: &mut HeadlessRenderer, resolution: u32) {
    r.world_mut().insert_resource(CaptureBudget::UNLIMITED);
    r.world_mut().insert_resource(AutoProbes { enabled: false, ..default() });
    scene::spawn(r.world_mut(), resolution, false);
}

/// `probes` small mirror spheres in a row above the scene, each with its own probe.
fn spawn_probe_row(r: &mut HeadlessRenderer, probes: u32, resolution: u32) {
    let world = r.world_mut();
    let sphere = world.resource_mut::<Assets<Mesh>>().add(Sphere::new(0.3).mesh().uv(48, 24));
    let mirror = world.resource_mut::<Assets<RefractiveMaterial>>().add(RefractiveMaterial::mirror());
    for i in 0..probes {
        let x = (i as f32 - (probes as f32 - 1.0) / 2.0) * 0.7;
        world.spawn((
            Mesh3d(sphere.clone()),
            MeshMaterial3d(mirror.clone()),
            ReflectionProbe { resolution, ..default() },
            Transform::from_xyz(x, 1.5, -0.5),
        ));
    }
}

/// Where a capture view's time goes: `probes` probes at `resolution`, every face every frame,
/// against the same scene with the captures seeing nothing (the views' passes without their
/// draws) and with the probes paused (no capture views), alternating in one run; each
/// configuration's frame split into the main world with extraction, the render world's
/// preparation (specialisation, queueing, bind groups) and the encoding and execution of the
/// passes (llvmpipe executes at submission).
fn attribute(size: u32, frames: u32, probes: u32, resolution: u32, rounds: u32) -> String {
    use bevy::camera::visibility::RenderLayers;
    use bevy::render::{Render, RenderApp, RenderSystems};
    use std::sync::{Arc, Mutex};

    /// Instants of the render schedule's stage boundaries.
    #[derive(Resource, Clone, Default)]
    struct Marks(Arc<Mutex<Vec<(usize, Instant)>>>);
    fn mark<const N: usize>(marks: Res<Marks>) {
        marks.0.lock().unwrap().push((N, Instant::now()));
    }
    let marks = Marks::default();
    let render_marks = marks.clone();
    let mut r = HeadlessRenderer::with_setup(size, size, move |app| {
        app.sub_app_mut(RenderApp).insert_resource(render_marks).add_systems(
            Render,
            (
                mark::<0>.in_set(RenderSystems::ExtractCommands),
                mark::<1>.after(RenderSystems::PrepareBindGroups).before(RenderSystems::Render),
                mark::<2>.after(RenderSystems::Render).before(RenderSystems::Cleanup),
            ),
        );
    });
    spawn_scene(&mut r, resolution);
    spawn_probe_row(&mut r, probes, resolution);
    // Mirrors and glass on layer 1, everything else on layer 0: captures can leave either out.
    let world = r.world_mut();
    let refractive: Vec<Entity> =
        world.query_filtered::<Entity, With<MeshMaterial3d<RefractiveMaterial>>>().iter(world).collect();
    for e in refractive {
        world.entity_mut(e).insert(RenderLayers::layer(1));
    }
    let camera = r.main_camera();
    r.world_mut().spawn((camera, scene::camera_transform(), RenderLayers::from_layers(&[0, 1])));
    r.settle(30);
    let set = |r: &mut HeadlessRenderer, layers: Option<RenderLayers>, update: ProbeUpdate| {
        let world = r.world_mut();
        let mut q = world.query::<&mut ReflectionProbe>();
        for mut p in q.iter_mut(world) {
            p.capture_layers = layers.clone();
            p.update = update;
        }
    };
    let all = Some(RenderLayers::from_layers(&[0, 1]));
    let configs: [(&str, Option<RenderLayers>, ProbeUpdate); 4] = [
        ("every face, everything drawn", all.clone(), ProbeUpdate::EveryFrame),
        ("every face, StandardMaterial objects only", Some(RenderLayers::layer(0)), ProbeUpdate::EveryFrame),
        ("every face, nothing drawn", Some(RenderLayers::layer(31)), ProbeUpdate::EveryFrame),
        ("probes paused", all, ProbeUpdate::Paused),
    ];
    // Per configuration: frame, main world + extraction, preparation, passes (ms), per frame.
    let mut samples: Vec<Vec<[f64; 5]>> = vec![Vec::new(); configs.len()];
    for _ in 0..rounds {
        for (i, (_, layers, update)) in configs.iter().enumerate() {
            set(&mut r, layers.clone(), *update);
            r.step(4);
            for _ in 0..frames {
                marks.0.lock().unwrap().clear();
                let start = Instant::now();
                r.step(1);
                let end = Instant::now();
                let m = marks.0.lock().unwrap().clone();
                let at = |n: usize| m.iter().find(|(k, _)| *k == n).map_or(end, |(_, t)| *t);
                let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1000.0;
                samples[i].push([
                    ms(start, end),
                    ms(start, at(0)),
                    ms(at(0), at(1)),
                    ms(at(1), at(2)),
                    ms(at(2), end),
                ]);
            }
        }
    }
    let median = |v: &[[f64; 5]], k: usize| {
        let mut x: Vec<f64> = v.iter().map(|s| s[k]).collect();
        x.sort_by(f64::total_cmp);
        x[x.len() / 2]
    };
    let views = probes * 6;
    let mut out = format!(
        "\n### {probes} probes at {resolution}² ({views} capture views), {rounds} rounds of {frames} frames, medians\n\n| configuration | frame ms | main world + extraction | render-world preparation | passes (encode + submit) | rest (GPU wait) |\n|---|---:|---:|---:|---:|---:|\n"
    );
    for (i, (name, ..)) in configs.iter().enumerate() {
        out += &format!(
            "| {name} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} |\n",
            median(&samples[i], 0),
            median(&samples[i], 1),
            median(&samples[i], 2),
            median(&samples[i], 3),
            median(&samples[i], 4)
        );
    }
    let paused = configs.len() - 1;
    out += "\nper capture view, over probes paused (ms): frame / main world / preparation / passes / GPU wait\n\n";
    for (i, (name, ..)) in configs.iter().enumerate().take(paused) {
        let per_view = |k: usize| (median(&samples[i], k) - median(&samples[paused], k)) / views as f64;
        out += &format!(
            "- {name}: {:.2} / {:.2} / {:.2} / {:.2} / {:.2}\n",
            per_view(0),
            per_view(1),
            per_view(2),
            per_view(3),
            per_view(4)
        );
    }
    out
}

/// What a GGX filter pass of a probe's cubemap costs in faces of that probe: one mirror probe
/// at `resolution` with and without a `ProbeLight` (a filter pass every frame while every face
/// renders), each also paused, alternating in one run; medians. Returns a Markdown row.
fn filter_cost(size: u32, frames: u32, resolution: u32, rounds: u32) -> String {
    let mut r = HeadlessRenderer::new(size, size);
    spawn_scene(&mut r, resolution);
    let world = r.world_mut();
    let mesh = world.resource_mut::<Assets<Mesh>>().add(Sphere::new(0.4).mesh().uv(64, 32));
    let material = world.resource_mut::<Assets<RefractiveMaterial>>().add(RefractiveMaterial::mirror());
    let probe = world
        .spawn((
            Mesh3d(mesh),
            MeshMaterial3d(material),
            ReflectionProbe { resolution, ..default() },
            Transform::from_xyz(0.0, 1.5, -0.5),
        ))
        .id();
    let camera = r.main_camera();
    r.world_mut().spawn((camera, scene::camera_transform()));
    r.settle(30);
    let set = |r: &mut HeadlessRenderer, light: bool, update: ProbeUpdate| {
        let mut e = r.world_mut().entity_mut(probe);
        if light {
            e.insert(ProbeLight { volume: LightVolume::Cameras, ..default() });
        } else {
            e.remove::<ProbeLight>();
        }
        e.get_mut::<ReflectionProbe>().unwrap().update = update;
    };
    let configs = [
        (true, ProbeUpdate::EveryFrame),
        (false, ProbeUpdate::EveryFrame),
        (true, ProbeUpdate::Paused),
        (false, ProbeUpdate::Paused),
    ];
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); configs.len()];
    let mut passes = 0u64;
    for _ in 0..rounds {
        for (i, &(light, update)) in configs.iter().enumerate() {
            set(&mut r, light, update);
            r.step(8);
            let before = r.world().resource::<bevy_prism::LightStats>().filtered;
            times[i].push(median_frame(&mut r, 0, frames));
            if i == 0 {
                passes += r.world().resource::<bevy_prism::LightStats>().filtered - before;
            }
        }
    }
    let median = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let [lit, unlit, lit_paused, unlit_paused] = [0, 1, 2, 3].map(|i| median(&times[i]));
    let face = (unlit - unlit_paused) / 6.0;
    let filter = (lit - lit_paused) - (unlit - unlit_paused);
    let per_frame = passes as f64 / (rounds * frames) as f64;
    format!(
        "| {resolution} | {lit:.1} | {unlit:.1} | {lit_paused:.1} | {unlit_paused:.1} | {per_frame:.2} | {face:.2} | {:.2} | {:.2} |\n",
        filter / per_frame.max(1e-3),
        filter / per_frame.max(1e-3) / face
    )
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
    r.world_mut().insert_resource(clustering);
    r.world_mut().insert_resource(shading);
    spawn_scene(&mut r, resolution);
    spawn_probe_row(&mut r, probes, resolution);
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

/// Prints a Markdown report and writes it to `path`, if given.
fn report(out: String, path: Option<String>) -> ExitCode {
    println!("{out}");
    if let Some(path) = path
        && let Err(e) = std::fs::write(&path, out)
    {
        eprintln!("error: cannot write {path}: {e}");
        return ExitCode::FAILURE;
    }
    ExitCode::SUCCESS
}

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
    if args.filter_cost {
        let mut out = format!(
            "adapter: {}\nmain view {1}x{1}, one mirror probe, 6 rounds of {2} frames, medians (ms)\n\n| face res | light, every face | no light, every face | light, paused | no light, paused | filter passes/frame | one face | one filter pass | filter ÷ face |\n|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
            HeadlessRenderer::new(8, 8).adapter_name(),
            args.size,
            args.frames
        );
        for &res in &args.resolutions {
            out += &filter_cost(args.size, args.frames, res, 6);
        }
        return report(out, args.csv);
    }
    if let Some(probes) = args.passes {
        let mut out = format!("adapter: {}\n", HeadlessRenderer::new(8, 8).adapter_name());
        for &res in &args.resolutions {
            out += &attribute(args.size, args.frames, probes, res, 3);
        }
        return report(out, args.csv);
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
    let mut csv_fit = String::from(
        "adapter,probes,intercept_ms,ms_per_1000_face_texels,fixed_ms_per_capture_view,fixed_over_no_probe_frame\n",
    );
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
    // The fixed cost of a capture view: a straight line through frame time against face
    // texels, per probe count (simplified capture shading), leaves at zero texels what no
    // pixel explains.
    for probes in [1, 7] {
        let points: Vec<(f64, f64)> = rows
            .iter()
            .filter(|m| m.probes == probes && m.shading == simple)
            .map(|m| (m.faces as f64 * (m.resolution as f64).powi(2), m.median_ms))
            .collect();
        if points.len() < 2 {
            continue;
        }
        let n = points.len() as f64;
        let (mx, my) =
            (points.iter().map(|p| p.0).sum::<f64>() / n, points.iter().map(|p| p.1).sum::<f64>() / n);
        let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
        let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
        let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
        let intercept = my - slope * mx;
        let views = 6.0 * probes as f64;
        let fixed = (intercept - base_ms) / views;
        println!(
            "\n{probes} probe(s): frame ≈ {intercept:.1} ms + {:.3} ms per 1000 face texels; fixed cost per capture view {fixed:.2} ms = {:.3} of the no-probe frame",
            slope * 1000.0,
            fixed / base_ms
        );
        csv_fit += &format!(
            "\"{adapter}\",{probes},{intercept:.3},{:.6},{fixed:.4},{:.5}\n",
            slope * 1000.0,
            fixed / base_ms
        );
    }
    if let Some(path) = args.csv {
        let fit_path = path.replace(".csv", "-fit.csv");
        if let Err(e) = std::fs::write(&fit_path, &csv_fit) {
            eprintln!("error: cannot write {fit_path}: {e}");
            return ExitCode::FAILURE;
        }
        if let Err(e) = std::fs::write(&path, csv) {
            eprintln!("error: cannot write {path}: {e}");
            return ExitCode::FAILURE;
        }
        println!("\nwrote {path}");
    }
    ExitCode::SUCCESS
}
