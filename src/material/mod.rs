//! [`RefractiveMaterial`]: mirror reflection and refraction through the object, from a
//! probe's cubemap.
//!
//! For each fragment the shader builds the view ray `I` from the camera, reflects it about the
//! surface normal (`R = I − 2(N·I)N`) and refracts it with Snell's law (`η = n₁/n₂`).
//!
//! - **Lookups** ([`RefractiveMaterial::lookup`], [`CubeLookup`]): a ray leaving a point of the
//!   object reads the probe cubemap either by its direction alone, from the probe centre (the
//!   classic environment map: everything captured is far away), or, by default, by searching
//!   the cubemap's distances along the real ray (Szirmay-Kalos et al. 2005; see
//!   [`optics::lookup`]). Rays that escape everything the probe captured take the probe's sky.
//! - **The exit surface** ([`RefractiveMaterial::exit`], [`ExitSurface`]): the refracted ray is
//!   followed through the object to where it leaves (an analytic sphere or box, or the mesh's
//!   own distance map), refracted again there, and the part Fresnel or total internal
//!   reflection keeps inside is followed for
//!   [`internal_bounces`](RefractiveMaterial::internal_bounces) more exits (see
//!   [`optics::exit`]). [`ExitSurface::None`] is the seed report's single interface.
//! - **Neighbours** ([`RefractiveMaterial::trace_neighbour`], on for mirrors): a searched ray
//!   that meets the nearest other probe's glass sphere or box is traced through its exact shape and
//!   shaded from that object's own probe, not read as this probe's centre saw it (glass and
//!   mirrors look different from every point; see [`optics::neighbour`]).
//! - **Fresnel.** Reflection is weighted by `F` and refraction by `1 − F`, so no energy is
//!   created: exact unpolarised dielectric Fresnel by default (Born & Wolf §1.5.2), Schlick's
//!   approximation (Schlick 1994), or the seed report's `1 − N·V`. The mirror `reflectance`
//!   `ρ` raises it: `F' = ρ + (1 − ρ)F` (`ρ = 1` is a perfect mirror).
//! - **Total internal reflection.** Beyond the critical angle `arcsin(1/n)` everything is
//!   reflected: at inner exits, and where the eye is inside the object (back faces).
//! - **Dispersion.** With a finite Abbe number `V_d`, the index follows the Cauchy fit
//!   `n(λ) = A + B/λ²` through `n_d` with `n_F − n_C = (n_d − 1)/V_d`
//!   ([`optics::dispersed_ior`]); the whole path through the object is traced per colour
//!   channel ([`optics::CHANNEL_WAVELENGTHS`]) or at `N` wavelengths weighted to RGB by the CIE
//!   colour matching functions ([`optics::spectral_samples`]).
//! - **Absorption.** Beer–Lambert, parameterised as glTF's `KHR_materials_volume`: light keeps
//!   `attenuation_color` after `attenuation_distance`, along each inner segment of the path
//!   (with no exit surface: `thickness · cos θt`, exact for a sphere of diameter `thickness`),
//!   and over the eye distance when the eye is inside.
//! - **Roughness** ([`RefractiveMaterial::roughness`], GGX `α = roughness²`): every ray reads
//!   the probe's cubemap prefiltered with the GGX lobe at the point its search found, the
//!   reflection along the lobe's dominant direction and refracted rays with the narrower lobe
//!   a rough interface gives them, and the surface keeps the lobe's single-scattering albedo
//!   (Walter et al. 2007; Karis 2013's split sum; see [`optics::rough`]). Bevy's lights add
//!   their GGX highlights to the reflected lobe, through Bevy's clusters and shadow maps
//!   (`bevy_pbr::lighting`); a smooth surface shows none, as in a path tracer.
//! - **Planar mirrors** (`crate::planar`): a smooth mirror on a flat mesh or slab, seen by a
//!   camera with a planar view of it, takes `env(R)` from that view at the fragment's own
//!   position (the camera mirrored in the plane sees there what the reflected ray meets).
//! - Finally `colour = mix(tint · (F'·env(R) + (1 − F')·through), base_color, base_color_mix)`
//!   (times the albedo `E(μ, α)` when rough).
//!
//! Every formula has a CPU twin in [`optics`](crate::optics)
//! ([`optics::SurfaceOptics::shade_through`] is the whole fragment shader), which the tests use
//! to predict pixels.
//!
//! ## Which cubemap a material samples
//! The plugin binds a cubemap to every material (its hidden [`MaterialBinding`]): an entity with
//! [`UseProbe`] samples the named probe; otherwise the entity itself or its nearest ancestor
//! with a [`ReflectionProbe`](crate::ReflectionProbe) (so the meshes of a glTF scene under a
//! probe root use that probe). An entity that resolves to no probe samples the
//! [`environment`](RefractiveMaterial::environment) you set (for example a skybox cubemap);
//! the plugin never writes your settings. If one material asset is shared by
//! entities that resolve to *different* probes, each further probe's entities get their own
//! copy of the material (logged once), since a material binds one cubemap. An image of your
//! own that is not a filterable cube texture, or a file that fails to load, is not bound, with
//! an error ([`check_cube_texture`] says why), until it is one; meanwhile the material renders
//! without it.

