//! Changes: what happened this frame that a probe's captures would show.
//!
//! [`ProbeUpdate::OnChange`](super::ProbeUpdate::OnChange) probes re-capture when one of these
//! reaches them:
//! - a mesh entity moved, appeared, disappeared, changed mesh or visibility, within the
//!   probe's far plane and capture layers (its old place counts too);
//! - the probe moved, its settings or its background ([`ProbeSky`]) changed;
//! - a light changed, moved, appeared or disappeared, or the ambient light changed (all
//!   probes);
//! - a mesh, `StandardMaterial` or image asset was added or modified (all probes: assets
//!   carry no position), or someone sent [`RecaptureProbes`] (for other material types);
//! - another probe whose objects it sees re-captures (see the scheduler: the change then
//!   settles over [`CaptureBudget::bounces`](super::CaptureBudget::bounces) frames).
//!
//! Occlusion is ignored, so a probe may re-capture for a change it cannot see.

use bevy::camera::primitives::Aabb;
use bevy::camera::visibility::RenderLayers;
use bevy::ecs::entity::EntityHashSet;
use bevy::ecs::system::SystemParam;
use bevy::platform::collections::HashMap;
use bevy::prelude::*;

use super::super::{ProbeFaceCamera, ProbeSky, ReflectionProbe};

/// Asks every [`OnChange`](super::ProbeUpdate::OnChange) probe to re-capture: send it after
/// changing something the plugin cannot see change (a custom material's asset, a shader).
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_prism::RecaptureProbes;
/// fn after_editing_my_material(mut recapture: MessageWriter<RecaptureProbes>) {
///     recapture.write(RecaptureProbes);
/// }
/// ```
#[derive(Message, Clone, Copy, Debug, Default)]
pub struct RecaptureProbes;

/// What changed this frame.
#[derive(Default)]
pub(super) struct Changes {
    /// Something every probe sees changed.
    pub everything: bool,
    /// Places where a mesh changed: (world centre, radius, layers).
    pub places: Vec<(Vec3, f32, RenderLayers)>,
    /// Probes whose own position, settings or background changed.
    pub probes: EntityHashSet,
    /// Mesh assets modified or removed (their cached surfaces are stale).
    pub meshes: Vec<AssetId<Mesh>>,
}

type MeshChanged =
    Or<(Changed<GlobalTransform>, Changed<Mesh3d>, Changed<InheritedVisibility>, Changed<Aabb>)>;
type LightChanged = Or<(
    Changed<DirectionalLight>,
    Changed<PointLight>,
    Changed<SpotLight>,
    (Changed<GlobalTransform>, Or<(With<DirectionalLight>, With<PointLight>, With<SpotLight>)>),
)>;

/// Everything [`collect`] reads.
#[derive(SystemParam)]
pub(super) struct ChangeInputs<'w, 's> {
    meshes: Query<
        'w,
        's,
        (Entity, &'static GlobalTransform, Option<&'static Aabb>, Option<&'static RenderLayers>),
        (With<Mesh3d>, MeshChanged),
    >,
    removed_meshes: RemovedComponents<'w, 's, Mesh3d>,
    lights: Query<'w, 's, (), LightChanged>,
    removed_directional: RemovedComponents<'w, 's, DirectionalLight>,
    removed_point: RemovedComponents<'w, 's, PointLight>,
    removed_spot: RemovedComponents<'w, 's, SpotLight>,
    ambient: Option<Res<'w, GlobalAmbientLight>>,
    probes: Query<
        'w,
        's,
        Entity,
        (
            Or<(Changed<ReflectionProbe>, Changed<GlobalTransform>, Changed<ProbeSky>)>,
            With<ReflectionProbe>,
            Without<ProbeFaceCamera>,
        ),
    >,
    mesh_assets: MessageReader<'w, 's, AssetEvent<Mesh>>,
    material_assets: MessageReader<'w, 's, AssetEvent<StandardMaterial>>,
    image_assets: MessageReader<'w, 's, AssetEvent<Image>>,
    recapture: MessageReader<'w, 's, RecaptureProbes>,
    /// Where each mesh entity was when it last changed.
    last_places: Local<'s, HashMap<Entity, (Vec3, f32, RenderLayers)>>,
}

fn edited<A: Asset>(events: &mut MessageReader<AssetEvent<A>>) -> bool {
    events.read().fold(false, |any, e| {
        any | matches!(
            e,
            AssetEvent::Added { .. }
                | AssetEvent::Modified { .. }
                | AssetEvent::LoadedWithDependencies { .. }
        )
    })
}

/// Reads this frame's changes.
pub(super) fn collect(inputs: &mut ChangeInputs) -> Changes {
    let mut changes = Changes::default();
    for (entity, transform, aabb, layers) in &inputs.meshes {
        let (centre, radius) = aabb.map_or((transform.translation(), 0.0), |a| {
            super::bounding_sphere(transform, a.center.into(), a.half_extents.into())
        });
        let place = (centre, radius, layers.cloned().unwrap_or_default());
        if let Some(old) = inputs.last_places.insert(entity, place.clone()) {
            changes.places.push(old);
        }
        changes.places.push(place);
    }
    for entity in inputs.removed_meshes.read() {
        if let Some(old) = inputs.last_places.remove(&entity) {
            changes.places.push(old);
        }
    }
    let lights_removed = inputs.removed_directional.read().count()
        + inputs.removed_point.read().count()
        + inputs.removed_spot.read().count()
        > 0;
    let ambient = inputs.ambient.as_ref().is_some_and(|a| a.is_changed());
    // Every reader is drained each frame, so no event is seen twice.
    let mut meshes = false;
    for event in inputs.mesh_assets.read() {
        match event {
            AssetEvent::Modified { id } | AssetEvent::Removed { id } => {
                changes.meshes.push(*id);
                meshes = true;
            }
            AssetEvent::Added { .. } | AssetEvent::LoadedWithDependencies { .. } => meshes = true,
            _ => {}
        }
    }
    let assets = meshes | edited(&mut inputs.material_assets) | edited(&mut inputs.image_assets);
    let asked = inputs.recapture.read().count() > 0;
    changes.everything = !inputs.lights.is_empty() || lights_removed || ambient || assets || asked;
    changes.probes.extend(inputs.probes.iter());
    changes
}

impl Changes {
    /// Whether a probe at `centre` with far plane `far`, seeing `layers`, sees a change.
    pub fn reaches(&self, probe: Entity, centre: Vec3, far: f32, layers: &RenderLayers) -> bool {
        self.everything
            || self.probes.contains(&probe)
            || self.places.iter().any(|(p, r, l)| l.intersects(layers) && p.distance(centre) - r <= far)
    }
}
