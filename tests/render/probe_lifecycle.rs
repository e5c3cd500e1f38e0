//! Probe life cycle: bad settings never panic or break the rest of the scene, and despawned
//! probes give back every view and image.

use bevy::prelude::*;
use bevy::render::render_asset::RenderAssets;
use bevy::render::texture::GpuImage;
use bevy_prism::headless::HeadlessRenderer;
use bevy_prism::prelude::*;
use bevy_prism::probe::{ProbeFaceCamera, ProbeStats};

use crate::common::*;

fn live_views(r: &mut HeadlessRenderer) -> usize {
    r.world_mut().query::<&ProbeFaceCamera>().iter(r.world()).count()
}

fn gpu_images(r: &HeadlessRenderer) -> usize {
    r.render_world().unwrap().resource::<RenderAssets<GpuImage>>().iter().count()
}

/// Spawning and despawning 200 probes returns capture views, images and GPU images to their
/// baseline counts.
#[test]
fn despawned_probes_free_views_and_images() {
    let mut r = renderer();
    // 20 probes render all their faces each frame.
    r.world_mut().insert_resource(CaptureBudget::UNLIMITED);
    spawn_box(&mut r, Vec3::new(2.0, 0.0, 0.0), 1.0, Vec3::X);
    spawn_camera(&mut r, Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO);
    settle_shaders(&mut r, 10);
    let images = r.world().resource::<Assets<Image>>().len();
    let gpu = gpu_images(&r);
    assert_eq!(live_views(&mut r), 0);

    for round in 0..10 {
        let probes: Vec<Entity> = (0..20)
            .map(|i| {
                let p = Vec3::new(i as f32 * 0.1, round as f32 * 0.1, 0.0);
                r.world_mut()
                    .spawn((ReflectionProbe { resolution: 4, ..default() }, Transform::from_translation(p)))
                    .id()
            })
            .collect();
        r.step(2); // built in the first frame, rendering from the second
        assert_eq!(live_views(&mut r), 20 * 6);
        assert_eq!(r.world().resource::<ProbeStats>().faces_rendered, 20 * 6);
        for p in probes {
            r.world_mut().despawn(p);
        }
        r.step(1);
    }
    r.step(3);
    assert!(r.exit_requested().is_none());
    assert_eq!(live_views(&mut r), 0);
    assert_eq!(r.world().resource::<Assets<Image>>().len(), images);
    assert_eq!(gpu_images(&r), gpu);
    assert_eq!(r.world().resource::<ProbeStats>().texture_bytes, 0);
}

/// Bad probes in a live scene: disabled or clamped, no panic, no wgpu validation error, and a
/// good probe next to them still captures correctly.
#[test]
fn bad_probes_do_not_break_the_scene() {
    let mut r = renderer();
    every_face_every_frame(&mut r);
    let red = Vec3::new(1.0, 0.0, 0.0);
    spawn_box(&mut r, Vec3::new(3.0, 0.0, 0.0), 1.0, red);
    let spawn =
        |r: &mut HeadlessRenderer, probe: ReflectionProbe, t: Transform| r.world_mut().spawn((probe, t)).id();
    let zero = spawn(&mut r, ReflectionProbe { resolution: 0, ..default() }, Transform::IDENTITY);
    let npot = spawn(&mut r, ReflectionProbe { resolution: 20, ..default() }, Transform::IDENTITY);
    let planes = spawn(&mut r, ReflectionProbe { near: 5.0, far: 1.0, ..default() }, Transform::IDENTITY);
    let nan = spawn(
        &mut r,
        ReflectionProbe { resolution: 16, ..default() },
        Transform::from_xyz(f32::NAN, 0.0, 0.0),
    );
    let good = spawn(&mut r, ReflectionProbe { resolution: 16, ..default() }, Transform::IDENTITY);
    spawn_camera(&mut r, Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO);
    settle_shaders(&mut r, 10);
    r.step(2);
    assert!(r.exit_requested().is_none(), "a render error ended the app");

    assert!(r.world().get::<ProbeCubemap>(zero).is_none());
    assert!(r.world().get::<ProbeCubemap>(planes).is_none());
    assert_eq!(r.world().get::<ProbeCubemap>(npot).unwrap().resolution, 32);
    // The NaN probe keeps a (black) cubemap but renders no faces.
    let nan_face = r.read_probe_face(nan, 0).unwrap();
    assert_eq!(rgb(nan_face.sample_uv(0.5, 0.5)), Vec3::ZERO);
    let stats = r.world().resource::<ProbeStats>().clone();
    assert_eq!(stats.probes, 3);
    assert_eq!(stats.faces_rendered, 2 * 6, "npot and good render; NaN does not");

    let face = r.read_probe_face(good, 0).unwrap();
    assert!(near(rgb(face.sample_uv(0.5, 0.5)), red, 0.02));

    // Fixing the bad values brings the probes back.
    r.world_mut().get_mut::<ReflectionProbe>(zero).unwrap().resolution = 16;
    r.world_mut().get_mut::<Transform>(nan).unwrap().translation = Vec3::ZERO;
    r.step(2); // a new probe's images reach the GPU one frame after it is spawned
    for probe in [zero, nan] {
        let face = r.read_probe_face(probe, 0).unwrap();
        assert!(near(rgb(face.sample_uv(0.5, 0.5)), red, 0.02));
    }
}
