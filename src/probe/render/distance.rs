//! The distance pass: each capture view stores, per texel, the distance from the probe centre
//! to the surface it sees, in the alpha channel of its face image (and so of the cubemap).
//!
//! After a capture view's main passes, one full-screen pass reads the view's main texture and
//! depth buffer and writes the face image: the colour as the main passes left it, and in alpha
//! `near / depth · √(1 + x² + y²)`. Bevy's perspective is infinite reverse-Z, so `near / depth`
//! is the distance along the view axis, and `√(1 + x² + y²)` turns it into the length of the
//! ray through NDC `(x, y)` of a 90° face. Texels where nothing was drawn (depth 0: the sky or
//! the clear colour) get [`BACKGROUND_DISTANCE`](crate::cubemap::BACKGROUND_DISTANCE). The face
//! is then copied into the cubemap (`copy`).
//!
//! This pass takes the place of Bevy's upscaling blit, which capture views skip
//! ([`skip_upscaling`]): a face is the size of its view and needs no tone mapping, so the blit
//! only copied the main texture into the face image, one full-screen pass and one render pass
//! per view more.
//!
//! This is the distance map of Szirmay-Kalos et al., "Approximate Ray-Tracing on the GPU with
//! Distance Impostors" (Computer Graphics Forum 24(3), 2005); the material searches it along
//! reflected and refracted rays (`optics/lookup.wgsl`).

use bevy::asset::{embedded_asset, load_embedded_asset};
use bevy::core_pipeline::upscaling::ViewUpscalingPipeline;
use bevy::core_pipeline::{Core3d, Core3dSystems, FullscreenShader};
use bevy::platform::collections::HashMap;
use bevy::prelude::*;
use bevy::render::extract_component::{ComponentUniforms, DynamicUniformIndex, UniformComponentPlugin};
use bevy::render::render_resource::binding_types::{texture_2d, texture_depth_2d, uniform_buffer};
use bevy::render::render_resource::{
    BindGroup, BindGroupEntries, BindGroupLayoutDescriptor, BindGroupLayoutEntries, BufferId,
    CachedRenderPipelineId, ColorTargetState, ColorWrites, FragmentState, LoadOp, Operations, PipelineCache,
    RenderPassColorAttachment, RenderPassDescriptor, RenderPipelineDescriptor, ShaderStages, StoreOp,
    TextureSampleType, TextureViewId,
};
use bevy::render::renderer::{RenderContext, RenderDevice, ViewQuery};
use bevy::render::view::{ViewDepthTexture, ViewTarget};
use bevy::render::{Render, RenderApp, RenderStartup, RenderSystems};

use crate::cubemap;
use crate::probe::{CaptureDistance, ProbeFaceTarget};

pub(super) fn plugin(app: &mut App) {
    embedded_asset!(app, "distance.wgsl");
    app.add_plugins(UniformComponentPlugin::<CaptureDistance>::default());
    let Some(render_app) = app.get_sub_app_mut(RenderApp) else {
        return;
    };
    render_app
        .init_resource::<DistanceBindGroups>()
        .add_systems(RenderStartup, init_pipeline)
        .add_systems(Render, prepare_bind_groups.in_set(RenderSystems::PrepareBindGroups))
        .add_systems(Render, skip_upscaling.after(RenderSystems::Prepare).before(RenderSystems::Render))
        .add_systems(Core3d, write_distances.in_set(Core3dSystems::EarlyPostProcess));
}

#[derive(Resource)]
struct DistancePipeline {
    layout: BindGroupLayoutDescriptor,
    pipeline: CachedRenderPipelineId,
}

