//! Scene helpers and pixel predictions shared by the render tests.

use bevy::prelude::*;
use bevy_prism::headless::{HeadlessRenderer, LinearImage};
use bevy_prism::prelude::*;

/// Background of every test scene (linear RGB), distinct from every object colour.
pub const SKY: Vec3 = Vec3::new(0.2, 0.4, 0.8);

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

/// World-space ray direction through the centre of pixel `(x, y)` of a square view.
pub fn pixel_ray(camera: &Transform, x: u32, y: u32, size: u32) -> Vec3 {
    let t = (FOV / 2.0).tan();
    let ndc_x = (x as f32 + 0.5) / size as f32 * 2.0 - 1.0;
    let ndc_y = 1.0 - (y as f32 + 0.5) / size as f32 * 2.0;
    (camera.forward() * 1.0 + camera.right() * (ndc_x * t) + camera.up() * (ndc_y * t)).normalize()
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

/// Whether a ray hits an axis-aligned box (slab test).
pub fn hit_box(origin: Vec3, dir: Vec3, center: Vec3, half: f32) -> bool {
    let inv = dir.recip();
    let t0 = (center - Vec3::splat(half) - origin) * inv;
    let t1 = (center + Vec3::splat(half) - origin) * inv;
    let near = t0.min(t1).max_element();
    let far = t0.max(t1).min_element();
    far >= near.max(0.0)
}

pub fn rgb(p: Vec4) -> Vec3 {
    p.truncate()
}

/// Whether `got` is within `tol` of `want` in every channel.
pub fn near(got: Vec3, want: Vec3, tol: f32) -> bool {
    (got - want).abs().max_element() <= tol
}

/// Compares predicted colours with an image on every pixel whose prediction is robust (the
/// pixel and its 8 neighbours agree); returns (robust pixels compared, mismatches).
pub fn compare_robust(
    image: &LinearImage,
    predict: impl Fn(u32, u32) -> Option<Vec3>,
    tol: f32,
) -> (usize, Vec<(u32, u32, Vec3, Vec3)>) {
    let (w, h) = (image.width, image.height);
    let mut compared = 0;
    let mut bad = Vec::new();
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let Some(want) = predict(x, y) else { continue };
            let robust = (-1i32..=1).all(|dy| {
                (-1i32..=1).all(|dx| {
                    predict((x as i32 + dx) as u32, (y as i32 + dy) as u32)
                        .is_some_and(|p| near(p, want, 1e-6))
                })
            });
            if !robust {
                continue;
            }
            compared += 1;
            let got = rgb(image.get(x, y));
            if !near(got, want, tol) {
                bad.push((x, y, got, want));
            }
        }
    }
    (compared, bad)
}

/// Sets `update` on every probe.
pub fn set_probe_updates(r: &mut HeadlessRenderer, update: ProbeUpdate) {
    let mut q = r.world_mut().query::<&mut ReflectionProbe>();
    for mut p in q.iter_mut(r.world_mut()) {
        p.update = update;
    }
}

/// Steps until pipelines are compiled, with probes paused so that their first capture happens
/// at a known frame.
pub fn warm_up(r: &mut HeadlessRenderer) {
    set_probe_updates(r, ProbeUpdate::Paused);
    r.settle(20);
    set_probe_updates(r, ProbeUpdate::EveryFrame);
}
