//! Capture budget benchmark: frame cost and image error of update modes and budgets on the
//! showcase (the seed report's scene, six probes, plus a rough metal sphere whose probe lights
//! the `StandardMaterial`s: seven probes; Suzanne turning, the camera orbiting), all
//! in one run on one adapter.
//!
//! ```text
//! cargo run --all-features --example bench_budget -- [--frames 300] [--size 256] [--resolution 64]
//!     [--csv bench/results/budget-DATE-ADAPTER.csv]
//! ```
//!
//! Every row is a fresh app stepped with a fixed time step: `frames` frames, frame `i` showing
//! Suzanne turned by `0.4 · i / 60` rad and the camera `i / frames` of the way round its orbit.
//! Rows:
//! - `probes off`: the probes capture once, then pause (the same materials bound to static
//!   cubemaps): the baseline frame;
//! - `every face every frame`: no budget, `EveryFrame` (the seed report's method): the image
//!   baseline;
//! - budgets and modes: the default budget, other budgets, `Interval(4)`, `OnChange`,
//!   `AutoResolution`;
//! - `sun shadows`: the showcase's sun casting shadows, against probes off with the same sun:
//!   captures with shadows, and without (`ReflectionProbe::shadows: false`, scored by FLIP
//!   against the shadowed captures' images);
//! - `static`: nothing moves, `OnChange` probes, timed after convergence against the same
//!   static scene with probes off;
//! - `64 probes`: the showcase plus 58 small mirror spheres with probes, at the default
//!   budget, against the 6 probes at the default budget, and against the same 64 objects with
//!   their probes paused (what drawing the 58 extra mirrors costs, probes aside);
//! - `light`: the metal sphere's `ProbeLight` removed vs kept, at the default budget and with
//!   every face every frame: what filtering its cubemap for `StandardMaterial` costs (Bevy's
//!   GGX filter runs on the frame after each capture of that probe; filters/frame counts them).
//!
//! Per row: median and 99th-percentile frame time (wall clock: simulation, rendering, waiting
//! for the GPU; the readback is not timed) as ratios to the baseline of the same run, faces per
//! frame, and the mean and worst per-frame FLIP of the main view against the `every face every
//! frame` image of the same frame.

mod common;

use std::time::Instant;

use bevy::prelude::*;
use bevy_prism::LightStats;
use bevy_prism::eval::metrics::flip_map;
use bevy_prism::headless::{HeadlessRenderer, LinearImage};
use bevy_prism::prelude::*;
use bevy_prism::{AutoResolution, ProbeStats};
use clap::Parser;
use common::{cli, showcase};

/// Frame cost and image error of capture budgets and update modes on the showcase.
#[derive(Parser, Debug, Clone)]
struct Args {
    /// Frames per row
    #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u32).range(10..))]
    frames: u32,
    /// Main view size in pixels
    #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u32).range(16..))]
    size: u32,
    /// Probe face resolution
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(1..))]
    resolution: u32,
    /// Only the rows whose name contains one of these, comma-separated (the baseline always runs)
    #[arg(long)]
    only: Option<String>,
    /// CSV to write
    #[arg(long)]
    csv: Option<String>,
}

#[derive(Clone, Copy)]
struct Config {
    name: &'static str,
    budget: CaptureBudget,
    update: ProbeUpdate,
    /// Probes capture this many frames, then pause.
    freeze_after: Option<u32>,
    moving: bool,
    extra_probes: u32,
    /// `AutoResolution` on every probe.
    auto: Option<AutoResolution>,
    /// The sun casts shadows; `capture_shadows` is every probe's `shadows`.
    sun_shadows: bool,
    capture_shadows: bool,
    /// The metal sphere's `ProbeLight` stays (the showcase as shipped); `false` removes it.
    probe_light: bool,
}

