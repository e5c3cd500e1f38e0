//! A glTF scene made in Blender (a glass ball, a chrome ball, two boxes, a floor and a sun),
//! loaded as it is: its glass material becomes a `RefractiveMaterial`, its chrome one a live
//! mirror (`GltfMaterials::mirrors`), and both get automatic probes. No probe, material or light
//! is spawned here; only the camera, which slowly circles the scene.
//!
//! cargo run --example glass_scene
//!
//! The file is `assets/models/glass_scene.glb`, made by `scripts/blender/glass_scene.py`.

use bevy::prelude::*;
use bevy_prism::prelude::*;

/// What the camera looks at and circles.
const TARGET: Vec3 = Vec3::new(0.0, 0.4, 0.0);

fn main() {
    App::new()
        .add_plugins((DefaultPlugins, plugin()))
        .add_systems(Startup, setup)
        .add_systems(Update, orbit)
        .run();
}

/// The plugin, with glTF metals turned into mirrors (glass converts by default).
pub fn plugin() -> PrismPlugin {
    PrismPlugin { gltf: GltfMaterials { mirrors: true, ..default() }, ..default() }
}

/// Marks the camera that [`orbit`] moves (the probes' capture cameras are `Camera3d`s too).
#[derive(Component)]
pub struct Orbit;

pub fn setup(mut commands: Commands, assets: Res<AssetServer>) {
    commands
        .spawn(WorldAssetRoot(assets.load(GltfAssetLabel::Scene(0).from_asset("models/glass_scene.glb"))));
    commands.spawn((
        Camera3d::default(),
        Orbit,
        Transform::from_xyz(0.0, 1.4, 3.4).looking_at(TARGET, Vec3::Y),
    ));
}

/// Circles the camera about [`TARGET`], once every 40 seconds.
pub fn orbit(time: Res<Time>, mut cameras: Query<&mut Transform, With<Orbit>>) {
    let angle = time.elapsed_secs() * std::f32::consts::TAU / 40.0;
    for mut transform in &mut cameras {
        *transform =
            Transform::from_xyz(3.4 * angle.sin(), 1.4, 3.4 * angle.cos()).looking_at(TARGET, Vec3::Y);
    }
}
