//! Capture shading: what probes see of mirrors and glass is drawn with a cheaper copy of their
//! material.
//!
//! Every probe's six capture views draw every *other* mirror and glass object in sight, so on
//! a scene of several probes those draws outnumber the main view's many times over (the seed
//! scene: 7 probes × 6 faces). What they show are reflections of reflections, seen small,
//! distorted and one frame late, where the distance search and the internal reflections buy
//! little (docs/performance.md has the measured cost and accuracy). So each entity with a [`RefractiveMaterial`] gets a hidden child, its
//! *capture twin*: the same mesh with a copy of the material that follows no internal
//! reflection (its exit surface is kept), traces no neighbour, and looks up by direction ([`CubeLookup::Centre`])
//! if it is glass, with a short search ([`CAPTURE_MIRROR_SEARCH`]) if it is a mirror. After
//! visibility, capture views draw the twin in place of the original and every other view
//! draws only the original. Twins cast no shadows and follow their material one
//! frame late. [`CaptureShading::Full`] turns this off.

use bevy::camera::visibility::{RenderLayers, VisibleEntities};
use bevy::ecs::entity::EntityHashSet;
use bevy::light::NotShadowCaster;
use bevy::platform::collections::{HashMap, HashSet};
use bevy::prelude::*;
use core::any::TypeId;

use super::{MaterialBinding, RefractiveMaterial};
use crate::optics::CubeLookup;
use crate::probe::ProbeFaceCamera;

/// How probes' capture views shade mirrors and glass (a resource). By default they draw a
/// cheaper copy of each mirror and glass material (no internal reflections, no neighbour, a
/// short or no search): reflections of reflections are seen small and a frame late, where
/// the full material buys little and costs the most.
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_prism::CaptureShading;
/// // Reflections of reflections with the full material (slower on scenes of many probes).
/// App::new().insert_resource(CaptureShading::Full);
/// ```
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Eq, Reflect)]
#[reflect(Resource, Debug, Clone, Default)]
pub enum CaptureShading {
    /// Captures draw a copy of each material that looks up by direction and follows no
    /// internal reflection.
    #[default]
    Simplified,
    /// Captures draw the materials as they are.
    Full,
}

/// On a capture twin: the entity it stands in for.
#[derive(Component, Clone, Copy, Debug)]
pub(crate) struct CaptureTwin(Entity);

/// On an entity with a [`RefractiveMaterial`]: its capture twin.
#[derive(Component, Clone, Copy, Debug)]
pub(super) struct HasCaptureTwin(Entity);

/// Original material → its simplified copy.
#[derive(Resource, Default)]
pub(super) struct TwinMaterials {
    copies: HashMap<AssetId<RefractiveMaterial>, Handle<RefractiveMaterial>>,
    copy_ids: HashSet<AssetId<RefractiveMaterial>>,
}

impl TwinMaterials {
    /// Whether `id` is a simplified copy (its problems are its original's, reported once).
    pub(super) fn is_copy(&self, id: AssetId<RefractiveMaterial>) -> bool {
        self.copy_ids.contains(&id)
    }
}

pub(super) fn plugin(app: &mut App) {
    app.init_resource::<CaptureShading>().init_resource::<TwinMaterials>().register_type::<CaptureShading>();
}

/// The material a capture draws in place of `original`: dielectrics look up by direction,
/// mirrors search with at most [`CAPTURE_MIRROR_SEARCH`]; no internal reflection, no
/// neighbour traced through.
fn simplified(original: &RefractiveMaterial) -> RefractiveMaterial {
    let lookup = match (original.lookup, CAPTURE_MIRROR_SEARCH) {
        (
            CubeLookup::Search { linear_steps, secant_steps },
            CubeLookup::Search { linear_steps: l, secant_steps: s },
        ) if original.reflectance >= 1.0 => {
            CubeLookup::Search { linear_steps: linear_steps.min(l), secant_steps: secant_steps.min(s) }
        }
        _ => CubeLookup::Centre,
    };
    RefractiveMaterial {
        lookup,
        internal_bounces: 0,
        trace_neighbour: false,
        binding: twin_binding(&original.binding),
        ..original.clone()
    }
}

/// What a twin binds of its original's binding: all of it but the neighbour.
fn twin_binding(original: &MaterialBinding) -> MaterialBinding {
    MaterialBinding { neighbour: None, neighbour_environment: None, neighbour_sky: None, ..original.clone() }
}

/// The search mirrors use at most in captures. Not the centre lookup: a mirror that sees
/// another mirror (a ball on a mirror floor) through centre lookups on both sides closes a
/// loop that no light enters, and the gap between them stays black; a short search lets those
/// rays escape. (Glass passes the light of its own cubemap on, so it breaks such loops.)
pub const CAPTURE_MIRROR_SEARCH: CubeLookup = CubeLookup::Search { linear_steps: 4, secant_steps: 2 };