struct Row {
    name: &'static str,
    adapter: String,
    times: Vec<f64>,
    faces: Vec<u32>,
    flips: Vec<f64>,
    /// Probe-light filter passes requested per frame.
    filters: Vec<u32>,
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

impl Row {
    fn median_p99(&self) -> (f64, f64) {
        let mut t = self.times.clone();
        t.sort_by(f64::total_cmp);
        (percentile(&t, 0.5), percentile(&t, 0.99))
    }
}

/// Places the camera and Suzanne for frame `i`.
fn pose(r: &mut HeadlessRenderer, camera: Entity, i: u32, frames: u32, moving: bool) {
    let (angle, turn) = if moving {
        (i as f32 / frames as f32 * core::f32::consts::TAU, 0.4 * i as f32 / 60.0)
    } else {
        (0.0, 0.0)
    };
    let start = showcase::camera_start();
    let eye = Quat::from_rotation_y(angle) * start.translation;
    // Written only when they differ: a write is a change, and `OnChange` probes see it.
    if let Some(mut t) = r.world_mut().get_mut::<Transform>(camera) {
        t.set_if_neq(Transform::from_translation(eye).looking_at(Vec3::new(0.0, 0.7, 0.0), Vec3::Y));
    }
    let mut q = r.world_mut().query_filtered::<&mut Transform, With<showcase::Model>>();
    for mut t in q.iter_mut(r.world_mut()) {
        let turned = t.with_rotation(Quat::from_rotation_y(turn));
        t.set_if_neq(turned);
    }
}

fn set_updates(r: &mut HeadlessRenderer, update: ProbeUpdate) {
    let mut q = r.world_mut().query::<&mut ReflectionProbe>();
    for mut p in q.iter_mut(r.world_mut()) {
        // `Once` probes keep their mode.
        if p.update != update && p.update != ProbeUpdate::Once {
            p.update = update;
        }
    }
}

/// Small mirror spheres with probes on a ring around the scene.
fn spawn_extra_probes(r: &mut HeadlessRenderer, count: u32, resolution: u32) {
    let world = r.world_mut();
    let mesh = world.resource_mut::<Assets<Mesh>>().add(Sphere::new(0.12).mesh().uv(24, 12));
    let material = world.resource_mut::<Assets<RefractiveMaterial>>().add(RefractiveMaterial::mirror());
    for i in 0..count {
        let a = i as f32 / count as f32 * core::f32::consts::TAU;
        let radius = 3.0 + 0.4 * (i % 3) as f32;
        world.spawn((
            Mesh3d(mesh.clone()),
            MeshMaterial3d(material.clone()),
            ReflectionProbe { resolution, ..default() },
            Transform::from_xyz(radius * a.cos(), 0.12 + 0.3 * (i % 2) as f32, radius * a.sin()),
        ));
    }
}

/// Runs one row; `reference` holds the images of the every-frame row (recorded when `None`).
fn run_row(
    args: &Args,
    config: Config,
    reference: &mut Vec<LinearImage>,
    record: bool,
) -> Result<Row, String> {
    let assets = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
    let mut r = HeadlessRenderer::with_asset_folder(args.size, args.size, &assets);
    r.world_mut().insert_resource(showcase::Spinning(false));
    r.app_mut().add_systems(Update, showcase::model_fallback);
    showcase::spawn(r.world_mut(), args.resolution);
    spawn_extra_probes(&mut r, config.extra_probes, args.resolution);
    let mut lights = r.world_mut().query::<&mut DirectionalLight>();
    for mut light in lights.iter_mut(r.world_mut()) {
        light.shadow_maps_enabled = config.sun_shadows;
    }
    let mut probes = r.world_mut().query::<(Entity, &mut ReflectionProbe)>();
    let mut auto = Vec::new();
    for (entity, mut probe) in probes.iter_mut(r.world_mut()) {
        probe.shadows = config.capture_shadows;
        if probe.update != ProbeUpdate::Once {
            auto.extend(config.auto.map(|a| (entity, a)));
        }
    }
    for (entity, a) in auto {
        r.world_mut().entity_mut(entity).insert(a);
    }
    if !config.probe_light {
        let lit: Vec<Entity> =
            r.world_mut().query_filtered::<Entity, With<ProbeLight>>().iter(r.world()).collect();
        for entity in lit {
            r.world_mut().entity_mut(entity).remove::<ProbeLight>();
        }
    }
    let sky = r.world().resource::<AssetServer>().load(showcase::sky_path("sky"));
    let bundle = r.main_camera();
    let camera = r
        .world_mut()
        .spawn((bundle, EquirectSkybox { environment_light: Some(1000.0), ..EquirectSkybox::new(sky) }))
        .id();
    r.world_mut().insert_resource(config.budget);
    // Pipelines compile and the model and sky load with everything live and unlimited, so
    // every row starts from the same converged cubemaps.
    r.world_mut().insert_resource(CaptureBudget::UNLIMITED);
    pose(&mut r, camera, 0, args.frames, config.moving);
    r.settle(200);
    r.step(4);
    r.world_mut().insert_resource(config.budget);
    set_updates(&mut r, config.update);
    let adapter = r.adapter_name();
    let mut row = Row {
        name: config.name,
        adapter,
        times: Vec::new(),
        faces: Vec::new(),
        flips: Vec::new(),
        filters: Vec::new(),
    };
    let measured_from = if config.moving { 0 } else { 30 };
    for i in 0..args.frames + measured_from {
        let frame = i.saturating_sub(measured_from);
        pose(&mut r, camera, frame, args.frames, config.moving);
        if config.freeze_after == Some(i) {
            set_updates(&mut r, ProbeUpdate::Paused);
        }
        let start = Instant::now();
        r.step(1);
        let ms = start.elapsed().as_secs_f64() * 1000.0;
        if i < measured_from {
            continue;
        }
        row.times.push(ms);
        row.faces.push(r.world().resource::<ProbeStats>().faces_rendered);
        row.filters.push(r.world().resource::<LightStats>().filtering);
        if config.moving && (record || !reference.is_empty()) {
            let image = r.read_main_view().map_err(|e| e.to_string())?;
            if record {
                reference.push(image);
            } else if let Some(reference) = reference.get(frame as usize) {
                let flip = flip_map(reference, &image)?;
                row.flips.push(flip.iter().map(|&f| f as f64).sum::<f64>() / flip.len().max(1) as f64);
            }
        }
    }
    let mut sizes: Vec<u32> = r
        .world_mut()
        .query::<(&ProbeCubemap, &ReflectionProbe)>()
        .iter(r.world())
        .filter(|(_, p)| p.update != ProbeUpdate::Once)
        .map(|(c, _)| c.resolution)
        .collect();
    sizes.sort_unstable();
    eprintln!("{}: {} done (face sizes at the end: {sizes:?})", row.adapter, config.name);
    Ok(row)
}

fn main() -> std::process::ExitCode {
    cli::finish(run(Args::parse()))
}

fn run(args: Args) -> Result<(), String> {
    let every = ProbeUpdate::EveryFrame;
    let default = CaptureBudget::default();
    let faces = |n: u32| CaptureBudget { faces_per_frame: n, ..default };
    let row = |name, budget, update| Config {
        name,
        budget,
        update,
        freeze_after: None,
        moving: true,
        extra_probes: 0,
        auto: None,
        sun_shadows: false,
        capture_shadows: true,
        probe_light: true,
    };
    let off = Config { freeze_after: Some(0), ..row("probes off", CaptureBudget::UNLIMITED, every) };
    let all = row("every face every frame", CaptureBudget::UNLIMITED, every);
    let configs = [
        row("default budget (6 faces), EveryFrame", default, every),
        row("budget 24 faces, EveryFrame", faces(24), every),
        row("budget 12 faces, EveryFrame", faces(12), every),
        row("budget 6 faces, EveryFrame", faces(6), every),
        row("budget 3 faces, EveryFrame", faces(3), every),
        row("no budget, Interval(4)", CaptureBudget::UNLIMITED, ProbeUpdate::Interval(4)),
        row("default budget, OnChange", default, ProbeUpdate::OnChange),
        Config {
            auto: Some(AutoResolution { min: 16, max: 128 }),
            ..row("default budget, AutoResolution 16..=128", default, every)
        },
    ];
    let wanted = |name: &str| args.only.as_deref().is_none_or(|o| o.split(',').any(|o| name.contains(o)));
    let mut reference = Vec::new();
    let moving: Vec<Config> = configs.into_iter().filter(|c| wanted(c.name)).collect();
    // The every-frame images are only needed to score moving rows.
    let mut rows = Vec::new();
    if !moving.is_empty() {
        rows.push(run_row(&args, all, &mut reference, true)?);
    }
    let base = run_row(&args, off, &mut reference, false)?;
    for c in moving {
        rows.push(run_row(&args, c, &mut reference, false)?);
    }
    let mut static_rows = Vec::new();
    if wanted("static") {
        let still = |c: Config| Config { moving: false, ..c };
        static_rows.push(run_row(
            &args,
            Config { name: "static, probes off", ..still(off) },
            &mut Vec::new(),
            false,
        )?);
        static_rows.push(run_row(
            &args,
            still(row("static, default budget, OnChange", default, ProbeUpdate::OnChange)),
            &mut Vec::new(),
            false,
        )?);
    }
    let mut shadow_rows = Vec::new();
    if wanted("shadows") {
        let sun = |c: Config| Config { sun_shadows: true, ..c };
        let mut shadowed = Vec::new();
        let off = Config { name: "sun shadows, probes off", ..sun(off) };
        shadow_rows.push(run_row(&args, off, &mut Vec::new(), false)?);
        let with = sun(row("sun shadows, default budget, captures shadowed", default, every));
        shadow_rows.push(run_row(&args, with, &mut shadowed, true)?);
        let without = Config {
            capture_shadows: false,
            ..sun(row("sun shadows, default budget, captures shadow-free", default, every))
        };
        shadow_rows.push(run_row(&args, without, &mut shadowed, false)?);
    }
    let mut many_rows = Vec::new();
    if wanted("64") {
        let many = |c: Config| Config { extra_probes: 58, ..c };
        many_rows.push(run_row(
            &args,
            row("6 probes, default budget", default, every),
            &mut Vec::new(),
            false,
        )?);
        many_rows.push(run_row(
            &args,
            many(row("64 probes, default budget", default, every)),
            &mut Vec::new(),
            false,
        )?);
        // The same 64 objects with their probes paused: what the 58 extra objects cost to draw.
        let many_off =
            Config { freeze_after: Some(0), ..many(row("64 objects, probes off", default, every)) };
        many_rows.push(run_row(&args, many_off, &mut Vec::new(), false)?);
    }

    let mut light_rows = Vec::new();
    if wanted("light") {
        let unlit = |c: Config| Config { probe_light: false, ..c };
        for (off_name, on_name, budget) in [
            ("no probe light, default budget", "probe light, default budget", default),
            (
                "no probe light, every face every frame",
                "probe light, every face every frame",
                CaptureBudget::UNLIMITED,
            ),
        ] {
            light_rows.push(run_row(&args, unlit(row(off_name, budget, every)), &mut Vec::new(), false)?);
            light_rows.push(run_row(&args, row(on_name, budget, every), &mut Vec::new(), false)?);
        }
    }

    let adapter = base.adapter.clone();
    println!("adapter: {adapter}");
    println!(
        "showcase, main view {0}², probes {1}², {2} frames per row; ratios to the row named in 'against'\n",
        args.size, args.resolution, args.frames
    );
    println!(
        "| row | against | median ms | median × | p99 × | faces/frame | filters/frame | mean FLIP | worst FLIP |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|---:|---:|");
    let mut csv = String::from(
        "adapter,main_view,probe_resolution,frames,row,against,median_ms,median_ratio,p99_ratio,mean_faces,mean_filters,mean_flip,max_flip\n",
    );
    let mut report = |r: &Row, against: &Row| {
        let (m, p99) = r.median_p99();
        let (bm, _) = against.median_p99();
        let faces = r.faces.iter().sum::<u32>() as f64 / r.faces.len().max(1) as f64;
        let filters = r.filters.iter().sum::<u32>() as f64 / r.filters.len().max(1) as f64;
        let (mean_flip, max_flip) = if r.flips.is_empty() {
            (f64::NAN, f64::NAN)
        } else {
            (r.flips.iter().sum::<f64>() / r.flips.len() as f64, r.flips.iter().copied().fold(0.0, f64::max))
        };
        println!(
            "| {} | {} | {m:.1} | {:.3} | {:.3} | {faces:.1} | {filters:.2} | {mean_flip:.4} | {max_flip:.4} |",
            r.name,
            against.name,
            m / bm,
            p99 / bm
        );
        csv += &format!(
            "\"{adapter}\",{},{},{},\"{}\",\"{}\",{m:.3},{:.4},{:.4},{faces:.2},{filters:.3},{mean_flip:.5},{max_flip:.5}\n",
            args.size,
            args.resolution,
            args.frames,
            r.name,
            against.name,
            m / bm,
            p99 / bm
        );
    };
    report(&base, &base);
    for r in &rows {
        report(r, &base);
    }
    if let [off, on] = &static_rows[..] {
        report(off, off);
        report(on, off);
    }
    if let [off, with, without] = &shadow_rows[..] {
        report(off, off);
        report(with, off);
        report(without, off);
    }
    if let [few, many, many_off] = &many_rows[..] {
        report(few, &base);
        report(many, few);
        report(many_off, &base);
        report(many, many_off);
    }
    for pair in light_rows.chunks(2) {
        report(&pair[0], &base);
        report(&pair[1], &pair[0]);
    }
    if let Some(path) = &args.csv {
        std::fs::write(path, csv).map_err(|e| format!("cannot write {path}: {e}"))?;
        println!("\nwrote {path}");
    }
    Ok(())
}