use bevy::asset::embedded_asset;
use bevy::prelude::*;

use crate::probe::ProbeSystems;

mod asset;
mod auto_probe;
mod binding;
mod capture_twins;
mod environment;
mod exit_maps;
mod pipeline;

pub use asset::{
    DEFAULT_INTERNAL_BOUNCES, MAX_INTERNAL_BOUNCES, MaterialBinding, RefractiveMaterial, UseProbe,
};
pub(crate) use auto_probe::ShareAutoProbe;
pub use auto_probe::{AutoProbe, AutoProbes};
pub use capture_twins::CAPTURE_MIRROR_SEARCH;
pub use capture_twins::CaptureShading;
pub(crate) use capture_twins::CaptureTwin;
pub use environment::check_cube_texture;

/// Registers the material; added by [`PrismPlugin`](crate::PrismPlugin).
pub struct RefractiveMaterialPlugin;

impl Plugin for RefractiveMaterialPlugin {
    fn build(&self, app: &mut App) {
        embedded_asset!(app, "refractive.wgsl");
        crate::optics::plugin(app);
        app.add_plugins(MaterialPlugin::<RefractiveMaterial>::default())
            .register_type::<RefractiveMaterial>()
            .register_type::<UseProbe>()
            .add_plugins((
                binding::plugin,
                exit_maps::plugin,
                capture_twins::plugin,
                environment::plugin,
                auto_probe::plugin,
            ))
            .add_systems(
                PostUpdate,
                (
                    (
                        report_bad_materials,
                        report_missing_vertex_data,
                        recapture_on_material_edits,
                        (
                            binding::update_probe_table,
                            exit_maps::update_exit_maps,
                            binding::bind_materials.after(crate::planar::PlanarSystems),
                            capture_twins::update_capture_twins,
                        )
                            .chain(),
                    )
                        .after(ProbeSystems::Update)
                        .before(bevy::camera::visibility::VisibilitySystems::CheckVisibility),
                    capture_twins::swap_twins_into_captures.after(ProbeSystems::ExcludeSelf),
                    binding::tag_samplers.after(ProbeSystems::Capture).before(ProbeSystems::Update),
                    // After bounds and planar mirrors are known, before probes get their captures.
                    auto_probe::assign_auto_probes
                        .after(bevy::transform::TransformSystems::Propagate)
                        .after(bevy::camera::visibility::VisibilitySystems::CalculateBounds)
                        .after(crate::planar::PlanarSystems)
                        .before(ProbeSystems::Capture),
                ),
            );
    }

    fn finish(&self, app: &mut App) {
        if let Some(mut images) = app.world_mut().get_resource_mut::<Assets<Image>>() {
            let _ = images.insert(pipeline::NEAREST_SAMPLER.id(), pipeline::nearest_sampler_image());
            let _ = images.insert(pipeline::ALBEDO_TABLE.id(), pipeline::albedo_table_image());
        }
    }
}

/// The vertex positions of a triangle mesh, if it has them as `Float32x3`; an error if its
/// data has left the main world ([`MESH_IN_RENDER_WORLD_ONLY`]).
pub(crate) fn mesh_positions(mesh: &Mesh) -> Result<Option<Vec<Vec3>>, &'static str> {
    match mesh.try_attribute_option(Mesh::ATTRIBUTE_POSITION) {
        Err(_) => Err(MESH_IN_RENDER_WORLD_ONLY),
        Ok(Some(bevy::mesh::VertexAttributeValues::Float32x3(p))) => {
            Ok(Some(p.iter().map(|p| Vec3::from(*p)).collect()))
        }
        Ok(_) => Ok(None),
    }
}

/// Why the plugin cannot read a mesh's vertices: Bevy drops a mesh's data from the main world
/// once it is on the GPU when its `asset_usage` is `RENDER_WORLD` only.
const MESH_IN_RENDER_WORLD_ONLY: &str =
    "its data is in the render world only (RenderAssetUsages::RENDER_WORLD; keep MAIN_WORLD too)";

/// Marks the materials that `uses` picks as changed, so that Bevy prepares their bind groups
/// again: a storage buffer they bind that outgrew its GPU buffer is a new GPU buffer.
pub(crate) fn rebind(materials: &mut Assets<RefractiveMaterial>, uses: impl Fn(&RefractiveMaterial) -> bool) {
    let users: Vec<_> = materials.iter().filter(|(_, m)| uses(m)).map(|(id, _)| id).collect();
    for id in users {
        if let Some(material) = materials.get_mut(id) {
            material.into_inner();
        }
    }
}

