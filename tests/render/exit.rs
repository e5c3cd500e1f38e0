//! Light through objects: two refracting interfaces and internal reflections, predicted pixel
//! by pixel with exact CPU ray tracing of the geometry (`optics::exit`) and the optics
//! module's shading model.
//!
//! What the tests check:
//! - a glass ball inverts a checker wall as two-interface ray tracing predicts (2 % of pixels
//!   off; one interface: 88 %);
//! - a strongly dispersive ball (Abbe 5) shows each channel where tracing that channel's rays
//!   through both surfaces puts it (none of the 84 pixels that show the dispersion wrong);
//! - a tilted slab shifts the wall in parallel by the predicted offset;
//! - a diamond-IOR cube reflects inside where predicted and never shows anything brighter than
//!   what it sees;
//! - one mesh of two glass boxes, the smaller hidden behind the larger from the exit map's
//!   centre, shows the wall through the hidden box where tracing that box puts it, its later
//!   exits read by direction as a mesh's are (within a pixel: 0.4 % of 842 pixels off; 25.8 %
//!   with only the nearest surface kept in the map; 8.9 % with the later exits predicted as
//!   searched);
//! - stability cases (IOR 1, the eye inside a box with its trapped directions black, a grazing
//!   rim, a flat sheet, a torus on the mesh exit map): no NaN, no black pixel;
//! - a diamond-index cube drawn through its mesh exit map with no internal bounce, whose trapped
//!   light shows the mean of the probe's six faces (read back) as the CPU twin
//!   (`InnerPath::environment_mean`) predicts (on the 890 pixels where it shows; 400 of them off
//!   with the inner ray read by direction); the same with a cubemap of your own (one colour per
//!   face, no mips) as its environment, and with the same cubemap baked (a one-level KTX2 file
//!   bound with `BakedCubemap`): the mean of the six faces, not the +X face's colour.

use bevy::prelude::*;
use bevy_prism::BakedCubemap;
use bevy_prism::headless::{HeadlessRenderer, LinearImage};
use bevy_prism::optics::ExitSurface;
use bevy_prism::optics::exit::{BoxInterior, Interior, SphereInterior};
use bevy_prism::optics::lookup::by_throughput;
use bevy_prism::prelude::*;

use crate::common::*;

fn glass(ior: f32, exit: ExitSurface) -> RefractiveMaterial {
    RefractiveMaterial { ior, abbe: f32::INFINITY, exit, ..RefractiveMaterial::glass() }
}

/// Renders `object` (a mesh with `material` and its own 256² probe) in front of `backdrop`,
/// seen from `eye`.
fn render(
    backdrop: &Backdrop,
    object: Mesh,
    transform: Transform,
    material: RefractiveMaterial,
    eye: Vec3,
) -> (HeadlessRenderer, LinearImage, Transform) {
    let mut r = renderer();
    backdrop.spawn(&mut r);
    let m = mesh(&mut r, object);
    let mat = refractive(&mut r, material);
    r.world_mut().spawn((m, mat, ReflectionProbe { resolution: 256, ..default() }, transform));
    let camera = spawn_camera(&mut r, eye, transform.translation);
    warm_up(&mut r);
    r.step(3);
    assert!(r.exit_requested().is_none());
    let view = r.read_main_view().unwrap();
    (r, view, camera)
}

/// Where a ray enters the box of `half` extents turned by `rotation` about the origin, and
/// the entry face's normal (the box axis along which the entry point lies on the face).
fn box_entry(rotation: Quat, half: Vec3) -> impl Fn(Vec3, Vec3) -> Option<(f32, Vec3)> + Copy {
    move |o, d| {
        let t = hit_oriented_box(o, d, Vec3::ZERO, rotation, half)?;
        let local = rotation.inverse() * (o + d * t);
        let axis = (local.abs() / half).max_position();
        let mut n = Vec3::ZERO;
        n[axis] = local[axis].signum();
        Some((t, rotation * n))
    }
}

