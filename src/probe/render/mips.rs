//! The probe cubemap's mip chain (L. Williams, "Pyramidal Parametrics", SIGGRAPH 1983).
//!
//! Right after a frame's faces are copied into a cubemap (`copy`), every level below the first
//! is rebuilt from the one above: each texel the mean of the 2×2 it covers, one compute
//! dispatch per level for all six faces. The last level (1 × 1) holds the mean over all six
//! faces in every face, so that a material reads the environment's mean in one texel (what
//! light leaving a glass mesh after its last internal bounce sees, `optics::exit::InnerPath`).
//! The distance search reads level 0 only (through the nearest-texel sampler); the alpha of
//! the coarser levels (mean distances) is unused.

use bevy::asset::{embedded_asset, load_embedded_asset};
use bevy::ecs::system::SystemParam;
use bevy::platform::collections::HashMap;
use bevy::prelude::*;
use bevy::render::render_asset::RenderAssets;
use bevy::render::render_resource::binding_types::{texture_2d_array, texture_storage_2d_array};
use bevy::render::render_resource::{
    BindGroup, BindGroupEntries, BindGroupLayoutDescriptor, BindGroupLayoutEntries, CachedComputePipelineId,
    CommandEncoder, ComputePassDescriptor, ComputePipelineDescriptor, PipelineCache, ShaderStages,
    StorageTextureAccess, TextureId, TextureSampleType, TextureViewDescriptor, TextureViewDimension,
};
use bevy::render::renderer::RenderDevice;
use bevy::render::texture::GpuImage;
use bevy::render::{RenderApp, RenderStartup};

use crate::cubemap;

pub(super) fn plugin(app: &mut App) {
    embedded_asset!(app, "mips.wgsl");
    let Some(render_app) = app.get_sub_app_mut(RenderApp) else {
        return;
    };
    render_app.init_resource::<MipBindGroups>().add_systems(RenderStartup, init_pipeline);
}

#[derive(Resource)]
struct MipPipeline {
    layout: BindGroupLayoutDescriptor,
    downsample: CachedComputePipelineId,
    sphere_mean: CachedComputePipelineId,
}

fn init_pipeline(mut commands: Commands, pipeline_cache: Res<PipelineCache>, asset_server: Res<AssetServer>) {
    let layout = BindGroupLayoutDescriptor::new(
        "bevy_prism probe mips",
        &BindGroupLayoutEntries::sequential(
            ShaderStages::COMPUTE,
            (
                texture_2d_array(TextureSampleType::Float { filterable: false }),
                texture_storage_2d_array(cubemap::FORMAT, StorageTextureAccess::WriteOnly),
            ),
        ),
    );
    let shader = load_embedded_asset!(asset_server.as_ref(), "mips.wgsl");
    let queue = |entry: &'static str| {
        pipeline_cache.queue_compute_pipeline(ComputePipelineDescriptor {
            label: Some(format!("bevy_prism probe mips: {entry}").into()),
            layout: vec![layout.clone()],
            shader: shader.clone(),
            entry_point: Some(entry.into()),
            ..default()
        })
    };
    let (downsample, sphere_mean) = (queue("downsample"), queue("sphere_mean"));
    commands.insert_resource(MipPipeline { layout, downsample, sphere_mean });
}

/// Per cubemap, its texture and one bind group per level below the first (the level above it
/// read, it written). Kept while that texture lives: views and bind groups are not rebuilt per
/// frame.
#[derive(Resource, Default)]
struct MipBindGroups(HashMap<AssetId<Image>, (TextureId, Vec<BindGroup>)>);

/// What [`MipChains::rebuild`] needs (render world).
#[derive(SystemParam)]
pub(super) struct MipChains<'w> {
    pipeline: Option<Res<'w, MipPipeline>>,
    pipeline_cache: Res<'w, PipelineCache>,
    device: Res<'w, RenderDevice>,
    groups: ResMut<'w, MipBindGroups>,
}

impl MipChains<'_> {
    /// Rebuilds the mip chains of `cubes` (cubemaps whose faces were copied this frame) after
    /// the copies in `encoder`. Does nothing until the pipeline is compiled.
    pub(super) fn rebuild(
        &mut self,
        encoder: &mut CommandEncoder,
        images: &RenderAssets<GpuImage>,
        cubes: &[AssetId<Image>],
    ) {
        // Cubemaps that are gone or got a new texture let go of their bind groups.
        self.groups.0.retain(|id, (texture, _)| images.get(*id).is_some_and(|i| i.texture.id() == *texture));
        if cubes.is_empty() {
            return;
        }
        let Some(pipeline) = &self.pipeline else { return };
        let (Some(downsample), Some(sphere_mean)) = (
            self.pipeline_cache.get_compute_pipeline(pipeline.downsample),
            self.pipeline_cache.get_compute_pipeline(pipeline.sphere_mean),
        ) else {
            return;
        };
        let layout = self.pipeline_cache.get_bind_group_layout(&pipeline.layout);
        let mut pass = encoder.begin_compute_pass(&ComputePassDescriptor {
            label: Some("bevy_prism probe mips"),
            timestamp_writes: None,
        });
        for &id in cubes {
            let Some(cube) = images.get(id) else { continue };
            let levels = cube.texture.mip_level_count();
            if levels < 2 {
                continue;
            }
            let (_, groups) = self.groups.0.entry(id).or_insert_with(|| {
                let view = |level: u32| {
                    cube.texture.create_view(&TextureViewDescriptor {
                        label: Some("bevy_prism probe mip level"),
                        dimension: Some(TextureViewDimension::D2Array),
                        base_mip_level: level,
                        mip_level_count: Some(1),
                        ..default()
                    })
                };
                let groups = (1..levels)
                    .map(|level| {
                        self.device.create_bind_group(
                            "bevy_prism probe mips",
                            &layout,
                            &BindGroupEntries::sequential((&view(level - 1), &view(level))),
                        )
                    })
                    .collect();
                (cube.texture.id(), groups)
            });
            let size = cube.texture.width();
            for (level, group) in (1..levels).zip(groups.iter()) {
                pass.set_bind_group(0, group, &[]);
                if level + 1 < levels {
                    let texels = (size >> level).max(1);
                    pass.set_pipeline(downsample);
                    pass.dispatch_workgroups(texels.div_ceil(8), texels.div_ceil(8), 6);
                } else {
                    pass.set_pipeline(sphere_mean);
                    pass.dispatch_workgroups(1, 1, 1);
                }
            }
        }
    }
}
