//! A small built-in scene shared by the examples: a checker floor, coloured boxes, a mirror
//! sphere and a glass sphere, each with its own probe.

use super::checker;
use bevy::prelude::*;
use bevy_prism::prelude::*;

/// Background colour of the scene (linear).
pub const SKY: Color = Color::linear_rgb(0.35, 0.55, 0.9);

/// Spawns the scene (without a camera). `probe_resolution` is the face size of every probe;
/// `probes` = false spawns the same objects with no probes (for baselines).
pub fn spawn(world: &mut World, probe_resolution: u32, probes: bool) {
    world.insert_resource(ClearColor(SKY));
    world.insert_resource(GlobalAmbientLight::NONE);
    let floor_tex = checker::checker(&mut world.resource_mut::<Assets<Image>>(), 230, 40);
    let (floor_mesh, sphere, cube) = {
        let mut meshes = world.resource_mut::<Assets<Mesh>>();
        (
            meshes.add(Plane3d::default().mesh().size(12.0, 12.0)),
            meshes.add(Sphere::new(0.6).mesh().uv(64, 32)),
            meshes.add(Cuboid::from_length(0.7)),
        )
    };
    let mut standard = world.resource_mut::<Assets<StandardMaterial>>();
    let floor = standard.add(StandardMaterial {
        base_color_texture: Some(floor_tex),
        unlit: true,
        uv_transform: bevy::math::Affine2::from_scale(Vec2::splat(6.0)),
        ..default()
    });
    let colors = [
        Color::linear_rgb(0.9, 0.1, 0.1),
        Color::linear_rgb(0.1, 0.8, 0.2),
        Color::linear_rgb(1.0, 0.7, 0.1),
        Color::linear_rgb(0.6, 0.1, 0.9),
    ];
    let box_materials: Vec<_> = colors
        .iter()
        .map(|c| standard.add(StandardMaterial { base_color: *c, unlit: true, ..default() }))
        .collect();
    let mut refractive = world.resource_mut::<Assets<RefractiveMaterial>>();
    let mirror = refractive.add(RefractiveMaterial::mirror());
    let glass = refractive.add(RefractiveMaterial::glass());

    world.spawn((Mesh3d(floor_mesh), MeshMaterial3d(floor), Transform::default()));
    // Around the spheres, none between them and the camera (which looks from +Z).
    for (a, m) in [-0.4f32, -1.6, -2.7, 2.5].into_iter().zip(box_materials) {
        world.spawn((
            Mesh3d(cube.clone()),
            MeshMaterial3d(m),
            Transform::from_xyz(2.2 * a.cos(), 0.35, 2.2 * a.sin()).with_rotation(Quat::from_rotation_y(a)),
        ));
    }
    let probe = ReflectionProbe { resolution: probe_resolution, ..default() };
    for (x, material) in [(-0.8, mirror), (0.8, glass)] {
        let mut e =
            world.spawn((Mesh3d(sphere.clone()), MeshMaterial3d(material), Transform::from_xyz(x, 0.6, 0.0)));
        if probes {
            e.insert(probe.clone());
        }
    }
}

/// Where the examples' camera looks from.
pub fn camera_transform() -> Transform {
    Transform::from_xyz(0.0, 1.6, 4.2).looking_at(Vec3::new(0.0, 0.5, 0.0), Vec3::Y)
}
