//! A mirror ball on a lit floor beside a red box and a blue cylinder, while the camera slowly
//! circles it: the reflection is the live scene, seen from the ball, so it follows the camera.
//!
//! cargo run --example mirror

use bevy::prelude::*;
use bevy_prism::prelude::*;

/// What the camera looks at and circles.
const TARGET: Vec3 = Vec3::new(0.0, 0.5, 0.0);

fn main() {
    App::new()
        .add_plugins((DefaultPlugins, PrismPlugin::default()))
        .add_systems(Startup, setup)
        .add_systems(Update, orbit)
        .run();
}

/// Marks the camera that [`orbit`] moves. A probe's six capture cameras are `Camera3d`s too,
/// so a query for "the camera" must name yours, not `With<Camera3d>`.
#[derive(Component)]
pub struct Orbit;

pub fn setup(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut standard: ResMut<Assets<StandardMaterial>>,
    mut prism: ResMut<Assets<RefractiveMaterial>>,
) {
    // A lit floor and two coloured objects for the ball to reflect.
    commands.spawn((
        Mesh3d(meshes.add(Plane3d::default().mesh().size(10.0, 10.0))),
        MeshMaterial3d(standard.add(StandardMaterial::default())),
    ));
    commands.spawn((
        Mesh3d(meshes.add(Cuboid::new(1.0, 1.0, 1.0))),
        MeshMaterial3d(standard.add(Color::srgb(0.8, 0.1, 0.1))),
        Transform::from_xyz(0.0, 0.5, -1.5),
    ));
    commands.spawn((
        Mesh3d(meshes.add(Cylinder::new(0.3, 1.0))),
        MeshMaterial3d(standard.add(Color::srgb(0.1, 0.3, 0.9))),
        Transform::from_xyz(1.3, 0.5, 0.6),
    ));

    // The mirror ball. Its probe renders the scene around it into a cubemap every frame,
    // and the material on the same entity samples that cubemap.
    commands.spawn((
        Mesh3d(meshes.add(Sphere::new(0.5).mesh().uv(96, 48))),
        MeshMaterial3d(prism.add(RefractiveMaterial::mirror())),
        ReflectionProbe::default(),
        Transform::from_translation(TARGET),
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
        Orbit,
        Transform::from_xyz(0.0, 1.5, 3.6).looking_at(TARGET, Vec3::Y),
    ));
}

/// Circles the camera about [`TARGET`], once every 40 seconds.
pub fn orbit(time: Res<Time>, mut cameras: Query<&mut Transform, With<Orbit>>) {
    let angle = std::f32::consts::TAU * time.elapsed_secs() / 40.0;
    for mut transform in &mut cameras {
        *transform =
            Transform::from_xyz(3.6 * angle.sin(), 1.5, 3.6 * angle.cos()).looking_at(TARGET, Vec3::Y);
    }
}
