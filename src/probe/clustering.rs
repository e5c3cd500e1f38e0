//! Light clustering for capture views: the plugin has Bevy assign lights to clusters on the
//! CPU.
//!
//! Bevy 0.19 assigns point lights, spot lights, light probes and decals to the clusters of
//! each view on the GPU when the adapter can: every active camera view runs five passes (a
//! Z-slicing dispatch, two rasterisations, two prefix-sum dispatches), allocates new cluster
//! buffers and reads statistics back, every frame, whether or not the scene has a light to
//! cluster. A probe adds six camera views, so that per-view cost is paid six times per probe
//! (docs/performance.md has the measured share). Bevy's CPU clusterer (its only one before 0.19)
//! builds the same light lists on the CPU, at a cost that grows with the lights each view
//! sees, not with the views: nothing for a view with no point light in range.
//!
//! [`LightClustering::Cpu`], the default, switches Bevy's
//! [`GlobalClusterSettings`](bevy::light::cluster::GlobalClusterSettings) to CPU clustering
//! at startup; [`LightClustering::Gpu`] leaves Bevy's choice alone (for a scene of many
//! clustered lights and few probes, where the GPU clusterer may be faster).

use bevy::light::cluster::GlobalClusterSettings;
use bevy::prelude::*;

/// How Bevy clusters lights: set it on [`PrismPlugin`](crate::PrismPlugin), which inserts it
/// as a resource read once at startup. Images are the same either way.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Eq, Reflect)]
#[reflect(Resource, Debug, Clone, Default)]
pub enum LightClustering {
    /// Lights are assigned to clusters on the CPU: no clustering passes in any view.
    #[default]
    Cpu,
    /// Bevy's choice: on the GPU where the adapter supports it.
    Gpu,
}

pub(super) fn plugin(app: &mut App) {
    app.init_resource::<LightClustering>()
        .register_type::<LightClustering>()
        .add_systems(PreStartup, apply_light_clustering);
}

/// Before the first frame renders: Bevy's render world follows the main world's settings
/// from then on.
fn apply_light_clustering(mode: Res<LightClustering>, settings: Option<ResMut<GlobalClusterSettings>>) {
    if let (LightClustering::Cpu, Some(mut settings)) = (*mode, settings) {
        settings.gpu_clustering = None;
    }
}
