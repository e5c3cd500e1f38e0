//! Probe life cycle: bad settings never panic or break the rest of the scene, and despawned
//! probes give back every view and image.
//!
//! What the tests check: bad probe settings (disabled or clamped, no panic, a good probe beside
//! them still captures); 200 probes spawned and despawned with views and images returning to
//! baseline; an edit of a material shared by two balls of different probes shows on both; a
//! material with a cubemap of your own shared by a ball under a probe and one under none keeps
//! that cubemap on the second, in either spawn order.

use bevy::prelude::*;
use bevy::render::render_asset::RenderAssets;
use bevy::render::texture::GpuImage;
use bevy_prism::headless::HeadlessRenderer;
use bevy_prism::prelude::*;
use bevy_prism::{ProbeFaceCamera, ProbeStats};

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

/// One material shared by two glass balls, each with its own probe (so the second gets a
/// copy bound to its probe): an edit of the material (`base_color_mix` 1, a red base
/// colour) shows on both balls, not only on the one that kept the original (as before
/// 2026-12-21), and each ball still samples its own probe.
#[test]
fn edits_of_a_shared_material_reach_every_entity() {
    let mut r = renderer();
    let m = mesh(&mut r, sphere(0.4));
    let handle = r.world_mut().resource_mut::<Assets<RefractiveMaterial>>().add(RefractiveMaterial::glass());
    let centres = [Vec3::new(-0.6, 0.0, 0.0), Vec3::new(0.6, 0.0, 0.0)];
    let balls: Vec<Entity> = centres
        .iter()
        .map(|c| {
            let probe = ReflectionProbe { resolution: 16, ..default() };
            let bundle = (m.clone(), MeshMaterial3d(handle.clone()), probe, Transform::from_translation(*c));
            r.world_mut().spawn(bundle).id()
        })
        .collect();
    let eye = Vec3::new(0.0, 0.0, 3.0);
    let camera = spawn_camera(&mut r, eye, Vec3::ZERO);
    settle_shaders(&mut r, 20);
    r.step(2);
    let slots: Vec<Option<u32>> = balls
        .iter()
        .map(|&b| {
            let h = r.world().get::<MeshMaterial3d<RefractiveMaterial>>(b).unwrap();
            r.world().resource::<Assets<RefractiveMaterial>>().get(h).unwrap().binding.probe_slot
        })
        .collect();
    assert!(slots[0].is_some() && slots[1].is_some() && slots[0] != slots[1], "own probes: {slots:?}");

    let red = Vec3::new(0.9, 0.1, 0.1);
    {
        let mut materials = r.world_mut().resource_mut::<Assets<RefractiveMaterial>>();
        let mut material = materials.get_mut(&handle).unwrap();
        material.base_color = Color::linear_rgb(red.x, red.y, red.z);
        material.base_color_mix = 1.0;
    }
    settle_shaders(&mut r, 20);
    r.step(3);
    let view = r.read_main_view().unwrap();
    for centre in centres {
        let pixels: Vec<Vec3> = (0..VIEW * VIEW)
            .filter(|i| hit_sphere(eye, pixel_ray(&camera, i % VIEW, i / VIEW, VIEW), centre, 0.3).is_some())
            .map(|i| rgb(view.get(i % VIEW, i / VIEW)))
            .collect();
        assert!(pixels.len() > 20, "{} pixels", pixels.len());
        let off = pixels.iter().filter(|p| !near(**p, red, 0.02)).count();
        assert_eq!(off, 0, "ball at {centre}: {off} of {} pixels not the edited base colour", pixels.len());
    }
}

/// One material with a cubemap of your own (one colour), shared by a glass ball under a probe
/// and one under none, spawned in either order: the ball without a probe shows your cubemap's
/// colour (a uniform environment through clear glass), whichever entity the plugin bound
/// first (before 2026-12-21 its copy could be cloned from the probe-bound material, and
/// then it showed black or the other ball's probe).
#[test]
fn a_shared_material_keeps_your_cubemap_where_there_is_no_probe() {
    let colour = Vec3::new(0.6, 0.3, 0.1);
    for probe_first in [true, false] {
        let mut r = renderer();
        let cube = r.world_mut().resource_mut::<Assets<Image>>().add(solid_cube(&[colour; 6], 8));
        let material = RefractiveMaterial {
            environment: Some(cube),
            abbe: f32::INFINITY,
            ..RefractiveMaterial::glass()
        };
        let handle = refractive(&mut r, material);
        let m = mesh(&mut r, sphere(0.4));
        let (with_probe, without) = (Vec3::new(-0.6, 0.0, 0.0), Vec3::new(0.6, 0.0, 0.0));
        // Spawned whole, so that the first entity's archetype (and the plugin's pass) comes first.
        let spawn = |r: &mut HeadlessRenderer, probe: bool| {
            let common = (m.clone(), handle.clone());
            if probe {
                let probe = ReflectionProbe { resolution: 16, ..default() };
                r.world_mut().spawn((common, probe, Transform::from_translation(with_probe)));
            } else {
                r.world_mut().spawn((common, Transform::from_translation(without)));
            }
        };
        spawn(&mut r, probe_first);
        spawn(&mut r, !probe_first);
        let eye = Vec3::new(0.0, 0.0, 3.0);
        let camera = spawn_camera(&mut r, eye, Vec3::ZERO);
        settle_shaders(&mut r, 20);
        r.step(3);
        let view = r.read_main_view().unwrap();
        let pixels: Vec<Vec3> = (0..VIEW * VIEW)
            .filter(|i| hit_sphere(eye, pixel_ray(&camera, i % VIEW, i / VIEW, VIEW), without, 0.2).is_some())
            .map(|i| rgb(view.get(i % VIEW, i / VIEW)))
            .collect();
        let mean = pixels.iter().sum::<Vec3>() / pixels.len().max(1) as f32;
        assert!(
            pixels.len() > 20 && near(mean, colour, 0.03),
            "probe first {probe_first}: the ball without a probe shows {mean}"
        );
    }
}
