//! Cubemaps of your own, checked before they are bound.
//!
//! A material binds its [`environment`](RefractiveMaterial::environment) and
//! [`sky`](RefractiveMaterial::sky) as filterable cube textures. An image that is not one (an
//! equirectangular HDRI passed as it is, six layers without a cube view, an unfilterable
//! format such as `Rgba32Float` on most GPUs) would be a wgpu validation error, and Bevy quits
//! the app on the first; a file that fails to load would leave the object unprepared, so
//! invisible. [`set_aside_bad_cubemaps`] takes such an image off the material (which then
//! renders as if it had none: black where it would show the cubemap), logs one error naming
//! the material, its entities, the image and the problem, and puts it back once the image has
//! become a usable cubemap (for example after `reinterpret_stacked_2d_as_array(6)` and a cube
//! view, the pattern of Bevy's skybox example). The probes' own cubemaps always pass; a
//! probe's skybox (the scene camera's `Skybox`, or `ProbeBackground::Skybox`) is bound as a
//! material's `sky` only while it is a usable cube texture ([`SkyCheck`]), so until it has
//! loaded, or for good if it is not one (one error), rays that escape show the clear colour.

use bevy::asset::LoadState;
use bevy::ecs::system::SystemParam;
use bevy::platform::collections::{HashMap, HashSet};
use bevy::prelude::*;
use bevy::render::render_resource::{TextureSampleType, TextureViewDimension};
use bevy::render::renderer::RenderDevice;
use bevy::render::settings::WgpuFeatures;

use super::RefractiveMaterial;
use super::capture_lod::TwinMaterials;
use crate::cubemap::image_name;

/// Why `image` cannot be bound as a material's cube texture, on a device with `features`.
pub fn check_cube_texture(image: &Image, features: WgpuFeatures) -> Result<(), String> {
    let d = &image.texture_descriptor;
    let view = image.texture_view_descriptor.as_ref().and_then(|v| v.dimension);
    if view != Some(TextureViewDimension::Cube) {
        let (w, h, layers) = (d.size.width, d.size.height, d.size.depth_or_array_layers);
        let hint = match layers {
            1 => "; an equirectangular image needs bevy_prism::skybox::equirect_to_cubemap",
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

/// The cube textures of a material a user can set, by field name.
const FIELDS: [&str; 2] = ["environment", "sky"];

fn field<'a>(material: &'a RefractiveMaterial, name: &str) -> &'a Option<Handle<Image>> {
    if name == "sky" { &material.sky } else { &material.environment }
}

fn field_mut<'a>(material: &'a mut RefractiveMaterial, name: &str) -> &'a mut Option<Handle<Image>> {
    if name == "sky" { &mut material.sky } else { &mut material.environment }
}

/// Images taken off materials, to put back when they become usable.
#[derive(Resource, Default)]
pub(super) struct SetAside(HashMap<(AssetId<RefractiveMaterial>, &'static str), Handle<Image>>);

pub(super) fn plugin(app: &mut App) {
    app.init_resource::<SetAside>().init_resource::<ReportedSkies>();
}

/// Takes unusable cube textures off materials (one error each) and puts them back once usable.
pub(super) fn set_aside_bad_cubemaps(
    mut materials: ResMut<Assets<RefractiveMaterial>>,
    images: Res<Assets<Image>>,
    server: Res<AssetServer>,
    device: Option<Res<RenderDevice>>,
    copies: Res<TwinMaterials>,
    users: Query<(Entity, &MeshMaterial3d<RefractiveMaterial>)>,
    mut set_aside: ResMut<SetAside>,
) {
    let features = device.map_or(WgpuFeatures::empty(), |d| d.features());
    let problem = |handle: &Handle<Image>| match images.get(handle) {
        Some(image) => check_cube_texture(image, features).err(),
        None => match server.get_load_state(handle.id()) {
            Some(LoadState::Failed(error)) => Some(format!("it failed to load ({error})")),
            // Not loaded yet: the material waits for it.
            _ => None,
        },
    };
    // Put back what has become usable, unless the field was set again meanwhile.
    set_aside.0.retain(|(id, name), handle: &mut Handle<Image>| {
        let handle = &*handle;
        let Some(material) = materials.get(*id) else { return false };
        if field(material, name).is_some() {
            return false;
        }
        if problem(handle).is_some() || images.get(handle).is_none() {
            return true;
        }
        if let Some(mut material) = materials.get_mut(*id) {
            *field_mut(&mut material, name) = Some(handle.clone());
        }
        false
    });
    let bad: Vec<_> = materials
        .iter()
        .filter(|(_, m)| m.probe_slot.is_none())
        .flat_map(|(id, m)| {
            FIELDS.into_iter().filter_map(move |name| {
                let handle = field(m, name).as_ref()?;
                problem(handle).map(|why| (id, name, handle.clone(), why))
            })
        })
        .collect();
    for (id, name, handle, why) in bad {
        if let Some(mut material) = materials.get_mut(id) {
            *field_mut(&mut material, name) = None;
        }
        if !copies.is_copy(id) {
            let entities: Vec<String> =
                users.iter().filter(|(_, m)| m.id() == id).map(|(e, _)| e.to_string()).collect();
            error!(
                "RefractiveMaterial {id} (entities [{}]): {name} image {} is not usable as a \
                 cubemap: {why}; rendering without it until it is",
                entities.join(", "),
                image_name(&handle)
            );
        }
        set_aside.0.insert((id, name), handle);
    }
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
