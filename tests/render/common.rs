//! Scene helpers and pixel predictions shared by the render tests.

use bevy::prelude::*;
use bevy_prism::headless::{HeadlessRenderer, LinearImage};
use bevy_prism::optics::exit::SphereInterior;
use bevy_prism::prelude::*;

/// Background of every test scene (linear RGB), distinct from every object colour.
pub const SKY: Vec3 = Vec3::new(0.2, 0.4, 0.8);

/// One colour per axis direction, in face order (+X, −X, +Y, −Y, +Z, −Z).
pub const AXIS_COLORS: [Vec3; 6] = [
    Vec3::new(1.0, 0.0, 0.0),
    Vec3::new(0.0, 1.0, 0.0),
    Vec3::new(0.0, 0.0, 1.0),
    Vec3::new(1.0, 0.0, 1.0),
    Vec3::new(1.0, 0.5, 0.0),
    Vec3::new(0.5, 0.0, 1.0),
];

/// A cube image (`cubemap::FORMAT`, `size`² faces, no mips) whose faces, in lookup order
/// (+X, −X, +Y, −Y, +Z, −Z), are each one colour of `colours`.
pub fn solid_cube(colours: &[Vec3; 6], size: u32) -> Image {
    use bevy::asset::RenderAssetUsages;
    use bevy::render::render_resource::{
        Extent3d, TextureDimension, TextureViewDescriptor, TextureViewDimension,
    };
    let data: Vec<u8> = colours
        .iter()
        .flat_map(|c| (0..size * size).flat_map(move |_| [c.x, c.y, c.z, 1.0]))
        .flat_map(|v| half::f16::from_f32(v).to_le_bytes())
        .collect();
    let mut cube = Image::new(
        Extent3d { width: size, height: size, depth_or_array_layers: 6 },
        TextureDimension::D2,
        data,
        bevy_prism::cubemap::FORMAT,
        RenderAssetUsages::default(),
    );
    cube.texture_view_descriptor =
        Some(TextureViewDescriptor { dimension: Some(TextureViewDimension::Cube), ..default() });
    cube
}

/// Side of the main view in the tests, in pixels.
pub const VIEW: u32 = 96;

/// Vertical field of view of the test cameras (Bevy's default).
pub const FOV: f32 = core::f32::consts::FRAC_PI_4;

/// A harness with the test sky as clear colour and no ambient light.
pub fn renderer() -> HeadlessRenderer {
    let mut r = HeadlessRenderer::new(VIEW, VIEW);
    r.world_mut().insert_resource(ClearColor(Color::linear_rgb(SKY.x, SKY.y, SKY.z)));
    r.world_mut().insert_resource(GlobalAmbientLight::NONE);
    r
}

/// Renders every due face every frame (`CaptureBudget::UNLIMITED`): for tests that count
/// bounces or captures per frame. The default budget (6 faces) spreads the faces of more than
/// one probe over frames; the scheduler's own tests (`budget.rs`) cover that.
pub fn every_face_every_frame(r: &mut HeadlessRenderer) {
    r.world_mut().insert_resource(CaptureBudget::UNLIMITED);
}

/// An unlit material showing exactly `color` (linear).
pub fn unlit(r: &mut HeadlessRenderer, color: Vec3) -> MeshMaterial3d<StandardMaterial> {
    let m = StandardMaterial {
        base_color: Color::linear_rgb(color.x, color.y, color.z),
        unlit: true,
        ..default()
    };
    MeshMaterial3d(r.world_mut().resource_mut::<Assets<StandardMaterial>>().add(m))
}

pub fn mesh(r: &mut HeadlessRenderer, mesh: impl Into<Mesh>) -> Mesh3d {
    Mesh3d(r.world_mut().resource_mut::<Assets<Mesh>>().add(mesh.into()))
}

