//! What a glass sphere shows: refraction, Fresnel weighting and dispersion, predicted pixel
//! by pixel with the optics module's CPU shading model.
//!
//! What the tests check: a glass sphere over coloured quadrants (displaced and inverted, per
//! pixel), the Fresnel rim, the red/blue separation of an edge through a dispersive sphere,
//! spectral dispersion, Beer–Lambert absorption.

use bevy::prelude::*;
use bevy_prism::optics::{self, DispersionSampling, FresnelModel};
use bevy_prism::prelude::*;

use crate::common::*;

const EYE: Vec3 = Vec3::new(0.0, 0.0, 4.0);

/// The sphere scene; `single`: the material refracts at its entering surface only.
fn scene_with(
    backdrop: &Backdrop,
    material: RefractiveMaterial,
    single: bool,
) -> (bevy_prism::headless::HeadlessRenderer, Transform) {
    let mut r = renderer();
    backdrop.spawn(&mut r);
    let material = if single { one_interface(material) } else { centre_lookup(material) };
    spawn_refractive_sphere(&mut r, Vec3::ZERO, 1.0, material, 128);
    let camera = spawn_camera(&mut r, EYE, Vec3::ZERO);
    settle_shaders(&mut r, 20);
    r.step(2);
    assert!(r.exit_requested().is_none(), "render error");
    (r, camera)
}

fn scene(
    backdrop: &Backdrop,
    material: RefractiveMaterial,
) -> (bevy_prism::headless::HeadlessRenderer, Transform) {
    scene_with(backdrop, material, false)
}

/// A BK7 sphere in front of four coloured quadrants shows them displaced and inverted (the
/// upper-left quadrant appears lower right) exactly where single refraction predicts, with
/// Fresnel reflection of the sky on top.
#[test]
fn glass_sphere_refracts_backdrop_as_predicted() {
    let backdrop = Backdrop::quadrants(6.0, 20.0);
    let material = RefractiveMaterial { abbe: f32::INFINITY, ..RefractiveMaterial::glass() };
    let optics = material.optics();
    let (mut r, camera) = scene(&backdrop, material);
    let view = r.read_main_view().unwrap();
    assert_eq!(bad_texels(&view), (0, 0));
    let air = RefractiveMaterial { ior: 1.0, ..RefractiveMaterial::glass() }.optics();
    assert_sphere_shows(&view, &backdrop, &camera, &optics, &air, 0.03, 100);

    // Inversion, spelled out: a point up-left on the sphere shows the lower-right quadrant.
    let (x, y) = (VIEW / 2 - VIEW / 10, VIEW / 2 - VIEW / 10);
    let got = rgb(view.get(x, y));
    let lower_right = Vec3::new(0.9, 0.8, 0.1);
    assert!(near(got, 0.9 * lower_right + 0.1 * SKY, 0.1), "up-left pixel shows {got}");
}

