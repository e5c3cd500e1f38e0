//! Planar mirrors: a flat mirror reads the camera's mirrored view, not a cubemap.
//!
//! Every pixel is predicted by tracing the scene: the eye's ray meets a box (unlit, its own
//! colour) or the mirror; from the mirror the reflected ray meets a box or the sky (the clear
//! colour), times the mirror's tint. The mirror has no probe, so a pixel that did not read the
//! planar view would be black. A box behind the mirror must not appear (the oblique near plane),
//! a box through it shows only its front half; moving the camera and turning the mirror give
//! the new reflection in the same frame; two cameras each get their own view; a camera behind
//! the mirror renders none.

use bevy::asset::RenderAssetUsages;
use bevy::camera::{Hdr, RenderTarget};
use bevy::core_pipeline::tonemapping::{DebandDither, Tonemapping};
use bevy::prelude::*;
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureUsages};
use bevy_prism::ProbeStats;
use bevy_prism::prelude::*;

use crate::common::*;

const TINT: Vec3 = Vec3::new(0.9, 0.8, 0.7);
const RED: Vec3 = Vec3::new(0.9, 0.1, 0.1);
const GREEN: Vec3 = Vec3::new(0.1, 0.9, 0.1);
const BLUE: Vec3 = Vec3::new(0.1, 0.2, 0.9);
/// Half the side of the square mirror.
const HALF: f32 = 2.5;

/// Axis-aligned unlit boxes: centre, half size, colour.
const BOXES: [(Vec3, f32, Vec3); 3] = [
    // In front of the mirror.
    (Vec3::new(0.5, -0.4, 1.2), 0.3, RED),
    // Behind it: hidden by the mirror, and clipped out of its reflection.
    (Vec3::new(-0.4, 0.5, -1.0), 0.4, GREEN),
    // Through the plane: its front half is seen, and reflected.
    (Vec3::new(-0.9, -0.7, 0.0), 0.35, BLUE),
];

struct Scene {
    camera: Transform,
    mirror: Transform,
}

