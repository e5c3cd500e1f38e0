//! Distance-aware cubemaps: the distances stored in a probe's cubemap, and reflections and
//! refractions found by searching them along the real ray.
//!
//! What the tests check:
//! - distances read back from a box room equal the geometry's (within 2·10⁻³);
//! - a mirror sphere resting on a checker floor reflects the floor where exact ray tracing puts
//!   it (search: 0 % of the telling pixels off; centre lookup 4.3 %);
//! - a mirror box's flat face reflects a checker plane as a planar mirror;
//! - escaping rays show the sky exactly;
//! - a mirror sphere under a finely chequered sky shows in each pixel the sky's mean over that
//!   pixel (predicted from 6 × 6 rays traced per pixel; at least a third of the pixels differ
//!   from their centre ray's cell by over 0.2, so a lookup of one texel per pixel fails);
//! - a flat mirror shows a box in front of it wherever its reflected rays meet the box, also
//!   where they pass over the sky as the probe centre sees it before a march step lands behind
//!   the box (`rays_that_sweep_from_the_sky_onto_a_box_find_it`: 0 of 539 pixels off; 44, 8.2 %,
//!   with plain secant steps), and the rest of the mirror shows the sky;
//! - searches stay finite with no black texel (probe centre inside a wall, grazing rays on a
//!   mirror floor, silhouettes).

use bevy::prelude::*;
use bevy_prism::cubemap::{self, BACKGROUND_DISTANCE};
use bevy_prism::headless::HeadlessRenderer;
use bevy_prism::optics::CubeLookup;
use bevy_prism::prelude::*;

use crate::common::*;

/// Six unlit walls (thin boxes) whose inner faces bound the box `[-h, h]` around `centre`,
/// one colour each, the `+Y` wall left out when `open_top`.
fn spawn_room(r: &mut HeadlessRenderer, centre: Vec3, h: Vec3, open_top: bool) {
    let colours = [
        Vec3::X,
        Vec3::Y,
        Vec3::Z,
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(0.0, 1.0, 1.0),
        Vec3::new(1.0, 0.0, 1.0),
    ];
    const THICKNESS: f32 = 0.02;
    for (i, colour) in colours.into_iter().enumerate() {
        let (axis, sign) = (i / 2, if i % 2 == 0 { 1.0 } else { -1.0 });
        if open_top && axis == 1 && sign > 0.0 {
            continue;
        }
        let mut size = h * 2.0;
        size[axis] = THICKNESS;
        let mut offset = Vec3::ZERO;
        offset[axis] = sign * (h[axis] + THICKNESS / 2.0);
        let wall = mesh(r, Cuboid::from_size(size));
        let material = unlit(r, colour);
        r.world_mut().spawn((wall, material, Transform::from_translation(centre + offset)));
    }
}

