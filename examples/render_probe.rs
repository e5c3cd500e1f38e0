//! Renders the built-in probe scene headlessly to a PNG.
//!
//! ```text
//! cargo run --example render_probe -- [--out render.png] [--size 256] [--frames 8] [--resolution 128]
//! ```

#[path = "common/args.rs"]
mod cli_args;
mod scene;

use std::process::ExitCode;

use bevy_prism::headless::HeadlessRenderer;

const USAGE: &str =
    "usage: render_probe [--out FILE.png] [--size PIXELS] [--frames N] [--resolution FACE_TEXELS]";

struct Args {
    out: String,
    size: u32,
    frames: u32,
    resolution: u32,
}

fn parse() -> Result<Args, String> {
    let mut args = Args { out: "render.png".into(), size: 256, frames: 8, resolution: 128 };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        if flag == "--help" || flag == "-h" {
            return Err(String::new());
        }
        let value = it.next().ok_or_else(|| format!("{flag} needs a value"))?;
        let number = |name: &str| cli_args::positive_integer(name, &value);
        match flag.as_str() {
            "--out" => args.out = value.clone(),
            "--size" => args.size = number("--size")?,
            "--frames" => args.frames = number("--frames")?,
            "--resolution" => args.resolution = number("--resolution")?,
            other => return Err(format!("unknown option {other:?}")),
        }
    }
    Ok(args)
}

fn main() -> ExitCode {
    let args = match parse() {
        Ok(a) => a,
        Err(e) => {
            if !e.is_empty() {
                eprintln!("error: {e}");
            }
            eprintln!("{USAGE}");
            return ExitCode::from(2);
        }
    };
    let mut r = HeadlessRenderer::new(args.size, args.size);
    scene::spawn(r.world_mut(), args.resolution, true);
    let camera = r.main_camera();
    r.world_mut().spawn((camera, scene::camera_transform()));
    r.settle(30);
    r.step(args.frames);
    if let Some(exit) = r.exit_requested() {
        eprintln!("rendering failed: {exit:?}");
        return ExitCode::FAILURE;
    }
    match r.read_main_view().and_then(|image| image.save_png(&args.out)) {
        Ok(()) => {
            println!("wrote {} ({}×{}, adapter: {})", args.out, args.size, args.size, r.adapter_name());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