pub fn refractive(r: &mut HeadlessRenderer, m: RefractiveMaterial) -> MeshMaterial3d<RefractiveMaterial> {
    MeshMaterial3d(r.world_mut().resource_mut::<Assets<RefractiveMaterial>>().add(m))
}

/// A smooth sphere mesh.
pub fn sphere(radius: f32) -> Mesh {
    Sphere::new(radius).mesh().uv(96, 48)
}

/// An unlit axis-aligned box of `size` centred at `center`.
pub fn spawn_box(r: &mut HeadlessRenderer, center: Vec3, size: f32, color: Vec3) -> Entity {
    let mesh = mesh(r, Cuboid::from_length(size));
    let material = unlit(r, color);
    r.world_mut().spawn((mesh, material, Transform::from_translation(center))).id()
}

/// Spawns the main camera at `eye` looking at `target`.
pub fn spawn_camera(r: &mut HeadlessRenderer, eye: Vec3, target: Vec3) -> Transform {
    let transform = Transform::from_translation(eye).looking_at(target, Vec3::Y);
    let camera = r.main_camera();
    r.world_mut().spawn((
        camera,
        Projection::Perspective(PerspectiveProjection { fov: FOV, ..default() }),
        transform,
    ));
    transform
}

/// World-space ray direction through the centre of pixel `(x, y)` of a `width × height`
/// view with vertical field of view `fov`, from a camera turned by `rotation`.
pub fn view_ray(rotation: Quat, fov: f32, width: u32, height: u32, x: u32, y: u32) -> Vec3 {
    let t = (fov / 2.0).tan();
    let aspect = width as f32 / height as f32;
    let ndc_x = (x as f32 + 0.5) / width as f32 * 2.0 - 1.0;
    let ndc_y = 1.0 - (y as f32 + 0.5) / height as f32 * 2.0;
    (rotation * Vec3::new(ndc_x * t * aspect, ndc_y * t, -1.0)).normalize()
}

/// Where a world point `p` falls in a `width × height` view with vertical field of view
/// `fov` from `camera`, in pixels (the inverse of [`view_ray`]).
pub fn project(camera: &Transform, fov: f32, width: u32, height: u32, p: Vec3) -> Vec2 {
    let local = camera.rotation.inverse() * (p - camera.translation);
    let t = (fov / 2.0).tan();
    let aspect = width as f32 / height as f32;
    let (u, v) = (local.x / (-local.z * t * aspect), local.y / (-local.z * t));
    Vec2::new((u + 1.0) / 2.0 * width as f32, (1.0 - v) / 2.0 * height as f32)
}

/// [`view_ray`] of a square test view (field of view [`FOV`]).
pub fn pixel_ray(camera: &Transform, x: u32, y: u32, size: u32) -> Vec3 {
    view_ray(camera.rotation, FOV, size, size, x, y)
}

/// Nearest positive hit distance of a ray with a sphere.
pub fn hit_sphere(origin: Vec3, dir: Vec3, center: Vec3, radius: f32) -> Option<f32> {
    let oc = origin - center;
    let b = oc.dot(dir);
    let c = oc.length_squared() - radius * radius;
    let disc = b * b - c;
    if disc < 0.0 {
        return None;
    }
    let t = -b - disc.sqrt();
    (t > 0.0).then_some(t)
}

/// Entry distance of a ray into a box turned by `rotation` (slab test), if the ray hits it
/// ahead of the origin (negative when the origin is inside).
pub fn hit_oriented_box(origin: Vec3, dir: Vec3, center: Vec3, rotation: Quat, half: Vec3) -> Option<f32> {
    let inv = rotation.inverse();
    let (lo, ld) = (inv * (origin - center), inv * dir);
    let (t1, t2) = ((-half - lo) / ld, (half - lo) / ld);
    let (near, far) = (t1.min(t2).max_element(), t1.max(t2).min_element());
    (near <= far && far > 0.0).then_some(near)
}

