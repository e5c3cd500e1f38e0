//! The showcase scene: the seed report's set-up. A glass Suzanne (Bevy's glTF loader) turns on
//! a pedestal, surrounded by mirror and glass spheres and cubes (one strongly dispersive) over a
//! checker floor, every object with its own dynamic probe, under an HDRI sky. A rough metal
//! sphere (Bevy's `StandardMaterial`) carries a probe that lights Bevy's own materials
//! ([`ProbeLight`]): it, the glossy floor and the pedestal reflect the live scene.
//!
//! Shared by the showcase example (windowed and `--headless`) and its smoke test.

#[path = "../tools/common/checker.rs"]
pub mod checker;

use bevy::asset::LoadState;
use bevy::gltf::GltfAssetLabel;
use bevy::prelude::*;
use bevy_prism::optics::DispersionSampling;
use bevy_prism::prelude::*;

/// The skies shipped in `assets/hdri/`.
pub const SKIES: [&str; 4] = ["sky", "sunset", "studio", "city"];

/// The glTF model (mesh 0, primitive 0).
pub const MODEL: &str = "models/suzi.glb";

/// Turns around Y at this many radians per second.
#[derive(Component)]
pub struct Spin(pub f32);

/// The glass model, whose mesh is replaced by a sphere if the glTF cannot be loaded.
#[derive(Component)]
pub struct Model;

/// Whether the model turns.
#[derive(Resource)]
pub struct Spinning(pub bool);

/// Path of a shipped sky by name.
pub fn sky_path(name: &str) -> String {
    format!("hdri/{name}.exr")
}

/// Spawns the scene (no camera) with probes of `resolution`.
pub fn spawn(world: &mut World, resolution: u32) {
    spawn_with_model(world, resolution, MODEL);
}

