//! Cubemaps of your own, checked before they are bound.
//!
//! A material binds its cubemap and its probe's sky as filterable cube textures. An image of
//! your own that is not one (an equirectangular HDRI passed as it is, six layers without a
//! cube view, an unfilterable format such as `Rgba32Float` on most GPUs) would be a wgpu
//! validation error, and Bevy quits the app on the first; a file that fails to load would
//! leave the object unprepared, so invisible. [`CubemapCheck`] keeps such an image unbound
//! (the material renders as if it had none: black where it would show the cubemap), logs one
//! error naming the material, its entity, the image and the problem, and binds it once the
//! image has become a usable cubemap (for example after `reinterpret_stacked_2d_as_array(6)` and a cube
//! view, the pattern of Bevy's skybox example). The probes' own cubemaps always pass; a
//! probe's skybox (the scene camera's `Skybox`, or `ProbeBackground::Skybox`) is bound as the
//! materials' sky only while it is a usable cube texture ([`SkyCheck`]), so until it has
//! loaded, or for good if it is not one (one error), rays that escape show the clear colour.

use bevy::asset::LoadState;
use bevy::ecs::system::SystemParam;
use bevy::platform::collections::HashSet;
use bevy::prelude::*;
use bevy::render::render_resource::{TextureSampleType, TextureViewDimension};
use bevy::render::renderer::RenderDevice;
use bevy::render::settings::WgpuFeatures;

use super::RefractiveMaterial;
use crate::cubemap::image_name;

/// Why `image` cannot be bound as a material's cube texture, on a device with `features`.
pub fn check_cube_texture(image: &Image, features: WgpuFeatures) -> Result<(), String> {
    let d = &image.texture_descriptor;
    let view = image.texture_view_descriptor.as_ref().and_then(|v| v.dimension);
    if view != Some(TextureViewDimension::Cube) {
        let (w, h, layers) = (d.size.width, d.size.height, d.size.depth_or_array_layers);
        let hint = match layers {
            1 => "; an equirectangular image needs bevy_prism::equirect_to_cubemap",
            6 => "; give it a TextureViewDescriptor with dimension Cube",
            _ => "",
        };
        return Err(format!("its view is {view:?}, not a cube ({w}×{h}×{layers} texels{hint})"));
    }
    if d.size.width != d.size.height || d.size.width == 0 || d.size.depth_or_array_layers != 6 {
        return Err(format!(
            "{}×{}×{} texels, not six square faces",
            d.size.width, d.size.height, d.size.depth_or_array_layers
        ));
    }
    if d.format.sample_type(None, Some(features)) != Some(TextureSampleType::Float { filterable: true }) {
        return Err(format!("format {:?} cannot be sampled with filtering here", d.format));
    }
    Ok(())
}

/// Which probe skyboxes a material can bind.
#[derive(SystemParam)]
pub(super) struct SkyCheck<'w> {
    images: Res<'w, Assets<Image>>,
    device: Option<Res<'w, RenderDevice>>,
    reported: ResMut<'w, ReportedSkies>,
}

/// Skybox images already reported as unusable.
#[derive(Resource, Default)]
pub(super) struct ReportedSkies(HashSet<AssetId<Image>>);

impl SkyCheck<'_> {
    /// `sky` (`probe`'s skybox) if it is a usable cube texture now, else `None`; an image that
    /// has loaded and is not one is reported once.
    pub(super) fn usable(&mut self, probe: Entity, sky: &Option<Handle<Image>>) -> Option<Handle<Image>> {
        let handle = sky.as_ref()?;
        let image = self.images.get(handle)?;
        let features = self.device.as_ref().map_or(WgpuFeatures::empty(), |d| d.features());
        match check_cube_texture(image, features) {
            Ok(()) => Some(handle.clone()),
            Err(why) => {
                if self.reported.0.insert(handle.id()) {
                    error!(
                        "ReflectionProbe {probe}: its skybox image {} is not usable as a cubemap: {why}; \
                         materials sampling the probe show the clear colour where rays escape",
                        image_name(handle)
                    );
                }
                None
            }
        }
    }
}

/// Whether a material's own [`environment`](RefractiveMaterial::environment) can be bound.
#[derive(SystemParam)]
pub(super) struct CubemapCheck<'w> {
    images: Res<'w, Assets<Image>>,
    server: Res<'w, AssetServer>,
    device: Option<Res<'w, RenderDevice>>,
    reported: ResMut<'w, ReportedCubemaps>,
}

