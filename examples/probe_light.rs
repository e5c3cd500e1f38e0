//! A rough metal sphere with Bevy's own `StandardMaterial`, lit by a probe's live cubemap
//! through a `ProbeLight`: it reflects, blurred by its roughness, the red box and the green
//! box circling it.
//!
//! cargo run --example probe_light
//!
//! `ProbeLight` makes the probe's cubemap a Bevy light probe, which every `StandardMaterial`
//! mesh in its volume (by default a 10 m cube around the probe: here the whole floor too)
//! uses for its reflections and diffuse light. Bevy's GGX filter runs only when the cubemap
//! was re-captured; `StandardMaterial` sees it a frame after a `RefractiveMaterial` would.

use bevy::prelude::*;
use bevy_prism::prelude::*;

fn main() {
    App::new()
        .add_plugins((DefaultPlugins, PrismPlugin::default()))
        .add_systems(Startup, setup)
        .add_systems(Update, circle)
        .run();
}

/// The box that [`circle`] moves.
#[derive(Component)]
pub struct Circling;

pub fn setup(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut standard: ResMut<Assets<StandardMaterial>>,
) {
    commands.spawn((
        Mesh3d(meshes.add(Plane3d::default().mesh().size(10.0, 10.0))),
        MeshMaterial3d(standard.add(StandardMaterial::default())),
    ));
    let cube = meshes.add(Cuboid::new(0.5, 0.5, 0.5));
    commands.spawn((
        Mesh3d(cube.clone()),
        MeshMaterial3d(standard.add(Color::srgb(0.8, 0.1, 0.1))),
        Transform::from_xyz(-1.5, 0.25, -1.5),
    ));
    commands.spawn((
        Mesh3d(cube),
        MeshMaterial3d(standard.add(Color::srgb(0.1, 0.7, 0.2))),
        Transform::from_xyz(1.1, 0.25, 0.0),
        Circling,
    ));

    // The metal sphere carries the probe, so the probe sees the scene from where the sphere
    // is; a probe never captures its own entity, so the sphere does not reflect its inside.
    commands.spawn((
        Mesh3d(meshes.add(Sphere::new(0.5).mesh().uv(96, 48))),
        MeshMaterial3d(standard.add(StandardMaterial {
            base_color: Color::srgb(0.95, 0.93, 0.88),
            metallic: 1.0,
            perceptual_roughness: 0.3,
            ..default()
        })),
        ReflectionProbe::default(),
        ProbeLight::default(),
        Transform::from_xyz(0.0, 0.5, 0.0),
    ));

    commands.spawn((
        DirectionalLight {
            illuminance: light_consts::lux::OVERCAST_DAY,
            shadow_maps_enabled: true,
            ..default()
        },
        Transform::from_xyz(4.0, 8.0, 4.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    commands.spawn((
        Camera3d::default(),
        Transform::from_xyz(0.0, 1.5, 3.6).looking_at(Vec3::new(0.0, 0.5, 0.0), Vec3::Y),
    ));
}

/// Moves the green box round the sphere, once every 8 seconds.
pub fn circle(time: Res<Time>, mut boxes: Query<&mut Transform, With<Circling>>) {
    let angle = std::f32::consts::TAU * time.elapsed_secs() / 8.0;
    for mut transform in &mut boxes {
        *transform = Transform::from_xyz(1.1 * angle.cos(), 0.25, 1.1 * angle.sin())
            .with_rotation(Quat::from_rotation_y(-angle));
    }
}