/// [`spawn`] with another glTF file for the model.
pub fn spawn_with_model(world: &mut World, resolution: u32, model_path: &str) {
    world.insert_resource(GlobalAmbientLight { brightness: 300.0, ..default() });
    let model = world
        .resource::<AssetServer>()
        .load(GltfAssetLabel::Primitive { mesh: 0, primitive: 0 }.from_asset(model_path.to_string()));
    let floor_texture = checker::checker(&mut world.resource_mut::<Assets<Image>>(), 200, 40);
    let (floor, pedestal, sphere, cube, metal_sphere) = {
        let mut meshes = world.resource_mut::<Assets<Mesh>>();
        (
            meshes.add(Plane3d::default().mesh().size(14.0, 14.0)),
            meshes.add(Cylinder::new(0.45, 0.6)),
            meshes.add(Sphere::new(0.45).mesh().uv(64, 32)),
            meshes.add(Cuboid::from_length(0.7)),
            meshes.add(Sphere::new(0.35).mesh().uv(64, 32)),
        )
    };
    let (floor_material, stone, rough_metal) = {
        let mut m = world.resource_mut::<Assets<StandardMaterial>>();
        (
            m.add(StandardMaterial {
                base_color_texture: Some(floor_texture),
                uv_transform: bevy::math::Affine2::from_scale(Vec2::splat(7.0)),
                // Glossy: it reflects the scene through the metal sphere's probe light.
                perceptual_roughness: 0.35,
                ..default()
            }),
            m.add(StandardMaterial { base_color: Color::srgb(0.55, 0.5, 0.45), ..default() }),
            m.add(StandardMaterial {
                base_color: Color::srgb(0.95, 0.93, 0.88),
                metallic: 1.0,
                perceptual_roughness: 0.3,
                ..default()
            }),
        )
    };
    let materials = {
        let mut m = world.resource_mut::<Assets<RefractiveMaterial>>();
        [
            m.add(RefractiveMaterial {
                tint: Color::linear_rgb(0.9, 0.95, 1.0),
                ..RefractiveMaterial::glass()
            }),
            m.add(RefractiveMaterial::mirror()),
            m.add(RefractiveMaterial::glass()),
            m.add(RefractiveMaterial {
                ior: 1.7,
                abbe: 12.0,
                dispersion: DispersionSampling::Spectral(6),
                ..RefractiveMaterial::glass()
            }),
            m.add(RefractiveMaterial {
                tint: Color::linear_rgb(1.0, 0.85, 0.6),
                ..RefractiveMaterial::mirror()
            }),
            m.add(RefractiveMaterial::water()),
        ]
    };
    let probe = ReflectionProbe { resolution, ..default() };

    world.spawn((Name::new("Floor"), Mesh3d(floor), MeshMaterial3d(floor_material)));
    world.spawn((
        Name::new("Sun"),
        DirectionalLight { illuminance: 3000.0, shadow_maps_enabled: false, ..default() },
        Transform::from_xyz(2.0, 4.0, 3.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    world.spawn((
        Name::new("Pedestal"),
        Mesh3d(pedestal),
        MeshMaterial3d(stone),
        Transform::from_xyz(0.0, 0.3, 0.0),
    ));
    world.spawn((
        Name::new("Glass Suzanne"),
        Model,
        Spin(0.4),
        Mesh3d(model),
        MeshMaterial3d(materials[0].clone()),
        probe.clone(),
        Transform::from_xyz(0.0, 1.15, 0.0).with_scale(Vec3::splat(0.6)),
    ));
    let around = [
        ("Mirror sphere", sphere.clone(), 1, Vec3::new(-1.4, 0.45, 0.6)),
        ("Glass sphere", sphere.clone(), 2, Vec3::new(1.4, 0.45, 0.6)),
        ("Dispersive sphere", sphere, 3, Vec3::new(0.9, 0.45, -1.3)),
        ("Gold mirror cube", cube.clone(), 4, Vec3::new(-1.0, 0.35, -1.4)),
        ("Water cube", cube, 5, Vec3::new(2.1, 0.35, -0.6)),
    ];
    world.spawn((
        Name::new("Rough metal sphere"),
        Mesh3d(metal_sphere),
        MeshMaterial3d(rough_metal),
        probe.clone(),
        // Its cubemap lights every StandardMaterial on the 14 m floor.
        ProbeLight { volume: LightVolume::Cube(16.0), ..default() },
        Transform::from_xyz(-0.3, 0.35, 1.5),
    ));
    for (name, mesh, material, position) in around {
        world.spawn((
            Name::new(name),
            Mesh3d(mesh),
            MeshMaterial3d(materials[material].clone()),
            probe.clone(),
            Transform::from_translation(position).with_rotation(Quat::from_rotation_y(0.5)),
        ));
    }
}

/// Where the camera starts.
pub fn camera_start() -> Transform {
    Transform::from_xyz(0.0, 1.8, 4.6).looking_at(Vec3::new(0.0, 0.7, 0.0), Vec3::Y)
}

/// Turns the spinning objects.
pub fn spin(time: Res<Time>, spinning: Res<Spinning>, mut objects: Query<(&Spin, &mut Transform)>) {
    if spinning.0 {
        for (spin, mut t) in &mut objects {
            t.rotate_y(spin.0 * time.delta_secs());
        }
    }
}

/// Replaces the model's mesh by a sphere if the glTF failed to load, naming the path.
pub fn model_fallback(
    mut models: Query<&mut Mesh3d, With<Model>>,
    server: Res<AssetServer>,
    mut meshes: ResMut<Assets<Mesh>>,
) {
    for mut mesh in &mut models {
        if let Some(LoadState::Failed(e)) = server.get_load_state(mesh.id()) {
            let path = mesh.0.path().map_or_else(|| MODEL.to_string(), |p| p.to_string());
            error!("cannot load the model {path}: {e}; showing a sphere instead");
            mesh.0 = meshes.add(Sphere::new(0.8).mesh().uv(64, 32));
        }
    }
}

/// The systems the scene needs in any app.
pub fn plugin(app: &mut App) {
    app.insert_resource(Spinning(true)).add_systems(Update, (spin, model_fallback));
}
