//! The one GPU filtering path of the crate, main-world side: which filter entities owe a pass
//! this frame ([`FilterPass`]), and whether the render world ran it (`prefilter` runs the
//! passes: the GGX prefilter of the specular mip chain and the diffuse irradiance).

use std::sync::{Arc, Mutex};

use bevy::asset::RenderAssetUsages;
use bevy::diagnostic::FrameCount;
use bevy::image::Image;
use bevy::light::EnvironmentMapLight;
use bevy::prelude::*;
use bevy::render::render_resource::{
    Extent3d, TextureDimension, TextureFormat, TextureUsages, TextureViewDescriptor, TextureViewDimension,
};

use super::LightStats;
use crate::probe::{CaptureBudget, FilterDebt};

/// Face size of the diffuse irradiance cubemap: irradiance varies slowly with the normal.
const IRRADIANCE_SIZE: u32 = 16;

/// On an entity with an `EnvironmentMapLight`: the prefilter writes its maps from `source`
/// when a pass is owed.
#[derive(Component, Debug)]
pub(super) struct EnvironmentFilter {
    /// The cubemap filtered.
    pub(super) source: Handle<Image>,
    /// Face size of the maps (and of `source`).
    pub(super) size: u32,
    /// Frame the targets were made in (the render world has them one frame later); `None`
    /// until this module first sees the entity.
    pub(super) targets_frame: Option<u32>,
    /// A filter pass is owed.
    pub(super) pending: bool,
    /// The frame a filter pass was requested in, until it is seen to run.
    pub(super) requested: Option<u32>,
    /// Despawn the entity once its pass ran and none is owed (a sky's one-off filter).
    pub(super) once: bool,
    /// A one-off filter with [`Replaces`] that ran: its light is ready to take over.
    pub(super) done: bool,
    /// A pass was seen to run into these maps: they hold a filtered cubemap.
    pub(super) ran: bool,
}

impl EnvironmentFilter {
    /// A one-off filter of `source` (`size`² faces) into new maps: one pass owed.
    pub(super) fn new(source: Handle<Image>, size: u32) -> Self {
        Self {
            source,
            size,
            targets_frame: None,
            pending: true,
            requested: None,
            once: true,
            done: false,
            ran: false,
        }
    }
}

/// On a one-off filter entity whose maps a probe light takes over once they are filtered (its
/// probe's cubemap changed size; the light's old maps stay lit until then).
#[derive(Component, Clone, Copy, Debug)]
pub(super) struct Replaces;

/// On a filter entity for the frame its pass is owed in (extracted by `prefilter`).
#[derive(Component, Clone, Copy, Debug)]
pub(super) struct FilterPass;

/// Main entities whose filter pass ran, with the frame it ran in, written by the render world
/// and read (and emptied) by the main world.
#[derive(Resource, Clone, Default)]
pub(super) struct FilterLog(pub(super) Arc<Mutex<Vec<(Entity, u32)>>>);

/// Requests owed filter passes (from the frame after their targets exist: the render world has
/// them then), notices passes the render world skipped (pipelines still compiling, images not
/// on the GPU yet) and owes them again.
pub(super) fn run_filters(
    mut commands: Commands,
    frame: Res<FrameCount>,
    log: Res<FilterLog>,
    mut stats: ResMut<LightStats>,
    budget: Res<CaptureBudget>,
    mut debt: ResMut<FilterDebt>,
    mut filters: Query<(Entity, &mut EnvironmentFilter, Has<FilterPass>, Has<Replaces>)>,
) {
    let ran: Vec<(Entity, u32)> = std::mem::take(&mut *log.0.lock().unwrap());
    stats.filtering = 0;
    for (entity, mut filter, owed_now, replaces) in &mut filters {
        let made = *filter.targets_frame.get_or_insert(frame.0);
        if let Some(at) = filter.requested {
            if ran.iter().any(|&(e, f)| e == entity && f >= at) {
                filter.requested = None;
                filter.ran = true;
                stats.filtered += 1;
                // GPU work like faces: the next frames render fewer. Only passes that ran are
                // owed (where compute is missing none runs, and faces keep the whole budget).
                debt.add(budget.faces_per_filter, filter.size);
            } else if frame.0 >= at + 2 {
                // The render world answers within two frames (one more with pipelined
                // rendering): it skipped the pass.
                filter.requested = None;
                filter.pending = true;
            }
        }
        let ready = frame.0 > made;
        if ready && filter.pending && filter.requested.is_none() {
            commands.entity(entity).insert(FilterPass);
            filter.pending = false;
            filter.requested = Some(frame.0);
            stats.filtering += 1;
        } else if filter.once && !filter.pending && filter.requested.is_none() && filter.ran {
            if replaces {
                // A probe light's new targets: `update_lights` takes them over.
                filter.done = true;
                commands.entity(entity).try_remove::<FilterPass>();
            } else {
                commands.entity(entity).despawn();
            }
        } else if owed_now {
            commands.entity(entity).remove::<FilterPass>();
        }
    }
}

