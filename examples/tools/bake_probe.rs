//! Bakes the probes of a scene file (`assets/scenes/*.json`) to KTX2 files, headless.
//!
//! ```text
//! cargo run --all-features --example bake_probe -- assets/scenes/mirror_glass.json --out baked/
//! ```
//!
//! Every mirror or glass object's probe is captured with `ProbeUpdate::Once` (the budget's
//! bounces, so reflections of reflections converge), then written to `OUT/<object>.ktx2`.
//! Load a file on a probe with `BakedCubemap(asset_server.load("…"))`: it then captures nothing.

mod common;

use std::path::PathBuf;
use std::process::ExitCode;

use bevy::prelude::*;
use bevy_prism::eval::method::Method;
use bevy_prism::eval::scene::SceneFile;
use bevy_prism::eval::stage;
use bevy_prism::prelude::*;
use bevy_prism::{BakeProbe, ProbeBaked};
use clap::Parser;
use common::cli;

#[derive(Parser, Debug)]
struct Args {
    /// The scene file.
    scene: PathBuf,
    /// Folder to write the files into.
    #[arg(long)]
    out: PathBuf,
    /// At most this many frames before giving up.
    #[arg(long, default_value_t = 200)]
    max_frames: u32,
}

fn run(args: Args) -> Result<(), String> {
    let assets = stage::default_assets_dir();
    let scene = SceneFile::load(&args.scene, &assets)?;
    let mut staged = stage::stage(&scene, &Method::default(), &assets)?;
    staged.wait_until_ready(600)?;
    if staged.probes.is_empty() {
        return Err(format!("{} has no mirror or glass object, so no probe", args.scene.display()));
    }
    let out = std::fs::canonicalize(&args.out)
        .or_else(|_| std::fs::create_dir_all(&args.out).and_then(|()| std::fs::canonicalize(&args.out)))
        .map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
    let world = staged.renderer.world_mut();
    for (i, &probe) in staged.probes.iter().enumerate() {
        let name = world.get::<Name>(probe).map_or_else(|| format!("probe{i}"), |n| n.to_string());
        let file = name
            .split(|c: char| !c.is_alphanumeric())
            .filter(|w| !w.is_empty())
            .collect::<Vec<_>>()
            .join("_");
        world.get_mut::<ReflectionProbe>(probe).unwrap().update = ProbeUpdate::Once;
        world.entity_mut(probe).insert(BakeProbe { path: out.join(format!("{file}.ktx2")) });
    }
    let mut done = Vec::new();
    for _ in 0..args.max_frames {
        staged.renderer.step(1);
        done.extend(staged.renderer.world_mut().resource_mut::<Messages<ProbeBaked>>().drain());
        if done.len() == staged.probes.len() {
            break;
        }
    }
    let mut failed = false;
    for baked in &done {
        match &baked.result {
            Ok(size) => println!("wrote {} ({size}² faces)", baked.path.display()),
            Err(e) => {
                eprintln!("{}: {e}", baked.path.display());
                failed = true;
            }
        }
    }
    if done.len() < staged.probes.len() {
        return Err(format!(
            "{} of {} probes baked within {} frames",
            done.len(),
            staged.probes.len(),
            args.max_frames
        ));
    }
    if failed { Err("some probes could not be written".into()) } else { Ok(()) }
}

fn main() -> ExitCode {
    cli::finish(run(Args::parse()))
}
