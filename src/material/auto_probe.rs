//! Automatic probes: an object drawn with a [`RefractiveMaterial`] that has no probe gets one.
//!
//! An entity whose material would sample no cubemap (no [`ReflectionProbe`] of its own or on an
//! ancestor, no [`UseProbe`], no [`environment`](RefractiveMaterial::environment) of its own)
//! renders black where it should show its surroundings. While [`AutoProbes::enabled`] (the
//! default), such an entity gets a probe the frame its bounds are known: a child entity
//! ([`AutoProbe`]) at the centre of its bounds, with [`AutoResolution`] (so its face size follows
//! the object's size on screen) and every other setting at [`ReflectionProbe::default`]. It is
//! a probe like any other: the [`CaptureBudget`](crate::CaptureBudget), update modes and
//! statistics apply, and you may change its settings (query `With<AutoProbe>`).
//!
//! **Sharing.** The primitives of one glTF mesh (one object in the tool that made the file,
//! with one material per primitive) are siblings under their mesh node: they share one probe,
//! placed at the centre of their joint bounds and parented to that node, since they are one
//! object to the eye and one probe costs a sixth of six. Every other object gets its own probe:
//! a probe at one object's centre sees its neighbours from where they are seen, which a shared
//! probe would not (glass sharing a probe beside it would refract the view from somewhere
//! else).
//!
//! **Which objects get none.** A flat mirror with a planar view (`PlanarMode::Auto`) is exact
//! without a probe in the views that see it; in captures it shows its first planar view's
//! texels, so it is never black. A material with its own `environment` samples that.
//!
//! **Life cycle.** Removing the material (or the entity) removes the probe once no object uses
//! it; a probe of your own added later (on the entity, an ancestor, or through [`UseProbe`])
//! takes over, and the automatic one goes. With [`AutoProbes::enabled`] off, each object that
//! needs a probe is reported once, naming it and the fix.

use bevy::camera::primitives::{Aabb, MeshAabb};
use bevy::camera::visibility::RenderLayers;
use bevy::math::Affine3A;
use bevy::platform::collections::{HashMap, HashSet};
use bevy::prelude::*;

use super::{RefractiveMaterial, UseProbe};
use crate::probe::{AutoResolution, ReflectionProbe, box_corners};

/// Whether objects without a probe get one, and its face sizes (a resource; change it at any
/// time). See the [module docs](self).
///
/// ```no_run
/// # use bevy::prelude::*;
/// # use bevy_prism::prelude::*;
/// App::new()
///     .add_plugins((DefaultPlugins, PrismPlugin::default()))
///     .insert_resource(AutoProbes { enabled: false, ..default() });
/// ```
#[derive(Resource, Reflect, Clone, Copy, Debug, PartialEq, Eq)]
#[reflect(Resource, Default, Debug, Clone)]
pub struct AutoProbes {
    /// Objects without a probe get one (on by default).
    pub enabled: bool,
    /// The face sizes of the probes it makes.
    pub resolution: AutoResolution,
}

impl Default for AutoProbes {
    fn default() -> Self {
        Self { enabled: true, resolution: AutoResolution::default() }
    }
}

/// On a probe the plugin made for objects that had none ([`AutoProbes`]); a child of the object
/// (or of the glTF mesh node its primitives share).
#[derive(Component, Reflect, Clone, Debug, Default, PartialEq)]
#[reflect(Component, Debug, Clone, Default)]
pub struct AutoProbe {
    #[entities]
    objects: Vec<Entity>,
}

impl AutoProbe {
    /// The objects whose materials sample it.
    pub fn objects(&self) -> &[Entity] {
        &self.objects
    }
}

