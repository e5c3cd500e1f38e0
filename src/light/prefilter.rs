//! The GGX prefilter: the compute passes that turn a cubemap into the maps of an
//! `EnvironmentMapLight` (render world).
//!
//! For each filter pass owed this frame (`filter`), one dispatch per level of the specular map
//! and one for the diffuse map, all reading the source cubemap's own mip chain:
//!
//! - **Specular**, level `k` of `L`: the split-sum prefilter of Karis 2013 ("Real Shading in
//!   Unreal Engine 4") for perceptual roughness `k / (L − 1)` (GGX `α` its square, the level
//!   Bevy's `StandardMaterial` and `optics::rough` read), view = normal, GGX-distributed
//!   half vectors, weights `n · l`; level 0 is the source's level 0.
//! - **Diffuse**: irradiance over π, the mean of cosine-distributed samples (what Bevy's
//!   diffuse environment map holds).
//!
//! Each sample reads the source at the level whose texels cover the solid angle the sample
//! stands for (filtered importance sampling: Křivánek & Colbert, "Real-time Shading with
//! Filtered Importance Sampling", EGSR 2008), so a few samples per texel give a smooth lobe:
//! [`RADIANCE_SAMPLES`] and [`IRRADIANCE_SAMPLES`], from one Hammersley set. The probe cubemap
//! already has that chain (box-filtered after each copy, `probe/render/mips.rs`).
//!
//! Why not Bevy's `GeneratedEnvironmentMapLight`: it rebuilds the source's mip chain, takes
//! 1024 level-0 samples per diffuse texel and 32–512 per specular texel, and makes new uniform
//! buffers, views and bind groups for every pass (resident memory grew by about 30 kB per pass
//! on lavapipe). Here views, buffers and bind groups are made once per set of textures and
//! kept while those live.

use bevy::asset::{embedded_asset, load_embedded_asset};
use bevy::diagnostic::FrameCount;
use bevy::light::EnvironmentMapLight;
use bevy::platform::collections::HashMap;
use bevy::prelude::*;
use bevy::render::render_asset::RenderAssets;
use bevy::render::render_resource::binding_types::{
    sampler, texture_cube, texture_storage_2d_array, uniform_buffer_sized,
};
use bevy::render::render_resource::{
    AddressMode, BindGroup, BindGroupEntries, BindGroupLayoutDescriptor, BindGroupLayoutEntries,
    BufferInitDescriptor, BufferUsages, CachedComputePipelineId, ComputePassDescriptor,
    ComputePipelineDescriptor, FilterMode, MipmapFilterMode, PipelineCache, SamplerBindingType,
    SamplerDescriptor, ShaderStages, StorageTextureAccess, TextureFormat, TextureId, TextureSampleType,
    TextureViewDescriptor, TextureViewDimension,
};
use bevy::render::renderer::{RenderContext, RenderDevice};
use bevy::render::texture::GpuImage;
use bevy::render::{Extract, ExtractSchedule, Render, RenderApp, RenderStartup, RenderSystems};

use super::filter::{EnvironmentFilter, FilterLog, FilterPass};

/// Samples per specular texel.
pub(crate) const RADIANCE_SAMPLES: u32 = 32;
/// Samples per diffuse texel.
pub(crate) const IRRADIANCE_SAMPLES: u32 = 32;

pub(super) fn plugin(app: &mut App) {
    embedded_asset!(app, "prefilter.wgsl");
    let Some(render_app) = app.get_sub_app_mut(RenderApp) else {
        return;
    };
    render_app
        .init_resource::<FilterJobs>()
        .init_resource::<FilterBindGroups>()
        .add_systems(RenderStartup, init_pipelines)
        .add_systems(ExtractSchedule, extract_jobs)
        // Before the cameras render, as Bevy's own filter: this frame's lights read the maps.
        .add_systems(
            Render,
            run_passes.after(RenderSystems::PrepareBindGroups).before(RenderSystems::Render),
        );
}

