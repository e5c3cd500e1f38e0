//! A wall mirror behind a red box and a blue cylinder on a lit floor, while the camera slowly
//! swings in front of it. The mirror is a flat `Rectangle` with `RefractiveMaterial::mirror()`
//! and no probe: flat mirrors get a planar view, the camera mirrored in their plane, so the
//! reflection is exact and follows the camera in the same frame.
//!
//! cargo run --example planar_mirror

use bevy::prelude::*;
use bevy_prism::prelude::*;

/// What the camera looks at.
const TARGET: Vec3 = Vec3::new(0.0, 0.7, -0.5);

fn main() {
    App::new()
        .add_plugins((DefaultPlugins, PrismPlugin::default()))
        .add_systems(Startup, setup)
        .add_systems(Update, swing)
        .run();
}

/// Marks the camera that [`swing`] moves. Planar views are `Camera3d`s too (as a probe's
/// capture cameras are), so a query for "the camera" must name yours, not `With<Camera3d>`.
#[derive(Component)]
pub struct Swing;

pub fn setup(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut standard: ResMut<Assets<StandardMaterial>>,
    mut prism: ResMut<Assets<RefractiveMaterial>>,
) {
    // A lit floor and two coloured objects in front of the mirror.
    commands.spawn((
        Mesh3d(meshes.add(Plane3d::default().mesh().size(10.0, 10.0))),
        MeshMaterial3d(standard.add(StandardMaterial::default())),
    ));
    commands.spawn((
        Mesh3d(meshes.add(Cuboid::new(0.6, 0.6, 0.6))),
        MeshMaterial3d(standard.add(Color::srgb(0.8, 0.1, 0.1))),
        Transform::from_xyz(-0.6, 0.3, 0.2).with_rotation(Quat::from_rotation_y(0.4)),
    ));
    commands.spawn((
        Mesh3d(meshes.add(Cylinder::new(0.25, 1.0))),
        MeshMaterial3d(standard.add(Color::srgb(0.1, 0.3, 0.9))),
        Transform::from_xyz(0.7, 0.5, -0.3),
    ));

    // The wall mirror, facing +Z (towards the camera). A slightly tinted silver.
    commands.spawn((
        Mesh3d(meshes.add(Rectangle::new(3.0, 1.6))),
        MeshMaterial3d(
            prism.add(RefractiveMaterial {
                tint: Color::srgb(0.95, 0.95, 0.92),
                ..RefractiveMaterial::mirror()
            }),
        ),
        Transform::from_xyz(0.0, 0.9, -1.2),
    ));

    commands.spawn((
        DirectionalLight {
            illuminance: light_consts::lux::OVERCAST_DAY,
            shadow_maps_enabled: true,
            ..default()
        },
        Transform::from_xyz(3.0, 6.0, 4.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    commands.spawn((
        Camera3d::default(),
        Swing,
        Transform::from_xyz(0.0, 1.4, 3.4).looking_at(TARGET, Vec3::Y),
    ));
}

/// Swings the camera from side to side in front of the mirror, once every 20 seconds.
pub fn swing(time: Res<Time>, mut cameras: Query<&mut Transform, With<Swing>>) {
    let x = 1.8 * (std::f32::consts::TAU * time.elapsed_secs() / 20.0).sin();
    for mut transform in &mut cameras {
        *transform = Transform::from_xyz(x, 1.4, 3.4).looking_at(TARGET, Vec3::Y);
    }
}