/// An `EnvironmentMapLight` of `intensity` and the filter state that fills its maps from `cube`
/// (`size`² faces, a power of two): one pass owed, then despawned.
pub(super) fn filtered_light(
    images: &mut Assets<Image>,
    cube: Handle<Image>,
    size: u32,
    intensity: f32,
) -> (EnvironmentMapLight, EnvironmentFilter) {
    let (diffuse_map, specular_map) = filter_targets(images, size);
    let light = EnvironmentMapLight { diffuse_map, specular_map, intensity, ..default() };
    (light, EnvironmentFilter::new(cube, size))
}

/// An image-based light filtered once from a cubemap by Bevy's GPU filter (GGX-prefiltered
/// specular mip chain, diffuse irradiance): put the returned `EnvironmentMapLight` on a camera
/// (or a `LightProbe`) and spawn the returned bundle, an entity that runs the filter pass on
/// the next frame and then despawns itself. `cube` is a square cube image of `size`² faces,
/// `size` a power of two (otherwise an error). What
/// [`EquirectSkybox::environment_light`](crate::EquirectSkybox::environment_light)
/// uses.
///
/// ```
/// # use bevy::prelude::*;
/// # #[derive(Resource)]
/// # struct Sky(Handle<Image>);
/// fn light_camera(
///     mut commands: Commands,
///     mut images: ResMut<Assets<Image>>,
///     camera: Single<Entity, With<Camera3d>>,
///     sky: Res<Sky>, // a 256² cube image
/// ) {
///     let (light, filter) =
///         bevy_prism::environment_light(&mut images, sky.0.clone(), 256, 1000.0, Quat::IDENTITY)
///             .unwrap();
///     commands.entity(*camera).insert(light);
///     commands.spawn(filter);
/// }
/// ```
pub fn environment_light(
    images: &mut Assets<Image>,
    cube: Handle<Image>,
    size: u32,
    intensity: f32,
    rotation: Quat,
) -> Result<(EnvironmentMapLight, impl Bundle), String> {
    if !size.is_power_of_two() {
        return Err(format!("face size {size} is not a power of two"));
    }
    let (light, filter) = filtered_light(images, cube, size, intensity);
    let light = EnvironmentMapLight { rotation, ..light };
    Ok((light.clone(), (Name::new("environment light filter"), light, filter)))
}

/// The images the prefilter writes: a diffuse irradiance cube and a specular cube with a full
/// mip chain of `size`² faces (the layout Bevy's `EnvironmentMapLight` reads).
fn filter_targets(images: &mut Assets<Image>, size: u32) -> (Handle<Image>, Handle<Image>) {
    let cube = |size: u32, mips: u32| {
        let extent = Extent3d { width: size, height: size, depth_or_array_layers: 6 };
        let mut image = Image::new_fill(
            extent,
            TextureDimension::D2,
            &[0; 8],
            TextureFormat::Rgba16Float,
            RenderAssetUsages::all(),
        );
        image.texture_descriptor.usage = TextureUsages::TEXTURE_BINDING | TextureUsages::STORAGE_BINDING;
        image.texture_descriptor.mip_level_count = mips;
        if mips > 1 {
            // Written by the GPU; `Image::new_fill` only filled mip 0.
            image.data = None;
        }
        image.texture_view_descriptor = Some(TextureViewDescriptor {
            dimension: Some(TextureViewDimension::Cube),
            mip_level_count: Some(mips),
            ..default()
        });
        image
    };
    // Probe resolutions are powers of two (validated by the probe): a full chain down to 1².
    let mips = size.ilog2() + 1;
    (images.add(cube(IRRADIANCE_SIZE, 1)), images.add(cube(size, mips)))
}
