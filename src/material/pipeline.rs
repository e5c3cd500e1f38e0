//! How a [`RefractiveMaterial`] reaches the GPU: its uniform, its bind group (the settings
//! and the plugin's [`MaterialBinding`](super::MaterialBinding) together), and the pipeline key
//! that selects its shader variant.

use bevy::ecs::system::SystemParamItem;
use bevy::mesh::MeshVertexBufferLayoutRef;
use bevy::pbr::{MaterialPipeline, MaterialPipelineKey};
use bevy::prelude::*;
use bevy::render::render_resource::{
    AsBindGroup, AsBindGroupError, BindGroupLayout, BindGroupLayoutEntry, RenderPipelineDescriptor,
    ShaderType, SpecializedMeshPipelineError, UnpreparedBindGroup,
};
use bevy::render::renderer::RenderDevice;
use bevy::render::storage::ShaderBuffer;
use bevy::shader::{ShaderDefVal, ShaderRef};

use super::MAX_INTERNAL_BOUNCES;
use super::RefractiveMaterial;
use super::binding::PROBE_TABLE;
use crate::optics::lookup::DEFAULT_SEARCH_STEPS;
use crate::optics::{self, CubeLookup, ExitSurface, MAX_SPECTRAL_SAMPLES};

/// A 1×1 cube image whose only job is its nearest-texel sampler, bound beside every
/// material's cubemap: the distance search must read each texel's own distance, never a blend
/// across a silhouette (AsBindGroup takes samplers from images).
pub(crate) const NEAREST_SAMPLER: Handle<Image> =
    bevy::asset::uuid_handle!("5b1e8f6a-2c47-4d93-8e0b-7a6c4f2d9e13");

pub(super) fn nearest_sampler_image() -> Image {
    use bevy::render::render_resource::{
        Extent3d, TextureDimension, TextureFormat, TextureViewDescriptor, TextureViewDimension,
    };
    let mut image = Image::new_fill(
        Extent3d { width: 1, height: 1, depth_or_array_layers: 6 },
        TextureDimension::D2,
        &[0, 0, 0, 255],
        TextureFormat::Rgba8Unorm,
        bevy::asset::RenderAssetUsages::RENDER_WORLD,
    );
    image.texture_view_descriptor =
        Some(TextureViewDescriptor { dimension: Some(TextureViewDimension::Cube), ..default() });
    image.sampler = bevy::image::ImageSampler::nearest();
    image
}

/// The GGX albedo table of rough materials ([`optics::rough::albedo_table`]) as an
/// `R16Float` image (filterable everywhere, unlike `R32Float`), whose linear clamp-to-edge
/// sampler also reads the prefiltered cubemap (trilinear between its levels, whatever sampler
/// the app makes the default).
pub(crate) const ALBEDO_TABLE: Handle<Image> =
    bevy::asset::uuid_handle!("0c6f3a94-7d21-4b8e-9a5f-3e18d2c7b640");

pub(super) fn albedo_table_image() -> Image {
    use bevy::image::{ImageAddressMode, ImageSampler, ImageSamplerDescriptor};
    use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};
    let n = optics::rough::ALBEDO_TABLE_SIZE as u32;
    let data: Vec<u8> =
        optics::rough::table().iter().flat_map(|v| half::f16::from_f32(*v).to_le_bytes()).collect();
    let mut image = Image::new(
        Extent3d { width: n, height: n, depth_or_array_layers: 1 },
        TextureDimension::D2,
        data,
        TextureFormat::R16Float,
        bevy::asset::RenderAssetUsages::RENDER_WORLD,
    );
    image.sampler = ImageSampler::Descriptor(ImageSamplerDescriptor {
        address_mode_u: ImageAddressMode::ClampToEdge,
        address_mode_v: ImageAddressMode::ClampToEdge,
        address_mode_w: ImageAddressMode::ClampToEdge,
        ..ImageSamplerDescriptor::linear()
    });
    image
}