/// A probe inside a box room stores, at every texel, the distance to the wall along that
/// texel's direction, to half-float precision; where the room is open, the background value.
#[test]
fn capture_distances_equal_the_geometry() {
    let mut r = renderer();
    let (centre, h) = (Vec3::new(0.4, -0.2, 0.3), Vec3::new(2.0, 1.5, 2.5));
    spawn_room(&mut r, centre, h, true);
    let probe =
        r.world_mut().spawn((ReflectionProbe { resolution: 16, ..default() }, Transform::IDENTITY)).id();
    spawn_camera(&mut r, Vec3::new(0.0, 0.0, 1.0), Vec3::ZERO);
    warm_up(&mut r);
    r.step(2);
    let mut worst: f32 = 0.0;
    let mut background = 0;
    for face in 0..6 {
        let image = r.read_probe_face(probe, face).unwrap();
        for y in 0..16 {
            for x in 0..16 {
                let d = cubemap::face_direction(face, (x as f32 + 0.5) / 16.0, (y as f32 + 0.5) / 16.0)
                    .normalize();
                // Distance along d from the origin to the room's walls (rays that pass within
                // 1 % of an edge are left out: there the texel's footprint sees both walls).
                let mut hits: Vec<(f32, usize)> = (0..3)
                    .filter(|&axis| d[axis].abs() > 1e-6)
                    .map(|axis| {
                        (
                            (centre[axis] + h[axis] * d[axis].signum()) / d[axis],
                            2 * axis + (d[axis] < 0.0) as usize,
                        )
                    })
                    .collect();
                hits.sort_by(|a, b| a.0.total_cmp(&b.0));
                let (t, wall) = hits[0];
                if hits.len() > 1 && hits[1].0 - t < 0.01 * t {
                    continue;
                }
                let got = image.get(x, y).w;
                if wall == 2 {
                    background += 1;
                    assert_eq!(got, BACKGROUND_DISTANCE, "face {face} texel ({x}, {y}) sees the open top");
                } else {
                    worst = worst.max((got - t).abs() / t);
                }
            }
        }
    }
    assert!(background > 0);
    // Half floats: 2⁻¹¹ relative; the depth buffer adds a little.
    assert!(worst < 2e-3, "worst relative distance error {worst}");
}

/// Light and dark unlit tiles of a checker floor at height `y`: `n × n` tiles of side `tile`
/// centred on the origin.
struct Checker {
    y: f32,
    tile: f32,
    n: i32,
    light: Vec3,
    dark: Vec3,
}

impl Checker {
    fn spawn(&self, r: &mut HeadlessRenderer) {
        let quad = mesh(r, Plane3d::new(Vec3::Y, Vec2::splat(self.tile / 2.0)).mesh());
        let (light, dark) = (unlit(r, self.light), unlit(r, self.dark));
        for i in 0..self.n {
            for k in 0..self.n {
                let centre = self.tile_centre(i, k);
                let material = if (i + k) % 2 == 0 { light.clone() } else { dark.clone() };
                r.world_mut().spawn((quad.clone(), material, Transform::from_translation(centre)));
            }
        }
    }

    fn tile_centre(&self, i: i32, k: i32) -> Vec3 {
        let start = -(self.n as f32) * self.tile / 2.0 + self.tile / 2.0;
        Vec3::new(start + i as f32 * self.tile, self.y, start + k as f32 * self.tile)
    }

    /// The colour a ray from `origin` along `dir` sees on the floor, if it hits the floor.
    fn hit(&self, origin: Vec3, dir: Vec3) -> Option<(f32, Vec3)> {
        if dir.y >= -1e-6 || origin.y <= self.y {
            return None;
        }
        let t = (self.y - origin.y) / dir.y;
        let p = origin + t * dir;
        let half = self.n as f32 * self.tile / 2.0;
        if p.x.abs() >= half || p.z.abs() >= half {
            return None;
        }
        let (i, k) = (((p.x + half) / self.tile) as i32, ((p.z + half) / self.tile) as i32);
        Some((t, if (i + k) % 2 == 0 { self.light } else { self.dark }))
    }
}

/// Fraction of the predicted pixels of `image` that differ from the prediction (allowing a
/// displacement of two pixels), and how many were compared.
fn mismatch(
    image: &bevy_prism::headless::LinearImage,
    predict: impl Fn(u32, u32) -> Option<Vec3>,
) -> (f32, usize) {
    let (compared, bad) = compare_robust(image, predict, 0.08);
    (bad.len() as f32 / compared.max(1) as f32, compared)
}

/// A mirror of `shape` with `lookup` and its own probe of `resolution`² faces, at `transform`.
fn spawn_mirror(
    r: &mut HeadlessRenderer,
    shape: impl Into<Mesh>,
    lookup: CubeLookup,
    resolution: u32,
    transform: Transform,
) -> Entity {
    let shape = mesh(r, shape);
    let mirror = refractive(r, RefractiveMaterial { lookup, ..RefractiveMaterial::mirror() });
    r.world_mut().spawn((shape, mirror, ReflectionProbe { resolution, ..default() }, transform)).id()
}

