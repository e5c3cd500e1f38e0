//! Speckles: single wrong pixels on mirrors and glass in the scene a user makes first
//! (`eval::first_scene`: a lit floor receding to its edge, a sun, the default clear colour, a
//! mirror and a glass ball with default probes), counted by `eval::metrics::speckles`. Before
//! the distance search's fixes (`optics::lookup::crossing_holds_a_surface` and the step past the
//! last linear one), the far floor in the mirror was sprinkled with escaped rays (dark dots of
//! the clear colour), and the glass ball with pixels whose dispersed channels escaped one at a
//! time.

use bevy::prelude::*;
use bevy_prism::eval::first_scene::{self, FirstScene};
use bevy_prism::eval::metrics;

use crate::common::{self, dump};

/// Speckles allowed on each ball: the distance search as it was left 15 on the mirror.
const MAX_SPECKLES: usize = 2;

/// The first scene at 480×270 after 40 frames: at most [`MAX_SPECKLES`] on either ball (none on
/// llvmpipe; the margin is for adapters that round texel edges otherwise), and each ball shows
/// the lit floor where the geometry puts it (the scene rendered: not black, not the clear
/// colour alone).
#[test]
fn the_first_scene_has_no_speckles() {
    let scene = FirstScene { width: 480, height: 270, resolution: None };
    let mut staged = scene.stage().unwrap_or_else(|e| panic!("{e}"));
    staged.renderer.step(40);
    let image = staged.renderer.read_main_view().unwrap();
    dump("first_scene", &image);
    assert_eq!(image.non_finite_count(), 0, "NaN/Inf texels");
    let camera = scene.camera(0.0);
    let masks = scene.masks(&camera);
    let clear = ClearColor::default().0.to_linear();
    // Points whose pixel shows the lit floor: the mirror's lower front reflects the floor in
    // front of it, the glass ball's centre shows the floor behind it (that ray goes straight).
    let floor_seen =
        [first_scene::MIRROR_CENTRE - 0.5 * first_scene::RADIUS * Vec3::Y, first_scene::GLASS_CENTRE];
    for ((mask, name), point) in masks.iter().zip(["mirror", "glass"]).zip(floor_seen) {
        let pixels = mask.iter().filter(|m| **m).count();
        assert!(pixels > 2000, "{name}: {pixels} pixels");
        let speckled = metrics::speckle_mask(&image, mask);
        let at: Vec<(u32, u32)> = (0..image.pixels.len())
            .filter(|&i| speckled[i])
            .map(|i| (i as u32 % image.width, i as u32 / image.width))
            .collect();
        assert!(
            at.len() <= MAX_SPECKLES,
            "{name}: {} speckles, e.g. at {:?}",
            at.len(),
            &at[..at.len().min(8)]
        );
        let (x, y) = project(&scene, &camera, point);
        let p = image.get(x, y);
        let off_clear = (p.x - clear.red).abs().max((p.y - clear.green).abs()).max((p.z - clear.blue).abs());
        assert!(
            p.x + p.y + p.z > 0.05 && off_clear > 0.02,
            "{name} at ({x}, {y}) shows {p:?}, the clear colour is {clear:?}"
        );
    }
}

/// The pixel a world point falls in.
fn project(scene: &FirstScene, camera: &Transform, p: Vec3) -> (u32, u32) {
    let at = common::project(camera, PerspectiveProjection::default().fov, scene.width, scene.height, p);
    (at.x as u32, at.y as u32)
}