/// A red wall on the right (x = +6) and a blue one on the left: on the right half of the
/// sphere the reflected ray goes right and the refracted ray bends left, so the red channel
/// measures the Fresnel reflectance and the blue channel the transmittance. Red grows towards
/// the rim as the exact formula predicts, within 0.005 (Schlick's approximation is off by up
/// to 0.02 on these pixels, the seed's ratio by far more).
#[test]
fn fresnel_rim_brightens_towards_grazing() {
    let (red, blue, sky) = (Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, 0.0, 1.0), Vec3::splat(0.05));
    let (d, half) = (6.0, 60.0);
    let radiance = move |o: Vec3, dir: Vec3| {
        for (x, color) in [(d, red), (-d, blue)] {
            let t = (x - o.x) / dir.x;
            let p = o + dir * t;
            if t > 0.0 && p.y.abs() <= half && p.z.abs() <= half {
                return color;
            }
        }
        sky
    };
    let mut r = renderer();
    r.world_mut().insert_resource(ClearColor(Color::linear_rgb(sky.x, sky.y, sky.z)));
    for (x, color, normal) in [(d, red, Dir3::NEG_X), (-d, blue, Dir3::X)] {
        let m = mesh(&mut r, Plane3d::new(*normal, Vec2::splat(half)));
        let c = unlit(&mut r, color);
        r.world_mut().spawn((m, c, Transform::from_xyz(x, 0.0, 0.0)));
    }
    // Fresnel at the entering surface: one interface, as the formulas below assume.
    let material = one_interface(RefractiveMaterial { abbe: f32::INFINITY, ..RefractiveMaterial::glass() });
    let optics = material.optics();
    spawn_refractive_sphere(&mut r, Vec3::ZERO, 1.0, material.clone(), 128);
    let camera = spawn_camera(&mut r, EYE, Vec3::ZERO);
    settle_shaders(&mut r, 20);
    r.step(2);
    let view = r.read_main_view().unwrap();
    let predict = |x, y| {
        let dir = pixel_ray(&camera, x, y, VIEW);
        Some(match hit_sphere(EYE, dir, Vec3::ZERO, 1.0) {
            Some(t) => optics.shade(dir, EYE + dir * t, t, |d| radiance(Vec3::ZERO, d)),
            None => radiance(EYE, dir),
        })
    };
    assert_matches(&view, predict, 0.03, 2.0);

    // Along the horizontal radius to the right rim (the last pixel may be partly covered),
    // where the reflected ray sees only the red wall and the refracted ray only the blue one:
    // there red = F and blue = 1 − F.
    let y = VIEW / 2;
    let rim: Vec<u32> = (VIEW / 2..VIEW - 1)
        .filter(|&x| {
            let dir = pixel_ray(&camera, x, y, VIEW);
            let Some(t) = hit_sphere(EYE, dir, Vec3::ZERO, 1.0) else { return false };
            let n = EYE + dir * t;
            let next = pixel_ray(&camera, x + 1, y, VIEW);
            hit_sphere(EYE, next, Vec3::ZERO, 1.0).is_some()
                && radiance(Vec3::ZERO, optics::reflect(dir, n)) == red
                && optics::refract(dir, n, 1.0 / 1.5168).is_some_and(|t| radiance(Vec3::ZERO, t) == blue)
        })
        .collect();
    assert!(rim.len() >= 6, "{} pixels", rim.len());
    let reflectance = |x: u32| view.get(x, y).x;
    let profile: Vec<f32> = rim.iter().map(|&x| reflectance(x)).collect();
    for w in profile.windows(2) {
        assert!(w[1] >= w[0] - 0.005, "reflectance must grow outwards: {profile:?}");
    }
    let (first, last) = (profile[0], *profile.last().unwrap());
    assert!(last > 0.15 && last - first > 0.1, "from {first} to {last} at the rim");
    let mut schlick_off = false;
    for &x in &rim {
        let dir = pixel_ray(&camera, x, y, VIEW);
        let p = EYE + dir * hit_sphere(EYE, dir, Vec3::ZERO, 1.0).unwrap();
        let f = optics::fresnel_exact(-dir.dot(p), 1.0, 1.5168);
        assert!((reflectance(x) - f).abs() < 0.005, "x {x}: red {} vs exact Fresnel {f}", reflectance(x));
        assert!((view.get(x, y).z - (1.0 - f)).abs() < 0.005, "x {x}: blue vs 1 - F = {}", 1.0 - f);
        schlick_off |= (optics::fresnel_schlick(-dir.dot(p), 1.0, 1.5168) - f).abs() > 0.005;
    }
    assert!(schlick_off, "the rim must tell exact Fresnel from Schlick's approximation");
    // The ratio model would be visibly different on these pixels; Schlick slightly.
    let ratio = RefractiveMaterial { fresnel: FresnelModel::Ratio, ..material }.optics();
    let p = predict_sphere_in(radiance, &ratio, &camera, Vec3::ZERO, 1.0);
    assert!(rim.iter().any(|&x| (p(x, y).unwrap().x - reflectance(x)).abs() > 0.1));
}

