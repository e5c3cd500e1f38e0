//! The render-world side of probes: what happens to the captured faces on the GPU.
//!
//! - `distance`: the distance pass, which writes each face texel's distance from the probe
//!   centre into its alpha channel;
//! - `copy`: the face-to-cubemap copy, placed so that multi-bounce reflections are
//!   deterministic;
//! - `mips`: the cubemap's mip chain, rebuilt after the copy;
//! - `stale_views`: drops Bevy's per-view caches of capture views that are gone.

mod copy;
mod distance;
mod mips;
mod stale_views;

use bevy::prelude::*;
use bevy::render::extract_component::ExtractComponentPlugin;

use super::{CaptureDistance, ProbeFaceTarget};

pub(super) fn plugin(app: &mut App) {
    app.add_plugins((
        ExtractComponentPlugin::<ProbeFaceTarget>::default(),
        ExtractComponentPlugin::<CaptureDistance>::default(),
        distance::plugin,
        copy::plugin,
        mips::plugin,
        stale_views::plugin,
    ));
}
