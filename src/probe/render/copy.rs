//! The face-to-cubemap copy, and why it makes multi-bounce reflections deterministic.
//!
//! Capture cameras render into six plain 2D face images per probe. Materials never sample
//! those; they sample the probe's cubemap, which only this module writes: one
//! `copy_texture_to_texture` per face rendered this frame, encoded
//!
//! - at the start of the first non-capture `Camera3d` of the frame (before its prepass), or
//! - after all cameras, if no such camera rendered (a probe-only app, a 2D-only main view).
//!
//! All capture cameras have [`CAPTURE_ORDER`](crate::probe::CAPTURE_ORDER) and so render before any
//! other camera. Every capture of frame *t* therefore reads the cubemaps of frame *t − 1*
//! (whatever the spawn or camera order), while every other camera reads frame *t*. Two facing
//! mirrors show one more nested reflection each frame. The cost is one GPU copy per face.

use bevy::core_pipeline::schedule::camera_driver;
use bevy::core_pipeline::{Core3d, Core3dSystems};
use bevy::prelude::*;
use bevy::render::camera::ExtractedCamera;
use bevy::render::render_asset::RenderAssets;
use bevy::render::render_resource::{Extent3d, Origin3d, TexelCopyTextureInfo, TextureAspect};
use bevy::render::renderer::{RenderContext, RenderGraph, RenderGraphSystems, ViewQuery};
use bevy::render::texture::GpuImage;
use bevy::render::{Render, RenderApp, RenderSystems};

use super::mips::MipChains;
use crate::probe::ProbeFaceTarget;

/// Face copies of the current frame (render world).
#[derive(Resource, Default)]
struct PendingFaceCopies {
    copies: Vec<ProbeFaceTarget>,
    done: bool,
}

pub(super) fn plugin(app: &mut App) {
    let Some(render_app) = app.get_sub_app_mut(RenderApp) else {
        return;
    };
    render_app
        .init_resource::<PendingFaceCopies>()
        .add_systems(Render, collect_face_copies.in_set(RenderSystems::PrepareResources))
        .add_systems(Core3d, copy_before_main_view.before(Core3dSystems::Prepass))
        .add_systems(RenderGraph, copy_after_cameras.in_set(RenderGraphSystems::Render).after(camera_driver));
}

/// Lists the faces whose capture cameras render this frame (inactive cameras have no
/// `ExtractedCamera`).
fn collect_face_copies(
    faces: Query<&ProbeFaceTarget, With<ExtractedCamera>>,
    mut pending: ResMut<PendingFaceCopies>,
) {
    pending.copies.clear();
    pending.copies.extend(faces.iter().copied());
    pending.done = false;
}

fn copy_before_main_view(
    _view: ViewQuery<(), (With<ExtractedCamera>, Without<ProbeFaceTarget>)>,
    pending: ResMut<PendingFaceCopies>,
    images: Res<RenderAssets<GpuImage>>,
    mips: MipChains,
    ctx: RenderContext,
) {
    encode_copies(pending, &images, mips, ctx);
}

fn copy_after_cameras(
    pending: ResMut<PendingFaceCopies>,
    images: Res<RenderAssets<GpuImage>>,
    mips: MipChains,
    ctx: RenderContext,
) {
    encode_copies(pending, &images, mips, ctx);
}

/// The copies, then the mip chains of the cubemaps they wrote.
fn encode_copies(
    mut pending: ResMut<PendingFaceCopies>,
    images: &RenderAssets<GpuImage>,
    mut mips: MipChains,
    mut ctx: RenderContext,
) {
    if pending.done {
        return;
    }
    pending.done = true;
    let mut written = Vec::new();
    for copy in &pending.copies {
        // Images not yet on the GPU (first frame) are skipped; the cubemap stays as it was.
        let (Some(face), Some(cube)) = (images.get(copy.face), images.get(copy.cube)) else {
            continue;
        };
        let size = face.texture.size();
        if cube.texture.width() != size.width || cube.texture.depth_or_array_layers() <= copy.layer {
            continue;
        }
        ctx.command_encoder().copy_texture_to_texture(
            face.texture.as_image_copy(),
            TexelCopyTextureInfo {
                texture: &cube.texture,
                mip_level: 0,
                origin: Origin3d { x: 0, y: 0, z: copy.layer },
                aspect: TextureAspect::All,
            },
            Extent3d { depth_or_array_layers: 1, ..size },
        );
        if !written.contains(&copy.cube) {
            written.push(copy.cube);
        }
    }
    mips.rebuild(ctx.command_encoder(), images, &written);
}
