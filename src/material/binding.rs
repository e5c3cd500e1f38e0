//! Which probe a material samples, what the shader knows about each probe, which exit
//! surface a material uses for its entity's mesh, and which neighbour its rays trace through.
//!
//! [`bind_materials`] points every [`RefractiveMaterial`] at its entity's probe (the probe's
//! cubemap, its sky and its slot in the probe table), resolves its exit model, and names the
//! neighbour its rays trace through (the nearest other probe whose own entity is a glass
//! sphere or box, [`crate::optics::neighbour`]). The probe table is one storage
//! buffer ([`PROBE_TABLE`], shared by every material) with a row per live probe: its world
//! centre (the origin of distance searches), its background (for rays that escape) and the
//! object at it (its transform, shape and optics, for rays of other materials that meet it). Rows
//! are rewritten only when a probe moves or its background changes, so a moving probe
//! re-prepares no material; only when the table outgrows its buffer are the materials that
//! use it prepared again (once per doubling).

use bevy::asset::uuid_handle;
use bevy::platform::collections::{HashMap, HashSet};
use bevy::prelude::*;
use bevy::render::render_resource::ShaderType;
use bevy::render::storage::ShaderBuffer;

use super::auto_probe::{AutoProbe, AutoProbed};
use super::environment::CubemapCheck;
use super::{MaterialBinding, RefractiveMaterial, UseProbe};
use crate::light::{GgxChain, RoughReaders};
use crate::optics::ExitSurface;
use crate::probe::{ProbeCubemap, ProbeSampler, ProbeSky, ReflectionProbe};

/// The probe table every [`RefractiveMaterial`] binds.
pub const PROBE_TABLE: Handle<ShaderBuffer> = uuid_handle!("0d4c2a57-7b3e-4f21-9a61-3c8e9f1b2d40");

/// Rows the table starts with; it doubles when full.
const INITIAL_ROWS: usize = 16;

/// One row of the probe table, as `lookup.wgsl`'s `Probe`.
#[derive(ShaderType, Clone, Copy, Debug, Default, PartialEq)]
pub struct ProbeRow {
    /// World position of the probe (`w` unused).
    pub centre: Vec4,
    /// `rgb`: the factor from skybox texels to cubemap texels; `w`: 1 with a skybox.
    pub sky: Vec4,
    /// The clear colour (linear), where there is no skybox.
    pub clear: Vec4,
    /// World direction to skybox direction (Bevy's skybox `rotation⁻¹`).
    pub sky_from_world: Mat3,
    /// The object at the probe (the probe entity's own glass or mirror sphere or box; zero
    /// without one): local from world.
    pub object_from_world: Mat4,
    /// World from local.
    pub world_from_object: Mat4,
    /// Its shape in local space: sphere `xyz` centre, `w` radius; box `xyz` centre.
    pub object_a: Vec4,
    /// Box: `xyz` half extents.
    pub object_b: Vec4,
    /// `x`: index of refraction `n_d`; `y`: reflectance; `z`: base colour blend.
    pub object_optics: Vec4,
    /// Linear tint.
    pub object_tint: Vec4,
    /// Linear base colour.
    pub object_base: Vec4,
    /// Absorption coefficient per unit length.
    pub object_absorption: Vec4,
}

impl ProbeRow {
    /// The row of a probe at `centre` with background `sky`, whose skybox materials bind if
    /// `skybox` (one that is not a usable cube texture, or has not loaded, is not bound).
    fn new(centre: Vec3, sky: &ProbeSky, skybox: bool) -> Self {
        Self {
            centre: centre.extend(1.0),
            sky: Vec3::splat(sky.brightness).extend(skybox as u32 as f32),
            clear: sky.clear.to_vec4(),
            sky_from_world: Mat3::from_quat(sky.rotation.inverse()),
            ..default()
        }
    }

