//! Probes that start from a baked cubemap instead of capturing.
//!
//! A [`BakedCubemap`] names a cubemap file (a KTX2 file written by
//! [`bake`](crate::bake), or any `Rgba16Float` cube Bevy's loader reads). Once it is loaded
//! and is a probe cubemap, the probe's [`ProbeCubemap`] points at it and the probe captures
//! nothing (as if [`ProbeUpdate::Paused`](super::ProbeUpdate::Paused)); until then, and for
//! good if the file is missing or is not a probe cubemap (logged with the probe and the path),
//! the probe captures live.

use bevy::asset::LoadState;
use bevy::prelude::*;
use bevy::render::render_resource::TextureViewDimension;

use super::{ProbeCubemap, ReflectionProbe};
use crate::cubemap;

/// On a [`ReflectionProbe`]: use this baked cubemap and never capture (see the module docs of
/// `probe::baked`: a missing or bad file leaves the probe capturing live, with an error that
/// names the probe and the path).
///
/// ```no_run
/// # use bevy::prelude::*;
/// # use bevy_prism::prelude::*;
/// # use bevy_prism::probe::BakedCubemap;
/// fn spawn(mut commands: Commands, assets: Res<AssetServer>) {
///     commands.spawn((
///         ReflectionProbe::default(),
///         BakedCubemap(assets.load("probes/hall.ktx2")),
///         Transform::from_xyz(0.0, 1.0, 0.0),
///     ));
/// }
/// ```
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(Component, Debug, Clone)]
#[require(ReflectionProbe)]
pub struct BakedCubemap(pub Handle<Image>);

/// Where a probe's [`BakedCubemap`] stands (kept by the plugin).
#[derive(Component, Clone, Debug, PartialEq)]
pub(crate) enum BakedState {
    /// Bound: the probe does not capture.
    Bound(AssetId<Image>),
    /// Refused (reported once): the probe captures live.
    Refused(AssetId<Image>),
}

/// Why `image` cannot be a probe's cubemap, if it cannot.
pub fn check_cubemap(image: &Image) -> Result<u32, String> {
    let d = &image.texture_descriptor;
    let size = d.size.width;
    if d.format != cubemap::FORMAT {
        return Err(format!("format {:?}, not {:?}", d.format, cubemap::FORMAT));
    }
    if d.mip_level_count == 0 {
        return Err("no mip level".into());
    }
    if d.size.height != size || d.size.depth_or_array_layers != 6 || !size.is_power_of_two() {
        return Err(format!(
            "{}×{}×{} texels, not six square power-of-two faces",
            size, d.size.height, d.size.depth_or_array_layers
        ));
    }
    let cube =
        image.texture_view_descriptor.as_ref().and_then(|v| v.dimension) == Some(TextureViewDimension::Cube);
    if !cube {
        return Err("not a cube texture (a KTX2 file needs 6 faces)".into());
    }
    Ok(size)
}

/// Binds loaded baked cubemaps, and falls back to live capture (once, with an error) for
/// files that failed to load or are not probe cubemaps. A baked image that stops being used
/// stays bound until the live cubemap is captured (the scheduler swaps it then, as after a
/// change of size), so nothing flashes black.
pub(super) fn bind_baked(
    mut commands: Commands,
    mut probes: Query<(Entity, &BakedCubemap, Option<&BakedState>, &mut ProbeCubemap)>,
    unbaked: Query<Entity, (Without<BakedCubemap>, With<BakedState>)>,
    images: Res<Assets<Image>>,
    server: Res<AssetServer>,
) {
    for (entity, baked, state, mut cubemap) in &mut probes {
        let id = baked.0.id();
        // Bound and still bound (a rebuilt capture brings a new live cubemap), or refused.
        let settled = match state {
            Some(BakedState::Bound(b)) => *b == id && cubemap.image.id() == id,
            Some(BakedState::Refused(r)) => *r == id,
            None => false,
        };
        if settled {
            continue;
        }
        let path = baked.0.path().map_or_else(|| format!("{id:?}"), |p| p.to_string());
        let checked = match (images.get(id), server.get_load_state(id)) {
            (Some(image), _) => check_cubemap(image),
            (None, Some(LoadState::Failed(e))) => Err(e.to_string()),
            (None, None) if baked.0.path().is_none() => Err("no such image".into()),
            _ => continue, // still loading: capture live meanwhile
        };
        match checked {
            Ok(size) => {
                *cubemap = ProbeCubemap { image: baked.0.clone(), resolution: size };
                commands.entity(entity).insert(BakedState::Bound(id));
            }
            Err(why) => {
                error!("BakedCubemap on {entity}: cannot use {path}: {why}; the probe captures live instead");
                commands.entity(entity).insert(BakedState::Refused(id));
            }
        }
    }
    // A BakedCubemap removed: capture live again.
    for entity in &unbaked {
        commands.entity(entity).remove::<BakedState>();
    }
}