/// A mirror sphere resting on a checker floor: its reflection of the floor, near the contact
/// point too, lands where exact ray tracing of the scene puts it (within two pixels); with
/// the centre lookup it measurably does not.
#[test]
fn sphere_on_floor_reflects_the_floor_where_ray_tracing_does() {
    let floor = Checker {
        y: 0.0,
        tile: 0.25,
        n: 24,
        light: Vec3::new(0.9, 0.85, 0.8),
        dark: Vec3::new(0.1, 0.15, 0.3),
    };
    let (centre, radius) = (Vec3::new(0.0, 0.5, 0.0), 0.5);
    let mut results = Vec::new();
    for lookup in [CubeLookup::default(), CubeLookup::Centre] {
        let mut r = renderer();
        floor.spawn(&mut r);
        let probe = spawn_mirror(&mut r, sphere(radius), lookup, 128, Transform::from_translation(centre));
        let camera = spawn_camera(&mut r, Vec3::new(0.3, 0.55, 2.1), Vec3::new(0.0, 0.25, 0.0));
        warm_up(&mut r);
        r.step(2);
        let image = r.read_main_view().unwrap();
        let eye = camera.translation;
        // Pixels on the sphere whose reflection hits the floor within 0.6 of the contact
        // point, where the centre's view of the floor differs most from the surface's.
        let contact = Vec3::new(centre.x, floor.y, centre.z);
        let predict = |x: u32, y: u32| {
            let dir = pixel_ray(&camera, x, y, VIEW);
            let t = hit_sphere(eye, dir, centre, radius)?;
            let p = eye + dir * t;
            let reflected = bevy_prism::optics::reflect(dir, (p - centre).normalize());
            let (s, colour) = floor.hit(p, reflected)?;
            (p + s * reflected).distance(contact).lt(&0.6).then_some(colour)
        };
        results.push(mismatch(&image, predict));
        assert_eq!(image.non_finite_count(), 0);
        if lookup != CubeLookup::Centre {
            twin_predicts_the_pixels(&mut r, &image, &camera, probe, centre, radius, lookup);
        }
    }
    let [(search, n), (centre_lookup, _)] = [results[0], results[1]];
    assert!(n > 100, "only {n} pixels compared");
    assert!(search < 0.03, "search: {:.1} % of {n} floor-reflection pixels off", search * 100.0);
    // Measured: search 0 %, centre 4.3 % of the pixels off by more than two pixels.
    assert!(centre_lookup > search + 0.02, "centre lookup {centre_lookup} vs search {search}");
}

/// The CPU twin of the search (`optics::lookup::search`) over the cubemap read back from the
/// GPU predicts every pixel of the mirror sphere (probe at its centre; the sky is the clear
/// colour), apart from a few where the GPU filters across a cube seam and the twin does not.
fn twin_predicts_the_pixels(
    r: &mut HeadlessRenderer,
    image: &bevy_prism::headless::LinearImage,
    camera: &Transform,
    probe: Entity,
    centre: Vec3,
    radius: f32,
    lookup: CubeLookup,
) {
    use bevy_prism::optics::lookup::{CubeImage, lookup as cube_lookup};
    let faces: Vec<_> = (0..6).map(|f| r.read_probe_face(probe, f).unwrap()).collect();
    let cube =
        CubeImage { size: faces[0].width, texels: faces.iter().flat_map(|f| f.pixels.clone()).collect() };
    let eye = camera.translation;
    let (mut compared, mut off) = (0, 0);
    for y in 0..VIEW {
        for x in 0..VIEW {
            let dir = pixel_ray(camera, x, y, VIEW);
            let Some(t) = hit_sphere(eye, dir, centre, radius) else { continue };
            let p = eye + dir * t;
            // Pixels on the rim are partly sky.
            if hit_sphere(eye, pixel_ray(camera, x + 1, y + 1, VIEW), centre, radius).is_none()
                || hit_sphere(
                    eye,
                    pixel_ray(camera, x.saturating_sub(1), y.saturating_sub(1), VIEW),
                    centre,
                    radius,
                )
                .is_none()
            {
                continue;
            }
            let reflected = bevy_prism::optics::reflect(dir, (p - centre).normalize());
            let want = cube_lookup(&cube, lookup, p - centre, reflected).unwrap_or(SKY);
            compared += 1;
            off += !near(rgb(image.get(x, y)), want, 0.05) as usize;
        }
    }
    assert!(compared > 1000, "{compared}");
    assert!(off * 50 <= compared, "the twin predicts {off} of {compared} sphere pixels wrong");
}