impl Scene {
    /// The nearest box a ray meets (distance, colour).
    fn boxes(origin: Vec3, dir: Vec3) -> Option<(f32, Vec3)> {
        BOXES
            .iter()
            .filter_map(|(c, h, colour)| {
                hit_oriented_box(origin, dir, *c, Quat::IDENTITY, Vec3::splat(*h))
                    .filter(|t| *t > 1e-4)
                    .map(|t| (t, *colour))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
    }

    /// Where a ray meets the mirror's square (distance), if it does, from the front.
    fn mirror_hit(&self, origin: Vec3, dir: Vec3) -> Option<f32> {
        let n = self.mirror.rotation * Vec3::Z;
        let denom = dir.dot(n);
        if denom >= 0.0 {
            return None;
        }
        let t = (self.mirror.translation - origin).dot(n) / denom;
        let local = self.mirror.rotation.inverse() * (origin + t * dir - self.mirror.translation);
        (t > 0.0 && local.x.abs() <= HALF && local.y.abs() <= HALF).then_some(t)
    }

    fn predict(&self, ray: Vec3) -> Vec3 {
        let eye = self.camera.translation;
        let direct = Self::boxes(eye, ray);
        match self.mirror_hit(eye, ray) {
            Some(t) if direct.is_none_or(|(d, _)| t < d) => {
                let p = eye + t * ray;
                let n = self.mirror.rotation * Vec3::Z;
                let r = ray - 2.0 * ray.dot(n) * n;
                TINT * Self::boxes(p, r).map_or(SKY, |(_, c)| c)
            }
            _ => direct.map_or(SKY, |(_, c)| c),
        }
    }

    fn predict_pixel(&self, x: u32, y: u32) -> Vec3 {
        self.predict(view_ray(self.camera.rotation, FOV, VIEW, VIEW, x, y))
    }
}

fn camera_at(eye: Vec3) -> Transform {
    Transform::from_translation(eye).looking_at(Vec3::new(0.0, 0.0, 0.0), Vec3::Y)
}

fn spawn_scene(r: &mut bevy_prism::headless::HeadlessRenderer, mirror: Transform) -> Entity {
    for (c, h, colour) in BOXES {
        spawn_box(r, c, 2.0 * h, colour);
    }
    let (m, mat) = (
        mesh(r, Rectangle::new(2.0 * HALF, 2.0 * HALF)),
        refractive(
            r,
            RefractiveMaterial {
                tint: Color::linear_rgb(TINT.x, TINT.y, TINT.z),
                ..RefractiveMaterial::mirror()
            },
        ),
    );
    r.world_mut().spawn((m, mat, mirror)).id()
}

fn planar_views(r: &mut bevy_prism::headless::HeadlessRenderer) -> (u32, usize) {
    let stats = r.world().resource::<ProbeStats>().planar_views;
    let mut q = r.world_mut().query::<(&PlanarViewCamera, &Camera)>();
    let active = q.iter(r.world()).filter(|(_, c)| c.is_active).count();
    (stats, active)
}

fn check(image: &bevy_prism::headless::LinearImage, scene: &Scene, name: &str) {
    dump(name, image);
    let (compared, bad) = compare_robust(image, |x, y| Some(scene.predict_pixel(x, y)), 0.02);
    assert!(compared > 8000, "{compared}");
    assert!(
        bad.len() <= 4,
        "{name}: {} of {compared} pixels differ from the mirrored geometry: {:?}",
        bad.len(),
        &bad[..bad.len().min(8)]
    );
    // The reflected red box is there, and nothing green: the box behind the mirror is hidden
    // by it and clipped out of the reflection.
    let reflected_red = TINT * RED;
    let (mut red, mut green) = (0, 0);
    for y in 0..image.height {
        for x in 0..image.width {
            let got = rgb(image.get(x, y));
            red += near(got, reflected_red, 0.02) as u32;
            green += (near(got, GREEN, 0.05) || near(got, TINT * GREEN, 0.05)) as u32;
        }
    }
    assert!(red > 30, "{name}: the red box's reflection covers {red} pixels");
    assert_eq!(green, 0, "{name}: the box behind the mirror shows in {green} pixels");
}

#[test]
fn a_planar_mirror_shows_the_mirrored_scene_in_the_same_frame_and_clips_what_is_behind_it() {
    let mut r = renderer();
    let mut scene = Scene { camera: camera_at(Vec3::new(0.6, 0.4, 4.0)), mirror: Transform::IDENTITY };
    let mirror = spawn_scene(&mut r, scene.mirror);
    let main_camera = r.main_camera();
    let camera = r
        .world_mut()
        .spawn((
            main_camera,
            Projection::Perspective(PerspectiveProjection { fov: FOV, ..default() }),
            scene.camera,
        ))
        .id();
    settle_shaders(&mut r, 60);
    check(&r.read_main_view().unwrap(), &scene, "planar_mirror");
    assert_eq!(planar_views(&mut r), (1, 1));

    // The camera moves and the mirror turns: the next frame shows the new reflection.
    scene.camera = camera_at(Vec3::new(-0.8, 0.9, 3.6));
    scene.mirror = Transform::from_rotation(Quat::from_euler(EulerRot::YXZ, 0.25, -0.15, 0.0));
    *r.world_mut().get_mut::<Transform>(camera).unwrap() = scene.camera;
    *r.world_mut().get_mut::<Transform>(mirror).unwrap() = scene.mirror;
    r.step(1);
    check(&r.read_main_view().unwrap(), &scene, "planar_mirror_moved");

    // A camera behind the mirror renders no planar view.
    *r.world_mut().get_mut::<Transform>(camera).unwrap() = camera_at(Vec3::new(0.3, 0.2, -4.0));
    r.step(2);
    assert_eq!(planar_views(&mut r), (0, 0));
}

#[test]
fn two_cameras_get_one_planar_view_each() {
    let mut r = renderer();
    let scenes = [
        Scene { camera: camera_at(Vec3::new(0.6, 0.4, 4.0)), mirror: Transform::IDENTITY },
        Scene { camera: camera_at(Vec3::new(-1.2, -0.3, 3.5)), mirror: Transform::IDENTITY },
    ];
    spawn_scene(&mut r, Transform::IDENTITY);
    let projection = Projection::Perspective(PerspectiveProjection { fov: FOV, ..default() });
    let main_camera = r.main_camera();
    r.world_mut().spawn((main_camera, projection.clone(), scenes[0].camera));
    let mut target = Image::new_uninit(
        Extent3d { width: VIEW, height: VIEW, depth_or_array_layers: 1 },
        TextureDimension::D2,
        bevy_prism::headless::MAIN_VIEW_FORMAT,
        RenderAssetUsages::default(),
    );
    target.texture_descriptor.usage |= TextureUsages::RENDER_ATTACHMENT;
    let second = r.world_mut().resource_mut::<Assets<Image>>().add(target);
    r.world_mut().spawn((
        Camera3d::default(),
        Camera { order: 1, ..default() },
        RenderTarget::Image(second.clone().into()),
        Hdr,
        Msaa::Off,
        Tonemapping::None,
        DebandDither::Disabled,
        projection,
        scenes[1].camera,
    ));
    settle_shaders(&mut r, 60);
    assert_eq!(planar_views(&mut r), (2, 2));
    check(&r.read_main_view().unwrap(), &scenes[0], "planar_first_camera");
    check(&r.read_image(&second).unwrap().remove(0), &scenes[1], "planar_second_camera");
}

/// Two flat mirrors facing each other across a box, no probes, the camera between them: nested
/// planar views (and, past `MAX_PLANAR_DEPTH`, each mirror's own first view) over 200 frames
/// stay finite, never brighter than the brightest thing in the scene, and show no black.
#[test]
fn two_facing_planar_mirrors_stay_bounded() {
    let mut r = renderer();
    spawn_box(&mut r, Vec3::new(0.0, 0.0, 0.0), 0.5, RED);
    let square = mesh(&mut r, Rectangle::new(3.0, 3.0));
    let tint = Color::linear_rgb(TINT.x, TINT.y, TINT.z);
    let mirror = refractive(&mut r, RefractiveMaterial { tint, ..RefractiveMaterial::mirror() });
    for x in [-1.5f32, 1.5] {
        let facing = Quat::from_rotation_y(-x.signum() * core::f32::consts::FRAC_PI_2);
        r.world_mut().spawn((
            square.clone(),
            mirror.clone(),
            Transform::from_xyz(x, 0.0, 0.0).with_rotation(facing),
        ));
    }
    // Between the mirrors, looking at the left one: its view sees the right one.
    let eye = Vec3::new(0.5, 0.3, 0.8);
    let main_camera = r.main_camera();
    r.world_mut().spawn((
        main_camera,
        Projection::Perspective(PerspectiveProjection { fov: FOV, ..default() }),
        Transform::from_translation(eye).looking_at(Vec3::new(-1.5, 0.0, 0.0), Vec3::Y),
    ));
    settle_shaders(&mut r, 60);
    // The left mirror's view of the camera, and the right mirror's view of that view (the
    // camera does not see the right one); deeper, each mirror shows its first view.
    assert_eq!(planar_views(&mut r).0, 2);
    let brightest = RED.max_element().max(SKY.max_element()) + 1e-3;
    for frame in 0..200 {
        r.step(1);
        if frame % 50 == 49 {
            let view = r.read_main_view().unwrap();
            dump("planar_facing", &view);
            assert_eq!(bad_texels(&view), (0, 0), "frame {frame}: NaN/Inf or black texels");
            let max = view.pixels.iter().map(|p| p.truncate().max_element()).fold(0.0, f32::max);
            assert!(max <= brightest, "frame {frame}: {max} exceeds the scene's radiance");
        }
    }
}

/// A mirror sphere and a flat mirror, each with its probe: the flat mirror shows the sphere
/// (drawn in its planar view from the sphere's cubemap) and the sphere shows the flat mirror
/// (drawn in the sphere's captures from the flat mirror's cubemap). Pixels are traced through
/// both mirrors to the red box or the sky.
#[test]
fn a_sphere_mirror_and_a_flat_mirror_show_each_other() {
    const BALL: Vec3 = Vec3::new(0.0, 0.0, 0.2);
    const RADIUS: f32 = 0.4;
    const BOX: Vec3 = Vec3::new(-1.1, -0.2, 1.0);
    let mut r = renderer();
    every_face_every_frame(&mut r);
    let square = mesh(&mut r, Rectangle::new(4.0, 4.0));
    let tint = Color::linear_rgb(TINT.x, TINT.y, TINT.z);
    let flat = refractive(&mut r, RefractiveMaterial { tint, ..RefractiveMaterial::mirror() });
    r.world_mut().spawn((
        square,
        flat,
        ReflectionProbe { resolution: 64, ..default() },
        Transform::from_xyz(0.0, 0.0, -1.0),
    ));
    spawn_box(&mut r, BOX, 0.6, RED);
    spawn_refractive_sphere(&mut r, BALL, RADIUS, RefractiveMaterial::mirror(), 64);
    // From the side: the sphere's far half reflects the flat mirror, which shows the sphere.
    let camera = spawn_camera(&mut r, Vec3::new(2.5, 0.4, 0.6), Vec3::new(0.0, 0.0, -0.9));
    settle_shaders(&mut r, 60);
    r.step(6);
    let view = r.read_main_view().unwrap();
    dump("planar_and_sphere", &view);
    assert_eq!(view.non_finite_count(), 0);

    // What a ray sees, and through which mirrors ('f' flat, 's' sphere), up to three.
    fn trace(o: Vec3, d: Vec3, path: &mut String) -> Option<Vec3> {
        if path.len() > 3 {
            return None;
        }
        let boxed = hit_oriented_box(o, d, BOX, Quat::IDENTITY, Vec3::splat(0.3)).filter(|t| *t > 1e-4);
        let ball = hit_sphere(o, d, BALL, RADIUS).filter(|t| *t > 1e-4);
        let flat = (d.z < 0.0).then(|| (-1.0 - o.z) / d.z).filter(|t| {
            let p = o + *t * d;
            *t > 1e-4 && p.x.abs() <= 2.0 && p.y.abs() <= 2.0
        });
        let nearest = [boxed, ball, flat].into_iter().flatten().fold(f32::INFINITY, f32::min);
        if nearest == f32::INFINITY {
            return Some(SKY);
        }
        if Some(nearest) == boxed {
            return Some(RED);
        }
        let p = o + nearest * d;
        let (n, weight) =
            if Some(nearest) == ball { ((p - BALL).normalize(), Vec3::ONE) } else { (Vec3::Z, TINT) };
        path.push(if Some(nearest) == ball { 's' } else { 'f' });
        Some(weight * trace(p, d - 2.0 * d.dot(n) * n, path)?)
    }
    let predict = |x: u32, y: u32, want: &str| {
        let mut path = String::new();
        let c = trace(camera.translation, pixel_ray(&camera, x, y, VIEW), &mut path)?;
        (path == want).then_some(c)
    };
    for (want, what) in [("fs", "the sphere in the flat mirror"), ("sf", "the flat mirror in the sphere")] {
        // One pixel of displacement: the regions are thin rings.
        let (compared, bad) = compare_within(&view, |x, y| predict(x, y, want), 0.05, 1);
        assert!(compared > 40, "{what}: {compared} pixels");
        assert!(
            bad.len() * 10 <= compared,
            "{what}: {} of {compared} pixels differ: {:?}",
            bad.len(),
            &bad[..bad.len().min(6)]
        );
    }
}

/// A mirror sphere forced to planar views keeps its cubemap (with a warning naming it): no
/// planar view, and its reflection of the red box where the cubemap lookup puts it.
#[test]
fn a_curved_mirror_forced_to_planar_keeps_its_cubemap() {
    let mut r = renderer();
    spawn_box(&mut r, Vec3::new(0.0, 0.0, 2.2), 0.8, RED);
    let ball = spawn_refractive_sphere(&mut r, Vec3::ZERO, 0.5, RefractiveMaterial::mirror(), 32);
    r.world_mut().entity_mut(ball).insert(PlanarReflection { mode: PlanarMode::Always, ..default() });
    let camera = spawn_camera(&mut r, Vec3::new(0.0, 0.0, 4.0), Vec3::ZERO);
    settle_shaders(&mut r, 60);
    r.step(3);
    assert_eq!(planar_views(&mut r), (0, 0));
    let view = r.read_main_view().unwrap();
    // The sphere's centre reflects straight back, at the red box (between it and the camera).
    let px = project(&camera, FOV, VIEW, VIEW, Vec3::new(0.0, 0.0, 0.5));
    let got = rgb(view.get(px.x as u32, px.y as u32));
    assert!(near(got, RED, 0.05), "the forced sphere shows {got} at its centre, not the box");
}
