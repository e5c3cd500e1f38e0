//! Renders a scene file (`assets/scenes/*.json`) headless with bevy_prism and writes the image
//! without tone mapping (sRGB PNG, optionally linear EXR) and a JSON of timings.
//!
//! ```text
//! cargo run --all-features --example render_scene -- assets/scenes/mirror_glass.json \
//!     --out out.png [--exr out.exr] [--json out.json] [--frames N] [--reference reference/images/mirror_glass.exr] \
//!     [--heatmap flip.png] [--supersample N] [method options]
//! ```
//!
//! The JSON holds the median frame time after warm-up, the same scene's median frame time with
//! the probes paused (same run), their ratio, the adapter, the method, and with `--reference`
//! the PSNR, SSIM and FLIP against that image, whole and inside the mirror/glass mask; and the
//! speckles inside that mask (isolated outliers, `metrics::speckles`), of the image and, with
//! `--reference`, of the reference.

mod common;

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use bevy::math::Vec4;
use bevy_prism::eval::method::{dispersion_name, fresnel_name};
use bevy_prism::eval::scene::SceneFile;
use bevy_prism::eval::{metrics, read_exr, stage, write_exr, write_rgb8_png};
use bevy_prism::headless::LinearImage;
use clap::Parser;
use common::{cli, method_args};

/// Renders a scene file headless and writes the image (no tone mapping) and its timings.
#[derive(Parser, Debug)]
struct Args {
    /// The scene file (assets/scenes/*.json)
    scene: PathBuf,
    /// sRGB PNG to write
    #[arg(long)]
    out: PathBuf,
    /// Linear EXR to write
    #[arg(long)]
    exr: Option<PathBuf>,
    /// JSON of timings and scores (default: beside --out)
    #[arg(long)]
    json: Option<PathBuf>,
    /// Timed frames with probes on, and as many with probes paused (0: no timing)
    #[arg(long, default_value_t = 10)]
    frames: u32,
    /// Reference image (EXR) to score against
    #[arg(long)]
    reference: Option<PathBuf>,
    /// FLIP heat map to write (needs --reference)
    #[arg(long)]
    heatmap: Option<PathBuf>,
    /// Renders N× wider and taller and averages each N×N block (a box filter over every
    /// pixel, as a path tracer's pixel integral): how much of a method's error is aliasing
    /// that filtering over the pixel could remove. Timings are of the larger image.
    #[arg(long, default_value_t = 1)]
    supersample: u32,
    #[command(flatten)]
    method: method_args::MethodArgs,
}

fn run(args: Args) -> Result<(), String> {
    let method = args.method.method()?;
    let assets = stage::default_assets_dir();
    let scene = SceneFile::load(&args.scene, &assets)?;
    let n = args.supersample.max(1);
    let mut large = scene.clone();
    large.camera.width *= n;
    large.camera.height *= n;
    let mut rendered = stage::render(&large, &method, &assets, args.frames)?;
    if n > 1 {
        rendered.image = box_downsample(&rendered.image, n);
    }
    rendered.image.save_png(&args.out).map_err(|e| e.to_string())?;
    println!("wrote {}", args.out.display());
    if let Some(exr) = &args.exr {
        write_exr(&rendered.image, exr)?;
        println!("wrote {}", exr.display());
    }
    let mask = stage::object_mask(&scene, &assets)?;
    let speckles = metrics::speckles(&rendered.image, &mask);
    println!("{speckles} speckles on the objects");
    let mut scores = format!(",\n  \"speckles_objects\": {speckles}");
    if let Some(reference) = &args.reference {
        let reference = read_exr(reference)?;
        let reference_speckles = metrics::speckles(&reference, &mask);
        println!("{reference_speckles} speckles on the objects in the reference");
        write!(scores, ",\n  \"speckles_reference\": {reference_speckles}").unwrap();
        let s = metrics::score(&reference, &rendered.image, &mask)?;
        let num = |v: f64| if v.is_finite() { format!("{v:.5}") } else { "null".into() };
        write!(
            scores,
            ",\n  \"flip\": {},\n  \"flip_objects\": {},\n  \"psnr\": {},\n  \"psnr_objects\": {},\n  \"ssim\": {},\n  \"ssim_objects\": {}",
            num(s.flip),
            num(s.flip_masked),
            num(s.psnr),
            num(s.psnr_masked),
            num(s.ssim),
            num(s.ssim_masked)
        )
        .unwrap();
        println!(
            "FLIP {:.4} (objects {:.4}), PSNR {:.2} dB, SSIM {:.4}",
            s.flip, s.flip_masked, s.psnr, s.ssim
        );
        if let Some(path) = &args.heatmap {
            let map = metrics::flip_heatmap(&reference, &rendered.image)?;
            write_rgb8_png(reference.width, reference.height, map, path)?;
            println!("wrote {}", path.display());
        }
    }
    let m = &method;
    let num = |v: f64| if v.is_finite() { format!("{v:.3}") } else { "null".into() };
    let json = format!(
        "{{\n  \"scene\": {:?},\n  \"method\": {:?},\n  \"technique\": \"{:?}\",\n  \"resolution\": {},\n  \"near\": {},\n  \"fresnel\": {:?},\n  \"dispersion\": {:?},\n  \"bounces\": {},\n  \"adapter\": {:?},\n  \"width\": {},\n  \"height\": {},\n  \"timed_frames\": {},\n  \"median_frame_ms\": {},\n  \"median_frame_ms_probes_off\": {},\n  \"frame_time_ratio\": {},\n  \"faces_per_frame\": {}{scores}\n}}\n",
        args.scene.display().to_string(),
        m.label(),
        m.technique,
        m.resolution.map_or("null".into(), |r| r.to_string()),
        m.near.map_or("null".into(), |n| n.to_string()),
        fresnel_name(m.fresnel),
        dispersion_name(m.dispersion),
        m.bounces,
        rendered.adapter,
        scene.camera.width,
        scene.camera.height,
        args.frames,
        num(rendered.frame_ms),
        num(rendered.frame_ms_probes_off),
        num(rendered.frame_ms / rendered.frame_ms_probes_off),
        rendered.faces_per_frame,
    );
    let json_path = args.json.clone().unwrap_or_else(|| args.out.with_extension("json"));
    std::fs::write(&json_path, &json).map_err(|e| format!("cannot write {}: {e}", json_path.display()))?;
    println!("wrote {}", json_path.display());
    if args.frames > 0 {
        println!(
            "{}: {:.1} ms/frame, {:.1} ms with probes paused (×{:.2}), {}",
            m.label(),
            rendered.frame_ms,
            rendered.frame_ms_probes_off,
            rendered.frame_ms / rendered.frame_ms_probes_off,
            rendered.adapter
        );
    }
    Ok(())
}

/// The mean of every `n × n` block of `image`.
fn box_downsample(image: &LinearImage, n: u32) -> LinearImage {
    let (width, height) = (image.width / n, image.height / n);
    let pixels = (0..height)
        .flat_map(|y| (0..width).map(move |x| (x, y)))
        .map(|(x, y)| {
            let sum: Vec4 = (0..n * n).map(|i| image.get(x * n + i % n, y * n + i / n)).sum();
            sum / (n * n) as f32
        })
        .collect();
    LinearImage { width, height, pixels }
}

fn main() -> ExitCode {
    cli::finish(run(Args::parse()))
}
