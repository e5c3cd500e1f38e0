//! The windowed first-contact examples, run headless: each example file is included as a
//! module, its `setup` and `Update` systems run in a windowless app for a few dozen frames, its
//! own camera renders into the test's image (with the example's tone mapping), and the image
//! must be the scene: lit and varied, not black and not the clear colour, and every object
//! with a probe (the mirror, glass or probe-lit ball) shows something on its centre, with no
//! speckles on it. An example whose material lost its cubemap renders its ball black; one
//! whose camera query caught a probe's capture cameras renders a wrong or empty view.

use bevy::camera::RenderTarget;
use bevy::prelude::*;
use bevy_prism::headless::{HeadlessRenderer, LinearImage};
use bevy_prism::prelude::*;

use bevy_prism::optics::luminance;

use crate::common::{dump, project};

#[allow(dead_code)]
#[path = "../../examples/bake.rs"]
mod bake;
#[allow(dead_code)]
#[path = "../../examples/glass.rs"]
mod glass;
#[allow(dead_code)]
#[cfg(feature = "gltf")]
#[path = "../../examples/glass_scene.rs"]
mod glass_scene;
#[allow(dead_code)]
#[path = "../../examples/mirror.rs"]
mod mirror;
#[allow(dead_code)]
#[path = "../../examples/planar_mirror.rs"]
mod planar_mirror;
#[allow(dead_code)]
#[path = "../../examples/probe_light.rs"]
mod probe_light;
#[allow(dead_code)]
#[path = "../../examples/update_modes.rs"]
mod update_modes;

const WIDTH: u32 = 320;
const HEIGHT: u32 = 180;

/// Runs an example's systems for `frames` frames and returns the image with its probe
/// objects' centres (world positions).
fn run(name: &str, frames: u32, systems: impl FnOnce(&mut App)) -> (LinearImage, Vec<Vec3>, Transform) {
    run_with(name, frames, PrismPlugin::default(), systems)
}

/// [`run`] with the example's own plugin settings. The probe objects are those with a probe of
/// their own and those of every automatic probe.
fn run_with(
    name: &str,
    frames: u32,
    plugin: PrismPlugin,
    systems: impl FnOnce(&mut App),
) -> (LinearImage, Vec<Vec3>, Transform) {
    let mut r = HeadlessRenderer::with_plugin(WIDTH, HEIGHT, plugin);
    systems(r.app_mut());
    r.step(1);
    // The example's own camera (not a probe's capture camera) renders into the test's image.
    let main_view = r.main_view();
    let world = r.world_mut();
    let cameras: Vec<Entity> = world
        .query_filtered::<Entity, (With<Camera3d>, Without<ProbeFaceCamera>, Without<PlanarViewCamera>)>()
        .iter(world)
        .collect();
    assert_eq!(cameras.len(), 1, "{name}: {} cameras of its own", cameras.len());
    world.entity_mut(cameras[0]).insert(RenderTarget::Image(main_view.into()));
    r.step(frames);
    let world = r.world_mut();
    let camera = *world.get::<Transform>(cameras[0]).unwrap();
    let mut objects: Vec<Vec3> = world
        .query_filtered::<&GlobalTransform, (With<ReflectionProbe>, With<Mesh3d>)>()
        .iter(world)
        .map(|t| t.translation())
        .collect();
    let automatic: Vec<Entity> =
        world.query::<&AutoProbe>().iter(world).flat_map(|a| a.objects().to_vec()).collect();
    objects
        .extend(automatic.iter().filter_map(|e| world.get::<GlobalTransform>(*e)).map(|t| t.translation()));
    let image = r.read_main_view().unwrap();
    dump(&format!("example_{name}"), &image);
    (image, objects, camera)
}

/// The pixels within `radius` pixels of where `p` projects.
fn disc(camera: &Transform, p: Vec3, radius: f32) -> Vec<(u32, u32)> {
    let Vec2 { x: cx, y: cy } = project(camera, PerspectiveProjection::default().fov, WIDTH, HEIGHT, p);
    let mut out = Vec::new();
    for y in 0..HEIGHT {
        for x in 0..WIDTH {
            let (dx, dy) = (x as f32 + 0.5 - cx, y as f32 + 0.5 - cy);
            if dx * dx + dy * dy <= radius * radius {
                out.push((x, y));
            }
        }
    }
    out
}

