//! glTF glass and mirrors: transmissive glTF materials become [`RefractiveMaterial`]s as the
//! scene loads.
//!
//! Bevy's glTF loader turns every material into a `StandardMaterial`, whose transmission is a
//! screen-space effect (it refracts only what the camera already drew). With the `gltf` feature
//! (on by default), [`PrismPlugin`](crate::PrismPlugin) registers a glTF extension handler that,
//! for each material it converts (see [`GltfMaterials`]), adds a `RefractiveMaterial` beside
//! Bevy's (labelled `Material<n>/prism`) and draws the material's primitives with it. Those
//! primitives then get [automatic probes](crate::AutoProbes): a scene exported with glass needs
//! no code. The primitives of one glTF mesh share one probe.
//!
//! ## The mapping
//!
//! | glTF | `RefractiveMaterial` |
//! |---|---|
//! | `KHR_materials_transmission` `transmissionFactor` > 0 | a dielectric ([`RefractiveMaterial::glass`]); `base_color_mix` = 1 − factor (the rest shows the unlit base colour) |
//! | `KHR_materials_ior` `ior` (default 1.5) | `ior` |
//! | `KHR_materials_dispersion` `dispersion` (`20 / V_d`) | `abbe` = 20 / dispersion; none or 0: no dispersion |
//! | `KHR_materials_volume` `attenuationColor`, `attenuationDistance` | `attenuation_color`, `attenuation_distance` (Beer–Lambert) |
//! | `KHR_materials_volume` `thicknessFactor` | `thickness` (used only without an exit surface) |
//! | `baseColorFactor`, `baseColorTexture` | `tint`, `tint_texture` (glTF tints transmitted light by the base colour) and `base_color` |
//! | `roughnessFactor`, `metallicRoughnessTexture` (green) | `roughness`, `roughness_texture` |
//! | `normalTexture` | `normal_map_texture` |
//! | metallic 1, roughness 0 (with [`GltfMaterials::mirrors`]) | [`RefractiveMaterial::mirror`] tinted by the base colour |
//!
//! Textures are read at the mesh's first UVs (a texture on `TEXCOORD_1` is read at the first).
//! Not mapped: `KHR_materials_specular` (the Fresnel of a `RefractiveMaterial` follows from its
//! IOR; a specular factor or colour other than 1 is reported once per material), the
//! transmission and thickness *textures*, emission, occlusion, clearcoat, anisotropy, alpha
//! modes and texture transforms. glTF calls a transmissive material without
//! `KHR_materials_volume` *thin-walled* (no bending); it is refracted through the mesh's
//! interfaces here, as Blender renders the same object (Blender's exporter writes no volume
//! for a plain glass material).

use bevy::asset::LoadContext;
use bevy::ecs::world::EntityWorldMut;
use bevy::gltf::extensions::{ErasedGltfExtensionHandler, GltfExtensionHandler, GltfExtensionHandlers};
use bevy::gltf::{GltfMaterial, gltf};
use bevy::platform::collections::HashSet;
use bevy::prelude::*;

use crate::material::{RefractiveMaterial, ShareAutoProbe};

/// Which glTF materials become [`RefractiveMaterial`]s as a glTF file loads (a field of
/// [`PrismPlugin`](crate::PrismPlugin): the loader reads it).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Reflect)]
#[reflect(Default, Debug, Clone)]
pub struct GltfMaterials {
    /// Transmissive materials (`KHR_materials_transmission`) become glass (on by default).
    pub glass: bool,
    /// Smooth metals (metallic 1, roughness 0) become live mirrors. Off by default: Bevy already
    /// reflects them with its environment maps and light probes, and each converted object
    /// costs a probe of six views; turn it on for the mirrors a scene is about.
    pub mirrors: bool,
}

impl Default for GltfMaterials {
    fn default() -> Self {
        Self { glass: true, mirrors: false }
    }
}

/// Roughness below which a metal counts as a mirror.
const MIRROR_ROUGHNESS: f32 = 1e-3;