/// Keeps one twin per entity with a [`RefractiveMaterial`], with its mesh, layers and the
/// simplified copy of its material; despawns twins whose original is gone.
pub(super) fn update_capture_twins(
    mut commands: Commands,
    originals: Query<
        (
            Entity,
            &Mesh3d,
            &MeshMaterial3d<RefractiveMaterial>,
            Option<&RenderLayers>,
            &GlobalTransform,
            Option<&HasCaptureTwin>,
        ),
        Without<CaptureTwin>,
    >,
    mut twins: Query<
        (Entity, &CaptureTwin, &mut Mesh3d, &mut MeshMaterial3d<RefractiveMaterial>, Option<&RenderLayers>),
        Without<HasCaptureTwin>,
    >,
    mut events: MessageReader<AssetEvent<RefractiveMaterial>>,
    mut copies: ResMut<TwinMaterials>,
    mut materials: ResMut<Assets<RefractiveMaterial>>,
) {
    let copies = &mut *copies;
    for event in events.read() {
        match event {
            AssetEvent::Modified { id } if !copies.copy_ids.contains(id) => {
                if let (Some(copy), Some(original)) = (copies.copies.get(id), materials.get(*id)) {
                    let updated = simplified(original);
                    let copy = copy.clone();
                    let _ = materials.insert(copy.id(), updated);
                }
            }
            AssetEvent::Removed { id } | AssetEvent::Unused { id } => {
                if let Some(copy) = copies.copies.remove(id) {
                    copies.copy_ids.remove(&copy.id());
                }
            }
            _ => {}
        }
    }
    for (entity, mesh, material, layers, global, twin) in &originals {
        let copy = match copies.copies.get(&material.id()) {
            Some(copy) => copy.clone(),
            None => {
                let Some(original) = materials.get(&material.0).map(simplified) else { continue };
                let copy = materials.add(original);
                copies.copy_ids.insert(copy.id());
                copies.copies.insert(material.id(), copy.clone());
                copy
            }
        };
        // The plugin rebinds originals in this frame's `bind_materials` (a probe's cubemap, or
        // your own once it is usable or no longer): the copy follows at once, not on the next
        // frame's asset event, so no capture draws an image its original no longer binds.
        if let Some(original) = materials.get(&material.0)
            && materials.get(&copy).is_some_and(|c| c.binding != twin_binding(&original.binding))
        {
            let updated = simplified(original);
            let _ = materials.insert(copy.id(), updated);
        }
        if let Some(&HasCaptureTwin(twin)) = twin
            && let Ok((_, _, mut twin_mesh, mut twin_material, twin_layers)) = twins.get_mut(twin)
        {
            if twin_mesh.0 != mesh.0 {
                twin_mesh.0 = mesh.0.clone();
            }
            if twin_material.0 != copy {
                twin_material.0 = copy;
            }
            if twin_layers != layers {
                match layers {
                    Some(layers) => commands.entity(twin).insert(layers.clone()),
                    None => commands.entity(twin).remove::<RenderLayers>(),
                };
            }
            continue;
        }
        // Placed where its parent is already: this frame's transforms have propagated.
        let mut twin = commands.spawn((
            CaptureTwin(entity),
            Mesh3d(mesh.0.clone()),
            MeshMaterial3d(copy),
            Transform::IDENTITY,
            *global,
            NotShadowCaster,
            ChildOf(entity),
        ));
        if let Some(layers) = layers {
            twin.insert(layers.clone());
        }
        let twin = twin.id();
        commands.entity(entity).insert(HasCaptureTwin(twin));
    }
    for (twin, CaptureTwin(original), ..) in &twins {
        if !originals.contains(*original) {
            commands.entity(twin).despawn();
            if let Ok(mut original) = commands.get_entity(*original) {
                original.remove::<HasCaptureTwin>();
            }
        }
    }
}

/// After visibility: capture views draw twins in place of their originals (once the twin is
/// visible there), every other view draws no twin.
pub(super) fn swap_twins_into_captures(
    mut views: Query<(Has<ProbeFaceCamera>, &mut VisibleEntities), With<Camera>>,
    twins: Query<&CaptureTwin>,
    shading: Res<CaptureShading>,
    mut replaced: Local<EntityHashSet>,
) {
    for (capture, mut visible) in &mut views {
        let Some(list) = visible.entities.get_mut(&TypeId::of::<Mesh3d>()) else { continue };
        if capture && *shading == CaptureShading::Simplified {
            replaced.clear();
            replaced.extend(list.iter().filter_map(|e| twins.get(*e).ok().map(|t| t.0)));
            if !replaced.is_empty() {
                list.retain(|e| !replaced.contains(e));
            }
        } else {
            list.retain(|e| !twins.contains(*e));
        }
    }
}
