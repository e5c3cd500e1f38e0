//! The stability set: the scene a Bevy user makes first (`bevy_prism::eval::first_scene`: a lit
//! floor, a sun with shadows, the default clear colour, a mirror and a glass ball with default
//! probes) at 1280×720, once with default probes and once with 64² faces. For each it counts
//! the speckles on the mirror and on the glass after 40 frames, then orbits the camera by
//! 0.25° a frame for 60 frames, with the probes capturing and again with them paused, and
//! reports how many mirror and glass pixels visibly jump from frame to frame (flicker) and the
//! mean change. No path-traced reference is needed.
//!
//! ```text
//! cargo run --all-features --example stability -- [--frames 60] [--csv out.csv] [--images DIR]
//! ```

mod common;

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use bevy_prism::ProbeUpdate;
use bevy_prism::eval::first_scene::FirstScene;
use bevy_prism::eval::metrics;
use clap::Parser;
use common::cli;

/// Speckles and flicker of the first scene, probes capturing and paused.
#[derive(Parser, Debug)]
struct Args {
    /// Frames of the orbit
    #[arg(long, default_value_t = 60, value_parser = clap::value_parser!(u32).range(2..))]
    frames: u32,
    /// Image width (the height is 9/16 of it)
    #[arg(long, default_value_t = 1280)]
    width: u32,
    /// CSV to write
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Folder to write the still images (PNG) to
    #[arg(long)]
    images: Option<PathBuf>,
}

const HEADER: &str = "adapter,scene,width,height,probes,speckles_mirror,speckles_glass,orbit_speckles_mirror,orbit_speckles_glass,jumps_mirror,jumps_glass,change_mirror,change_glass\n";

fn run(args: Args) -> Result<(), String> {
    let mut csv = String::from(HEADER);
    let height = args.width * 9 / 16;
    for (name, resolution) in [("first_scene", None), ("first_scene_64", Some(64))] {
        let scene = FirstScene { width: args.width, height, resolution };
        let mut staged = scene.stage()?;
        let adapter = staged.renderer.adapter_name();
        staged.renderer.step(40);
        let still = staged.renderer.read_main_view().map_err(|e| e.to_string())?;
        let masks = scene.masks(&scene.camera(0.0));
        let still_speckles = masks.clone().map(|m| metrics::speckles(&still, &m));
        println!("{name}: speckles mirror {} glass {} after 40 frames", still_speckles[0], still_speckles[1]);
        if let Some(dir) = &args.images {
            std::fs::create_dir_all(dir).map_err(|e| e.to_string())?;
            still.save_png(dir.join(format!("{name}.png"))).map_err(|e| e.to_string())?;
        }
        // The same orbit twice from the same start: probes capturing, then paused.
        for update in [ProbeUpdate::EveryFrame, ProbeUpdate::Paused] {
            staged.set_camera(scene.camera(0.0));
            staged.set_probes(update);
            staged.renderer.step(1);
            let start = staged.renderer.read_main_view().map_err(|e| e.to_string())?;
            let mut previous = (start, masks.clone());
            let (mut speckles, mut jumps, mut change) = ([0usize; 2], [0.0f64; 2], [0.0f64; 2]);
            for frame in 1..=args.frames {
                let camera = scene.camera(0.25 * frame as f32);
                staged.set_camera(camera);
                staged.renderer.step(1);
                let image = staged.renderer.read_main_view().map_err(|e| e.to_string())?;
                let masks = scene.masks(&camera);
                for k in 0..2 {
                    speckles[k] += metrics::speckles(&image, &masks[k]);
                    let both: Vec<bool> =
                        masks[k].iter().zip(&previous.1[k]).map(|(a, b)| *a && *b).collect();
                    let (j, c) = metrics::frame_change(&previous.0, &image, &both)?;
                    jumps[k] += j;
                    change[k] += c;
                }
                previous = (image, masks);
            }
            let n = args.frames as f64;
            let probes = if update == ProbeUpdate::Paused { "paused" } else { "capturing" };
            // Per frame of the orbit: speckles, jumping pixels and mean change, mirror then glass.
            let [s_m, s_g, j_m, j_g, c_m, c_g] =
                [speckles[0] as f64, speckles[1] as f64, jumps[0], jumps[1], change[0], change[1]]
                    .map(|v| v / n);
            println!(
                "{name} ({probes}): orbit: mirror and glass {s_m:.1} and {s_g:.1} speckles a frame, \
                 jumps {j_m:.5} and {j_g:.5} of the pixels a frame, mean change {c_m:.5} and {c_g:.5} ({adapter})"
            );
            let [still_m, still_g] = still_speckles;
            writeln!(
                csv,
                "\"{}\",{name},{},{height},{probes},{still_m},{still_g},{s_m:.2},{s_g:.2},{j_m:.6},{j_g:.6},{c_m:.6},{c_g:.6}",
                adapter.replace('"', "'"),
                args.width,
            )
            .unwrap();
        }
    }
    if let Some(path) = &args.csv {
        std::fs::write(path, &csv).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        println!("wrote {}", path.display());
    } else {
        print!("{csv}");
    }
    Ok(())
}

fn main() -> ExitCode {
    cli::finish(run(Args::parse()))
}
