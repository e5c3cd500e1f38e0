//! Drops Bevy's per-view caches of views that no longer exist.
//!
//! Bevy 0.19.1 keys three render-world caches by `RetainedViewEntity` and never prunes them:
//! `BinUnpackingBindGroups` (bevy_pbr `render/gpu_preprocess.rs`: wgpu bind groups per view
//! and render phase, which keep that view's buffers alive), `ViewKeyCache` (`render/mesh.rs`)
//! and `ViewKeyPrepassCache` (`prepass/mod.rs`). Every capture camera a probe spawns (a new
//! probe, or new views for a new size) that renders adds entries, shadow cascade views
//! included, so spawning, resizing and despawning probes grew resident memory by about 23 kB
//! per cycle (`tests/render/memory.rs`, `probe_object_churn_returns_to_baseline`). This
//! keeps only the entries of the views extracted this frame; an inactive view that comes back
//! is specialized again, as Bevy already does for it. It serves every camera, not only ours.

use bevy::pbr::{BinUnpackingBindGroups, ViewKeyCache, ViewKeyPrepassCache};
use bevy::platform::collections::HashSet;
use bevy::prelude::*;
use bevy::render::view::{ExtractedView, RetainedViewEntity};
use bevy::render::{Render, RenderApp, RenderSystems};

pub(super) fn plugin(app: &mut App) {
    if let Some(render_app) = app.get_sub_app_mut(RenderApp) {
        render_app.add_systems(Render, drop_stale_view_caches.in_set(RenderSystems::Cleanup));
    }
}

fn drop_stale_view_caches(
    views: Query<&ExtractedView>,
    bin_unpacking: Option<ResMut<BinUnpackingBindGroups>>,
    view_keys: Option<ResMut<ViewKeyCache>>,
    prepass_keys: Option<ResMut<ViewKeyPrepassCache>>,
    mut live: Local<HashSet<RetainedViewEntity>>,
) {
    live.clear();
    live.extend(views.iter().map(|v| v.retained_view_entity));
    if let Some(mut groups) = bin_unpacking {
        groups.retain(|k, _| live.contains(&k.view));
    }
    if let Some(mut keys) = view_keys {
        keys.retain(|k, _| live.contains(k));
    }
    if let Some(mut keys) = prepass_keys {
        keys.retain(|k, _| live.contains(k));
    }
}
