//! Renders the built-in probe scene headlessly to a PNG.
//!
//! ```text
//! cargo run --features headless --example render_probe -- [--out render.png] [--size 256] [--frames 8] [--resolution 128]
//! ```

mod common;

use std::process::ExitCode;

use bevy_prism::headless::HeadlessRenderer;
use clap::Parser;
use common::probe_scene as scene;

/// Renders the built-in probe scene headlessly to a PNG.
#[derive(Parser, Debug)]
struct Args {
    /// PNG to write
    #[arg(long, default_value = "render.png")]
    out: String,
    /// Main view size in pixels
    #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u32).range(1..))]
    size: u32,
    /// Frames to render
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..))]
    frames: u32,
    /// Probe face resolution
    #[arg(long, default_value_t = 128, value_parser = clap::value_parser!(u32).range(1..))]
    resolution: u32,
}

fn main() -> ExitCode {
    let args = Args::parse();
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