/// Whether a ray hits an axis-aligned cube of half-size `half`.
pub fn hit_box(origin: Vec3, dir: Vec3, center: Vec3, half: f32) -> bool {
    hit_oriented_box(origin, dir, center, Quat::IDENTITY, Vec3::splat(half)).is_some()
}

pub fn rgb(p: Vec4) -> Vec3 {
    p.truncate()
}

/// Whether `got` is within `tol` of `want` in every channel.
pub fn near(got: Vec3, want: Vec3, tol: f32) -> bool {
    (got - want).abs().max_element() <= tol
}

/// How far (in pixels) the render may be displaced from the prediction: the cubemap's
/// bilinear filtering blurs edges by about one texel (up to 1.5 main-view pixels in these
/// scenes), and the meshes are polygons, not ideal shapes.
pub const ROBUST_RADIUS: i32 = 2;

/// The per-channel range of the predictions within [`ROBUST_RADIUS`] of `(x, y)`, or `None`
/// where any of them is unpredicted.
pub fn envelope(predict: &impl Fn(u32, u32) -> Option<Vec3>, x: u32, y: u32) -> Option<(Vec3, Vec3)> {
    envelope_within(predict, x, y, ROBUST_RADIUS)
}

/// [`envelope`] over a radius of `k` pixels.
pub fn envelope_within(
    predict: &impl Fn(u32, u32) -> Option<Vec3>,
    x: u32,
    y: u32,
    k: i32,
) -> Option<(Vec3, Vec3)> {
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for dy in -k..=k {
        for dx in -k..=k {
            let p = predict((x as i32 + dx) as u32, (y as i32 + dy) as u32)?;
            lo = lo.min(p);
            hi = hi.max(p);
        }
    }
    Some((lo, hi))
}

/// Compares an image with predicted colours, allowing for a displacement of up to
/// [`ROBUST_RADIUS`] pixels: a pixel matches if each channel lies within `tol` of the range of
/// the predictions around it. Flat regions are held to `tol`; edges and gradients may shift by
/// two pixels, no more. Returns (pixels compared, mismatches as (x, y, got, prediction)).
pub fn compare_robust(
    image: &LinearImage,
    predict: impl Fn(u32, u32) -> Option<Vec3>,
    tol: f32,
) -> (usize, Vec<(u32, u32, Vec3, Vec3)>) {
    compare_within(image, predict, tol, ROBUST_RADIUS)
}

/// [`compare_robust`] allowing a displacement of `radius` pixels.
pub fn compare_within(
    image: &LinearImage,
    predict: impl Fn(u32, u32) -> Option<Vec3>,
    tol: f32,
    radius: i32,
) -> (usize, Vec<(u32, u32, Vec3, Vec3)>) {
    let k = ROBUST_RADIUS as u32;
    let mut compared = 0;
    let mut bad = Vec::new();
    for y in k..image.height - k {
        for x in k..image.width - k {
            let Some((lo, hi)) = envelope_within(&predict, x, y, radius) else { continue };
            compared += 1;
            let got = rgb(image.get(x, y));
            if got.cmplt(lo - tol).any() || got.cmpgt(hi + tol).any() {
                bad.push((x, y, got, predict(x, y).unwrap()));
            }
        }
    }
    (compared, bad)
}

/// Sets `update` on every probe but the `Once` ones (which the budget tests watch).
pub fn set_probe_updates(r: &mut HeadlessRenderer, update: ProbeUpdate) {
    let mut q = r.world_mut().query::<&mut ReflectionProbe>();
    for mut p in q.iter_mut(r.world_mut()) {
        if p.update != ProbeUpdate::Once {
            p.update = update;
        }
    }
}

/// Steps until no pipeline waits for its shaders (`HeadlessRenderer::settle`), then fails the
/// test if any failed to compile: Bevy only logs that and draws nothing with the pipeline.
pub fn settle_shaders(r: &mut HeadlessRenderer, max_frames: u32) {
    if let Err(e) = r.settle_shaders(max_frames) {
        panic!("{e}");
    }
}