/// Where a ray enters the sphere of `radius` at `centre`, and the outward normal there.
fn sphere_entry(centre: Vec3, radius: f32) -> impl Fn(Vec3, Vec3) -> Option<(f32, Vec3)> + Copy {
    move |o, d| hit_sphere(o, d, centre, radius).map(|t| (t, (o + d * t - centre) / radius))
}

/// Exact prediction: the eye ray enters `interior`, refracts, is followed through it, and
/// every ray that leaves sees `backdrop` from where it leaves (the rays too faint to search,
/// from the probe at `probe`).
fn predict<'a>(
    backdrop: &'a Backdrop,
    interior: &'a dyn Interior,
    entry: impl Fn(Vec3, Vec3) -> Option<(f32, Vec3)> + 'a,
    optics: &'a bevy_prism::optics::SurfaceOptics,
    camera: &'a Transform,
    probe: Vec3,
) -> impl Fn(u32, u32) -> Option<Vec3> + 'a {
    let eye = camera.translation;
    let env = by_throughput(|o, d| backdrop.radiance(o, d), probe);
    move |x, y| {
        let dir = pixel_ray(camera, x, y, VIEW);
        Some(match entry(eye, dir) {
            Some((t, normal)) => {
                let p = eye + dir * t;
                optics.shade_through(p, dir, normal, t, Some(interior), &env)
            }
            None => backdrop.radiance(eye, dir),
        })
    }
}

/// Share of the compared pixels that differ from a prediction by more than `tol` (allowing
/// two pixels of displacement), and the number compared.
fn off(view: &LinearImage, predict: impl Fn(u32, u32) -> Option<Vec3>, tol: f32) -> (f32, usize) {
    let (compared, bad) = compare_robust(view, predict, tol);
    (bad.len() as f32 / compared.max(1) as f32, compared)
}

/// On the pixels where the one-interface prediction `single` lies outside the 1-pixel
/// envelope of the two-interface prediction `through` (by more than `tol`), the share of
/// rendered pixels outside that envelope, and how many such pixels there are.
fn wrong_where_it_matters(
    view: &LinearImage,
    through: &impl Fn(u32, u32) -> Option<Vec3>,
    single: &impl Fn(u32, u32) -> Option<Vec3>,
    tol: f32,
) -> (f32, usize) {
    let (mut n, mut wrong) = (0, 0);
    for y in 2..VIEW - 2 {
        for x in 2..VIEW - 2 {
            let (Some((lo, hi)), Some(alt)) = (envelope_within(through, x, y, 1), single(x, y)) else {
                continue;
            };
            if alt.cmplt(lo - tol).any() || alt.cmpgt(hi + tol).any() {
                n += 1;
                let got = rgb(view.get(x, y));
                wrong += (got.cmplt(lo - tol).any() || got.cmpgt(hi + tol).any()) as usize;
            }
        }
    }
    (wrong as f32 / n.max(1) as f32, n)
}

/// The one-interface prediction (the entering surface only), for the same scene.
fn predict_single<'a>(
    backdrop: &'a Backdrop,
    entry: impl Fn(Vec3, Vec3) -> Option<(f32, Vec3)> + 'a,
    optics: &'a bevy_prism::optics::SurfaceOptics,
    camera: &'a Transform,
) -> impl Fn(u32, u32) -> Option<Vec3> + 'a {
    let eye = camera.translation;
    move |x, y| {
        let dir = pixel_ray(camera, x, y, VIEW);
        Some(match entry(eye, dir) {
            Some((t, normal)) => {
                optics.shade_at(eye + dir * t, dir, normal, t, |o, d| backdrop.radiance(o, d))
            }
            None => backdrop.radiance(eye, dir),
        })
    }
}

