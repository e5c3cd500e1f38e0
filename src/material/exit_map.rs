//! Exit maps: the distance-and-normal cubemap of a mesh, for [`ExitSurface::Mesh`].
//!
//! For every mesh that a [`RefractiveMaterial`](super::RefractiveMaterial) needs as an exit
//! surface, the plugin spawns a copy of the mesh with no transform on a render layer of its
//! own, drawn with a material that outputs its outward normal, and an ordinary
//! [`ReflectionProbe`] at the centre of its bounding box that sees only that layer (both
//! faces: from inside, the object's surface is its back). The probe's cubemap is then the
//! object's distance map (alpha) and normal map (rgb) in its local space, valid however the
//! object later moves, turns or scales. It captures a few frames ([`ProbeUpdate::Once`]), then
//! freezes: an exit map costs nothing per frame. When no entity uses the mesh any more, both are despawned.
//!
//! The map is exact for shapes every surface point of which its centre sees (star-shaped,
//! as most convex-ish models are). A concavity hidden from the centre, or a part thinner than
//! a texel, is where it breaks: the search then finds the nearer surface or misses the thin
//! part.
//!
//! [`ExitSurface::Mesh`]: crate::optics::ExitSurface::Mesh

use bevy::asset::embedded_asset;
use bevy::camera::visibility::RenderLayers;
use bevy::mesh::MeshVertexBufferLayoutRef;
use bevy::pbr::{MaterialPipeline, MaterialPipelineKey};
use bevy::platform::collections::HashMap;
use bevy::prelude::*;
use bevy::render::render_resource::{AsBindGroup, RenderPipelineDescriptor, SpecializedMeshPipelineError};
use bevy::shader::ShaderRef;

use crate::probe::{ProbeBackground, ProbeCubemap, ProbeSchedule, ProbeUpdate, ReflectionProbe};

/// Face size of exit maps.
pub const EXIT_MAP_RESOLUTION: u32 = 128;

/// Captures of every face before an exit map is used (pipelines that compile late leave the
/// first ones empty).
const CAPTURES: u32 = 3;

/// The first render layer of exit maps (one layer per mesh from here up).
pub const EXIT_MAP_FIRST_LAYER: usize = 48;

/// Outputs the outward normal: the exit map's colour.
#[derive(Asset, AsBindGroup, TypePath, Clone, Default)]
pub(super) struct ExitNormalMaterial {}

impl Material for ExitNormalMaterial {
    fn fragment_shader() -> ShaderRef {
        "embedded://bevy_prism/material/exit_normal.wgsl".into()
    }

    fn specialize(
        _: &MaterialPipeline,
        descriptor: &mut RenderPipelineDescriptor,
        _: &MeshVertexBufferLayoutRef,
        _: MaterialPipelineKey<Self>,
    ) -> Result<(), SpecializedMeshPipelineError> {
        // Seen from its centre, the object's surface is its inside.
        descriptor.primitive.cull_mode = None;
        Ok(())
    }

    fn enable_shadows() -> bool {
        false
    }

    fn enable_prepass() -> bool {
        false
    }
}

struct ExitMap {
    probe: Entity,
    object: Entity,
    /// Centre of the mesh's bounding box (local space).
    centre: Vec3,
    /// Whether its probe has captured every face [`CAPTURES`] times (it is a
    /// [`ProbeUpdate::Once`] probe, frozen after that with the default budget).
    ready: bool,
}

/// The exit maps, by mesh.
#[derive(Resource, Default)]
pub(super) struct ExitMaps {
    maps: HashMap<AssetId<Mesh>, ExitMap>,
    /// Meshes the materials asked for this frame.
    wanted: HashMap<AssetId<Mesh>, Handle<Mesh>>,
    next_layer: usize,
}

impl ExitMaps {
    /// The exit map of `mesh` (its cubemap and centre) once it has been captured; asks for it
    /// otherwise.
    pub fn get(
        &mut self,
        mesh: &Handle<Mesh>,
        cubemaps: &Query<&ProbeCubemap>,
    ) -> Option<(Handle<Image>, Vec3)> {
        self.wanted.insert(mesh.id(), mesh.clone());
        let map = self.maps.get(&mesh.id())?;
        let cubemap = cubemaps.get(map.probe).ok()?;
        map.ready.then(|| (cubemap.image.clone(), map.centre))
    }
}

pub(super) fn plugin(app: &mut App) {
    embedded_asset!(app, "exit_normal.wgsl");
    app.add_plugins(MaterialPlugin::<ExitNormalMaterial>::default()).init_resource::<ExitMaps>();
}

/// Spawns the exit maps asked for last frame, marks the captured ones, removes unused ones.
pub(super) fn update_exit_maps(
    mut commands: Commands,
    mut maps: ResMut<ExitMaps>,
    meshes: Res<Assets<Mesh>>,
    mut normal_materials: ResMut<Assets<ExitNormalMaterial>>,
    schedules: Query<&ProbeSchedule>,
    mut material: Local<Option<Handle<ExitNormalMaterial>>>,
) {
    let maps = &mut *maps;
    let wanted = core::mem::take(&mut maps.wanted);
    maps.maps.retain(|mesh, map| {
        let keep = wanted.contains_key(mesh);
        if !keep {
            commands.entity(map.probe).try_despawn();
            commands.entity(map.object).try_despawn();
        }
        keep
    });
    for (mesh, map) in maps.maps.iter_mut().filter(|(_, m)| !m.ready) {
        if schedules.get(map.probe).is_ok_and(|s| s.ready || s.captures.iter().all(|&c| c >= CAPTURES)) {
            map.ready = true;
            debug!("exit map of mesh {mesh} captured");
        }
    }
    let material = material.get_or_insert_with(|| normal_materials.add(ExitNormalMaterial {})).clone();
    for (id, handle) in wanted {
        if maps.maps.contains_key(&id) {
            continue;
        }
        let Some(positions) = meshes.get(id).and_then(super::mesh_positions) else { continue };
        let Some((lo, hi)) = positions.iter().fold(None, |acc: Option<(Vec3, Vec3)>, p| {
            Some(acc.map_or((*p, *p), |(lo, hi)| (lo.min(*p), hi.max(*p))))
        }) else {
            continue;
        };
        let (centre, radius) = ((lo + hi) / 2.0, ((hi - lo) / 2.0).length().max(1e-4));
        let layer = RenderLayers::from_layers(&[EXIT_MAP_FIRST_LAYER + maps.next_layer]);
        maps.next_layer += 1;
        let object = commands
            .spawn((
                Name::new(format!("exit map object of mesh {id}")),
                Mesh3d(handle),
                MeshMaterial3d(material.clone()),
                Transform::IDENTITY,
                layer.clone(),
            ))
            .id();
        let probe = commands
            .spawn((
                Name::new(format!("exit map probe of mesh {id}")),
                ReflectionProbe {
                    resolution: EXIT_MAP_RESOLUTION,
                    near: 1e-3 * radius,
                    far: 4.0 * radius,
                    background: ProbeBackground::Color(Color::BLACK),
                    capture_layers: Some(layer.clone()),
                    // Captured once (the object is still, alone on its layer), then frozen.
                    update: ProbeUpdate::Once,
                    ..default()
                },
                Transform::from_translation(centre),
                layer,
            ))
            .id();
        maps.maps.insert(id, ExitMap { probe, object, centre, ready: false });
    }
}
