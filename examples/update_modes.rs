//! Three mirror balls whose probes re-render on different schedules, while a red box moves in
//! front of them for two seconds, then rests for two: left `EveryFrame`, middle
//! `Interval(30)`, right `OnChange`.
//!
//! cargo run --example update_modes
//!
//! A probe renders one camera view per cube face it re-captures (culling, draws, and the
//! shadow cascades of a shadowed directional light once more), and skips faces nothing on
//! screen samples. `ReflectionProbe::update` says when its faces are due:
//! - `EveryFrame` (the default): every frame, always current; up to six views a frame.
//! - `Interval(30)`: every 30th frame (probes spread over it): a thirtieth of the cost, and
//!   the reflected box visibly jumps.
//! - `OnChange`: when something it can see moves, appears or changes, then for a few frames
//!   while reflections of reflections settle: as current as `EveryFrame` while the box
//!   moves, nothing at all while it rests. It looks the same as the left ball; it costs less.
//! - `Once` (capture, freeze, send `ProbeReady`) and `Paused` are not shown.
//!
//! `CaptureBudget` caps the faces rendered per frame over all probes (six by default, shared
//! by priority); it is lifted here so each ball shows its own mode's rate.

use bevy::prelude::*;
use bevy_prism::prelude::*;

fn main() {
    App::new()
        .add_plugins((DefaultPlugins, PrismPlugin::default()))
        .add_systems(Startup, setup)
        .add_systems(Update, move_box)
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
    // Every due face renders, whatever the number of probes (see the header).
    commands.insert_resource(CaptureBudget::UNLIMITED);
    commands.spawn((
        Mesh3d(meshes.add(Plane3d::default().mesh().size(10.0, 10.0))),
        MeshMaterial3d(standard.add(StandardMaterial::default())),
    ));
    commands.spawn((
        Mesh3d(meshes.add(Cuboid::new(0.5, 0.5, 0.5))),
        MeshMaterial3d(standard.add(Color::srgb(0.8, 0.1, 0.1))),
        Transform::from_xyz(0.0, 0.25, 1.2),
        Mover,
    ));

    let ball = meshes.add(Sphere::new(0.5).mesh().uv(96, 48));
    let modes = [ProbeUpdate::EveryFrame, ProbeUpdate::Interval(30), ProbeUpdate::OnChange];
    for (x, update) in [-1.5, 0.0, 1.5].into_iter().zip(modes) {
        commands.spawn((
            Mesh3d(ball.clone()),
            MeshMaterial3d(prism.add(RefractiveMaterial::mirror())),
            ReflectionProbe { update, ..default() },
            Transform::from_xyz(x, 0.5, 0.0),
        ));
    }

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
        Transform::from_xyz(0.0, 2.0, 5.0).looking_at(Vec3::new(0.0, 0.5, 0.0), Vec3::Y),
    ));
}

/// Slides the box from side to side for two seconds out of every four. It is left untouched
/// while it rests: writing even the same `Transform` counts as a change to an `OnChange` probe.
pub fn move_box(time: Res<Time>, mut boxes: Query<&mut Transform, With<Mover>>) {
    let t = time.elapsed_secs();
    if t % 4.0 >= 2.0 {
        return;
    }
    // Seconds spent moving so far, so it starts again where it stopped.
    let moving = (t / 4.0).floor() * 2.0 + t % 4.0;
    for mut transform in &mut boxes {
        transform.translation.x = 2.2 * (1.2 * moving).sin();
    }
}