#[derive(Resource)]
struct PrefilterPipelines {
    layout: BindGroupLayoutDescriptor,
    radiance: CachedComputePipelineId,
    irradiance: CachedComputePipelineId,
}

fn init_pipelines(
    mut commands: Commands,
    pipeline_cache: Res<PipelineCache>,
    asset_server: Res<AssetServer>,
) {
    let layout = BindGroupLayoutDescriptor::new(
        "bevy_prism prefilter",
        &BindGroupLayoutEntries::sequential(
            ShaderStages::COMPUTE,
            (
                texture_cube(TextureSampleType::Float { filterable: true }),
                sampler(SamplerBindingType::Filtering),
                texture_storage_2d_array(TextureFormat::Rgba16Float, StorageTextureAccess::WriteOnly),
                uniform_buffer_sized(false, None),
            ),
        ),
    );
    let shader = load_embedded_asset!(asset_server.as_ref(), "prefilter.wgsl");
    let queue = |entry: &'static str| {
        pipeline_cache.queue_compute_pipeline(ComputePipelineDescriptor {
            label: Some(format!("bevy_prism prefilter: {entry}").into()),
            layout: vec![layout.clone()],
            shader: shader.clone(),
            entry_point: Some(entry.into()),
            ..default()
        })
    };
    let (radiance, irradiance) = (queue("radiance"), queue("irradiance"));
    commands.insert_resource(PrefilterPipelines { layout, radiance, irradiance });
}

/// One filter entity of the main world, as extracted this frame.
struct Job {
    entity: Entity,
    source: AssetId<Image>,
    specular: AssetId<Image>,
    diffuse: AssetId<Image>,
    /// A pass is owed this frame.
    run: bool,
}

#[derive(Resource, Default)]
struct FilterJobs(Vec<Job>);

fn extract_jobs(
    filters: Extract<Query<(Entity, &EnvironmentFilter, &EnvironmentMapLight, Has<FilterPass>)>>,
    mut jobs: ResMut<FilterJobs>,
) {
    jobs.0.clear();
    jobs.0.extend(filters.iter().map(|(entity, filter, light, run)| Job {
        entity,
        source: filter.source.id(),
        specular: light.specular_map.id(),
        diffuse: light.diffuse_map.id(),
        run,
    }));
}

/// Per filter entity: the textures its bind groups were made for, one bind group per specular
/// level, and the diffuse one (the uniform buffers live as long as the bind groups).
#[derive(Resource, Default)]
struct FilterBindGroups(HashMap<Entity, ([TextureId; 3], Vec<BindGroup>, BindGroup)>);

/// The constants of one dispatch (`Constants` in the shader).
fn constants(roughness: f32, samples: u32, source: &GpuImage) -> [u8; 16] {
    let mut bytes = [0u8; 16];
    bytes[0..4].copy_from_slice(&roughness.to_le_bytes());
    bytes[4..8].copy_from_slice(&samples.to_le_bytes());
    bytes[8..12].copy_from_slice(&(source.texture.width() as f32).to_le_bytes());
    // The last level of a probe cubemap is the mean over the sphere: no direction is left in it.
    let last = source.texture.mip_level_count().saturating_sub(2) as f32;
    bytes[12..16].copy_from_slice(&last.to_le_bytes());
    bytes
}

