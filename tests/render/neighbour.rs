//! Neighbours: a mirror's image of a glass sphere beside it, traced through the sphere's exact
//! shape from the mirror's surface (`optics::neighbour`), predicted pixel by pixel with CPU
//! ray tracing of the geometry.
//!
//! What the tests check: a mirror sphere shows the glass ball beside it (between it and a
//! checker wall) as CPU ray tracing from the mirror's surface through the ball predicts: of the
//! 65 pixels where that differs from the ball as the mirror's centre saw it, none is off with
//! `trace_neighbour` and 47 without; a turned glass box and a mirror as neighbours (and glass
//! tracing glass) leave no NaN or black pixel, with the mirror drawn.

use bevy::prelude::*;
use bevy_prism::headless::LinearImage;
use bevy_prism::optics::exit::{Interior, SphereInterior};
use bevy_prism::optics::lookup::by_throughput;
use bevy_prism::optics::neighbour::{Neighbour, through_neighbour};
use bevy_prism::optics::reflect;
use bevy_prism::prelude::*;

use crate::common::*;

const MIRROR: Vec3 = Vec3::ZERO;
const GLASS: Vec3 = Vec3::new(0.0, 0.0, -1.3);
const RADIUS: f32 = 0.5;
const EYE: Vec3 = Vec3::new(1.6, 0.0, -0.65);

fn glass() -> RefractiveMaterial {
    RefractiveMaterial { ior: 1.5, abbe: f32::INFINITY, ..RefractiveMaterial::glass() }
}

/// A mirror sphere with a glass sphere between it and a checker wall, seen from the side:
/// the mirror's rays that meet the glass go through it to the wall.
fn render(trace_neighbour: bool) -> LinearImage {
    let wall = checker_wall(3.5, 0.6, 16);
    let mut r = renderer();
    wall.spawn(&mut r);
    let mirror = RefractiveMaterial { trace_neighbour, ..RefractiveMaterial::mirror() };
    spawn_refractive_sphere(&mut r, MIRROR, RADIUS, mirror, 256);
    spawn_refractive_sphere(&mut r, GLASS, RADIUS, glass(), 256);
    spawn_camera(&mut r, EYE, MIRROR);
    warm_up(&mut r);
    r.step(4);
    assert!(r.exit_requested().is_none());
    r.read_main_view().unwrap()
}

/// The view: on the mirror, `env` gives what its reflected ray (from the surface point)
/// sees; elsewhere `direct` what the eye sees (the glass is out of view).
fn predict_mirror<'a>(
    env: impl Fn(Vec3, Vec3) -> Vec3 + 'a,
    direct: impl Fn(Vec3, Vec3) -> Vec3 + 'a,
    camera: &'a Transform,
) -> impl Fn(u32, u32) -> Option<Vec3> + 'a {
    move |x, y| {
        let dir = pixel_ray(camera, x, y, VIEW);
        match hit_sphere(EYE, dir, MIRROR, RADIUS) {
            Some(t) => {
                let p = EYE + t * dir;
                Some(env(p, reflect(dir, (p - MIRROR) / RADIUS)))
            }
            None => Some(direct(EYE, dir)),
        }
    }
}