/// A glass ball before a checker wall: the wall through it is inverted and scaled exactly as
/// tracing the ray through both surfaces predicts; with one interface it measurably is not.
#[test]
fn glass_sphere_inverts_the_wall_as_ray_tracing_does() {
    let wall = checker_wall(1.5, 0.2, 30);
    let (centre, radius) = (Vec3::ZERO, 0.5);
    let interior = SphereInterior { centre, radius };
    let entry = sphere_entry(centre, radius);
    let mut shares = Vec::new();
    for exit in [ExitSurface::Auto, ExitSurface::None] {
        let material = glass(1.5, exit);
        let optics = material.optics();
        let (_, view, camera) =
            render(&wall, sphere(radius), Transform::IDENTITY, material, Vec3::new(0.0, 0.0, 2.5));
        assert_eq!(bad_texels(&view), (0, 0));
        let through = predict(&wall, &interior, entry, &optics, &camera, Vec3::ZERO);
        let single = predict_single(&wall, entry, &optics, &camera);
        if exit == ExitSurface::Auto {
            let (share, n) = off(&view, &through, 0.08);
            assert!(n > 2000 && share < 0.04, "two interfaces: {:.1} % of {n} pixels off", share * 100.0);
        }
        shares.push(wrong_where_it_matters(&view, &through, &single, 0.08));
    }
    let [(through, n), (single, _)] = [shares[0], shares[1]];
    assert!(n > 150, "only {n} pixels tell one interface from two");
    // Measured: 194 telling pixels, 2.1 % wrong with two interfaces, 87.6 % with one.
    assert!(through < 0.1, "two interfaces: {:.1} % of the {n} telling pixels wrong", through * 100.0);
    assert!(single > 0.6, "one interface: only {:.1} % of them wrong", single * 100.0);
}

/// A strongly dispersive glass ball (Abbe 5: the channels part by several degrees) before the
/// checker wall: each channel's image through both surfaces lies where exact tracing of that
/// channel's rays puts it (every channel follows its own path through the object).
#[test]
fn dispersion_through_both_surfaces_lands_where_each_channel_traces() {
    let wall = checker_wall(1.5, 0.1, 60);
    let (centre, radius) = (Vec3::ZERO, 0.5);
    let interior = SphereInterior { centre, radius };
    let entry = sphere_entry(centre, radius);
    let material = RefractiveMaterial { abbe: 5.0, ..glass(1.5, ExitSurface::Auto) };
    let optics = material.optics();
    let plain = glass(1.5, ExitSurface::Auto).optics();
    let (_, view, camera) =
        render(&wall, sphere(radius), Transform::IDENTITY, material, Vec3::new(0.0, 0.0, 2.5));
    assert_eq!(bad_texels(&view), (0, 0));
    let through = predict(&wall, &interior, entry, &optics, &camera, Vec3::ZERO);
    let (share, n) = off(&view, &through, 0.08);
    assert!(n > 2000 && share < 0.05, "{:.1} % of {n} pixels off", share * 100.0);
    let without = predict(&wall, &interior, entry, &plain, &camera, Vec3::ZERO);
    let (wrong, telling) = wrong_where_it_matters(&view, &through, &without, 0.08);
    // Measured: 84 telling pixels (the ball shows the wall inverted and small), none wrong,
    // none of the 8,464 off (a ball without dispersion differs on all of them, by their choice).
    assert!(telling > 50, "only {telling} pixels show the dispersion");
    assert!(wrong < 0.15, "{:.1} % of the {telling} pixels that show dispersion wrong", wrong * 100.0);
}