/// Uniform data of a [`RefractiveMaterial`], laid out as the shader's `RefractiveMaterial`.
#[derive(Clone, Default, ShaderType)]
pub(crate) struct RefractiveMaterialUniform {
    /// Linear base colour.
    pub base_color: Vec4,
    /// Linear tint.
    pub tint: Vec4,
    /// `xyz`: absorption coefficient per unit length; `w`: thickness.
    pub absorption: Vec4,
    /// Mirror reflectance.
    pub reflectance: f32,
    /// Base colour blend.
    pub base_color_mix: f32,
    /// Row of the probe table (0 without a probe; then the shader does not read the table).
    pub probe_slot: u32,
    /// Exit surface, local space: sphere `xyz` centre, `w` radius; box `xyz` centre; mesh
    /// the sphere that holds it (the exit map's centre, `w` its radius).
    pub exit_a: Vec4,
    /// Exit surface: box half extents.
    pub exit_b: Vec4,
    /// Row of the probe table of the neighbour traced through (0 without one).
    pub neighbour_slot: u32,
    /// Perceptual roughness (read only by the rough variant, [`RefractiveMaterialKey::rough`]).
    pub roughness: f32,
    /// Index of refraction `n_d` (the rough variant's highlights: their Fresnel at normal
    /// incidence).
    pub ior: f32,
    /// 1 where the rough variant's cubemap has box-filtered mips (the probe's own cubemap
    /// before its first GGX filter pass, or your own), read at the level as wide as the lobe;
    /// 0 for the GGX chain.
    pub rough_box: f32,
    /// A planar mirror's first row in the planar table (read by the planar variant only).
    pub planar_first: u32,
    /// Per sample: `xyz` RGB weight, `w` index of refraction (the first
    /// [`RefractiveMaterialKey::samples`] are used).
    pub samples: [Vec4; MAX_SPECTRAL_SAMPLES],
}

impl RefractiveMaterial {
    fn uniform(&self) -> RefractiveMaterialUniform {
        let o = self.optics();
        let mut samples = [Vec4::ZERO; MAX_SPECTRAL_SAMPLES];
        for (slot, (weight, ior)) in samples.iter_mut().zip(&o.samples) {
            *slot = weight.extend(*ior);
        }
        RefractiveMaterialUniform {
            base_color: o.base_color.extend(1.0),
            tint: o.tint.extend(1.0),
            absorption: o.absorption.extend(o.thickness),
            reflectance: o.reflectance,
            base_color_mix: o.base_color_mix,
            probe_slot: self.binding.probe_slot.unwrap_or(0),
            exit_a: match self.binding.exit {
                ExitSurface::Sphere { centre, radius } => centre.extend(radius),
                ExitSurface::Box { centre, .. } => centre.extend(0.0),
                ExitSurface::Mesh => self.binding.exit_map_sphere,
                _ => Vec4::ZERO,
            },
            exit_b: match self.binding.exit {
                ExitSurface::Box { half_extents, .. } => half_extents.extend(0.0),
                _ => Vec4::ZERO,
            },
            neighbour_slot: self.binding.neighbour.map_or(0, |(slot, _)| slot),
            roughness: o.roughness,
            ior: self.sanitized().0.ior,
            rough_box: if self.binding.reads_box_mips() { 1.0 } else { 0.0 },
            planar_first: self.binding.planar.as_ref().map_or(0, |(_, first)| *first),
            samples,
        }
    }
}

/// The bind group's layout, as `refractive.wgsl` declares it: built from the material and its
/// binding each time Bevy prepares the material.
#[derive(AsBindGroup)]
#[doc(hidden)]
pub struct RefractiveBindings {
    #[uniform(0)]
    uniform: RefractiveMaterialUniform,
    #[texture(1, dimension = "cube")]
    #[sampler(2)]
    environment: Option<Handle<Image>>,
    #[texture(3, dimension = "cube")]
    sky: Option<Handle<Image>>,
    #[storage(4, read_only)]
    probe_table: Handle<ShaderBuffer>,
    #[texture(5, dimension = "2d_array")]
    exit_map: Option<Handle<Image>>,
    /// Carries the nearest-texel sampler the distance search reads distances with.
    #[texture(6, dimension = "cube")]
    #[sampler(7)]
    nearest_sampler: Handle<Image>,
    #[texture(8, dimension = "cube")]
    neighbour_environment: Option<Handle<Image>>,
    #[texture(9, dimension = "cube")]
    neighbour_sky: Option<Handle<Image>>,
    #[texture(10, dimension = "cube")]
    rough_environment: Option<Handle<Image>>,
    /// Carries the linear sampler the rough lookups read with.
    #[texture(11)]
    #[sampler(12)]
    albedo_table: Handle<Image>,
    #[texture(13)]
    #[sampler(14)]
    tint_texture: Option<Handle<Image>>,
    #[texture(15)]
    #[sampler(16)]
    base_color_texture: Option<Handle<Image>>,
    #[texture(17)]
    #[sampler(18)]
    roughness_texture: Option<Handle<Image>>,
    #[texture(19)]
    #[sampler(20)]
    normal_map_texture: Option<Handle<Image>>,
    #[texture(21, dimension = "2d_array")]
    planar_views: Option<Handle<Image>>,
    #[storage(22, read_only)]
    planar_table: Handle<ShaderBuffer>,
}

