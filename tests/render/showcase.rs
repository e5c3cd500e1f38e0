//! Smoke test of the showcase scene (`examples/showcase/scene.rs`, the code the example's
//! `--headless` mode runs): it renders something that is neither blank nor uniform, the mirror
//! and glass objects differ from the plain sky behind them, and two skies give two images.
//!
//! A missing glTF model falls back to a sphere.

#[path = "../../examples/showcase/scene.rs"]
#[allow(dead_code)]
mod scene;

use bevy::prelude::*;
use bevy_prism::headless::{HeadlessRenderer, LinearImage};
use bevy_prism::optics::luminance;
use bevy_prism::prelude::*;

use crate::common::settle_shaders;

const SIZE: u32 = 128;

fn render(sky: &str, objects: bool, model: &str) -> (HeadlessRenderer, LinearImage) {
    let mut r = HeadlessRenderer::with_setup(SIZE, SIZE, scene::plugin);
    if objects {
        scene::spawn_with_model(r.world_mut(), 32, model);
    }
    let sky = r.world().resource::<AssetServer>().load(scene::sky_path(sky));
    let camera = r.main_camera();
    r.world_mut().spawn((camera, EquirectSkybox::new(sky), scene::camera_start()));
    settle_shaders(&mut r, 60);
    r.step(4);
    assert!(r.exit_requested().is_none(), "render error");
    let image = r.read_main_view().unwrap();
    assert_eq!(image.non_finite_count(), 0);
    (r, image)
}

/// Pixel of a world point in the showcase camera (Bevy's default 45° field of view).
fn project(p: Vec3) -> (u32, u32) {
    let camera = scene::camera_start();
    let v = camera.compute_affine().inverse().transform_point3(p);
    let t = (core::f32::consts::FRAC_PI_4 / 2.0).tan();
    let (x, y) = (v.x / (-v.z * t), v.y / (-v.z * t));
    (((x + 1.0) / 2.0 * SIZE as f32) as u32, ((1.0 - y) / 2.0 * SIZE as f32) as u32)
}

fn mean_abs_difference(a: &LinearImage, b: &LinearImage) -> f32 {
    a.pixels.iter().zip(&b.pixels).map(|(x, y)| (*x - *y).truncate().abs().element_sum() / 3.0).sum::<f32>()
        / a.pixels.len() as f32
}

#[test]
fn showcase_renders_the_scene() {
    let (r, sky) = render("sky", true, scene::MODEL);
    // The glTF model loaded (no fallback).
    let model = r.world().iter_entities().find(|e| e.contains::<scene::Model>()).unwrap();
    let mesh = model.get::<Mesh3d>().unwrap().id();
    assert!(r.world().resource::<Assets<Mesh>>().get(mesh).is_some(), "suzi.glb did not load");

    let lum: Vec<f32> = sky.pixels.iter().map(|p| luminance(p.truncate())).collect();
    let mean = lum.iter().sum::<f32>() / lum.len() as f32;
    let var = lum.iter().map(|l| (l - mean).powi(2)).sum::<f32>() / lum.len() as f32;
    assert!(mean > 0.05 && var.sqrt() > 0.05, "blank or uniform: mean {mean}, sd {}", var.sqrt());

    let (_, empty) = render("sky", false, scene::MODEL);
    for (name, at) in
        [("mirror sphere", Vec3::new(-1.4, 0.45, 0.6)), ("glass sphere", Vec3::new(1.4, 0.45, 0.6))]
    {
        let (x, y) = project(at);
        let d = (sky.get(x, y) - empty.get(x, y)).truncate().abs().max_element();
        assert!(d > 0.05, "the {name} at ({x}, {y}) looks like the plain sky ({d})");
    }

    let (_, sunset) = render("sunset", true, scene::MODEL);
    let d = mean_abs_difference(&sky, &sunset);
    assert!(d > 0.02, "two skies give the same image ({d})");
}

#[test]
fn missing_model_falls_back_to_a_sphere() {
    let (r, image) = render("studio", true, "models/missing.glb");
    let model = r.world().iter_entities().find(|e| e.contains::<scene::Model>()).unwrap();
    let mesh = model.get::<Mesh3d>().unwrap().id();
    assert!(r.world().resource::<Assets<Mesh>>().get(mesh).is_some(), "no fallback mesh");
    assert!(image.pixels.iter().any(|p| p.truncate() != image.pixels[0].truncate()));
}
