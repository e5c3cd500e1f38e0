//! The speed-vs-accuracy sweep: renders every canonical scene under many methods, scores each
//! image against the committed Mitsuba reference (`reference/images/<scene>.exr`) and writes
//! one CSV row per (scene, method): frame-time ratio (probes on ÷ probes paused, same run) and
//! FLIP / PSNR / SSIM, whole image and inside the mirror/glass mask, and the speckles
//! (isolated outliers, `metrics::speckles`) inside that mask, of the image and of the
//! reference (whose noise is their floor).
//!
//! ```text
//! cargo run --all-features --example sweep -- [--scenes a,b] [--frames N] [--quick]
//!     [--csv bench/results/accuracy.csv] [--record reference/images/expected.json]
//!     [--noise-floor DIR] [--images DIR]
//! ```
//!
//! `--record` writes the default method's scores into that JSON (keeping the entries of scenes
//! not swept), which the regression test
//! (`tests/render/evaluation.rs`) holds each scene to. `--noise-floor DIR` also scores the
//! references rendered with another seed (`DIR/<scene>.seed1.exr`) as a row of their own.
//! `reference/chart.py` draws the chart from the CSV; `scripts/sweep.sh` runs both.

mod common;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use bevy_prism::eval::method::{Dispersion, Method, dispersion_name, exit_name, fresnel_name, lookup_name};
use bevy_prism::eval::scene::SceneFile;
use bevy_prism::eval::{metrics, read_exr, stage, write_rgb8_png};
use bevy_prism::optics::{CubeLookup, DispersionSampling, ExitSurface};
use clap::Parser;
use common::cli;

/// The canonical scenes, in the order of the issue.
const SCENES: [&str; 17] = [
    "mirror_glass",
    "seed_scene",
    "glass_suzanne",
    "facing_mirrors",
    "near_mirror",
    "diamond",
    "sphere_corner",
    "tilted_slab",
    "glass_slab",
    "glass_bunny",
    "turned_suzanne",
    "glass_in_mirror",
    "rough_metal",
    "frosted_glass",
    "rough_mixed",
    "wall_mirror",
    "pond",
];

/// Renders every canonical scene under many methods and scores them against Mitsuba.
#[derive(Parser, Debug)]
struct Args {
    /// Scenes to sweep, comma-separated
    #[arg(long, value_delimiter = ',', default_values_t = SCENES.map(String::from))]
    scenes: Vec<String>,
    /// Timed frames per configuration (probes on, then as many paused)
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..))]
    frames: u32,
    /// Only the seed, Bevy and default methods
    #[arg(long)]
    quick: bool,
    /// CSV to write
    #[arg(long, default_value = "bench/results/accuracy.csv")]
    csv: PathBuf,
    /// JSON to record the default method's scores in (for the regression test)
    #[arg(long)]
    record: Option<PathBuf>,
    /// Folder of references rendered with another seed (<scene>.seed1.exr): the noise floor
    #[arg(long)]
    noise_floor: Option<PathBuf>,
    /// Folder to write every image and FLIP heat map to
    #[arg(long)]
    images: Option<PathBuf>,
    /// Only the methods whose label contains one of these (comma-separated)
    #[arg(long, value_delimiter = ',')]
    methods: Vec<String>,
}