    /// The row with the object at the probe: `material` on the probe's own entity, whose
    /// transform is `transform`; no object unless its exit is a sphere or box.
    fn with_object(mut self, transform: &GlobalTransform, material: &RefractiveMaterial) -> Self {
        let (a, b) = match material.binding.exit {
            ExitSurface::Sphere { centre, radius } => (centre.extend(radius), Vec4::ZERO),
            ExitSurface::Box { centre, half_extents } => (centre.extend(0.0), half_extents.extend(0.0)),
            _ => return self,
        };
        let world_from_object = transform.affine();
        let o = material.optics();
        self.object_from_world = Mat4::from(world_from_object.inverse());
        self.world_from_object = Mat4::from(world_from_object);
        self.object_a = a;
        self.object_b = b;
        self.object_optics = Vec4::new(material.sanitized().0.ior, o.reflectance, o.base_color_mix, 0.0);
        self.object_tint = o.tint.extend(1.0);
        self.object_base = o.base_color.extend(1.0);
        self.object_absorption = o.absorption.extend(0.0);
        self
    }
}

/// Slots of the probe table, main world.
#[derive(Resource, Default)]
pub(super) struct ProbeTable {
    slots: HashMap<Entity, u32>,
    free: Vec<u32>,
    rows: Vec<ProbeRow>,
    /// Probes whose own entity is a sphere or box other materials can trace through: its
    /// shape model, the probe's centre, and whether it is glass (else a mirror).
    objects: HashMap<Entity, (ExitSurface, Vec3, bool)>,
    /// Each probe's skybox while it is a usable cube texture: what its row says and what
    /// materials bind as their `sky`, decided once a frame.
    skyboxes: HashMap<Entity, Handle<Image>>,
}

impl ProbeTable {
    fn slot(&mut self, probe: Entity) -> u32 {
        if let Some(&slot) = self.slots.get(&probe) {
            return slot;
        }
        let next = self.slots.len() as u32;
        let slot = self.free.pop().unwrap_or(next);
        self.slots.insert(probe, slot);
        slot
    }
}

pub(super) fn plugin(app: &mut App) {
    app.init_resource::<ProbeTable>().init_resource::<ResolvedExits>().init_resource::<SharedCopies>();
    if let Some(mut buffers) = app.world_mut().get_resource_mut::<Assets<ShaderBuffer>>() {
        let _ = buffers.insert(PROBE_TABLE.id(), ShaderBuffer::from(vec![ProbeRow::default(); INITIAL_ROWS]));
    }
}

/// Keeps the probe table's rows in step with the probes.
pub(super) fn update_probe_table(
    probes: Query<
        (
            Entity,
            &GlobalTransform,
            &ProbeSky,
            Option<&MeshMaterial3d<RefractiveMaterial>>,
            Option<&AutoProbe>,
        ),
        With<ProbeCubemap>,
    >,
    objects: Query<(&GlobalTransform, &MeshMaterial3d<RefractiveMaterial>)>,
    mut table: ResMut<ProbeTable>,
    mut buffers: ResMut<Assets<ShaderBuffer>>,
    mut materials: ResMut<Assets<RefractiveMaterial>>,
    mut skies: super::environment::SkyCheck,
) {
    let table = &mut *table;
    let free = &mut table.free;
    table.slots.retain(|probe, slot| {
        let live = probes.contains(*probe);
        if !live {
            free.push(*slot);
        }
        live
    });
    let mut dirty = false;
    let old_rows = table.rows.len();
    table.objects.clear();
    table.skyboxes.clear();
    for (probe, probe_transform, sky, material, auto) in &probes {
        // The object at an automatic probe is the one object it was made for.
        let (transform, material) = match (material, auto.map(|a| a.objects())) {
            (None, Some(&[object])) => match objects.get(object) {
                Ok((t, m)) => (t, Some(m)),
                Err(_) => (probe_transform, None),
            },
            _ => (probe_transform, material),
        };
        let slot = table.slot(probe) as usize;
        if slot >= table.rows.len() {
            let rows = (slot + 1).next_power_of_two().max(INITIAL_ROWS);
            table.rows.resize(rows, ProbeRow::default());
        }
        let skybox = skies.usable(probe, &sky.skybox);
        let centre = probe_transform.translation();
        let mut row = ProbeRow::new(centre, sky, skybox.is_some());
        table.skyboxes.extend(skybox.map(|s| (probe, s)));
        if let Some(material) = material.and_then(|m| materials.get(&m.0)) {
            row = row.with_object(transform, material);
            if let shape @ (ExitSurface::Sphere { .. } | ExitSurface::Box { .. }) = material.binding.exit {
                // `with_object` just wrote the object's reflectance.
                let glass = row.object_optics.y < 1.0;
                table.objects.insert(probe, (shape, centre, glass));
            }
        }
        if table.rows[slot] != row {
            table.rows[slot] = row;
            dirty = true;
        }
    }
    if !dirty {
        return;
    }
    if let Some(mut buffer) = buffers.get_mut(PROBE_TABLE.id()) {
        buffer.set_data(table.rows.clone());
    }
    if table.rows.len() > old_rows.max(INITIAL_ROWS) {
        super::rebind(&mut materials, |m| m.binding.probe_slot.is_some());
    }
}

