//! Bakes a probe to a KTX2 file with `BakeProbe`, then loads the file back with `BakedCubemap`
//! on a second mirror ball: it keeps showing the red box where it was at the bake, while the
//! live mirror ball beside it follows the box.
//!
//! cargo run --example bake
//!
//! The file is `assets/probes/bake_example.ktx2`, overwritten on each run: `BakeProbe::path`
//! is a file path, so the example puts it in the folder Bevy loads assets from, and
//! `BakedCubemap` loads it as an asset, as a game would load a probe baked in its editor.

use bevy::asset::io::file::FileAssetReader;
use bevy::prelude::*;
use bevy_prism::prelude::*;

/// Where the probe is baked, and where the ball showing the file appears.
const BAKED_AT: Vec3 = Vec3::new(0.75, 0.5, 0.0);

/// The baked file, as an asset path.
const BAKED_FILE: &str = "probes/bake_example.ktx2";

fn main() {
    App::new()
        .add_plugins((DefaultPlugins, PrismPlugin::default()))
        .add_systems(Startup, setup)
        .add_systems(Update, (move_box, show_baked))
        .run();
}

/// The box that [`move_box`] moves.
#[derive(Component)]
pub struct Mover;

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
    commands.spawn((
        Mesh3d(meshes.add(Cuboid::new(0.5, 0.5, 0.5))),
        MeshMaterial3d(standard.add(Color::srgb(0.8, 0.1, 0.1))),
        Transform::from_xyz(0.0, 0.25, 1.3),
        Mover,
    ));

    // A live mirror ball.
    commands.spawn((
        Mesh3d(meshes.add(Sphere::new(0.5).mesh().uv(96, 48))),
        MeshMaterial3d(prism.add(RefractiveMaterial::mirror())),
        ReflectionProbe::default(),
        Transform::from_xyz(-0.75, 0.5, 0.0),
    ));
    // The probe to bake, with no mesh of its own. `Once` captures every face a few times (so
    // reflections of reflections settle) and freezes; then the bake reads it back and writes it.
    commands.spawn((
        ReflectionProbe { update: ProbeUpdate::Once, ..default() },
        BakeProbe { path: FileAssetReader::new("assets").root_path().join(BAKED_FILE) },
        Transform::from_translation(BAKED_AT),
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

/// Swings the box from side to side in front of the balls.
pub fn move_box(time: Res<Time>, mut boxes: Query<&mut Transform, With<Mover>>) {
    for mut transform in &mut boxes {
        transform.translation.x = 1.8 * (0.8 * time.elapsed_secs()).sin();
    }
}

/// Once the file is written, replaces the baking probe by a mirror ball whose probe loads it
/// (a probe with a `BakedCubemap` captures nothing).
pub fn show_baked(
    mut commands: Commands,
    mut baked: MessageReader<ProbeBaked>,
    assets: Res<AssetServer>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut prism: ResMut<Assets<RefractiveMaterial>>,
) {
    for bake in baked.read() {
        if let Err(why) = &bake.result {
            error!("the bake failed: {why}");
            continue;
        }
        commands.entity(bake.probe).despawn();
        commands.spawn((
            Mesh3d(meshes.add(Sphere::new(0.5).mesh().uv(96, 48))),
            MeshMaterial3d(prism.add(RefractiveMaterial::mirror())),
            ReflectionProbe::default(),
            BakedCubemap(assets.load(BAKED_FILE)),
            Transform::from_translation(BAKED_AT),
        ));
    }
}