/// The configurations: the seed report's method, Bevy's own materials, our default, and each
/// knob turned on its own from the default.
fn methods(height: u32, quick: bool) -> Vec<Method> {
    let d = Method::default();
    let mut list = vec![
        Method::seed(height),
        Method::standard(),
        Method::standard_probe(),
        Method {
            name: "prism default (128², 4 bounces, search 8+8 mirrors / 8+4 glass, exit auto, 2 internal, simple captures)"
                .into(),
            ..d.clone()
        },
    ];
    if quick {
        return list;
    }
    let knob = |name: String, m: Method| Method { name: format!("default, {name}"), ..m };
    for r in [32, 64, 256] {
        list.push(knob(format!("{r}² probes"), Method { resolution: Some(r), ..d.clone() }));
    }
    list.push(knob("no dispersion".into(), Method { dispersion: Dispersion::Off, ..d.clone() }));
    let spectral = Dispersion::On(DispersionSampling::Spectral(5));
    list.push(knob("5 spectral samples".into(), Method { dispersion: spectral, ..d.clone() }));
    list.push(knob("centre lookup".into(), Method { lookup: Some(CubeLookup::Centre), ..d.clone() }));
    for (l, s) in [(4, 2), (8, 4), (8, 8), (16, 8)] {
        let lookup = Some(CubeLookup::Search { linear_steps: l, secant_steps: s });
        list.push(knob(format!("search {l}+{s}"), Method { lookup, ..d.clone() }));
    }
    let full = bevy_prism::CaptureShading::Full;
    list.push(knob("full shading in captures".into(), Method { capture_shading: full, ..d.clone() }));
    list.push(knob("no neighbour tracing".into(), Method { neighbour: false, ..d.clone() }));
    let cubemap = bevy_prism::prelude::PlanarMode::Cubemap;
    list.push(knob("cubemap flat mirrors (no planar views)".into(), Method { planar: cubemap, ..d.clone() }));
    list.push(knob("planar views at half resolution".into(), Method { planar_scale: 0.5, ..d.clone() }));
    list.push(knob(
        "one interface (no exit surface)".into(),
        Method { exit: ExitSurface::None, ..d.clone() },
    ));
    for b in [0, 1, 4] {
        let name = format!("{b} internal bounce{}", if b == 1 { "" } else { "s" });
        list.push(knob(name, Method { internal_bounces: b, ..d.clone() }));
    }
    // The Fresnel models and 2 or 8 bounce frames are on the 2026-12-13 chart; they moved little.
    list.push(knob("1 bounce frame".into(), Method { bounces: 1, ..d.clone() }));
    list
}

const HEADER: &str = "date,adapter,scene,method,technique,resolution,fresnel,dispersion,bounces,lookup,exit,internal_bounces,capture,faces_per_frame,frame_ms,frame_ms_probes_off,frame_time_ratio,frame_ms_baseline,cost_ratio,flip,flip_objects,psnr,psnr_objects,ssim,ssim_objects,flip_mirrors,flip_dielectrics,speckles_objects,speckles_reference\n";

fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.5}")
    } else if v == f64::INFINITY {
        "inf".into()
    } else {
        String::new()
    }
}

/// The CSV's eight score columns.
fn score_columns(s: &metrics::Scores, mirrors: f64, dielectrics: f64) -> String {
    [s.flip, s.flip_masked, s.psnr, s.psnr_masked, s.ssim, s.ssim_masked, mirrors, dielectrics]
        .map(num)
        .join(",")
}

fn today() -> String {
    std::process::Command::new("date")
        .arg("+%Y-%m-%d")
        .output()
        .ok()
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .map_or_else(|| "unknown".into(), |s| s.trim().to_string())
}