impl AsBindGroup for RefractiveMaterial {
    type Data = RefractiveMaterialKey;
    type Param = <RefractiveBindings as AsBindGroup>::Param;

    fn label() -> &'static str {
        "refractive_material"
    }

    fn bind_group_data(&self) -> Self::Data {
        self.into()
    }

    fn unprepared_bind_group(
        &self,
        layout: &BindGroupLayout,
        render_device: &RenderDevice,
        param: &mut SystemParamItem<'_, '_, Self::Param>,
        force_no_bindless: bool,
    ) -> Result<UnpreparedBindGroup, AsBindGroupError> {
        let b = &self.binding;
        RefractiveBindings {
            uniform: self.uniform(),
            environment: b.environment.clone(),
            sky: b.sky.clone(),
            probe_table: PROBE_TABLE,
            exit_map: b.exit_map.clone(),
            nearest_sampler: NEAREST_SAMPLER,
            neighbour_environment: b.neighbour_environment.clone(),
            neighbour_sky: b.neighbour_sky.clone(),
            rough_environment: b.rough_environment.clone(),
            albedo_table: ALBEDO_TABLE,
            tint_texture: self.tint_texture.clone(),
            base_color_texture: self.base_color_texture.clone(),
            roughness_texture: self.roughness_texture.clone(),
            normal_map_texture: self.normal_map_texture.clone(),
            planar_views: b.planar.as_ref().map(|(image, _)| image.clone()),
            planar_table: crate::planar::PLANAR_TABLE,
        }
        .unprepared_bind_group(layout, render_device, param, force_no_bindless)
    }

    fn bind_group_layout_entries(
        render_device: &RenderDevice,
        force_no_bindless: bool,
    ) -> Vec<BindGroupLayoutEntry> {
        RefractiveBindings::bind_group_layout_entries(render_device, force_no_bindless)
    }
}

/// The discrete settings of a [`RefractiveMaterial`] that select its shader variant (one
/// render pipeline per distinct key).
///
/// Every branch and loop bound of the fragment shader that depends only on the material is
/// decided here, at pipeline creation, instead of by a uniform at draw time. That makes the
/// shader cheaper everywhere, and it is what keeps Mesa's lavapipe (22.x) from leaking: that
/// driver re-inlines uniform values into a shader whose control flow depends on a uniform
/// buffer at *every draw*, compiling and keeping a new copy each time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct RefractiveMaterialKey {
    /// Reflectance 1: a perfect mirror, no refraction at all.
    pub mirror: bool,
    /// Wavelength samples refracted (1: no dispersion), at most [`MAX_SPECTRAL_SAMPLES`].
    pub samples: u8,
    /// [`FresnelModel::shader_index`].
    pub fresnel: u8,
    /// Whether an environment cubemap is bound (black otherwise).
    pub environment: bool,
    /// Whether that cubemap is a probe's, whose coarsest level (live, with mips) holds the
    /// environment's mean in every face: one read instead of six for light trapped in a mesh.
    pub probe_environment: bool,
    /// Whether the medium absorbs (Beer–Lambert).
    pub absorption: bool,
    /// Search steps `(linear, secant)` of a distance search; `None`: lookups by direction
    /// from the centre (also when no probe is bound).
    pub search: Option<(u8, u8)>,
    /// [`ExitSurface::shader_index`] of the model in use (0: one interface), and the internal
    /// bounces after the first exit.
    pub exit: (u8, u8),
    /// [`ExitSurface::shader_index`] of the neighbour traced through (0: none; 1 sphere, 2 box).
    pub neighbour: u8,
    /// Roughness above 0 with a cubemap bound: rays read the GGX-prefiltered cubemap. A smooth
    /// material's variant has no rough code at all, so it renders exactly as without it.
    pub rough: bool,
    /// Which textures are read: tint, base colour, roughness (only by the rough variant), the
    /// normal map, and whether its green channel is flipped. Each reads nothing without the
    /// mesh's UVs (and the normal map without its tangents): Bevy's `VERTEX_UVS_A` and
    /// `VERTEX_TANGENTS` decide that in the shader.
    pub textures: TextureKey,
    /// A planar mirror: the reflection seen by a camera with a planar view reads that view.
    pub planar: bool,
}