/// The copies [`bind_materials`] made of shared materials, and the material each copies: an
/// edit of the original reaches its copies.
#[derive(Resource, Default)]
pub(super) struct SharedCopies(HashMap<AssetId<RefractiveMaterial>, AssetId<RefractiveMaterial>>);

/// What you set on a material: without what the plugin binds.
fn settings(m: &RefractiveMaterial) -> RefractiveMaterial {
    RefractiveMaterial { binding: MaterialBinding::default(), ..m.clone() }
}

/// The exit models [`ExitSurface::Auto`] picks, by mesh (forgotten when a mesh changes).
#[derive(Resource, Default)]
pub(super) struct ResolvedExits(HashMap<AssetId<Mesh>, ExitSurface>);

/// The probe an entity's material samples: the one [`UseProbe`] names, or the entity's own or
/// its nearest ancestor's, or else its automatic one.
pub(super) fn probe_of(
    entity: Entity,
    use_probe: Option<&UseProbe>,
    auto: Option<&AutoProbed>,
    parents: &Query<&ChildOf>,
    is_probe: impl Fn(Entity) -> bool,
) -> Option<Entity> {
    match use_probe {
        Some(UseProbe(p)) => Some(*p),
        None => core::iter::once(entity)
            .chain(parents.iter_ancestors(entity))
            .find(|e| is_probe(*e))
            .or(auto.map(|a| a.0)),
    }
}

/// The probe nearest to `probe` (not itself) whose own entity can be traced through, and its
/// shape. A mirror's neighbour is glass: a lens image is what its cubemap gets most wrong
/// (another mirror beside it moved no score, `facing_mirrors`); glass also traces a mirror
/// (behind glass, a mirror's image moves with the eye too).
fn nearest_neighbour(table: &ProbeTable, probe: Entity, mirror: bool) -> Option<(Entity, ExitSurface)> {
    let centre = table.rows.get(*table.slots.get(&probe)? as usize)?.centre.truncate();
    table
        .objects
        .iter()
        .filter(|(q, (_, _, glass))| **q != probe && (*glass || !mirror))
        .min_by(|a, b| centre.distance_squared(a.1.1).total_cmp(&centre.distance_squared(b.1.1)))
        .map(|(q, (shape, _, _))| (*q, *shape))
}