/// A strongly dispersive sphere (Abbe number 5) in front of a vertical white/dark edge: each
/// channel shows the edge where its own index puts it, so the red and blue images of the edge
/// are apart by the predicted number of pixels, in the predicted direction.
#[test]
fn dispersion_separates_channels_at_an_edge() {
    let white = Vec3::ONE;
    let backdrop = Backdrop {
        distance: 6.0,
        rects: vec![(Vec2::new(-30.0, -30.0), Vec2::new(0.6, 30.0), white)],
        sky: Vec3::splat(0.05),
    };
    let material = RefractiveMaterial { ior: 1.5, abbe: 5.0, ..RefractiveMaterial::glass() };
    let optics = material.optics();
    // The dispersion of one refraction (the exit's is tested in `exit`).
    let (mut r, camera) = scene_with(&backdrop, material, true);
    let view = r.read_main_view().unwrap();
    let predict = predict_sphere_single(&backdrop, &optics, &camera, Vec3::ZERO, 1.0);
    assert_matches(&view, &predict, 0.04, 2.0);

    // Along the middle row, find where each channel's edge crosses half brightness inside the
    // sphere, in the render and in the prediction.
    let y = VIEW / 2 + 3;
    let crossing = |value: &dyn Fn(u32) -> f32| {
        (VIEW / 4..VIEW * 3 / 4 - 1).find(|&x| (value(x) - 0.5) * (value(x + 1) - 0.5) < 0.0)
    };
    let rendered = |c: usize| crossing(&|x| view.get(x, y)[c]);
    let predicted = |c: usize| crossing(&|x| predict(x, y).unwrap()[c]);
    let (r_got, b_got) = (rendered(0).expect("red edge"), rendered(2).expect("blue edge"));
    let (r_want, b_want) = (predicted(0).unwrap(), predicted(2).unwrap());
    let want = b_want as i32 - r_want as i32;
    let got = b_got as i32 - r_got as i32;
    assert!(want.abs() >= 2, "the scene must separate the channels visibly ({want} px)");
    assert!((got - want).abs() <= 1, "red/blue edge separation {got} px, predicted {want} px");
}

/// Spectral sampling (9 wavelengths weighted to RGB) of the dispersive edge matches the
/// prediction, including the pixels where it differs from per-channel sampling and from no
/// dispersion at all.
#[test]
fn spectral_dispersion_matches_prediction() {
    let backdrop = Backdrop {
        distance: 6.0,
        rects: vec![(Vec2::new(-30.0, -30.0), Vec2::new(0.6, 30.0), Vec3::ONE)],
        sky: Vec3::splat(0.05),
    };
    let material = RefractiveMaterial {
        ior: 1.5,
        abbe: 5.0,
        dispersion: DispersionSampling::Spectral(9),
        ..RefractiveMaterial::glass()
    };
    assert_eq!(material.optics().samples.len(), 9);
    let optics = material.optics();
    let plain = RefractiveMaterial { abbe: f32::INFINITY, ..material.clone() }.optics();
    let per_channel =
        RefractiveMaterial { dispersion: DispersionSampling::PerChannel, ..material.clone() }.optics();
    let (mut r, camera) = scene_with(&backdrop, material, true);
    let view = r.read_main_view().unwrap();
    for without in [&plain, &per_channel] {
        assert_matches_effect(
            &view,
            predict_sphere_single(&backdrop, &optics, &camera, Vec3::ZERO, 1.0),
            predict_sphere_single(&backdrop, without, &camera, Vec3::ZERO, 1.0),
            0.03,
            2.0,
            20,
        );
    }
}

/// Beer–Lambert absorption: a sphere that keeps 30 % of green after 1 unit, seen at its
/// centre (path = diameter 2), transmits 0.3² of the green behind it.
#[test]
fn absorption_follows_beer_lambert() {
    let backdrop = Backdrop::quadrants(6.0, 20.0);
    let material = RefractiveMaterial {
        attenuation_color: Color::linear_rgb(1.0, 0.3, 1.0),
        attenuation_distance: 1.0,
        thickness: 2.0,
        ..material_clear()
    };
    let optics = material.optics();
    let (mut r, camera) = scene(&backdrop, material);
    let view = r.read_main_view().unwrap();
    let clear = RefractiveMaterial { attenuation_distance: f32::INFINITY, ..material_clear() }.optics();
    assert_sphere_shows(&view, &backdrop, &camera, &optics, &clear, 0.03, 100);
    let expected = optics::beer_lambert(Vec3::new(1.0, 0.3, 1.0), 1.0, 2.0);
    assert!((expected.y - 0.09).abs() < 1e-5);
}

fn material_clear() -> RefractiveMaterial {
    RefractiveMaterial { abbe: f32::INFINITY, ..RefractiveMaterial::glass() }
}

/// The unit sphere at the origin matches `optics`' prediction, on the pixels where it differs
/// from `without`'s too (see [`assert_matches_effect`]).
#[track_caller]
fn assert_sphere_shows(
    view: &bevy_prism::headless::LinearImage,
    backdrop: &Backdrop,
    camera: &Transform,
    optics: &optics::SurfaceOptics,
    without: &optics::SurfaceOptics,
    tol: f32,
    min_sensitive: usize,
) {
    assert_matches_effect(
        view,
        predict_sphere(backdrop, optics, camera, Vec3::ZERO, 1.0),
        predict_sphere(backdrop, without, camera, Vec3::ZERO, 1.0),
        tol,
        2.0,
        min_sensitive,
    );
}