/// Which textures a [`RefractiveMaterial`] reads (part of [`RefractiveMaterialKey`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct TextureKey {
    /// [`RefractiveMaterial::tint_texture`].
    pub tint: bool,
    /// [`RefractiveMaterial::base_color_texture`].
    pub base_color: bool,
    /// [`RefractiveMaterial::roughness_texture`], on a rough material.
    pub roughness: bool,
    /// [`RefractiveMaterial::normal_map_texture`].
    pub normal_map: bool,
    /// [`RefractiveMaterial::flip_normal_map_y`], with a normal map.
    pub flip_normal_map_y: bool,
}

impl From<&RefractiveMaterial> for RefractiveMaterialKey {
    fn from(material: &RefractiveMaterial) -> Self {
        let o = material.optics();
        Self {
            mirror: o.reflectance >= 1.0,
            samples: o.samples.len().min(MAX_SPECTRAL_SAMPLES) as u8,
            fresnel: o.fresnel.shader_index() as u8,
            environment: material.binding.environment.is_some(),
            probe_environment: material.binding.environment.is_some()
                && material.binding.probe_slot.is_some(),
            absorption: o.absorption != Vec3::ZERO,
            exit: {
                let model = material.binding.exit;
                let usable = model != ExitSurface::Mesh || material.binding.exit_map.is_some();
                let index = if usable && !(o.reflectance >= 1.0) { model.shader_index() as u8 } else { 0 };
                (index, o.internal_bounces.min(MAX_INTERNAL_BOUNCES) as u8)
            },
            search: match (material.lookup.sanitized().0, material.binding.probe_slot) {
                (CubeLookup::Search { linear_steps, secant_steps }, Some(_)) => {
                    Some((linear_steps as u8, secant_steps as u8))
                }
                _ => None,
            },
            neighbour: match material.binding.neighbour {
                Some((_, shape @ (ExitSurface::Sphere { .. } | ExitSurface::Box { .. })))
                    if material.trace_neighbour
                        && material.binding.neighbour_environment.is_some()
                        && material.binding.environment.is_some()
                        && matches!(material.lookup.sanitized().0, CubeLookup::Search { .. })
                        && material.binding.probe_slot.is_some() =>
                {
                    shape.shader_index() as u8
                }
                _ => 0,
            },
            rough: material.is_rough() && material.binding.environment.is_some(),
            textures: TextureKey {
                tint: material.tint_texture.is_some(),
                base_color: material.base_color_texture.is_some(),
                roughness: material.roughness_texture.is_some()
                    && material.is_rough()
                    && material.binding.environment.is_some(),
                normal_map: material.normal_map_texture.is_some(),
                flip_normal_map_y: material.normal_map_texture.is_some() && material.flip_normal_map_y,
            },
            planar: material.binding.planar.is_some(),
        }
    }
}