/// A tilted glass slab shows the wall behind it displaced in parallel, undistorted, by the
/// offset of two parallel refractions.
#[test]
fn glass_slab_shifts_the_wall_in_parallel() {
    let wall = checker_wall(1.2, 0.15, 40);
    let half = Vec3::new(0.6, 0.45, 0.12);
    let rotation = Quat::from_rotation_y(0.6);
    let transform = Transform::from_rotation(rotation);
    let interior = BoxInterior { centre: Vec3::ZERO, rotation, half };
    let entry = box_entry(rotation, half);
    let material = glass(1.5, ExitSurface::Auto);
    let optics = material.optics();
    let (_, view, camera) =
        render(&wall, Cuboid::from_size(half * 2.0).into(), transform, material, Vec3::new(0.0, 0.0, 2.0));
    let through = predict(&wall, &interior, entry, &optics, &camera, Vec3::ZERO);
    let (share, n) = off(&view, &through, 0.08);
    assert!(n > 2000, "{n}");
    assert!(share < 0.04, "{:.1} % of pixels off", share * 100.0);
    let (wrong, telling) =
        wrong_where_it_matters(&view, &through, &predict_single(&wall, entry, &optics, &camera), 0.08);
    assert!(
        telling > 300 && wrong < 0.1,
        "{:.1} % of the {telling} pixels that show the shift wrong",
        wrong * 100.0
    );
    // The offset itself: straight ahead through the front face, the wall point seen is the
    // point behind, shifted along the face by t·sin(θ − θt)/cos θt.
    let (theta, eta) = (0.6f32, 1.0 / 1.5f32);
    let theta_t = (theta.sin() * eta).asin();
    let shift = 2.0 * half.z * (theta - theta_t).sin() / theta_t.cos();
    assert!(shift > 0.05, "the scene must shift the wall visibly ({shift})");
}

/// An exact shape standing in for the part of a mesh that a test traces: its exits, with the
/// light that leaves after an internal reflection read by direction, as a mesh's exit map
/// reads it (`Interior::searches_later_exits`).
struct AsMeshPart<I>(I);

impl<I: Interior> Interior for AsMeshPart<I> {
    fn exit(&self, origin: Vec3, dir: Vec3) -> Option<(f32, Vec3)> {
        self.0.exit(origin, dir)
    }

    fn entry(&self, origin: Vec3, dir: Vec3) -> Option<(f32, Vec3)> {
        self.0.entry(origin, dir)
    }

    fn searches_later_exits(&self) -> bool {
        false
    }

    fn analytic(&self) -> bool {
        self.0.analytic()
    }
}

/// One mesh of two glass boxes, the smaller one behind the larger as the centre of the mesh's
/// bounding box (inside the larger) sees it: the exit map keeps every surface each direction
/// crosses, so the wall through the hidden box lies where exact tracing of that box puts it
/// (a map of the nearest surface alone saw the larger box's face there, and no box at all).
#[test]
fn a_mesh_part_hidden_from_the_exit_maps_centre_refracts_as_traced() {
    let wall = checker_wall(1.2, 0.15, 40);
    let (big, small) = (
        (Vec3::new(-0.25, 0.0, 0.0), Vec3::new(0.35, 0.3, 0.3)),
        (Vec3::new(0.5, 0.0, 0.0), Vec3::new(0.15, 0.3, 0.3)),
    );
    let mut object = Cuboid::from_size(big.1 * 2.0).mesh().build().translated_by(big.0);
    object.merge(&Cuboid::from_size(small.1 * 2.0).mesh().build().translated_by(small.0)).unwrap();
    let material = glass(1.5, ExitSurface::Auto);
    let optics = material.optics();
    let (_, view, camera) = render(&wall, object, Transform::IDENTITY, material, Vec3::new(0.9, 0.15, 2.0));
    assert_eq!(bad_texels(&view), (0, 0));
    let interior = AsMeshPart(BoxInterior { centre: small.0, rotation: Quat::IDENTITY, half: small.1 });
    // Only the pixels whose ray enters the small box first.
    let entry = move |o: Vec3, d: Vec3| {
        let t = hit_oriented_box(o, d, small.0, Quat::IDENTITY, small.1)?;
        if hit_oriented_box(o, d, big.0, Quat::IDENTITY, big.1).is_some_and(|t_big| t_big < t) {
            return None;
        }
        let local = o + d * t - small.0;
        let axis = (local.abs() / small.1).max_position();
        let mut n = Vec3::ZERO;
        n[axis] = local[axis].signum();
        Some((t, n))
    };
    let through = predict(&wall, &interior, entry, &optics, &camera, Vec3::ZERO);
    let in_small = |x, y| entry(camera.translation, pixel_ray(&camera, x, y, VIEW)).and(through(x, y));
    // Within a pixel of where tracing puts each edge.
    let (mut n, mut wrong) = (0, 0);
    for y in 1..VIEW - 1 {
        for x in 1..VIEW - 1 {
            let Some((lo, hi)) = envelope_within(&in_small, x, y, 1) else { continue };
            n += 1;
            let got = rgb(view.get(x, y));
            wrong += (got.cmplt(lo - 0.08).any() || got.cmpgt(hi + 0.08).any()) as usize;
        }
    }
    let share = wrong as f32 / n.max(1) as f32;
    // Measured: 0.4 % of 842 off (0.8 % while meshes searched their later exits); 25.8 % with
    // only the nearest surface kept in the map; 8.9 % with the later exits predicted as a
    // box's (searched), where the mesh reads them by direction.
    assert!(n > 300, "only {n} pixels see the small box");
    assert!(share < 0.05, "{:.1} % of the {n} pixels through the hidden box off", share * 100.0);
}

