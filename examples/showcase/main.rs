//! The showcase: the seed report's scene with every feature of the crate.
//!
//! ```text
//! cargo run --example showcase --features headless,inspector   # a window, with the live UI
//! cargo run --example showcase --features headless             # a window, no UI
//! cargo run --example showcase --features headless -- --headless --frames 8 --screenshot out.png [--sky sunset] [--size 512]
//! cargo run --example showcase --features headless,inspector -- --frames 60 --screenshot window.png  # window capture
//! ```
//!
//! Controls (window): WASD move, Q/E down/up, right mouse button + drag to look, scroll to zoom
//! (field of view), 1–4 switch the sky, P toggles probes (paused/live), R pauses the rotation,
//! F12 saves a screenshot to `screenshots/`.

mod scene;

use std::process::ExitCode;

use bevy::input::mouse::{AccumulatedMouseMotion, AccumulatedMouseScroll};
use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, save_to_disk};
use bevy_prism::headless::HeadlessRenderer;
use bevy_prism::prelude::*;
use clap::Parser;

/// The showcase: the seed report's scene with every feature of the crate.
#[derive(Parser, Debug)]
struct Args {
    /// Render without a window into --screenshot (no display or GPU needed)
    #[arg(long, requires = "screenshot")]
    headless: bool,
    /// Frames to render before the screenshot
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..))]
    frames: u32,
    /// PNG to write (with a window: capture it after --frames, then quit)
    #[arg(long)]
    screenshot: Option<String>,
    /// Sky
    #[arg(long, default_value = "sky", value_parser = scene::SKIES)]
    sky: String,
    /// Main view size in pixels (headless)
    #[arg(long, default_value_t = 512, value_parser = clap::value_parser!(u32).range(1..))]
    size: u32,
    /// Probe face resolution
    #[arg(long, default_value_t = 128, value_parser = clap::value_parser!(u32).range(1..))]
    resolution: u32,
}

fn main() -> ExitCode {
    let args = Args::parse();
    if args.headless { headless(&args) } else { windowed(&args) }
}