fn init_pipeline(
    mut commands: Commands,
    fullscreen: Res<FullscreenShader>,
    pipeline_cache: Res<PipelineCache>,
    asset_server: Res<AssetServer>,
) {
    let layout = BindGroupLayoutDescriptor::new(
        "bevy_prism capture distance",
        &BindGroupLayoutEntries::sequential(
            ShaderStages::FRAGMENT,
            (
                texture_depth_2d(),
                uniform_buffer::<CaptureDistance>(true),
                texture_2d(TextureSampleType::Float { filterable: false }),
            ),
        ),
    );
    let pipeline = pipeline_cache.queue_render_pipeline(RenderPipelineDescriptor {
        label: Some("bevy_prism capture distance".into()),
        layout: vec![layout.clone()],
        vertex: fullscreen.to_vertex_state(),
        fragment: Some(FragmentState {
            shader: load_embedded_asset!(asset_server.as_ref(), "distance.wgsl"),
            targets: vec![Some(ColorTargetState {
                format: cubemap::FORMAT,
                blend: None,
                write_mask: ColorWrites::ALL,
            })],
            ..default()
        }),
        ..default()
    });
    commands.insert_resource(DistancePipeline { layout, pipeline });
}

/// Bind groups of the active capture views, rebuilt only when a view's textures or the uniform
/// buffer change.
#[derive(Resource, Default)]
struct DistanceBindGroups(HashMap<Entity, ((TextureViewId, TextureViewId, BufferId), BindGroup)>);

/// Capture views write their face image in the distance pass, so Bevy's upscaling blit, which
/// runs only for views with a blit pipeline, gets none for them.
fn skip_upscaling(
    mut commands: Commands,
    views: Query<Entity, (With<ProbeFaceTarget>, With<ViewUpscalingPipeline>)>,
) {
    for view in &views {
        commands.entity(view).remove::<ViewUpscalingPipeline>();
    }
}

fn prepare_bind_groups(
    views: Query<
        (Entity, &ViewDepthTexture, &ViewTarget),
        (With<ProbeFaceTarget>, With<DynamicUniformIndex<CaptureDistance>>),
    >,
    pipeline: Option<Res<DistancePipeline>>,
    pipeline_cache: Res<PipelineCache>,
    uniforms: Res<ComponentUniforms<CaptureDistance>>,
    device: Res<RenderDevice>,
    mut groups: ResMut<DistanceBindGroups>,
) {
    let (Some(pipeline), Some(binding), Some(buffer)) =
        (pipeline, uniforms.uniforms().binding(), uniforms.uniforms().buffer())
    else {
        groups.0.clear();
        return;
    };
    // Views that stopped rendering (despawned or paused probes) let go of their textures.
    groups.0.retain(|e, _| views.contains(*e));
    for (entity, depth, target) in &views {
        let colour = target.main_texture_view();
        let key = (depth.view().id(), colour.id(), buffer.id());
        if groups.0.get(&entity).is_some_and(|(k, _)| *k == key) {
            continue;
        }
        let group = device.create_bind_group(
            "bevy_prism capture distance",
            &pipeline_cache.get_bind_group_layout(&pipeline.layout),
            &BindGroupEntries::sequential((depth.view(), binding.clone(), colour)),
        );
        groups.0.insert(entity, (key, group));
    }
}

fn write_distances(
    view: ViewQuery<(&ViewTarget, &DynamicUniformIndex<CaptureDistance>), With<ProbeFaceTarget>>,
    pipeline: Option<Res<DistancePipeline>>,
    pipeline_cache: Res<PipelineCache>,
    groups: Res<DistanceBindGroups>,
    mut ctx: RenderContext,
) {
    let entity = view.entity();
    let (target, index) = view.into_inner();
    let Some(render_pipeline) = pipeline.and_then(|p| pipeline_cache.get_render_pipeline(p.pipeline)) else {
        return;
    };
    let Some((_, group)) = groups.0.get(&entity) else { return };
    // Every texel is written: nothing to load or clear.
    let Some(out) = target.out_texture_color_attachment(None) else { return };
    let mut pass = ctx.command_encoder().begin_render_pass(&RenderPassDescriptor {
        label: Some("bevy_prism capture distance"),
        color_attachments: &[Some(RenderPassColorAttachment {
            ops: Operations { load: LoadOp::Clear(Default::default()), store: StoreOp::Store },
            ..out
        })],
        depth_stencil_attachment: None,
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    });
    pass.set_pipeline(render_pipeline);
    pass.set_bind_group(0, group, &[index.index()]);
    pass.draw(0..3, 0..1);
}