/// A diamond-index cube (turned so that light meets its faces obliquely) reflects inside
/// totally where ray tracing predicts it, and no pixel is brighter than the brightest thing
/// the scene shows. (A ball cannot show it: a chord meets both surfaces at the same angle.)
#[test]
fn diamond_cube_reflects_inside_and_creates_no_light() {
    let wall = checker_wall(1.5, 0.25, 24);
    let half = Vec3::splat(0.35);
    let rotation = Quat::from_rotation_y(0.7) * Quat::from_rotation_x(0.5);
    let interior = BoxInterior { centre: Vec3::ZERO, rotation, half };
    let entry = box_entry(rotation, half);
    let material = RefractiveMaterial { internal_bounces: 4, ..glass(2.42, ExitSurface::Auto) };
    let optics = material.optics();
    let (_, view, camera) = render(
        &wall,
        Cuboid::from_size(half * 2.0).into(),
        Transform::from_rotation(rotation),
        material,
        Vec3::new(0.0, 0.0, 2.5),
    );
    let through = predict(&wall, &interior, entry, &optics, &camera, Vec3::ZERO);
    let (share, n) = off(&view, &through, 0.1);
    assert!(n > 2000, "{n}");
    assert!(share < 0.06, "{:.1} % of pixels off", share * 100.0);
    // Pixels whose light meets the first exit beyond the critical angle.
    let eye = camera.translation;
    let path = bevy_prism::optics::exit::InnerPath {
        ior: 2.42,
        fresnel: bevy_prism::optics::FresnelModel::Exact,
        bounces: 0,
        absorption: Vec3::ZERO,
        entered: true,
        environment_mean: Vec3::ZERO,
    };
    let trapped = (0..VIEW * VIEW)
        .filter(|i| {
            let dir = pixel_ray(&camera, i % VIEW, i / VIEW, VIEW);
            entry(eye, dir).is_some_and(|(t, normal)| {
                let inside = bevy_prism::optics::refract(dir, normal, 1.0 / 2.42).unwrap();
                let (_, out) = interior.exit(eye + dir * t, inside).unwrap();
                path.split(inside, out).0.is_none()
            })
        })
        .count();
    assert!(trapped > 200, "the scene must show total internal reflection ({trapped} pixels)");
    let brightest = wall.rects.iter().map(|r| r.2.max_element()).fold(SKY.max_element(), f32::max);
    let max = view.pixels.iter().map(|p| p.truncate().max_element()).fold(0.0, f32::max);
    assert!(max <= brightest + 0.01, "a pixel of {max} exceeds the brightest input {brightest}");
}

/// A box traced as exact exits but treated as a mesh (no closed form): what is still inside
/// after the last bounce sees the environment's mean, as the shader's exit-map path does.
struct AsMesh(BoxInterior);

impl Interior for AsMesh {
    fn exit(&self, origin: Vec3, dir: Vec3) -> Option<(f32, Vec3)> {
        self.0.exit(origin, dir)
    }