/// Edited materials look different in captures: `OnChange` probes re-capture.
fn recapture_on_material_edits(
    mut events: MessageReader<AssetEvent<RefractiveMaterial>>,
    copies: Res<capture_twins::TwinMaterials>,
    mut recapture: MessageWriter<crate::probe::RecaptureProbes>,
) {
    let edited = events.read().fold(false, |any, e| {
        any | matches!(e, AssetEvent::Added { id } | AssetEvent::Modified { id } if !copies.is_copy(*id))
    });
    if edited {
        recapture.write(crate::probe::RecaptureProbes);
    }
}

/// Warns once per added or changed material about values outside their ranges, naming the
/// material and the entities that use it.
fn report_bad_materials(
    mut events: MessageReader<AssetEvent<RefractiveMaterial>>,
    materials: Res<Assets<RefractiveMaterial>>,
    users: Query<(Entity, &MeshMaterial3d<RefractiveMaterial>)>,
    copies: Res<capture_twins::TwinMaterials>,
) {
    for event in events.read() {
        if let AssetEvent::Added { id } | AssetEvent::Modified { id } = event
            && !copies.is_copy(*id)
            && let Some(material) = materials.get(*id)
        {
            let problems = material.sanitized().1;
            if problems.is_empty() {
                continue;
            }
            let entities: Vec<String> =
                users.iter().filter(|(_, m)| m.id() == *id).map(|(e, _)| e.to_string()).collect();
            for problem in problems {
                warn!("RefractiveMaterial {id} (entities [{}]): {problem}", entities.join(", "));
            }
        }
    }
}

/// Warns once per entity and mesh-material pair whose material reads a texture its mesh cannot
/// map: no UVs (every texture), or no tangents (a normal map). The shader then leaves the
/// texture out. Entities are looked at only when their mesh or material changed, and until both
/// are loaded.
fn report_missing_vertex_data(
    users: Query<
        (Entity, Ref<Mesh3d>, Ref<MeshMaterial3d<RefractiveMaterial>>),
        Without<capture_twins::CaptureTwin>,
    >,
    materials: Res<Assets<RefractiveMaterial>>,
    meshes: Res<Assets<Mesh>>,
    mut mesh_events: MessageReader<AssetEvent<Mesh>>,
    mut material_events: MessageReader<AssetEvent<RefractiveMaterial>>,
    mut pending: Local<bevy::platform::collections::HashSet<Entity>>,
    mut warned: Local<
        bevy::platform::collections::HashMap<Entity, (AssetId<Mesh>, AssetId<RefractiveMaterial>)>,
    >,
) {
    use bevy::platform::collections::HashSet;
    fn changed<A: Asset>(e: &AssetEvent<A>) -> Option<AssetId<A>> {
        match e {
            AssetEvent::Added { id }
            | AssetEvent::Modified { id }
            | AssetEvent::LoadedWithDependencies { id } => Some(*id),
            _ => None,
        }
    }
    let new_meshes: HashSet<AssetId<Mesh>> = mesh_events.read().filter_map(changed).collect();
    let new_materials: HashSet<AssetId<RefractiveMaterial>> =
        material_events.read().filter_map(changed).collect();
    for (entity, mesh, handle) in &users {
        if mesh.is_changed()
            || handle.is_changed()
            || new_meshes.contains(&mesh.id())
            || new_materials.contains(&handle.id())
        {
            pending.insert(entity);
        }
    }
    warned.retain(|e, _| users.contains(*e));
    pending.retain(|entity| {
        let Ok((_, mesh, handle)) = users.get(*entity) else { return false };
        let pair = (mesh.id(), handle.id());
        let (Some(material), Some(mesh)) = (materials.get(&handle.0), meshes.get(&mesh.0)) else {
            // Not loaded yet: looked at again next frame.
            return true;
        };
        if !material.reads_textures() {
            return false;
        }
        // A mesh whose data went to the render world only cannot be asked: Bevy's own
        // specialisation still decides, and nothing is said.
        let (Ok(uvs), Ok(tangents)) = (
            mesh.try_contains_attribute(Mesh::ATTRIBUTE_UV_0),
            mesh.try_contains_attribute(Mesh::ATTRIBUTE_TANGENT),
        ) else {
            return false;
        };
        let problem = if !uvs {
            "its mesh has no UVs (Mesh::ATTRIBUTE_UV_0): its textures are not read"
        } else if material.normal_map_texture.is_some() && !tangents {
            "its mesh has no tangents: the normal map is not read (call Mesh::generate_tangents)"
        } else {
            return false;
        };
        if warned.insert(*entity, pair) != Some(pair) {
            warn!("RefractiveMaterial {} (entity {entity}): {problem}", handle.id());
        }
        false
    });
}