/// On an object: the automatic probe its material samples (after its own, an ancestor's or
/// [`UseProbe`]'s, which take over).
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq, Eq)]
#[reflect(Component, Debug, Clone)]
pub(crate) struct AutoProbed(#[entities] pub Entity);

/// On a glTF primitive: it shares the automatic probe of its siblings (the glTF loader marks
/// the primitives it converts).
#[derive(Component, Reflect, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[reflect(Component, Default, Clone)]
pub(crate) struct ShareAutoProbe;

pub(super) fn plugin(app: &mut App) {
    app.init_resource::<AutoProbes>()
        .register_type::<AutoProbes>()
        .register_type::<AutoProbe>()
        .register_type::<AutoProbed>()
        .register_type::<ShareAutoProbe>();
}

type ObjectItem<'a> = (
    Entity,
    (&'a MeshMaterial3d<RefractiveMaterial>, Option<&'a Mesh3d>, Option<&'a RenderLayers>),
    Option<&'a UseProbe>,
    Option<&'a AutoProbed>,
    Option<&'a Aabb>,
    &'a GlobalTransform,
    Option<&'a ChildOf>,
    Has<ShareAutoProbe>,
);

/// Gives each object that needs a probe its automatic one, moves those probes with their
/// objects' bounds, and removes the ones no object uses.
pub(super) fn assign_auto_probes(
    mut commands: Commands,
    settings: Res<AutoProbes>,
    objects: Query<ObjectItem, (Without<super::CaptureTwin>, Without<crate::PlanarViewCamera>)>,
    orphans: Query<Entity, (With<AutoProbed>, Without<MeshMaterial3d<RefractiveMaterial>>)>,
    user_probes: Query<(), (With<ReflectionProbe>, Without<AutoProbe>)>,
    mut probes: Query<(
        Entity,
        &mut AutoProbe,
        &mut Transform,
        Option<&ChildOf>,
        Option<&mut AutoResolution>,
        Option<&RenderLayers>,
    )>,
    parents: Query<&ChildOf>,
    transforms: Query<(&GlobalTransform, Option<&RenderLayers>)>,
    materials: Res<Assets<RefractiveMaterial>>,
    meshes: Res<Assets<Mesh>>,
    planar: Res<crate::planar::PlanarMirrors>,
    mut warned: Local<HashSet<Entity>>,
) {
    for entity in &orphans {
        commands.entity(entity).try_remove::<AutoProbed>();
    }
    // Group root -> its members needing a probe: (member, world from member, member bounds,
    // member layers).
    let mut groups: HashMap<Entity, Vec<(Entity, Affine3A, Aabb, Option<RenderLayers>)>> = HashMap::default();
    // Probes kept whatever this frame decides (members waiting for their bounds or material).
    let mut kept: HashSet<Entity> = HashSet::default();
    for (entity, (handle, mesh, layers), use_probe, auto, aabb, transform, parent, share) in &objects {
        let Some(material) = materials.get(&handle.0) else {
            kept.extend(auto.map(|a| a.0));
            continue;
        };
        // A probe of the user's (through `UseProbe`, or on it or an ancestor) takes over.
        let own = super::binding::probe_of(entity, use_probe, None, &parents, |e| user_probes.contains(e))
            .is_some();
        let needs = !own && material.environment.is_none() && !planar.is_planar(entity);
        if !needs || !settings.enabled {
            if auto.is_some() {
                commands.entity(entity).try_remove::<AutoProbed>();
            }
            if needs && warned.insert(entity) {
                warn!(
                    "RefractiveMaterial on {entity} samples no probe (none on it or an ancestor, no UseProbe, \
                     no environment of its own) and AutoProbes is off: it shows black where it would show its \
                     surroundings; add a ReflectionProbe to it or set AutoProbes::enabled"
                );
            }
            if !needs {
                warned.remove(&entity);
            }
            continue;
        }
        // Bevy computes no bounds for `NoFrustumCulling` or `NoAutoAabb` meshes: their mesh's.
        let aabb =
            aabb.copied().or_else(|| mesh.and_then(|m| meshes.get(&m.0)).and_then(|m| m.compute_aabb()));
        let Some(aabb) = aabb else {
            kept.extend(auto.map(|a| a.0));
            continue;
        };
        let root = parent.filter(|_| share).map_or(entity, |p| p.parent());
        groups.entry(root).or_default().push((entity, transform.affine(), aabb, layers.cloned()));
    }
    warned.retain(|e| objects.contains(*e));

    let auto_of: HashMap<Entity, Entity> =
        objects.iter().filter_map(|(e, _, _, auto, ..)| auto.map(|a| (e, a.0))).collect();
    for (root, members) in &groups {
        let Ok((root_transform, root_layers)) = transforms.get(*root) else { continue };
        // A parent scaled to zero (a pop-in animation) has no inverse: wait.
        let det = root_transform.affine().matrix3.determinant();
        if !(det.is_finite() && det != 0.0) {
            kept.extend(members.iter().filter_map(|m| auto_of.get(&m.0)));
            continue;
        }
        let local_from_world = root_transform.affine().inverse();
        // The captures see what the object is drawn in: its own layers, or its parent's.
        let layers = members.iter().find_map(|m| m.3.clone()).or_else(|| root_layers.cloned());
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for (_, world_from_member, aabb, _) in members {
            let local_from_member = GlobalTransform::from(local_from_world * *world_from_member);
            for p in box_corners(&local_from_member, aabb.center.into(), aabb.half_extents.into()) {
                (lo, hi) = (lo.min(p), hi.max(p));
            }
        }
        let centre = (lo + hi) / 2.0;
        let objects: Vec<Entity> = members.iter().map(|m| m.0).collect();
        // The probe one of its members already has, if it is still this group's.
        let existing = members.iter().find_map(|(m, ..)| {
            let p = *auto_of.get(m)?;
            probes
                .get(p)
                .ok()
                .filter(|(_, _, _, child_of, ..)| child_of.is_some_and(|c| c.parent() == *root))
                .map(|_| p)
        });
        let probe = match existing {
            Some(p) => {
                let (_, mut auto, mut transform, _, mut resolution, old_layers) =
                    probes.get_mut(p).expect("checked above");
                // Moved only by more than 1 % of the object's size: bounds that wobble (skinned
                // meshes) do not recapture the probe every frame.
                if !(transform.translation.distance(centre) <= 0.01 * (hi - lo).length()) {
                    transform.translation = centre;
                }
                if auto.objects != objects {
                    auto.objects = objects;
                }
                // A probe whose `AutoResolution` you removed keeps the size you gave it.
                if let Some(resolution) = resolution.as_mut()
                    && settings.is_changed()
                    && **resolution != settings.resolution
                {
                    **resolution = settings.resolution;
                }
                if let Some(layers) = &layers
                    && old_layers != Some(layers)
                {
                    commands.entity(p).try_insert(layers.clone());
                }
                p
            }
            None => {
                let local = Transform::from_translation(centre);
                let mut probe = commands.spawn((
                    Name::new("AutoProbe"),
                    AutoProbe { objects },
                    ReflectionProbe::default(),
                    settings.resolution,
                    local,
                    // Placed now (after propagation): its captures start this frame.
                    root_transform.mul_transform(local),
                    ChildOf(*root),
                ));
                if let Some(layers) = layers {
                    probe.insert(layers);
                }
                probe.id()
            }
        };
        kept.insert(probe);
        for (member, ..) in members {
            if auto_of.get(member) != Some(&probe) {
                commands.entity(*member).try_insert(AutoProbed(probe));
            }
        }
    }
    // Unused, or detached from their object (a parent gone before the spawn applied).
    for (probe, _, _, parent, ..) in &probes {
        if !kept.contains(&probe) || parent.is_none() {
            commands.entity(probe).try_despawn();
        }
    }
}