    fn analytic(&self) -> bool {
        false
    }
}

/// A diamond-index cube drawn through its mesh exit map, with no internal bounce followed:
/// the light that total internal reflection keeps inside at the first exit leaves as the mean
/// of the probe cubemap (predicted from its six faces read back), so those pixels show the
/// checker wall's grey mean, not the light or dark tile along one inner ray (the tolerance is
/// below half the tiles' difference) and not black.
#[test]
fn light_trapped_in_a_mesh_leaves_as_the_environment_mean() {
    let wall = checker_wall(1.5, 0.25, 24);
    let half = Vec3::splat(0.35);
    let rotation = Quat::from_rotation_y(0.7) * Quat::from_rotation_x(0.5);
    let material = RefractiveMaterial { internal_bounces: 0, ..glass(2.42, ExitSurface::Mesh) };
    let (mut r, view, camera) = render(
        &wall,
        Cuboid::from_size(half * 2.0).into(),
        Transform::from_rotation(rotation),
        material.clone(),
        Vec3::new(0.0, 0.0, 2.5),
    );
    assert_eq!(bad_texels(&view), (0, 0));
    let probe = r.world_mut().query_filtered::<Entity, With<ReflectionProbe>>().single(r.world()).unwrap();
    let faces: Vec<_> = (0..6).map(|f| r.read_probe_face(probe, f).unwrap()).collect();
    let mean = faces
        .iter()
        .map(|f| f.pixels.iter().map(|p| p.truncate()).sum::<Vec3>() / f.pixels.len() as f32)
        .sum::<Vec3>()
        / 6.0;
    let interior = AsMesh(BoxInterior { centre: Vec3::ZERO, rotation, half });
    let entry = box_entry(rotation, half);
    let with_mean = bevy_prism::optics::SurfaceOptics { environment_mean: mean, ..material.optics() };
    let dropped = material.optics();
    let through = predict(&wall, &interior, entry, &with_mean, &camera, Vec3::ZERO);
    let without = predict(&wall, &interior, entry, &dropped, &camera, Vec3::ZERO);
    assert_trapped_light_matches(&view, &through, &without, mean);
}

/// On the pixels where the light trapped inside shows (`through` and `without`, the
/// predictions with and without it, differ by over 0.15), at most one in twenty rendered
/// pixels lies off `through`'s 1-pixel envelope by more than 0.1.
fn assert_trapped_light_matches(
    view: &LinearImage,
    through: &impl Fn(u32, u32) -> Option<Vec3>,
    without: &impl Fn(u32, u32) -> Option<Vec3>,
    mean: Vec3,
) {
    let (mut n, mut wrong) = (0, 0);
    for y in 1..VIEW - 1 {
        for x in 1..VIEW - 1 {
            let (Some((lo, hi)), Some(a), Some(b)) =
                (envelope_within(through, x, y, 1), through(x, y), without(x, y))
            else {
                continue;
            };
            if (a - b).max_element() < 0.15 {
                continue;
            }
            n += 1;
            let got = rgb(view.get(x, y));
            wrong += (got.cmplt(lo - 0.1).any() || got.cmpgt(hi + 0.1).any()) as usize;
        }
    }
    assert!(n > 300, "only {n} pixels show trapped light");
    assert!(
        wrong * 20 <= n,
        "{wrong} of the {n} pixels with trapped light off the environment's mean {mean}"
    );
}

/// The same cube with a cubemap of your own as its `environment` (no probe; one colour per
/// face, no mips): the trapped light leaves as the mean of all six faces, not as the +X face's
/// colour (what one texel of the coarsest level gave before 2026-12-21).
#[test]
fn light_trapped_in_a_mesh_sees_the_mean_of_a_cubemap_of_your_own() {
    let mut r = renderer();
    let cube = r.world_mut().resource_mut::<Assets<Image>>().add(solid_cube(&AXIS_COLORS, 16));
    let material =
        RefractiveMaterial { internal_bounces: 0, environment: Some(cube), ..glass(2.42, ExitSurface::Mesh) };
    assert_trapped_light_shows_the_six_faces_mean(&mut r, material, ());
}