/// The [`RefractiveMaterial`] a glTF material becomes, if `settings` convert it; `dispersion` is
/// `KHR_materials_dispersion`'s value (0 without it).
fn refractive_from_gltf(
    m: &GltfMaterial,
    dispersion: f32,
    settings: GltfMaterials,
) -> Option<RefractiveMaterial> {
    let base = m.base_color.to_linear().with_alpha(1.0);
    if settings.glass && m.specular_transmission > 0.0 {
        return Some(RefractiveMaterial {
            base_color: base.into(),
            base_color_texture: m.base_color_texture.clone(),
            base_color_mix: (1.0 - m.specular_transmission).clamp(0.0, 1.0),
            tint: base.into(),
            tint_texture: m.base_color_texture.clone(),
            roughness: m.perceptual_roughness,
            roughness_texture: m.metallic_roughness_texture.clone(),
            normal_map_texture: m.normal_map_texture.clone(),
            ior: m.ior,
            abbe: if dispersion > 0.0 { 20.0 / dispersion } else { f32::INFINITY },
            attenuation_color: m.attenuation_color,
            attenuation_distance: m.attenuation_distance,
            thickness: m.thickness,
            ..RefractiveMaterial::glass()
        });
    }
    let smooth = m.perceptual_roughness <= MIRROR_ROUGHNESS && m.metallic_roughness_texture.is_none();
    if settings.mirrors && m.metallic >= 1.0 && smooth && m.specular_transmission <= 0.0 {
        return Some(RefractiveMaterial {
            tint: base.into(),
            tint_texture: m.base_color_texture.clone(),
            normal_map_texture: m.normal_map_texture.clone(),
            ..RefractiveMaterial::mirror()
        });
    }
    None
}

/// `KHR_materials_dispersion`'s `dispersion` of a glTF material (0 without it).
fn gltf_dispersion(material: &gltf::Material) -> f32 {
    material
        .extension_value("KHR_materials_dispersion")
        .and_then(|e| e.get("dispersion"))
        .and_then(|d| d.as_f64())
        .map_or(0.0, |d| d as f32)
}

/// What of `KHR_materials_specular` a converted material drops, if anything.
fn dropped_specular(material: &gltf::Material) -> Option<String> {
    let ext = material.extension_value("KHR_materials_specular")?;
    let factor = ext.get("specularFactor").and_then(|v| v.as_f64()).unwrap_or(1.0);
    let color = ext
        .get("specularColorFactor")
        .and_then(|v| v.as_array())
        .map(|c| c.iter().filter_map(|v| v.as_f64()).collect::<Vec<_>>());
    let white = color.as_ref().is_none_or(|c| c.iter().all(|v| *v == 1.0));
    (factor != 1.0 || !white).then(|| format!("specularFactor {factor}, specularColorFactor {color:?}"))
}

/// Registers the conversion with Bevy's glTF loader (if the app has one); called from
/// `PrismPlugin::finish`, after Bevy's own handler (whose material this one replaces).
pub(crate) fn plugin(app: &mut App, settings: GltfMaterials) {
    let Some(handlers) = app.world().get_resource::<GltfExtensionHandlers>() else { return };
    let handler = Box::new(RefractiveGltf { settings, converted: HashSet::default() });
    #[cfg(not(target_family = "wasm"))]
    handlers.0.write_blocking().push(handler);
    #[cfg(target_family = "wasm")]
    bevy::tasks::block_on(async { handlers.0.write().await.push(handler) });
}

/// The extension handler (cloned for each file the loader reads).
#[derive(Clone)]
struct RefractiveGltf {
    settings: GltfMaterials,
    /// Labels of this file's materials that were converted.
    converted: HashSet<String>,
}

impl GltfExtensionHandler for RefractiveGltf {
    fn dyn_clone(&self) -> Box<dyn ErasedGltfExtensionHandler> {
        Box::new(self.clone())
    }

    fn on_material(
        &mut self,
        load_context: &mut LoadContext<'_>,
        gltf_material: &gltf::Material,
        _material: Handle<GltfMaterial>,
        material_asset: &GltfMaterial,
        material_label: &str,
    ) {
        let Some(material) =
            refractive_from_gltf(material_asset, gltf_dispersion(gltf_material), self.settings)
        else {
            return;
        };
        if let Some(dropped) = dropped_specular(gltf_material) {
            info!(
                "glTF {} material {material_label} ({}): KHR_materials_specular is not mapped ({dropped}); \
                 its Fresnel follows from its IOR",
                load_context.path(),
                gltf_material.name().unwrap_or("unnamed")
            );
        }
        load_context.add_labeled_asset(format!("{material_label}/prism"), material);
        self.converted.insert(material_label.to_string());
    }