/// Tags every entity drawn with a [`RefractiveMaterial`] as sampling its probe
/// ([`ProbeSampler`]), and the probes rough materials read ([`RoughReaders`]: their cubemaps
/// are GGX-filtered), before the probes' scheduler decides which faces are needed.
pub(super) fn tag_samplers(
    mut commands: Commands,
    objects: Query<
        (
            Entity,
            &MeshMaterial3d<RefractiveMaterial>,
            Option<&UseProbe>,
            Option<&AutoProbed>,
            Option<&ProbeSampler>,
        ),
        Without<super::capture_twins::CaptureTwin>,
    >,
    probes: Query<(Entity, Has<RoughReaders>), With<ReflectionProbe>>,
    parents: Query<&ChildOf>,
    materials: Res<Assets<RefractiveMaterial>>,
    mut rough: Local<HashSet<Entity>>,
) {
    rough.clear();
    for (entity, handle, use_probe, auto, sampler) in &objects {
        let Some(material) = materials.get(&handle.0) else { continue };
        let probe = probe_of(entity, use_probe, auto, &parents, |e| probes.contains(e))
            .filter(|p| probes.contains(*p));
        if let Some(p) = probe
            && material.is_rough()
        {
            rough.insert(p);
        }
        let new = probe.map(|probe| ProbeSampler {
            probe,
            ior: (material.reflectance < 1.0).then_some(material.ior),
            parallax: matches!(material.lookup, crate::optics::CubeLookup::Search { .. }),
        });
        if sampler != new.as_ref() {
            match new {
                Some(s) => commands.entity(entity).insert(s),
                None => commands.entity(entity).remove::<ProbeSampler>(),
            };
        }
    }
    for (probe, tagged) in &probes {
        match (tagged, rough.contains(&probe)) {
            (false, true) => {
                commands.entity(probe).insert(RoughReaders);
            }
            (true, false) => {
                commands.entity(probe).remove::<RoughReaders>();
            }
            _ => {}
        }
    }
}