/// A mirror reflects a glass sphere beside it as ray tracing from its surface predicts: the
/// wall seen through the sphere, inverted and magnified as a lens shows it from there. Without
/// the neighbour traced, the mirror shows the sphere as the mirror's centre saw it, which is
/// measurably wrong on the same pixels.
#[test]
fn a_mirror_shows_a_glass_sphere_as_seen_from_its_surface() {
    let wall = checker_wall(3.5, 0.6, 16);
    let camera = Transform::from_translation(EYE).looking_at(MIRROR, Vec3::Y);
    let sphere = SphereInterior { centre: GLASS, radius: RADIUS };
    let neighbour = Neighbour { shape: &sphere, optics: Neighbour::optics_of(&glass().optics(), 1.5) };
    // What leaves the glass sees: the wall, or the mirror reflecting it.
    let scene = |o: Vec3, d: Vec3| match hit_sphere(o, d, MIRROR, RADIUS) {
        Some(t) => {
            let p = o + t * d;
            wall.radiance(p, reflect(d, (p - MIRROR) / RADIUS))
        }
        None => wall.radiance(o, d),
    };
    let theirs = by_throughput(scene, GLASS);
    let env = through_neighbour(&neighbour, |_, _| None, |o, d, _| wall.radiance(o, d), theirs);
    let direct = |o, d| wall.radiance(o, d);
    let predict = predict_mirror(|o, d| env(o, d, 1.0), direct, &camera);
    // The glass as the mirror's centre saw it, at the point the reflected ray meets it.
    let from_centre = predict_mirror(
        |o, d| match sphere.entry(o, d) {
            Some((t, _)) => {
                let towards = (o + t * d - MIRROR).normalize();
                let (t, n) = sphere.entry(MIRROR, towards).unwrap_or((t, -towards));
                neighbour.shade(MIRROR + t * towards, towards, n, 1.0, &by_throughput(scene, GLASS))
            }
            None => wall.radiance(o, d),
        },
        direct,
        &camera,
    );
    let meets = predict_mirror(
        |o, d| Vec3::splat(sphere.entry(o, d).is_some() as u32 as f32),
        |_, _| Vec3::ZERO,
        &camera,
    );
    let seen = (0..VIEW * VIEW).filter(|i| meets(i % VIEW, i / VIEW) == Some(Vec3::ONE)).count();
    assert!(seen > 60, "the glass covers only {seen} pixels of the mirror");

    let traced = render(true);
    dump("neighbour_traced", &traced);
    let (bad, n) = (nan_or_black(&traced), VIEW * VIEW);
    assert_eq!(bad, 0, "{bad} of {n} pixels NaN or black");
    assert_matches_effect(&traced, &predict, &from_centre, 0.08, 3.0, 30);

    let untraced = render(false);
    dump("neighbour_untraced", &untraced);
    let (shown, wrong) = effect_counts(&untraced, &predict, &from_centre, 0.08);
    let traced_counts = effect_counts(&traced, &predict, &from_centre, 0.08);
    eprintln!(
        "pixels showing the effect: traced {traced_counts:?} (shown, wrong), untraced ({shown}, {wrong})"
    );
    assert!(
        wrong * 10 > shown * 3,
        "without the neighbour {wrong} of {shown} pixels are off: the test cannot tell"
    );
}

/// The pixel of the view from `eye` looking at `target` that shows world point `p`.
fn camera_pixel(eye: Vec3, target: Vec3, p: Vec3) -> (u32, u32) {
    let camera = Transform::from_translation(eye).looking_at(target, Vec3::Y);
    let v = camera.rotation.inverse() * (p - eye);
    let t = (FOV / 2.0).tan();
    let (ndc_x, ndc_y) = (v.x / (-v.z * t), v.y / (-v.z * t));
    (((ndc_x + 1.0) / 2.0 * VIEW as f32) as u32, ((1.0 - ndc_y) / 2.0 * VIEW as f32) as u32)
}

/// Pixels with a non-finite channel or exactly black (nothing in this scene is black).
fn nan_or_black(image: &LinearImage) -> usize {
    let (nan, black) = bad_texels(image);
    nan + black
}

/// Boxes and mirrors as neighbours: a mirror sees a turned glass box beside it, and a glass
/// sphere that traces neighbours sees the mirror (nearer than the box), without NaN or black
/// speckles.
#[test]
fn neighbour_boxes_and_mirrors_stay_finite() {
    let wall = checker_wall(3.5, 0.6, 16);
    let mut r = renderer();
    wall.spawn(&mut r);
    spawn_refractive_sphere(&mut r, MIRROR, RADIUS, RefractiveMaterial::mirror(), 128);
    let cube = mesh(&mut r, Cuboid::new(0.9, 0.9, 0.9));
    let glass_box = refractive(&mut r, glass());
    r.world_mut().spawn((
        cube,
        glass_box,
        ReflectionProbe { resolution: 128, ..default() },
        Transform::from_translation(GLASS).with_rotation(Quat::from_rotation_y(0.4)),
    ));
    // Glass tracing: the mirror is its nearest neighbour.
    let traced_glass = RefractiveMaterial { trace_neighbour: true, ..glass() };
    spawn_refractive_sphere(&mut r, Vec3::new(-1.4, 0.0, -0.6), 0.4, traced_glass, 128);
    spawn_camera(&mut r, Vec3::new(0.3, 0.4, 2.0), Vec3::new(-0.3, 0.0, -0.8));
    warm_up(&mut r);
    r.step(4);
    assert!(r.exit_requested().is_none());
    let view = r.read_main_view().unwrap();
    dump("neighbour_boxes", &view);
    let bad = nan_or_black(&view);
    assert_eq!(bad, 0, "{bad} pixels NaN or black");
    // The mirror is drawn (its shader compiled): the pixel at its centre reflects the sky
    // behind the camera, where without it the wall would show.
    let centre = camera_pixel(Vec3::new(0.3, 0.4, 2.0), Vec3::new(-0.3, 0.0, -0.8), MIRROR);
    let got = rgb(view.get(centre.0, centre.1));
    assert!(near(got, SKY, 0.05), "the mirror's centre shows {got}, not the sky");
}