/// A flat mirror face reflects a nearby checker floor as a planar mirror does.
#[test]
fn flat_mirror_face_reflects_like_a_planar_mirror() {
    let floor = Checker {
        y: 0.0,
        tile: 0.2,
        n: 30,
        light: Vec3::new(0.9, 0.9, 0.9),
        dark: Vec3::new(0.15, 0.05, 0.05),
    };
    // A mirror box leaning over the floor, its big face towards the camera and down.
    let (centre, half) = (Vec3::new(0.0, 0.55, 0.0), Vec3::new(0.6, 0.4, 0.02));
    let rotation = Quat::from_rotation_y(0.35) * Quat::from_rotation_x(0.3);
    let normal = rotation * Vec3::Z;
    let mut r = renderer();
    floor.spawn(&mut r);
    spawn_mirror(
        &mut r,
        Cuboid::from_size(half * 2.0),
        CubeLookup::default(),
        128,
        Transform::from_translation(centre).with_rotation(rotation),
    );
    let camera = spawn_camera(&mut r, Vec3::new(0.4, 0.9, 2.4), Vec3::new(0.0, 0.45, 0.0));
    warm_up(&mut r);
    r.step(2);
    let image = r.read_main_view().unwrap();
    let eye = camera.translation;
    let face = centre + normal * half.z;
    let predict = |x: u32, y: u32| {
        let dir = pixel_ray(&camera, x, y, VIEW);
        // The ray must hit the front face first.
        let t = hit_oriented_box(eye, dir, centre, rotation, half)?;
        let p = eye + dir * t;
        if ((p - face).dot(normal)).abs() > 1e-3 {
            return None;
        }
        let reflected = bevy_prism::optics::reflect(dir, normal);
        floor.hit(p, reflected).map(|(_, c)| c)
    };
    let (off, n) = mismatch(&image, predict);
    assert!(n > 400, "only {n} pixels compared");
    assert!(off < 0.03, "{:.1} % of {n} reflected-floor pixels off", off * 100.0);
}