/// Points each material at its entity's probe (cubemap, sky, table slot) and exit model. A
/// material shared by entities that need different bindings is copied for each further one
/// (logged once per copy): a material binds one cubemap and one exit surface. Edits of the
/// original reach its copies the frame after.
#[allow(clippy::too_many_arguments)]
pub(super) fn bind_materials(
    mut objects: Query<
        (
            Entity,
            &mut MeshMaterial3d<RefractiveMaterial>,
            Option<&UseProbe>,
            Option<&AutoProbed>,
            Option<&Mesh3d>,
        ),
        Without<super::capture_twins::CaptureTwin>,
    >,
    probes: Query<(&ProbeCubemap, Option<&GgxChain>), With<ProbeSky>>,
    parents: Query<&ChildOf>,
    table: Res<ProbeTable>,
    meshes: Res<Assets<Mesh>>,
    mut mesh_events: MessageReader<AssetEvent<Mesh>>,
    mut resolved: ResMut<ResolvedExits>,
    mut exit_maps: ResMut<super::exit_maps::ExitMaps>,
    mut materials: ResMut<Assets<RefractiveMaterial>>,
    reflection_probes: Query<(), With<ReflectionProbe>>,
    mut not_probes: Local<HashSet<(Entity, Entity)>>,
    mut material_events: MessageReader<AssetEvent<RefractiveMaterial>>,
    mut shared: ResMut<SharedCopies>,
    mut own_cubemaps: CubemapCheck,
    planar: Res<crate::planar::PlanarMirrors>,
) {
    for event in mesh_events.read() {
        if let AssetEvent::Modified { id } | AssetEvent::Removed { id } = event {
            resolved.0.remove(id);
        }
    }
    // An edited original is copied again into its copies (their bindings are applied below).
    for event in material_events.read() {
        match *event {
            AssetEvent::Modified { id } => {
                let Some(original) = materials.get(id).cloned() else { continue };
                let stale: Vec<_> = shared
                    .0
                    .iter()
                    .filter(|(copy, of)| {
                        **of == id
                            && materials.get(**copy).is_some_and(|c| settings(c) != settings(&original))
                    })
                    .map(|(copy, _)| *copy)
                    .collect();
                for copy in stale {
                    let _ = materials.insert(copy, original.clone());
                }
            }
            AssetEvent::Removed { id } => {
                shared.0.remove(&id);
                own_cubemaps.forget(id);
            }
            _ => {}
        }
    }
    // Material asset -> the binding of the first entity that uses it this frame.
    let mut bound: HashMap<AssetId<RefractiveMaterial>, MaterialBinding> = HashMap::default();
    for (entity, mut handle, use_probe, auto, mesh) in &mut objects {
        let Some(material) = materials.get(&handle.0) else { continue };
        let probe_entity = probe_of(entity, use_probe, auto, &parents, |e| probes.contains(e));
        if let Some(&UseProbe(p)) = use_probe
            && !reflection_probes.contains(p)
            && not_probes.insert((entity, p))
        {
            warn!(
                "UseProbe on {entity} names {p}, which is not a ReflectionProbe: its material samples no cubemap"
            );
        }
        let neighbour = probe_entity
            .filter(|_| material.trace_neighbour)
            .and_then(|p| nearest_neighbour(&table, p, material.optics().reflectance >= 1.0))
            .and_then(|(q, shape)| {
                let (cube, _) = probes.get(q).ok()?;
                Some(((*table.slots.get(&q)?, shape), cube.image.clone(), table.skyboxes.get(&q).cloned()))
            });
        let probe = probe_entity.and_then(|p| Some((p, probes.get(p).ok()?)));
        let mut exit = match (material.exit.sanitized().0, mesh) {
            (ExitSurface::Auto, Some(mesh)) => match resolved.0.get(&mesh.id()) {
                Some(exit) => *exit,
                // A mesh still loading refracts at one interface until it is there.
                None => match meshes.get(mesh.id()).map(super::mesh_positions) {
                    Some(Ok(Some(positions))) => {
                        *resolved.0.entry(mesh.id()).or_insert(ExitSurface::Auto.resolve(&positions))
                    }
                    Some(Err(why)) => {
                        warn!(
                            "RefractiveMaterial of {entity}: ExitSurface::Auto needs the vertices of mesh {}, \
                             but {why}; it refracts at one interface",
                            mesh.id()
                        );
                        *resolved.0.entry(mesh.id()).or_insert(ExitSurface::None)
                    }
                    _ => ExitSurface::None,
                },
            },
            (ExitSurface::Auto, None) => ExitSurface::None,
            (other, _) => other,
        };
        let exit_map = match (exit, mesh) {
            (ExitSurface::Mesh, Some(mesh)) => exit_maps.get(&mesh.0, entity),
            _ => None,
        };
        if exit == ExitSurface::Mesh && exit_map.is_none() {
            // Until its exit map is built, the object refracts at one interface.
            exit = ExitSurface::None;
        }
        // With a probe, its cubemap, sky and row; without, your own cubemap while usable. A
        // rough material reads the probe's GGX chain once it is filtered (the cubemap's own
        // mips until then).
        let (environment, sky, probe_slot, chain) = match probe {
            Some((p, (cube, chain))) => (
                Some(cube.image.clone()),
                table.skyboxes.get(&p).cloned(),
                table.slots.get(&p).copied(),
                chain.map(|c| c.0.clone()),
            ),
            None => (own_cubemaps.usable(handle.id(), entity, &material.environment), None, None, None),
        };
        let rough_environment = material.is_rough().then(|| chain.or_else(|| environment.clone())).flatten();
        let binding = MaterialBinding {
            environment,
            sky,
            rough_environment,
            probe_slot,
            exit,
            exit_map_sphere: exit_map.as_ref().map_or(Vec4::ZERO, |(_, sphere)| *sphere),
            exit_map: exit_map.map(|(h, _)| h),
            neighbour: neighbour.as_ref().map(|(n, _, _)| *n),
            neighbour_environment: neighbour.as_ref().map(|(_, cube, _)| cube.clone()),
            neighbour_sky: neighbour.and_then(|(_, _, sky)| sky),
            planar: planar.binding(entity),
        };
        let original = shared.0.get(&handle.id()).copied().unwrap_or(handle.id());
        match bound.get(&handle.id()) {
            None => {
                bound.insert(handle.id(), binding.clone());
            }
            Some(other) if *other == binding => continue,
            Some(_) => {
                // Shared with an entity that needs another binding: this entity gets a copy.
                let copy = RefractiveMaterial { binding: binding.clone(), ..material.clone() };
                info!(
                    "RefractiveMaterial {} is shared by entities of different probes or exit surfaces; \
                     {entity} gets its own copy",
                    handle.id()
                );
                let new = materials.add(copy);
                bound.insert(new.id(), binding);
                shared.0.insert(new.id(), original);
                handle.0 = new;
                continue;
            }
        }
        if material.binding != binding
            && let Some(mut material) = materials.get_mut(&handle.0)
        {
            material.binding = binding;
        }
    }
}
