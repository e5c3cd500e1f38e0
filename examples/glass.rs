//! A glass ball and a block of water, each with its own probe, inside a ring of coloured
//! boxes, while the camera slowly circles them: whatever lies behind is refracted, upside down
//! through the ball, shifted through the block.
//!
//! cargo run --example glass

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
    commands.spawn((
        Mesh3d(meshes.add(Plane3d::default().mesh().size(10.0, 10.0))),
        MeshMaterial3d(standard.add(StandardMaterial::default())),
    ));
    // Low coloured boxes all around, so something stands behind the glass from every side
    // (low enough for the camera to look over them).
    let block = meshes.add(Cuboid::new(0.6, 0.6, 0.6));
    let colours = [(0.8, 0.1, 0.1), (0.1, 0.7, 0.2), (0.1, 0.3, 0.9), (0.9, 0.8, 0.1)];
    for (i, (r, g, b)) in colours.into_iter().enumerate() {
        let angle = std::f32::consts::FRAC_PI_4 + i as f32 * std::f32::consts::FRAC_PI_2;
        commands.spawn((
            Mesh3d(block.clone()),
            MeshMaterial3d(standard.add(Color::srgb(r, g, b))),
            Transform::from_xyz(2.2 * angle.sin(), 0.3, 2.2 * angle.cos()),
        ));
    }

    // Each refractive object carries its own probe: refraction is looked up in the cubemap
    // captured from where the object stands.
    commands.spawn((
        Mesh3d(meshes.add(Sphere::new(0.5).mesh().uv(96, 48))),
        MeshMaterial3d(prism.add(RefractiveMaterial::glass())),
        ReflectionProbe::default(),
        Transform::from_xyz(-0.7, 0.5, 0.0),
    ));
    commands.spawn((
        Mesh3d(meshes.add(Cuboid::new(0.8, 0.8, 0.8))),
        MeshMaterial3d(prism.add(RefractiveMaterial::water())),
        ReflectionProbe::default(),
        Transform::from_xyz(0.7, 0.4, 0.0).with_rotation(Quat::from_rotation_y(0.5)),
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