/// The same with the cubemap baked: one colour per face in the one-level KTX2 file a bake
/// writes, bound with `BakedCubemap` to the cube's own probe. The mip chain made when it is
/// bound holds the mean of the six faces at its coarsest level, so the trapped light shows
/// that mean, not the +X face's colour (what the file's only level gave before 2026-12-21).
#[test]
fn light_trapped_in_a_mesh_sees_the_mean_of_a_baked_cubemap() {
    let dir = std::env::temp_dir().join(format!("bevy_prism-baked-mean-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let size = 16u32;
    let texels: Vec<u8> = AXIS_COLORS
        .iter()
        .flat_map(|c| (0..size * size).flat_map(move |_| [c.x, c.y, c.z, 4.0]))
        .flat_map(|v| half::f16::from_f32(v).to_le_bytes())
        .collect();
    std::fs::write(dir.join("six.ktx2"), bevy_prism::internal::ktx2_cubemap(size, &texels).unwrap()).unwrap();
    let mut r = HeadlessRenderer::with_asset_folder(VIEW, VIEW, &dir);
    r.world_mut().insert_resource(ClearColor(Color::linear_rgb(SKY.x, SKY.y, SKY.z)));
    r.world_mut().insert_resource(GlobalAmbientLight::NONE);
    let baked = r.world().resource::<AssetServer>().load::<Image>("six.ktx2");
    let material =
        centre_lookup(RefractiveMaterial { internal_bounces: 0, ..glass(2.42, ExitSurface::Mesh) });
    let probe = ReflectionProbe { resolution: size, ..default() };
    assert_trapped_light_shows_the_six_faces_mean(&mut r, material, (probe, BakedCubemap(baked.clone())));
    let image = r.world().resource::<Assets<Image>>().get(&baked).unwrap();
    assert_eq!(image.texture_descriptor.mip_level_count, 5, "the mip chain of a 16² probe");
}

/// Renders a diamond-index cube (turned, `material` with `extra` on its entity) and checks
/// that its trapped light shows the mean of `AXIS_COLORS`, every other ray the face colour
/// of its direction.
fn assert_trapped_light_shows_the_six_faces_mean(
    r: &mut HeadlessRenderer,
    material: RefractiveMaterial,
    extra: impl Bundle,
) {
    let half = Vec3::splat(0.35);
    let rotation = Quat::from_rotation_y(0.7) * Quat::from_rotation_x(0.5);
    let m = mesh(r, Cuboid::from_size(half * 2.0));
    let mat = refractive(r, material.clone());
    r.world_mut().spawn((m, mat, Transform::from_rotation(rotation), extra));
    let camera = spawn_camera(r, Vec3::new(0.0, 0.0, 2.5), Vec3::ZERO);
    warm_up(r);
    r.step(3);
    let view = r.read_main_view().unwrap();
    assert_eq!(bad_texels(&view), (0, 0));

    let mean = AXIS_COLORS.iter().sum::<Vec3>() / 6.0;
    assert!((AXIS_COLORS[0] - mean).max_element() > 0.3, "the +X face must differ from the mean");
    let environment = |_: Vec3, d: Vec3, _: f32| AXIS_COLORS[bevy_prism::cubemap::face_uv(d).0];
    let interior = AsMesh(BoxInterior { centre: Vec3::ZERO, rotation, half });
    let interior: &dyn Interior = &interior;
    let entry = box_entry(rotation, half);
    let predict_with = |optics: bevy_prism::optics::SurfaceOptics| {
        move |x: u32, y: u32| {
            let dir = pixel_ray(&camera, x, y, VIEW);
            entry(camera.translation, dir).map(|(t, normal)| {
                let p = camera.translation + dir * t;
                optics.shade_through(p, dir, normal, t, Some(interior), &environment)
            })
        }
    };
    let through =
        predict_with(bevy_prism::optics::SurfaceOptics { environment_mean: mean, ..material.optics() });
    let without = predict_with(material.optics());
    assert_trapped_light_matches(&view, &through, &without, mean);
}

/// Where exits are fragile: IOR 1 is invisible through both surfaces (the wall exactly), the
/// eye inside a glass box, grazing exits at a ball's rim, a flat glass sheet (no inside) and
/// a non-convex mesh (a torus, through its exit map): nothing is NaN or black.
#[test]
fn exits_stay_finite_where_approximations_break() {
    let wall = checker_wall(1.5, 0.2, 30);
    // IOR 1: the wall seen directly, both surfaces and the search invisible.
    let (_, view, camera) = render(
        &wall,
        sphere(0.5),
        Transform::IDENTITY,
        glass(1.0, ExitSurface::Auto),
        Vec3::new(0.0, 0.0, 2.5),
    );
    let direct = |x, y| Some(wall.radiance(camera.translation, pixel_ray(&camera, x, y, VIEW)));
    let (share, _) = off(&view, direct, 0.03);
    assert!(share < 0.02, "IOR 1 shows {:.1} % of the wall wrong", share * 100.0);
    // Inside a glass cube, directions whose every component is below cos θc = 0.745 are
    // trapped by total internal reflection on every face: black, as in reality; elsewhere the
    // view is not. Also with the cube mirrored (a negative scale turns its triangles over).
    for transform in [Transform::IDENTITY, Transform::from_scale(Vec3::new(-1.0, 1.0, 1.0))] {
        let (mut r, view, camera) = render(
            &wall,
            Cuboid::new(2.0, 2.0, 2.0).into(),
            transform,
            RefractiveMaterial { internal_bounces: 3, ..glass(1.5, ExitSurface::Auto) },
            Vec3::new(0.3, 0.2, 0.5),
        );
        r.step(1);
        assert_eq!(view.non_finite_count(), 0);
        let cos_critical = (1.0f32 - (1.0 / 1.5f32).powi(2)).sqrt();
        let mut trapped_black = 0;
        for y in 0..VIEW {
            for x in 0..VIEW {
                let d = pixel_ray(&camera, x, y, VIEW);
                let black = bevy_prism::optics::luminance(rgb(view.get(x, y))) < 1e-3;
                if d.abs().max_element() > cos_critical + 0.02 {
                    assert!(
                        !black,
                        "inside a box ({transform:?}): pixel ({x}, {y}) along {d} can leave but is black"
                    );
                }
                trapped_black += (black && d.abs().max_element() < cos_critical - 0.02) as usize;
            }
        }
        assert!(trapped_black > 100, "{transform:?}: {trapped_black}");
    }
    let cases: [(&str, Mesh, Transform, Vec3); 3] = [
        ("grazing rim", sphere(0.5), Transform::from_xyz(0.49, 0.0, 0.0), Vec3::new(0.0, 0.0, 2.5)),
        (
            "flat sheet",
            Plane3d::new(Vec3::Z, Vec2::splat(0.6)).mesh().build(),
            Transform::IDENTITY,
            Vec3::new(0.2, 0.1, 2.0),
        ),
        (
            "torus",
            Torus::new(0.2, 0.5).mesh().build(),
            Transform::from_rotation(Quat::from_rotation_x(1.2)),
            Vec3::new(0.0, 0.3, 2.0),
        ),
    ];
    for (label, object, transform, eye) in cases {
        let material = RefractiveMaterial { internal_bounces: 3, ..glass(1.5, ExitSurface::Auto) };
        let (mut r, view, _) = render(&wall, object, transform, material, eye);
        r.step(4); // and a few frames later, with the torus's exit map built
        let view2 = r.read_main_view().unwrap();
        for v in [&view, &view2] {
            let black =
                v.pixels.iter().filter(|p| bevy_prism::optics::luminance(p.truncate()) < 1e-3).count();
            assert_eq!((v.non_finite_count(), black), (0, 0), "{label}: (non-finite, black) pixels");
        }
    }
}