    fn on_spawn_mesh_and_material(
        &mut self,
        load_context: &mut LoadContext<'_>,
        _primitive: &gltf::Primitive,
        _mesh: &gltf::Mesh,
        _material: &gltf::Material,
        entity: &mut EntityWorldMut,
        material_label: &str,
    ) {
        if !self.converted.contains(material_label) {
            return;
        }
        let handle = load_context.get_label_handle::<RefractiveMaterial>(format!("{material_label}/prism"));
        entity.remove::<MeshMaterial3d<StandardMaterial>>();
        entity.insert((MeshMaterial3d(handle), ShareAutoProbe));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn glass() -> GltfMaterial {
        GltfMaterial {
            base_color: Color::linear_rgb(0.9, 1.0, 0.8),
            specular_transmission: 1.0,
            ior: 1.7,
            perceptual_roughness: 0.0,
            metallic: 0.0,
            attenuation_color: Color::linear_rgb(1.0, 0.3, 1.0),
            attenuation_distance: 2.0,
            thickness: 0.5,
            ..default()
        }
    }

    /// Transmission, IOR, dispersion, volume and base colour land on the fields the table
    /// names; no transmission and no mirror setting converts nothing.
    #[test]
    fn transmissive_materials_become_glass_with_their_optics() {
        let m = refractive_from_gltf(&glass(), 0.5, GltfMaterials::default()).unwrap();
        assert_eq!((m.ior, m.abbe, m.reflectance, m.base_color_mix), (1.7, 40.0, 0.0, 0.0));
        assert_eq!((m.attenuation_distance, m.thickness), (2.0, 0.5));
        assert_eq!(m.attenuation_color, Color::linear_rgb(1.0, 0.3, 1.0));
        assert_eq!(m.tint, Color::linear_rgb(0.9, 1.0, 0.8));
        let partial = GltfMaterial { specular_transmission: 0.25, ..glass() };
        let m = refractive_from_gltf(&partial, 0.0, GltfMaterials::default()).unwrap();
        assert_eq!((m.abbe, m.base_color_mix), (f32::INFINITY, 0.75));
        let opaque = GltfMaterial { specular_transmission: 0.0, ..glass() };
        assert_eq!(refractive_from_gltf(&opaque, 0.0, GltfMaterials::default()), None);
        let off = GltfMaterials { glass: false, mirrors: true };
        assert_eq!(refractive_from_gltf(&glass(), 0.0, off), None);
    }

    /// A smooth metal becomes a mirror only when asked, tinted by its base colour; a rough one
    /// never.
    #[test]
    fn smooth_metals_become_mirrors_only_when_asked() {
        let chrome = GltfMaterial {
            base_color: Color::linear_rgb(1.0, 0.8, 0.6),
            metallic: 1.0,
            perceptual_roughness: 0.0,
            ..default()
        };
        assert_eq!(refractive_from_gltf(&chrome, 0.0, GltfMaterials::default()), None);
        let on = GltfMaterials { mirrors: true, ..default() };
        let m = refractive_from_gltf(&chrome, 0.0, on).unwrap();
        assert_eq!((m.reflectance, m.tint), (1.0, Color::linear_rgb(1.0, 0.8, 0.6)));
        let brushed = GltfMaterial { perceptual_roughness: 0.4, ..chrome };
        assert_eq!(refractive_from_gltf(&brushed, 0.0, on), None);
    }

    /// The dispersion and specular extensions are read from the file's JSON.
    #[test]
    fn dispersion_and_specular_are_read_from_the_json() {
        let json = br#"{"asset":{"version":"2.0"},"extensionsUsed":["KHR_materials_dispersion","KHR_materials_specular"],
            "materials":[{"extensions":{"KHR_materials_dispersion":{"dispersion":0.8},
                                        "KHR_materials_specular":{"specularFactor":0.5}}},{}]}"#;
        let gltf = gltf::Gltf::from_slice(json).unwrap();
        let materials: Vec<_> = gltf.materials().collect();
        assert_eq!(gltf_dispersion(&materials[0]), 0.8);
        assert_eq!(gltf_dispersion(&materials[1]), 0.0);
        assert!(dropped_specular(&materials[0]).unwrap().contains("specularFactor 0.5"));
        assert_eq!(dropped_specular(&materials[1]), None);
    }
}
