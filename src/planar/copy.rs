//! The copy of each planar view's image into its layer of the mirror's array texture, at the
//! start of the first later camera of the frame that is not a capture (planar views render
//! after the captures and before every other camera, deeper views first: `planar_order`), so
//! every view reads this frame's reflections.

use bevy::core_pipeline::schedule::camera_driver;
use bevy::core_pipeline::{Core3d, Core3dSystems};
use bevy::prelude::*;
use bevy::render::camera::ExtractedCamera;
use bevy::render::render_asset::RenderAssets;
use bevy::render::render_resource::{Extent3d, Origin3d, TexelCopyTextureInfo, TextureAspect};
use bevy::render::renderer::{RenderContext, RenderGraph, RenderGraphSystems, ViewQuery};
use bevy::render::texture::GpuImage;
use bevy::render::{Render, RenderApp, RenderSystems};

use super::PlanarViewTarget;
use crate::probe::ProbeFaceTarget;

/// Planar view copies of the current frame (render world).
#[derive(Resource, Default)]
struct PendingPlanarCopies {
    /// Each view's target, its camera order, and whether it was copied.
    copies: Vec<(PlanarViewTarget, isize, bool)>,
}

pub(super) fn plugin(app: &mut App) {
    let Some(render_app) = app.get_sub_app_mut(RenderApp) else {
        return;
    };
    render_app
        .init_resource::<PendingPlanarCopies>()
        .add_systems(Render, collect_copies.in_set(RenderSystems::PrepareResources))
        .add_systems(Core3d, copy_before_view.before(Core3dSystems::Prepass))
        .add_systems(RenderGraph, copy_after_cameras.in_set(RenderGraphSystems::Render).after(camera_driver));
}

/// Lists the planar views that render this frame (inactive cameras have no `ExtractedCamera`).
fn collect_copies(
    views: Query<(&PlanarViewTarget, &ExtractedCamera)>,
    mut pending: ResMut<PendingPlanarCopies>,
) {
    pending.copies.clear();
    pending.copies.extend(views.iter().map(|(target, camera)| (*target, camera.order, false)));
}

fn copy_before_view(
    view: ViewQuery<&ExtractedCamera, Without<ProbeFaceTarget>>,
    pending: ResMut<PendingPlanarCopies>,
    images: Res<RenderAssets<GpuImage>>,
    ctx: RenderContext,
) {
    encode_copies(pending, view.into_inner().order, &images, ctx);
}

fn copy_after_cameras(
    pending: ResMut<PendingPlanarCopies>,
    images: Res<RenderAssets<GpuImage>>,
    ctx: RenderContext,
) {
    encode_copies(pending, isize::MAX, &images, ctx);
}

/// Copies the views that rendered before a camera of order `before`.
fn encode_copies(
    mut pending: ResMut<PendingPlanarCopies>,
    before: isize,
    images: &RenderAssets<GpuImage>,
    mut ctx: RenderContext,
) {
    for (copy, order, done) in pending.copies.iter_mut() {
        if *done || *order >= before {
            continue;
        }
        *done = true;
        // Images not yet on the GPU are skipped; their rows say so (`PlanarRow::eye.w`).
        let (Some(view), Some(array)) = (images.get(copy.image), images.get(copy.array)) else {
            continue;
        };
        let size = view.texture.size();
        let room = array.texture.size();
        if size.width > room.width || size.height > room.height || room.depth_or_array_layers <= copy.layer {
            continue;
        }
        ctx.command_encoder().copy_texture_to_texture(
            view.texture.as_image_copy(),
            TexelCopyTextureInfo {
                texture: &array.texture,
                mip_level: 0,
                origin: Origin3d { x: 0, y: 0, z: copy.layer },
                aspect: TextureAspect::All,
            },
            Extent3d { depth_or_array_layers: 1, ..size },
        );
    }
}