/// What every example's image must be; `min_objects` probe objects must be on screen.
#[track_caller]
fn assert_is_the_scene(
    name: &str,
    (image, objects, camera): &(LinearImage, Vec<Vec3>, Transform),
    min_objects: usize,
) {
    assert_eq!(image.non_finite_count(), 0, "{name}: NaN/Inf pixels");
    let lum: Vec<f32> = image.pixels.iter().map(|p| luminance(p.truncate())).collect();
    let mean = lum.iter().sum::<f32>() / lum.len() as f32;
    let spread = (lum.iter().map(|l| (l - mean).powi(2)).sum::<f32>() / lum.len() as f32).sqrt();
    assert!(mean > 0.05 && spread > 0.03, "{name}: mean luminance {mean}, spread {spread}: black or plain");
    // The clear colour after the example's tone mapping: the colour of the top row's middle
    // (sky) in every example; most pixels must show something else.
    let sky = image.get(WIDTH / 2, 0);
    let clear = image.pixels.iter().filter(|p| (**p - sky).abs().max_element() < 0.01).count();
    assert!(
        clear < image.pixels.len() * 3 / 4,
        "{name}: {clear} of {} pixels are the clear colour",
        image.pixels.len()
    );
    assert!(objects.len() >= min_objects, "{name}: {} probe objects", objects.len());
    for centre in objects {
        // Inside the ball's silhouette (radius 0.5 m): 0.35 m about its centre.
        let distance = (*centre - camera.translation).length();
        let tan = (PerspectiveProjection::default().fov / 2.0).tan();
        let radius = 0.35 / (distance * tan) * HEIGHT as f32 / 2.0;
        let pixels = disc(camera, *centre, radius);
        assert!(pixels.len() > 50, "{name}: the object at {centre} is off screen ({} pixels)", pixels.len());
        let on: Vec<f32> = pixels.iter().map(|(x, y)| luminance(image.get(*x, *y).truncate())).collect();
        let brightest = on.iter().copied().fold(0.0, f32::max);
        let mean = on.iter().sum::<f32>() / on.len() as f32;
        let spread = (on.iter().map(|l| (l - mean).powi(2)).sum::<f32>() / on.len() as f32).sqrt();
        // A ball that lost its cubemap is black; one showing one texel's colour is plain.
        assert!(
            brightest > 0.1 && spread > 0.02,
            "{name}: the object at {centre} shows nothing: brightest {brightest}, spread {spread}"
        );
        #[cfg(feature = "eval")]
        {
            let mut mask = vec![false; image.pixels.len()];
            for (x, y) in pixels {
                mask[(y * WIDTH + x) as usize] = true;
            }
            let speckles =
                bevy_prism::eval::metrics::speckle_mask(image, &mask).iter().filter(|s| **s).count();
            assert!(speckles <= 1, "{name}: {speckles} speckles on the object at {centre}");
        }
    }
}

/// The wall mirror shows the scene in front of it: its middle is lit and varied (the floor, the
/// box, the cylinder), not black or one colour, as a mirror that read no planar view would be.
#[test]
fn planar_mirror_example_shows_the_scene() {
    let result = run("planar_mirror", 30, |app| {
        app.add_systems(Startup, planar_mirror::setup).add_systems(Update, planar_mirror::swing);
    });
    assert_is_the_scene("planar_mirror", &result, 0);
    let (image, _, camera) = &result;
    let pixels = disc(camera, Vec3::new(0.0, 0.6, -1.2), 25.0);
    let on: Vec<f32> = pixels.iter().map(|(x, y)| luminance(image.get(*x, *y).truncate())).collect();
    let mean = on.iter().sum::<f32>() / on.len() as f32;
    let spread = (on.iter().map(|l| (l - mean).powi(2)).sum::<f32>() / on.len() as f32).sqrt();
    assert!(
        pixels.len() > 500 && mean > 0.05 && spread > 0.02,
        "the mirror shows mean {mean}, spread {spread}"
    );
}

/// The Blender scene, loaded with no other code: its glass and chrome balls become refractive
/// and mirror materials with automatic probes, and both show the scene (not black, not plain).
#[cfg(feature = "gltf")]
#[test]
fn glass_scene_example_shows_the_scene() {
    let result = run_with("glass_scene", 40, glass_scene::plugin(), |app| {
        app.add_systems(Startup, glass_scene::setup).add_systems(Update, glass_scene::orbit);
    });
    assert_is_the_scene("glass_scene", &result, 2);
}

#[test]
fn mirror_example_shows_the_scene() {
    let result = run("mirror", 30, |app| {
        app.add_systems(Startup, mirror::setup).add_systems(Update, mirror::orbit);
    });
    assert_is_the_scene("mirror", &result, 1);
}

#[test]
fn glass_example_shows_the_scene() {
    let result = run("glass", 30, |app| {
        app.add_systems(Startup, glass::setup).add_systems(Update, glass::orbit);
    });
    assert_is_the_scene("glass", &result, 2);
}

#[test]
fn update_modes_example_shows_the_scene() {
    let result = run("update_modes", 30, |app| {
        app.add_systems(Startup, update_modes::setup).add_systems(Update, update_modes::move_box);
    });
    assert_is_the_scene("update_modes", &result, 3);
}

#[test]
fn probe_light_example_shows_the_scene() {
    let result = run("probe_light", 30, |app| {
        app.add_systems(Startup, probe_light::setup).add_systems(Update, probe_light::circle);
    });
    assert_is_the_scene("probe_light", &result, 1);
}

/// The bake example bakes, and within 90 frames shows the file loaded back on a second mirror
/// ball (two probe objects: the live one and the baked one).
#[test]
fn bake_example_bakes_and_shows_the_file() {
    let result = run("bake", 90, |app| {
        app.add_systems(Startup, bake::setup).add_systems(Update, (bake::move_box, bake::show_baked));
    });
    assert_is_the_scene("bake", &result, 2);
}