impl RefractiveMaterialKey {
    /// The shader definitions of this variant.
    pub fn shader_defs(&self) -> Vec<ShaderDefVal> {
        let mut defs = vec![
            ShaderDefVal::UInt("PRISM_SAMPLES".into(), self.samples.max(1) as u32),
            ShaderDefVal::UInt("PRISM_FRESNEL".into(), self.fresnel as u32),
            ShaderDefVal::UInt("PRISM_MAX_SAMPLES".into(), MAX_SPECTRAL_SAMPLES as u32),
            ShaderDefVal::UInt("PRISM_MAX_PLANAR_VIEWS".into(), crate::planar::MAX_PLANAR_VIEWS as u32),
        ];
        for (on, name) in [
            (self.mirror, "PRISM_MIRROR"),
            (self.environment, "PRISM_ENVIRONMENT"),
            (self.probe_environment, "PRISM_PROBE_ENVIRONMENT"),
            (self.absorption, "PRISM_ABSORPTION"),
            (self.rough, "PRISM_ROUGH"),
            (self.textures.tint, "PRISM_TINT_TEXTURE"),
            (self.textures.base_color, "PRISM_BASE_COLOR_TEXTURE"),
            (self.textures.roughness, "PRISM_ROUGHNESS_TEXTURE"),
            (self.textures.normal_map, "PRISM_NORMAL_MAP"),
            (self.textures.flip_normal_map_y, "PRISM_FLIP_NORMAL_MAP_Y"),
            (self.planar, "PRISM_PLANAR"),
        ] {
            if on {
                defs.push(name.into());
            }
        }
        // Always defined: the preprocessor evaluates `#if` even inside an inactive `#ifdef`.
        defs.push(ShaderDefVal::UInt("PRISM_EXIT".into(), self.exit.0 as u32));
        defs.push(ShaderDefVal::UInt("PRISM_BOUNCES".into(), self.exit.1 as u32));
        if self.exit.0 > 0 {
            defs.push("PRISM_HAS_EXIT".into());
        }
        if self.search.is_some() {
            defs.push("PRISM_SEARCH".into());
        }
        defs.push(ShaderDefVal::UInt("PRISM_NEIGHBOUR".into(), self.neighbour as u32));
        if self.neighbour > 0 {
            defs.push("PRISM_HAS_NEIGHBOUR".into());
        }
        // The mesh exit searches the object's own distance map, with the default steps when
        // the environment is looked up from the centre.
        let default_steps = (DEFAULT_SEARCH_STEPS.0 as u8, DEFAULT_SEARCH_STEPS.1 as u8);
        if let Some((linear, secant)) = self.search.or((self.exit.0 == 3).then_some(default_steps)) {
            defs.push(ShaderDefVal::UInt("PRISM_LINEAR_STEPS".into(), linear as u32));
            defs.push(ShaderDefVal::UInt("PRISM_SECANT_STEPS".into(), secant as u32));
        }
        defs
    }
}

impl Material for RefractiveMaterial {
    fn fragment_shader() -> ShaderRef {
        "embedded://bevy_prism/material/refractive.wgsl".into()
    }

    fn specialize(
        _: &MaterialPipeline,
        descriptor: &mut RenderPipelineDescriptor,
        _: &MeshVertexBufferLayoutRef,
        key: MaterialPipelineKey<Self>,
    ) -> Result<(), SpecializedMeshPipelineError> {
        // Back faces are drawn so that a camera inside the object sees its inside
        // (refraction out of the denser medium, total internal reflection).
        descriptor.primitive.cull_mode = None;
        if let Some(fragment) = descriptor.fragment.as_mut() {
            fragment.shader_defs.extend(key.bind_group_data.shader_defs());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_rough_material_with_a_cubemap_gets_the_rough_variant() {
        let cube = Handle::<Image>::default();
        let bound = |roughness: f32| {
            let mut m = RefractiveMaterial { roughness, ..RefractiveMaterial::mirror() };
            m.binding.environment = Some(cube.clone());
            RefractiveMaterialKey::from(&m)
        };
        let smooth = bound(0.0);
        assert!(!smooth.rough);
        assert!(
            !smooth
                .shader_defs()
                .iter()
                .any(|d| matches!(d, ShaderDefVal::Bool(name, _) if name == "PRISM_ROUGH"))
        );
        assert!(bound(0.3).rough);
        // Clamped to smooth: NaN and negative roughness.
        assert!(!bound(f32::NAN).rough && !bound(-1.0).rough);
        // Nothing bound: nothing to read a lobe from.
        assert!(!RefractiveMaterialKey::from(&RefractiveMaterial { roughness: 0.5, ..default() }).rough);
    }
}