fn run(args: Args) -> Result<(), String> {
    let assets = stage::default_assets_dir();
    let root = assets.parent().unwrap_or(Path::new(".")).to_path_buf();
    let date = today();
    let mut csv = String::from(HEADER);
    // Scenes not swept this time keep their recorded entries.
    let mut record: serde_json::Map<String, serde_json::Value> = args
        .record
        .as_ref()
        .and_then(|p| std::fs::read_to_string(p).ok())
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    let mut adapter = String::from("unknown");
    for name in &args.scenes {
        let scene = SceneFile::load(assets.join(format!("scenes/{name}.json")), &assets)?;
        let reference = read_exr(root.join(format!("reference/images/{name}.exr")))?;
        let baseline = stage::baseline_frame_ms(&scene, &assets, args.frames)?;
        println!("{name}: {baseline:.1} ms/frame without mirrors and glass (baseline)");
        let masks = stage::object_masks(&scene, &assets)?;
        let mask = masks.any();
        let reference_speckles = metrics::speckles(&reference, &mask);
        println!("{name}: {reference_speckles} speckles on the objects in the reference");
        let by_class = |image: &_| -> Result<(f64, f64), String> {
            Ok((
                metrics::masked_flip(&reference, image, &masks.mirrors)?,
                metrics::masked_flip(&reference, image, &masks.dielectrics)?,
            ))
        };
        if let Some(dir) = &args.noise_floor {
            let other = read_exr(dir.join(format!("{name}.seed1.exr")))?;
            let s = metrics::score(&reference, &other, &mask)?;
            let (fm, fd) = by_class(&other)?;
            println!(
                "{name}: Mitsuba noise floor (seed 0 vs seed 1) FLIP {:.4}, objects {:.4}",
                s.flip, s.flip_masked
            );
            writeln!(
                csv,
                "{date},Mitsuba 3.9.1 scalar_rgb,{name},Mitsuba seed 1 (noise floor),Mitsuba,,,,,,,,,,,,,,,{},{},{reference_speckles}",
                score_columns(&s, fm, fd),
                metrics::speckles(&other, &mask)
            )
            .unwrap();
        }
        let wanted = |m: &Method| {
            args.methods.is_empty() || args.methods.iter().any(|w| m.label().contains(w.as_str()))
        };
        for method in methods(scene.camera.height, args.quick).into_iter().filter(wanted) {
            let r = stage::render(&scene, &method, &assets, args.frames)?;
            adapter = r.adapter.clone();
            let s = metrics::score(&reference, &r.image, &mask)?;
            let (fm, fd) = by_class(&r.image)?;
            let ratio = r.frame_ms / r.frame_ms_probes_off;
            let speckles = metrics::speckles(&r.image, &mask);
            println!(
                "{name:>15} | {:<36} | {:7.1} ms ×{:5.2} of baseline, ×{:5.2} of paused | FLIP {:.4} objects {:.4} | PSNR {:5.2} | SSIM {:.4} | {speckles} speckles",
                method.label(),
                r.frame_ms,
                r.frame_ms / baseline,
                ratio,
                s.flip,
                s.flip_masked,
                s.psnr,
                s.ssim
            );
            writeln!(
                csv,
                "{date},\"{}\",{name},\"{}\",{:?},{},{},{},{},{},{},{},{:?},{},{:.3},{:.3},{:.4},{:.3},{:.4},{},{speckles},{reference_speckles}",
                r.adapter.replace('"', "'"),
                method.label(),
                method.technique,
                method.resolution.map_or(String::new(), |v| v.to_string()),
                fresnel_name(method.fresnel),
                dispersion_name(method.dispersion),
                method.bounces,
                lookup_name(method.lookup),
                exit_name(method.exit),
                method.internal_bounces,
                method.capture_shading,
                r.faces_per_frame,
                r.frame_ms,
                r.frame_ms_probes_off,
                ratio,
                baseline,
                r.frame_ms / baseline,
                score_columns(&s, fm, fd)
            )
            .unwrap();
            if let Some(dir) = &args.images {
                let stem = method.label().replace([' ', '²', '+', '/'], "_");
                r.image.save_png(dir.join(format!("{name}.{stem}.png"))).map_err(|e| e.to_string())?;
                let heat = metrics::flip_heatmap(&reference, &r.image)?;
                write_rgb8_png(
                    reference.width,
                    reference.height,
                    heat,
                    dir.join(format!("{name}.{stem}.flip.png")),
                )?;
            }
            if method.name.starts_with("prism default") {
                let round = |v: f64| (v * 1e5).round() / 1e5;
                record.insert(
                    name.clone(),
                    serde_json::json!({
                        "flip": round(s.flip),
                        "flip_objects": round(s.flip_masked),
                        "flip_mirrors": round(fm),
                        "flip_dielectrics": round(fd),
                        "method": method.label(),
                        "adapter": r.adapter,
                        "date": date,
                    }),
                );
            }
        }
    }
    if let Some(dir) = args.csv.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    }
    std::fs::write(&args.csv, csv).map_err(|e| format!("cannot write {}: {e}", args.csv.display()))?;
    println!("wrote {} ({adapter})", args.csv.display());
    if let Some(path) = &args.record {
        let text = serde_json::to_string_pretty(&record).unwrap() + "\n";
        std::fs::write(path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

fn main() -> ExitCode {
    cli::finish(run(Args::parse()))
}
