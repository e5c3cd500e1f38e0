//! Probes that start from a baked cubemap instead of capturing.
//!
//! A [`BakedCubemap`] names a cubemap file (a KTX2 file written by
//! [`bake`](crate::bake), or any `Rgba16Float` cube Bevy's loader reads). Once it is loaded
//! and is a probe cubemap, the probe's [`ProbeCubemap`] points at it and the probe captures
//! nothing (as if [`ProbeUpdate::Paused`](super::ProbeUpdate::Paused)); until then, and for
//! good if the file is missing or is not a probe cubemap (logged with the probe and the path),
//! the probe captures live. A file of one mip level (what [`bake`](crate::bake) writes) gets
//! the mip chain a live probe's cubemap has, once, when it is bound ([`with_mip_chain`]):
//! materials read the level of each ray's footprint, and the coarsest level holds the mean over
//! all six faces in every face (what light trapped in a mesh sees), as after each capture.

use bevy::asset::LoadState;
use bevy::prelude::*;
use bevy::render::render_resource::TextureViewDimension;

use super::{ProbeCubemap, ReflectionProbe};
use crate::cubemap;

/// On a [`ReflectionProbe`]: use this baked cubemap (a file [`BakeProbe`](crate::BakeProbe)
/// wrote, or any `Rgba16Float` cube with distances in alpha) and never capture. A missing or
/// bad file leaves the probe capturing live, with an error that names the probe and the path.
///
/// ```no_run
/// # use bevy::prelude::*;
/// # use bevy_prism::prelude::*;
/// # use bevy_prism::BakedCubemap;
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

/// The probe cubemap `image` (of [`check_cubemap`]) with the mip chain of a live probe's:
/// each level the 2×2 mean of the one above, the last (1²) the mean over all six faces in
/// every face (`probe/render/mips.wgsl`); `None` if it has its levels already, or no data.
pub fn with_mip_chain(image: &Image) -> Option<Image> {
    let size = image.texture_descriptor.size.width;
    let data = image.data.as_ref()?;
    if image.texture_descriptor.mip_level_count != 1
        || size < 2
        || data.len() != 6 * (size * size) as usize * 8
    {
        return None;
    }
    let half = |i: usize| half::f16::from_le_bytes([data[2 * i], data[2 * i + 1]]).to_f32();
    let n = (size * size) as usize;
    let mut faces: Vec<Vec<Vec<Vec4>>> = (0..6)
        .map(|f| {
            let level0: Vec<Vec4> = (0..n)
                .map(|t| {
                    let i = 4 * (f * n + t);
                    Vec4::new(half(i), half(i + 1), half(i + 2), half(i + 3))
                })
                .collect();
            let below = cubemap::mip_levels(&level0, size).into_iter().map(|(_, level)| level);
            core::iter::once(level0).chain(below).collect()
        })
        .collect();
    let mean = faces.iter().map(|levels| levels.last().unwrap()[0]).sum::<Vec4>() / 6.0;
    for levels in &mut faces {
        *levels.last_mut().unwrap() = vec![mean];
    }
    // Mip-major, as KTX2 files and Bevy's loader have it: each level for all six faces. (The
    // same texels in layer-major order, with `data_order` saying so, showed other faces'
    // mips as level 0 on llvmpipe: not understood, so the loader's order is kept.)
    let levels = faces[0].len();
    let mut mipped = image.clone();
    mipped.data = Some(
        (0..levels)
            .flat_map(|k| faces.iter().flat_map(move |f| f[k].iter()))
            .flat_map(|t| t.to_array())
            .flat_map(|c| half::f16::from_f32(c).to_le_bytes())
            .collect(),
    );
    mipped.texture_descriptor.mip_level_count = levels as u32;
    mipped.data_order = bevy::render::render_resource::TextureDataOrder::MipMajor;
    Some(mipped)
}

/// Binds loaded baked cubemaps, and falls back to live capture (once, with an error) for
/// files that failed to load or are not probe cubemaps. A baked image that stops being used
/// stays bound until the live cubemap is captured (the scheduler swaps it then, as after a
/// change of size), so nothing flashes black.
pub(super) fn bind_baked(
    mut commands: Commands,
    mut probes: Query<(Entity, &BakedCubemap, Option<&BakedState>, &mut ProbeCubemap)>,
    unbaked: Query<Entity, (Without<BakedCubemap>, With<BakedState>)>,
    mut images: ResMut<Assets<Image>>,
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
        let path = cubemap::image_name(&baked.0);
        let checked = match (images.get(id), server.get_load_state(id)) {
            (Some(image), _) => check_cubemap(image),
            (None, Some(LoadState::Failed(e))) => Err(e.to_string()),
            (None, None) if baked.0.path().is_none() => Err("no such image".into()),
            _ => continue, // still loading: capture live meanwhile
        };
        match checked {
            Ok(size) => {
                if let Some(mipped) = images.get(id).and_then(with_mip_chain) {
                    let _ = images.insert(id, mipped);
                }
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

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::asset::RenderAssetUsages;
    use bevy::render::render_resource::{Extent3d, TextureDimension, TextureViewDescriptor};

    /// A one-level 4² cube of six texel ramps gets three levels in mip-major order: level 0
    /// as it was, level 1 the 2×2 means, the last the mean over all six faces in every face.
    #[test]
    fn baked_cubemaps_get_the_mip_chain_of_a_live_probe() {
        let value = |f: usize, t: usize| Vec4::new(f as f32, t as f32, 1.0, 4.0);
        let data: Vec<u8> = (0..6)
            .flat_map(|f| (0..16).map(move |t| value(f, t)))
            .flat_map(|v| v.to_array())
            .flat_map(|c| half::f16::from_f32(c).to_le_bytes())
            .collect();
        let size = Extent3d { width: 4, height: 4, depth_or_array_layers: 6 };
        let mut image =
            Image::new(size, TextureDimension::D2, data, cubemap::FORMAT, RenderAssetUsages::default());
        image.texture_view_descriptor =
            Some(TextureViewDescriptor { dimension: Some(TextureViewDimension::Cube), ..default() });
        let mipped = with_mip_chain(&image).unwrap();
        assert_eq!(mipped.texture_descriptor.mip_level_count, 3);
        assert!(with_mip_chain(&mipped).is_none(), "made once");
        let out = mipped.data.unwrap();
        let texel = |i: usize| {
            let c =
                |k: usize| half::f16::from_le_bytes([out[8 * i + 2 * k], out[8 * i + 2 * k + 1]]).to_f32();
            Vec4::new(c(0), c(1), c(2), c(3))
        };
        assert_eq!(out.len(), 6 * (16 + 4 + 1) * 8);
        let mean = Vec4::new(2.5, 7.5, 1.0, 4.0);
        for f in 0..6 {
            assert_eq!(texel(f * 16 + 5), value(f, 5), "face {f}, level 0");
            // Level 1, texel (1, 0): level-0 texels (2, 0), (3, 0), (2, 1), (3, 1).
            let want = (value(f, 2) + value(f, 3) + value(f, 6) + value(f, 7)) / 4.0;
            assert_eq!(texel(6 * 16 + f * 4 + 1), want, "face {f}, level 1");
            assert_eq!(texel(6 * 20 + f), mean, "face {f}, last level");
        }
    }
}