/// A flat mirror shows a box in front of it wherever exact ray tracing says its reflected rays
/// meet the box. Towards the box's edges those rays pass over the sky, as the probe centre sees
/// it, until a march step lands behind the box: their bracket starts on a background texel,
/// where a secant step stays at the bracket's far end, and before such brackets were halved
/// those rays escaped to the sky (44 of the 539 pixels compared were off, 8.2 %; now none). The
/// rest of the mirror shows the sky.
#[test]
fn rays_that_sweep_from_the_sky_onto_a_box_find_it() {
    let half = Vec3::new(0.8, 0.6, 0.02);
    let (box_centre, box_half) = (Vec3::new(-0.9, 0.0, 1.0), Vec3::new(0.3, 0.45, 0.3));
    let colour = Vec3::new(0.9, 0.5, 0.1);
    let mut r = renderer();
    spawn_box_sized(&mut r, box_centre, box_half * 2.0, colour);
    spawn_mirror(&mut r, Cuboid::from_size(half * 2.0), CubeLookup::mirror(), 128, Transform::IDENTITY);
    let camera = spawn_camera(&mut r, Vec3::new(0.3, 0.2, 2.4), Vec3::ZERO);
    warm_up(&mut r);
    r.step(2);
    let image = r.read_main_view().unwrap();
    let eye = camera.translation;
    // What the mirror's front face shows: the box or the sky.
    let reflection = |x: u32, y: u32| {
        let dir = pixel_ray(&camera, x, y, VIEW);
        // The mirror's front face, seen past the box.
        let t = hit_oriented_box(eye, dir, Vec3::ZERO, Quat::IDENTITY, half)?;
        let p = eye + dir * t;
        if (p.z - half.z).abs() > 1e-3
            || hit_oriented_box(eye, dir, box_centre, Quat::IDENTITY, box_half).is_some_and(|b| b < t)
        {
            return None;
        }
        let reflected = bevy_prism::optics::reflect(dir, Vec3::Z);
        Some(if hit_oriented_box(p, reflected, box_centre, Quat::IDENTITY, box_half).is_some() {
            colour
        } else {
            SKY
        })
    };
    let (off, n) = mismatch(&image, |x, y| reflection(x, y).filter(|c| *c == colour));
    eprintln!("{:.1} % of {n} pixels of the box's image off", off * 100.0);
    assert!(n > 300, "only {n} pixels of the box's image compared");
    assert!(off < 0.03, "{:.1} % of {n} pixels of the box's image off", off * 100.0);
    // Nor is the box shown where the reflected rays miss it.
    let (off, n) = mismatch(&image, reflection);
    assert!(off < 0.03, "{:.1} % of {n} mirror pixels off", off * 100.0);
}

/// Renders the main view from `camera` under the cube `sky` (brightness 1000, exposed so that
/// a pixel showing the sky has the sky texel's value), after the probes' first captures.
fn render_under_sky(
    r: &mut HeadlessRenderer,
    camera: Transform,
    sky: Handle<Image>,
) -> bevy_prism::headless::LinearImage {
    use bevy::core_pipeline::Skybox;
    let bundle = r.main_camera();
    r.world_mut().spawn((
        bundle,
        Projection::Perspective(PerspectiveProjection { fov: FOV, ..default() }),
        camera,
        Skybox { image: Some(sky), brightness: 1000.0, ..default() },
        bevy::camera::Exposure { ev100: -(1.2f32.log2()) + 1000f32.log2() },
    ));
    warm_up(r);
    r.step(2);
    r.read_main_view().unwrap()
}