#[allow(clippy::too_many_arguments)]
fn run_passes(
    jobs: Res<FilterJobs>,
    pipelines: Option<Res<PrefilterPipelines>>,
    pipeline_cache: Res<PipelineCache>,
    images: Res<RenderAssets<GpuImage>>,
    device: Res<RenderDevice>,
    mut groups: ResMut<FilterBindGroups>,
    mut sampler: Local<Option<bevy::render::render_resource::Sampler>>,
    frame: Res<FrameCount>,
    log: Res<FilterLog>,
    mut ctx: RenderContext,
) {
    // Entities that are gone let go of their bind groups (and so of their textures).
    groups.0.retain(|e, _| jobs.0.iter().any(|j| j.entity == *e));
    let Some(pipelines) = pipelines else { return };
    let (Some(radiance), Some(irradiance)) = (
        pipeline_cache.get_compute_pipeline(pipelines.radiance),
        pipeline_cache.get_compute_pipeline(pipelines.irradiance),
    ) else {
        return;
    };
    let sampler = sampler.get_or_insert_with(|| {
        device.create_sampler(&SamplerDescriptor {
            label: Some("bevy_prism prefilter"),
            address_mode_u: AddressMode::ClampToEdge,
            address_mode_v: AddressMode::ClampToEdge,
            address_mode_w: AddressMode::ClampToEdge,
            mag_filter: FilterMode::Linear,
            min_filter: FilterMode::Linear,
            mipmap_filter: MipmapFilterMode::Linear,
            ..default()
        })
    });
    let layout = pipeline_cache.get_bind_group_layout(&pipelines.layout);
    for job in jobs.0.iter().filter(|j| j.run) {
        // Images not on the GPU yet: no pass, and none logged (the main world owes it again).
        let (Some(source), Some(specular), Some(diffuse)) =
            (images.get(job.source), images.get(job.specular), images.get(job.diffuse))
        else {
            continue;
        };
        let key = [source.texture.id(), specular.texture.id(), diffuse.texture.id()];
        let stale = groups.0.get(&job.entity).is_none_or(|(k, ..)| *k != key);
        if stale {
            let levels = specular.texture.mip_level_count();
            let group = |source_view: &bevy::render::render_resource::TextureView,
                         target: &GpuImage,
                         level: u32,
                         roughness: f32,
                         samples: u32| {
                let view = target.texture.create_view(&TextureViewDescriptor {
                    label: Some("bevy_prism prefilter target"),
                    dimension: Some(TextureViewDimension::D2Array),
                    base_mip_level: level,
                    mip_level_count: Some(1),
                    ..default()
                });
                let buffer = device.create_buffer_with_data(&BufferInitDescriptor {
                    label: Some("bevy_prism prefilter constants"),
                    contents: &constants(roughness, samples, source),
                    usage: BufferUsages::UNIFORM,
                });
                device.create_bind_group(
                    "bevy_prism prefilter",
                    &layout,
                    &BindGroupEntries::sequential((
                        source_view,
                        &*sampler,
                        &view,
                        buffer.as_entire_binding(),
                    )),
                )
            };
            // A cube view of the source whatever view its image asks for.
            let source_view = source.texture.create_view(&TextureViewDescriptor {
                label: Some("bevy_prism prefilter source"),
                dimension: Some(TextureViewDimension::Cube),
                ..default()
            });
            let last = levels.saturating_sub(1).max(1) as f32;
            let specular_groups = (0..levels)
                .map(|k| group(&source_view, specular, k, k as f32 / last, RADIANCE_SAMPLES))
                .collect();
            let diffuse_group = group(&source_view, diffuse, 0, 1.0, IRRADIANCE_SAMPLES);
            groups.0.insert(job.entity, (key, specular_groups, diffuse_group));
        }
        let (_, specular_groups, diffuse_group) = &groups.0[&job.entity];
        let mut pass = ctx.command_encoder().begin_compute_pass(&ComputePassDescriptor {
            label: Some("bevy_prism prefilter"),
            timestamp_writes: None,
        });
        pass.set_pipeline(radiance);
        let size = specular.texture.width();
        for (k, group) in specular_groups.iter().enumerate() {
            let texels = (size >> k).max(1);
            pass.set_bind_group(0, group, &[]);
            pass.dispatch_workgroups(texels.div_ceil(8), texels.div_ceil(8), 6);
        }
        pass.set_pipeline(irradiance);
        pass.set_bind_group(0, diffuse_group, &[]);
        let texels = diffuse.texture.width();
        pass.dispatch_workgroups(texels.div_ceil(8), texels.div_ceil(8), 6);
        drop(pass);
        log.0.lock().unwrap().push((job.entity, frame.0));
    }
}