/// Materials' own cubemaps reported as unusable (reported again if they break again).
#[derive(Resource, Default)]
pub(super) struct ReportedCubemaps(HashSet<(AssetId<RefractiveMaterial>, AssetId<Image>)>);

impl CubemapCheck<'_> {
    /// `own` (the environment set on `material`, drawn by `entity`) if it can be bound now:
    /// a usable cube texture, or one still loading (the material waits for it). An image that
    /// is not one, or a file that failed to load, is reported once.
    pub(super) fn usable(
        &mut self,
        material: AssetId<RefractiveMaterial>,
        entity: Entity,
        own: &Option<Handle<Image>>,
    ) -> Option<Handle<Image>> {
        let handle = own.as_ref()?;
        let features = self.device.as_ref().map_or(WgpuFeatures::empty(), |d| d.features());
        let problem = match self.images.get(handle) {
            Some(image) => check_cube_texture(image, features).err(),
            None => match self.server.get_load_state(handle.id()) {
                Some(LoadState::Failed(error)) => Some(format!("it failed to load ({error})")),
                _ => None,
            },
        };
        let key = (material, handle.id());
        let Some(why) = problem else {
            self.reported.0.remove(&key);
            return Some(handle.clone());
        };
        if self.reported.0.insert(key) {
            error!(
                "RefractiveMaterial {material} (entity {entity}): environment image {} is not usable as a \
                 cubemap: {why}; rendering without it until it is",
                image_name(handle)
            );
        }
        None
    }

    /// Forgets what was reported of a removed material.
    pub(super) fn forget(&mut self, material: AssetId<RefractiveMaterial>) {
        self.reported.0.retain(|(m, _)| *m != material);
    }
}

pub(super) fn plugin(app: &mut App) {
    app.init_resource::<ReportedCubemaps>().init_resource::<ReportedSkies>();
}

#[cfg(test)]
mod tests {
    use bevy::asset::RenderAssetUsages;
    use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat, TextureViewDescriptor};

    use super::*;

    fn image(size: (u32, u32, u32), format: TextureFormat, view: Option<TextureViewDimension>) -> Image {
        let mut image = Image::new_uninit(
            Extent3d { width: size.0, height: size.1, depth_or_array_layers: size.2 },
            TextureDimension::D2,
            format,
            RenderAssetUsages::default(),
        );
        image.texture_view_descriptor =
            view.map(|d| TextureViewDescriptor { dimension: Some(d), ..default() });
        image
    }

    /// A cube of half floats passes; an equirectangular image, six layers without a cube
    /// view, non-square faces and 32-bit floats without the filtering feature are refused,
    /// each saying why.
    #[test]
    fn only_filterable_cubes_pass() {
        let cube = Some(TextureViewDimension::Cube);
        let none = WgpuFeatures::empty();
        assert_eq!(check_cube_texture(&image((8, 8, 6), TextureFormat::Rgba16Float, cube), none), Ok(()));
        assert_eq!(check_cube_texture(&image((8, 8, 6), TextureFormat::Rgba8UnormSrgb, cube), none), Ok(()));
        let refused = [
            (image((512, 256, 1), TextureFormat::Rgba32Float, None), "equirect_to_cubemap"),
            (image((8, 8, 6), TextureFormat::Rgba16Float, None), "dimension Cube"),
            (image((8, 8, 6), TextureFormat::Rgba16Float, Some(TextureViewDimension::D2Array)), "D2Array"),
            (image((8, 4, 6), TextureFormat::Rgba16Float, cube), "8×4×6 texels"),
            (image((8, 8, 6), TextureFormat::Rgba32Float, cube), "Rgba32Float"),
            (image((8, 8, 6), TextureFormat::R32Uint, cube), "R32Uint"),
        ];
        for (image, message) in refused {
            let why = check_cube_texture(&image, none).unwrap_err();
            assert!(why.contains(message), "{message}: {why}");
        }
        let float32 = image((8, 8, 6), TextureFormat::Rgba32Float, cube);
        assert_eq!(check_cube_texture(&float32, WgpuFeatures::FLOAT32_FILTERABLE), Ok(()));
    }
}