/// Steps until pipelines are compiled, with probes paused so that their first capture happens
/// at a known frame.
pub fn warm_up(r: &mut HeadlessRenderer) {
    set_probe_updates(r, ProbeUpdate::Paused);
    settle_shaders(r, 20);
    set_probe_updates(r, ProbeUpdate::EveryFrame);
}

/// Axis-aligned unlit rectangles on the plane `z = -distance`, facing the scene, and the sky
/// (the clear colour) everywhere else: an environment whose radiance in any direction is
/// known exactly.
pub struct Backdrop {
    pub distance: f32,
    /// `(min_xy, max_xy, colour)`.
    pub rects: Vec<(Vec2, Vec2, Vec3)>,
    pub sky: Vec3,
}

impl Backdrop {
    /// Four quadrants of distinct colours, each `half` wide.
    pub fn quadrants(distance: f32, half: f32) -> Self {
        Self {
            distance,
            rects: vec![
                (Vec2::new(-half, 0.0), Vec2::new(0.0, half), Vec3::new(0.9, 0.1, 0.1)),
                (Vec2::new(0.0, 0.0), Vec2::new(half, half), Vec3::new(0.1, 0.8, 0.2)),
                (Vec2::new(-half, -half), Vec2::new(0.0, 0.0), Vec3::new(0.1, 0.2, 0.9)),
                (Vec2::new(0.0, -half), Vec2::new(half, 0.0), Vec3::new(0.9, 0.8, 0.1)),
            ],
            sky: SKY,
        }
    }

    /// Spawns the rectangles and sets the clear colour to the sky.
    pub fn spawn(&self, r: &mut HeadlessRenderer) {
        r.world_mut().insert_resource(ClearColor(Color::linear_rgb(self.sky.x, self.sky.y, self.sky.z)));
        for (min, max, color) in &self.rects {
            let size = *max - *min;
            let center = (*min + *max) / 2.0;
            let m = mesh(r, Rectangle::new(size.x, size.y));
            let c = unlit(r, *color);
            r.world_mut().spawn((m, c, Transform::from_xyz(center.x, center.y, -self.distance)));
        }
    }

    /// Radiance seen from `origin` in direction `dir`.
    pub fn radiance(&self, origin: Vec3, dir: Vec3) -> Vec3 {
        if dir.z < 0.0 {
            let t = (-self.distance - origin.z) / dir.z;
            if t > 0.0 {
                let p = (origin + dir * t).truncate();
                for (min, max, color) in &self.rects {
                    if p.cmpge(*min).all() && p.cmple(*max).all() {
                        return *color;
                    }
                }
            }
        }
        self.sky
    }
}

/// A checker wall of `n × n` tiles of side `tile` on the plane `z = −distance`.
pub fn checker_wall(distance: f32, tile: f32, n: i32) -> Backdrop {
    let mut rects = Vec::new();
    let start = -(n as f32) * tile / 2.0;
    for i in 0..n {
        for k in 0..n {
            let min = Vec2::new(start + i as f32 * tile, start + k as f32 * tile);
            let colour =
                if (i + k) % 2 == 0 { Vec3::new(0.9, 0.85, 0.75) } else { Vec3::new(0.1, 0.2, 0.45) };
            rects.push((min, min + Vec2::splat(tile), colour));
        }
    }
    Backdrop { distance, rects, sky: SKY }
}

/// `material` looking up its cubemap from the centre. The refraction tests use it: a sphere
/// of glass is a lens that magnifies the cubemap's texel blur where rays converge (a search
/// finds the true ray's hit, through that blur), and what they test is the optics.
pub fn centre_lookup(material: RefractiveMaterial) -> RefractiveMaterial {
    RefractiveMaterial { lookup: bevy_prism::optics::CubeLookup::Centre, ..material }
}