/// Rays that pass an object the probe centre sees, and escape, show the sky in their own
/// direction exactly (the probe's sky cubemap), not the object behind which the centre lookup
/// finds them.
#[test]
fn escaping_rays_show_the_sky_exactly() {
    // A sky of one colour per face (lookup faces +X, −X, +Y, −Y, +Z, −Z).
    let colours = [
        Vec3::new(0.9, 0.3, 0.3),
        Vec3::new(0.3, 0.9, 0.3),
        Vec3::new(0.3, 0.3, 0.9),
        Vec3::new(0.9, 0.9, 0.3),
        Vec3::new(0.3, 0.9, 0.9),
        Vec3::new(0.9, 0.3, 0.9),
    ];
    let sky = solid_cube(&colours, 8);
    let mut r = renderer();
    let sky = r.world_mut().resource_mut::<Assets<Image>>().add(sky);
    // A mirror sphere with a dark box close beside it.
    let (centre, radius) = (Vec3::ZERO, 0.5);
    let (box_centre, box_half) = (Vec3::new(0.75, 0.1, 0.2), 0.2);
    spawn_box(&mut r, box_centre, box_half * 2.0, Vec3::new(0.05, 0.05, 0.05));
    spawn_mirror(&mut r, sphere(radius), CubeLookup::default(), 64, Transform::IDENTITY);
    let camera = Transform::from_xyz(0.4, 0.2, 2.2).looking_at(Vec3::new(0.2, 0.0, 0.0), Vec3::Y);
    let image = render_under_sky(&mut r, camera, sky);
    let eye = camera.translation;
    let (mut checked, mut wrong, mut box_hidden_from_centre) = (0, Vec::new(), 0);
    for y in 0..VIEW {
        for x in 0..VIEW {
            let dir = pixel_ray(&camera, x, y, VIEW);
            let Some(t) = hit_sphere(eye, dir, centre, radius) else { continue };
            let p = eye + dir * t;
            let reflected = bevy_prism::optics::reflect(dir, (p - centre).normalize());
            // Rays that pass within two cubemap texels of the box are left out: there the
            // filtered distances blend the box with the sky.
            if hit_box(p, reflected, box_centre, box_half + 0.04) {
                continue;
            }
            // Unambiguous sky face (away from the face edges).
            let (face, u, v) = cubemap::face_uv(reflected);
            if !(0.08..0.92).contains(&u) || !(0.08..0.92).contains(&v) {
                continue;
            }
            box_hidden_from_centre += hit_box(centre, reflected, box_centre, box_half) as usize;
            checked += 1;
            let got = rgb(image.get(x, y));
            if !near(got, colours[face], 0.02) {
                wrong.push((x, y, got, colours[face]));
            }
        }
    }
    assert!(
        box_hidden_from_centre > 20,
        "the scene must test rays the centre sees blocked ({box_hidden_from_centre})"
    );
    assert!(checked > 300, "{checked}");
    assert!(
        wrong.len() * 100 <= checked,
        "{} of {checked} escaping rays off the sky: {:?}",
        wrong.len(),
        &wrong[..wrong.len().min(5)]
    );
}

/// A mirror sphere in a finely chequered sky squeezes several checker cells into each pixel:
/// each pixel shows their mean over its footprint (predicted by tracing 6 × 6 rays per pixel
/// through the sphere into the analytic checker, the box filter of the path tracer), not
/// whichever cell its centre ray hits (which the single-ray prediction shows is far off on
/// many pixels). The sky's mip chain, read at each ray's footprint, does it.
#[test]
fn curved_mirrors_show_the_sky_averaged_over_each_pixel() {
    use bevy_prism::{equirect_to_cubemap, internal::equirect_uv};
    // Checker cells of 2 × 2 texels of a 512 × 256 equirect (1.4° high).
    let (w, h) = (512u32, 256u32);
    let cell = |u: f32, v: f32| {
        let (x, y) = ((u * w as f32 / 2.0).floor() as i64, (v * h as f32 / 2.0).floor() as i64);
        if (x + y).rem_euclid(2) == 0 { 0.1 } else { 0.9 }
    };
    let source = rgba32f(
        w,
        h,
        (0..w * h).map(|i| {
            let (u, v) = (((i % w) as f32 + 0.5) / w as f32, ((i / w) as f32 + 0.5) / h as f32);
            Vec3::splat(cell(u, v))
        }),
    );
    let (sky, _) = equirect_to_cubemap(&source, 128).unwrap();
    let sky_at = |d: Vec3| {
        let uv = equirect_uv(d);
        cell(uv.x, uv.y)
    };
    let mut r = renderer();
    let sky = r.world_mut().resource_mut::<Assets<Image>>().add(sky);
    let (centre, radius) = (Vec3::ZERO, 0.5);
    spawn_mirror(&mut r, sphere(radius), CubeLookup::mirror(), 32, Transform::IDENTITY);
    let camera = Transform::from_xyz(0.3, 0.4, 2.2).looking_at(Vec3::ZERO, Vec3::Y);
    let image = render_under_sky(&mut r, camera, sky);
    let eye = camera.translation;
    // The sky the mirror shows along the ray through view coordinates (x, y), in pixels.
    let t = (FOV / 2.0).tan();
    let seen = |x: f32, y: f32| {
        let ndc = Vec2::new(x / VIEW as f32 * 2.0 - 1.0, 1.0 - y / VIEW as f32 * 2.0);
        let dir = (camera.rotation * Vec3::new(ndc.x * t, ndc.y * t, -1.0)).normalize();
        let p = eye + dir * hit_sphere(eye, dir, centre, radius)?;
        Some(sky_at(bevy_prism::optics::reflect(dir, (p - centre).normalize())))
    };
    let (mut compared, mut wrong, mut telling) = (0, Vec::new(), 0);
    for y in 0..VIEW {
        for x in 0..VIEW {
            // Pixels wholly on the sphere, one pixel in from its outline.
            let corners = [(-1.0, -1.0), (2.0, -1.0), (-1.0, 2.0), (2.0, 2.0)];
            if corners.iter().any(|(dx, dy)| seen(x as f32 + dx, y as f32 + dy).is_none()) {
                continue;
            }
            let samples: Vec<f32> = (0..36)
                .filter_map(|i| {
                    seen(x as f32 + ((i % 6) as f32 + 0.5) / 6.0, y as f32 + ((i / 6) as f32 + 0.5) / 6.0)
                })
                .collect();
            let want = samples.iter().sum::<f32>() / samples.len() as f32;
            let single = seen(x as f32 + 0.5, y as f32 + 0.5).unwrap();
            telling += ((single - want).abs() > 0.2) as usize;
            compared += 1;
            let got = rgb(image.get(x, y));
            if !near(got, Vec3::splat(want), 0.12) {
                wrong.push((x, y, got.x, want));
            }
        }
    }
    assert!(compared > 1200, "{compared}");
    assert!(telling * 3 > compared, "single rays would pass too: {telling} of {compared} telling");
    assert!(
        wrong.len() * 10 <= compared,
        "{} of {compared} pixels off the footprint's mean sky: {:?}",
        wrong.len(),
        &wrong[..wrong.len().min(6)]
    );
}