fn headless(args: &Args) -> ExitCode {
    let mut r = HeadlessRenderer::with_setup(args.size, args.size, scene::plugin);
    scene::spawn(r.world_mut(), args.resolution);
    let sky = r.world().resource::<AssetServer>().load(scene::sky_path(&args.sky));
    let camera = r.main_camera();
    r.world_mut().spawn((
        camera,
        EquirectSkybox { environment_light: Some(1000.0), ..EquirectSkybox::new(sky) },
        scene::camera_start(),
    ));
    r.settle(60);
    r.step(args.frames);
    let path = args.screenshot.as_deref().unwrap_or("showcase.png");
    if let Some(exit) = r.exit_requested() {
        eprintln!("rendering failed: {exit:?}");
        return ExitCode::FAILURE;
    }
    match r.read_main_view().and_then(|image| image.save_png(path)) {
        Ok(()) => {
            println!("wrote {path} ({0}×{0}, sky {1}, adapter: {2})", args.size, args.sky, r.adapter_name());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The sky the camera shows, by index into [`scene::SKIES`].
#[derive(Resource)]
struct SkyChoice(usize);

fn windowed(args: &Args) -> ExitCode {
    let sky = scene::SKIES.iter().position(|s| *s == args.sky).unwrap_or(0);
    let resolution = args.resolution;
    let mut app = App::new();
    app.add_plugins((
        DefaultPlugins.set(WindowPlugin {
            primary_window: Some(Window { title: "bevy_prism showcase".into(), ..default() }),
            ..default()
        }),
        PrismPlugin::default(),
        scene::plugin,
    ))
    .insert_resource(SkyChoice(sky));
    // With `--features inspector`: live editing of every probe and material, and a sky picker.
    #[cfg(feature = "inspector")]
    app.add_plugins(bevy_prism::inspector::PrismInspectorPlugin)
        .add_systems(bevy_egui::EguiPrimaryContextPass, sky_picker);
    app.add_systems(Startup, move |world: &mut World| {
        scene::spawn(world, resolution);
        let sky = world.resource::<AssetServer>().load(scene::sky_path(scene::SKIES[sky]));
        world.spawn((
            Camera3d::default(),
            EquirectSkybox { environment_light: Some(1000.0), ..EquirectSkybox::new(sky) },
            scene::camera_start(),
        ));
    })
    .add_systems(Update, (fly_camera, keys));
    // `--screenshot FILE` without `--headless`: capture the window after `--frames`, then quit.
    if let Some(path) = args.screenshot.clone() {
        let frames = args.frames;
        app.add_systems(
            Update,
            move |mut commands: Commands, mut n: Local<u32>, mut exit: MessageWriter<AppExit>| {
                *n += 1;
                if *n == frames {
                    commands.spawn(Screenshot::primary_window()).observe(save_to_disk(path.clone()));
                } else if *n == frames + 30 {
                    exit.write(AppExit::Success);
                }
            },
        );
    }
    app.run();
    ExitCode::SUCCESS
}

/// WASD/QE, right-drag to look, scroll to change the field of view.
fn fly_camera(
    time: Res<Time>,
    keys: Res<ButtonInput<KeyCode>>,
    buttons: Res<ButtonInput<MouseButton>>,
    motion: Res<AccumulatedMouseMotion>,
    scroll: Res<AccumulatedMouseScroll>,
    mut camera: Query<(&mut Transform, &mut Projection), With<Camera3d>>,
) {
    let Ok((mut t, mut projection)) = camera.single_mut() else { return };
    let mut m = Vec3::ZERO;
    for (key, dir) in [
        (KeyCode::KeyW, *t.forward()),
        (KeyCode::KeyS, *t.back()),
        (KeyCode::KeyA, *t.left()),
        (KeyCode::KeyD, *t.right()),
        (KeyCode::KeyE, Vec3::Y),
        (KeyCode::KeyQ, Vec3::NEG_Y),
    ] {
        if keys.pressed(key) {
            m += dir;
        }
    }
    t.translation += m.normalize_or_zero() * 2.0 * time.delta_secs();
    if buttons.pressed(MouseButton::Right) {
        let (yaw, pitch, _) = t.rotation.to_euler(EulerRot::YXZ);
        let yaw = yaw - motion.delta.x * 0.003;
        let pitch = (pitch - motion.delta.y * 0.003).clamp(-1.5, 1.5);
        t.rotation = Quat::from_euler(EulerRot::YXZ, yaw, pitch, 0.0);
    }
    if let Projection::Perspective(p) = projection.as_mut()
        && scroll.delta.y != 0.0
    {
        p.fov = (p.fov - scroll.delta.y * 0.05).clamp(0.2, 2.0);
    }
}

/// Sky switching, probe and rotation toggles, screenshots.
#[allow(clippy::too_many_arguments)] // a Bevy system: one parameter per resource it uses
fn keys(
    mut commands: Commands,
    keys: Res<ButtonInput<KeyCode>>,
    server: Res<AssetServer>,
    mut choice: ResMut<SkyChoice>,
    mut skies: Query<&mut EquirectSkybox>,
    mut probes: Query<&mut ReflectionProbe>,
    mut spinning: ResMut<scene::Spinning>,
    mut shots: Local<u32>,
) {
    for (i, key) in
        [KeyCode::Digit1, KeyCode::Digit2, KeyCode::Digit3, KeyCode::Digit4].into_iter().enumerate()
    {
        if keys.just_pressed(key) {
            set_sky(i, &mut choice, &mut skies, &server);
        }
    }
    if keys.just_pressed(KeyCode::KeyP) {
        for mut p in &mut probes {
            p.update = match p.update {
                // Probes that capture once keep their mode.
                ProbeUpdate::Once => continue,
                ProbeUpdate::Paused => ProbeUpdate::EveryFrame,
                _ => ProbeUpdate::Paused,
            };
        }
    }
    if keys.just_pressed(KeyCode::KeyR) {
        spinning.0 = !spinning.0;
    }
    if keys.just_pressed(KeyCode::F12) {
        *shots += 1;
        let path = format!("screenshots/showcase-{:03}.png", *shots);
        let _ = std::fs::create_dir_all("screenshots");
        println!("screenshot: {path}");
        commands.spawn(Screenshot::primary_window()).observe(save_to_disk(path));
    }
}

fn set_sky(i: usize, choice: &mut SkyChoice, skies: &mut Query<&mut EquirectSkybox>, server: &AssetServer) {
    if choice.0 != i {
        choice.0 = i;
        for mut sky in skies.iter_mut() {
            sky.image = server.load(scene::sky_path(scene::SKIES[i]));
        }
        info!("sky: {}", scene::SKIES[i]);
    }
}

/// The sky picker of the live UI.
#[cfg(feature = "inspector")]
fn sky_picker(
    mut contexts: bevy_egui::EguiContexts,
    mut choice: ResMut<SkyChoice>,
    mut skies: Query<&mut EquirectSkybox>,
    server: Res<AssetServer>,
) {
    let Ok(ctx) = contexts.ctx_mut() else { return };
    let mut picked = choice.0;
    bevy_egui::egui::Window::new("Sky").anchor(bevy_egui::egui::Align2::RIGHT_TOP, [-10.0, 10.0]).show(
        ctx,
        |ui| {
            for (i, name) in scene::SKIES.iter().enumerate() {
                ui.radio_value(&mut picked, i, *name);
            }
        },
    );
    set_sky(picked, &mut choice, &mut skies, &server);
}