/// `material` refracting at its entering surface only, looking up from the centre: the tests
/// of the single-interface formulas (Fresnel at the entry, dispersion of one refraction).
pub fn one_interface(material: RefractiveMaterial) -> RefractiveMaterial {
    RefractiveMaterial { exit: bevy_prism::optics::ExitSurface::None, ..centre_lookup(material) }
}

/// [`predict_sphere`] for a material with [`one_interface`].
pub fn predict_sphere_single<'a>(
    backdrop: &'a Backdrop,
    optics: &'a bevy_prism::optics::SurfaceOptics,
    camera: &'a Transform,
    center: Vec3,
    radius: f32,
) -> impl Fn(u32, u32) -> Option<Vec3> + 'a {
    predict_sphere_through(move |o, d| backdrop.radiance(o, d), optics, camera, center, radius, false)
}

/// Counts texels with a NaN/infinite channel, and texels that are exactly black.
pub fn bad_texels(image: &LinearImage) -> (usize, usize) {
    let black = image.pixels.iter().filter(|p| p.truncate() == Vec3::ZERO).count();
    (image.non_finite_count(), black)
}

/// Predicts the main view of a scene with one refractive sphere (with its own probe at its
/// centre, its material looking up from the centre: [`centre_lookup`]) in front of a
/// backdrop: the material's CPU shading model, light refracted through the sphere (the exit
/// model `Auto` picks for a sphere mesh) and leaving it seeing the environment as the probe
/// centre sees it, and the backdrop seen directly elsewhere.
pub fn predict_sphere(
    backdrop: &Backdrop,
    optics: &bevy_prism::optics::SurfaceOptics,
    camera: &Transform,
    center: Vec3,
    radius: f32,
) -> impl Fn(u32, u32) -> Option<Vec3> {
    predict_sphere_in(move |o, d| backdrop.radiance(o, d), optics, camera, center, radius)
}

/// [`predict_sphere`] for any environment, given as radiance from a point in a direction.
pub fn predict_sphere_in(
    radiance: impl Fn(Vec3, Vec3) -> Vec3,
    optics: &bevy_prism::optics::SurfaceOptics,
    camera: &Transform,
    center: Vec3,
    radius: f32,
) -> impl Fn(u32, u32) -> Option<Vec3> {
    predict_sphere_through(radiance, optics, camera, center, radius, true)
}

/// The sphere's pixels through both interfaces (`exit`) or the entering one only, every ray
/// leaving it looked up from the centre.
fn predict_sphere_through(
    radiance: impl Fn(Vec3, Vec3) -> Vec3,
    optics: &bevy_prism::optics::SurfaceOptics,
    camera: &Transform,
    center: Vec3,
    radius: f32,
    exit: bool,
) -> impl Fn(u32, u32) -> Option<Vec3> {
    let eye = camera.translation;
    move |x, y| {
        let dir = pixel_ray(camera, x, y, VIEW);
        Some(match hit_sphere(eye, dir, center, radius) {
            Some(t) => {
                let p = eye + dir * t;
                let interior = SphereInterior { centre: center, radius };
                let interior = exit.then_some(&interior as &dyn bevy_prism::optics::exit::Interior);
                optics.shade_through(p, dir, p - center, t, interior, &|_, d, _| radiance(center, d))
            }
            None => radiance(eye, dir),
        })
    }
}

/// Spawns a sphere with `material` and its own probe (resolution `probe`) at `center`.
pub fn spawn_refractive_sphere(
    r: &mut HeadlessRenderer,
    center: Vec3,
    radius: f32,
    material: RefractiveMaterial,
    probe: u32,
) -> Entity {
    let m = mesh(r, sphere(radius));
    let mat = refractive(r, material);
    r.world_mut()
        .spawn((
            m,
            mat,
            ReflectionProbe { resolution: probe, ..default() },
            Transform::from_translation(center),
        ))
        .id()
}