/// Where searches are fragile: a probe centre inside a wall (texels at zero distance, clipped
/// by the near plane), grazing rays along a mirror floor and at a sphere's silhouette. No
/// NaN, no black speckle anywhere (every surface and the sky are far from black).
#[test]
fn searches_stay_finite_where_approximations_break() {
    let mut r = renderer();
    // A thin wall through the sphere's centre (and its probe's).
    spawn_box_sized(&mut r, Vec3::ZERO, Vec3::new(3.0, 3.0, 0.02), Vec3::new(0.7, 0.5, 0.2));
    spawn_mirror(&mut r, sphere(0.5), CubeLookup::default(), 32, Transform::IDENTITY);
    // A mirror floor seen at grazing angles.
    spawn_mirror(
        &mut r,
        Plane3d::new(Vec3::Y, Vec2::splat(3.0)).mesh(),
        CubeLookup::Search { linear_steps: 4, secant_steps: 2 },
        32,
        Transform::from_xyz(0.0, -0.6, 0.0),
    );
    spawn_camera(&mut r, Vec3::new(0.8, -0.45, 2.5), Vec3::new(0.0, -0.1, 0.0));
    warm_up(&mut r);
    for frame in 0..6 {
        r.step(1);
        let view = r.read_main_view().unwrap();
        let black = view.pixels.iter().filter(|p| optics_luminance(p.truncate()) < 1e-3).count();
        assert_eq!((view.non_finite_count(), black), (0, 0), "frame {frame}: (non-finite, black) pixels");
    }
}

fn optics_luminance(c: Vec3) -> f32 {
    bevy_prism::optics::luminance(c)
}

/// An unlit box of `size` at `centre`.
fn spawn_box_sized(r: &mut HeadlessRenderer, centre: Vec3, size: Vec3, colour: Vec3) {
    let m = mesh(r, Cuboid::from_size(size));
    let c = unlit(r, colour);
    r.world_mut().spawn((m, c, Transform::from_translation(centre)));
}