/// Asserts that at most `percent` % of the robust pixels differ from the prediction, and that
/// there were enough of them.
#[track_caller]
pub fn assert_matches(
    image: &LinearImage,
    predict: impl Fn(u32, u32) -> Option<Vec3>,
    tol: f32,
    percent: f32,
) {
    let (compared, bad) = compare_robust(image, predict, tol);
    assert!(compared > (image.width * image.height / 2) as usize, "too few robust pixels: {compared}");
    assert!(
        (bad.len() as f32) <= compared as f32 * percent / 100.0,
        "{} of {compared} pixels differ from the prediction by more than {tol}, e.g. {:?}",
        bad.len(),
        &bad[..bad.len().min(6)]
    );
}

/// Saves `image` as `$PRISM_TEST_DUMP/<name>.png` when that variable is set (for looking at
/// what a failing test rendered).
pub fn dump(name: &str, image: &LinearImage) {
    if let Some(dir) = std::env::var_os("PRISM_TEST_DUMP") {
        let path = std::path::Path::new(&dir).join(format!("{name}.png"));
        image.save_png(&path).unwrap();
    }
}

/// [`assert_matches`], and a check that the render shows the effect under test: on the
/// pixels where `without` (the prediction without the effect) lies outside the 1-pixel
/// envelope of `predict` by more than `tol`, the render must lie inside that envelope on at
/// least 90 % of them, and there must be at least `min_sensitive` such pixels. A render that
/// ignored the effect would fail.
#[track_caller]
pub fn assert_matches_effect(
    image: &LinearImage,
    predict: impl Fn(u32, u32) -> Option<Vec3>,
    without: impl Fn(u32, u32) -> Option<Vec3>,
    tol: f32,
    percent: f32,
    min_sensitive: usize,
) {
    assert_matches(image, &predict, tol, percent);
    let (n, wrong) = effect_counts(image, &predict, &without, tol);
    assert!(n >= min_sensitive, "only {n} pixels show the effect");
    assert!(wrong * 10 <= n, "{wrong} of the {n} pixels that show the effect are wrong");
}

/// On the pixels where `without` lies outside the 1-pixel envelope of `predict` by more than
/// `tol` (the pixels that show the effect): how many there are, and how many of them the
/// image gets wrong (outside that envelope too).
pub fn effect_counts(
    image: &LinearImage,
    predict: &impl Fn(u32, u32) -> Option<Vec3>,
    without: &impl Fn(u32, u32) -> Option<Vec3>,
    tol: f32,
) -> (usize, usize) {
    let k = ROBUST_RADIUS as u32;
    let (mut n, mut wrong) = (0, 0);
    for y in k..image.height - k {
        for x in k..image.width - k {
            let (Some((lo, hi)), Some(alt)) = (envelope_within(predict, x, y, 1), without(x, y)) else {
                continue;
            };
            if alt.cmplt(lo - tol).any() || alt.cmpgt(hi + tol).any() {
                n += 1;
                let got = rgb(image.get(x, y));
                wrong += (got.cmplt(lo - tol).any() || got.cmpgt(hi + tol).any()) as usize;
            }
        }
    }
    (n, wrong)
}

/// An `Rgba32Float` image of `w × h` texels, row by row (an equirectangular sky, say).
pub fn rgba32f(w: u32, h: u32, texels: impl IntoIterator<Item = Vec3>) -> Image {
    use bevy::asset::RenderAssetUsages;
    use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};
    let data: Vec<u8> =
        texels.into_iter().flat_map(|c| [c.x, c.y, c.z, 1.0]).flat_map(f32::to_le_bytes).collect();
    Image::new(
        Extent3d { width: w, height: h, depth_or_array_layers: 1 },
        TextureDimension::D2,
        data,
        TextureFormat::Rgba32Float,
        RenderAssetUsages::default(),
    )
}
