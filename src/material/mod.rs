//! [`RefractiveMaterial`]: mirror reflection and refraction through the object, from a
//! probe's cubemap.
//!
//! For each fragment the shader builds the view ray `I` from the camera, reflects it about the
//! surface normal (`R = I − 2(N·I)N`) and refracts it with Snell's law (`η = n₁/n₂`).
//!
//! - **Lookups** ([`RefractiveMaterial::lookup`], [`CubeLookup`]): a ray leaving a point of the
//!   object reads the probe cubemap either by its direction alone, from the probe centre (the
//!   classic environment map: everything captured is far away), or, by default, by searching
//!   the cubemap's distances along the real ray (Szirmay-Kalos et al. 2005; see
//!   [`optics::lookup`]). Rays that escape everything the probe captured take the probe's sky.
//! - **The exit surface** ([`RefractiveMaterial::exit`], [`ExitSurface`]): the refracted ray is
//!   followed through the object to where it leaves (an analytic sphere or box, or the mesh's
//!   own distance map), refracted again there, and the part Fresnel or total internal
//!   reflection keeps inside is followed for
//!   [`internal_bounces`](RefractiveMaterial::internal_bounces) more exits (see
//!   [`optics::exit`]). [`ExitSurface::None`] is the seed report's single interface.
//! - **Neighbours** ([`RefractiveMaterial::trace_neighbour`], on for mirrors): a searched ray
//!   that meets the nearest other probe's glass sphere or box is traced through its exact shape and
//!   shaded from that object's own probe, not read as this probe's centre saw it (glass and
//!   mirrors look different from every point; see [`optics::neighbour`]).
//! - **Fresnel.** Reflection is weighted by `F` and refraction by `1 − F`, so no energy is
//!   created: exact unpolarised dielectric Fresnel by default (Born & Wolf §1.5.2), Schlick's
//!   approximation (Schlick 1994), or the seed report's `1 − N·V`. The mirror `reflectance`
//!   `ρ` raises it: `F' = ρ + (1 − ρ)F` (`ρ = 1` is a perfect mirror).
//! - **Total internal reflection.** Beyond the critical angle `arcsin(1/n)` everything is
//!   reflected: at inner exits, and where the eye is inside the object (back faces).
//! - **Dispersion.** With a finite Abbe number `V_d`, the index follows the Cauchy fit
//!   `n(λ) = A + B/λ²` through `n_d` with `n_F − n_C = (n_d − 1)/V_d`
//!   ([`optics::dispersed_ior`]); the whole path through the object is traced per colour
//!   channel ([`optics::CHANNEL_WAVELENGTHS`]) or at `N` wavelengths weighted to RGB by the CIE
//!   colour matching functions ([`optics::spectral_samples`]).
//! - **Absorption.** Beer–Lambert, parameterised as glTF's `KHR_materials_volume`: light keeps
//!   `attenuation_color` after `attenuation_distance`, along each inner segment of the path
//!   (with no exit surface: `thickness · cos θt`, exact for a sphere of diameter `thickness`),
//!   and over the eye distance when the eye is inside.
//! - Finally `colour = mix(tint · (F'·env(R) + (1 − F')·through), base_color, base_color_mix)`.
//!
//! Every formula has a CPU twin in [`optics`](crate::optics)
//! ([`optics::SurfaceOptics::shade_through`] is the whole fragment shader), which the tests use
//! to predict pixels.
//!
//! ## Which cubemap a material samples
//! The plugin binds [`RefractiveMaterial::environment`] automatically: an entity with
//! [`UseProbe`] samples the named probe; otherwise the entity itself or its nearest ancestor
//! with a [`ReflectionProbe`](crate::ReflectionProbe) (so the meshes of a glTF scene under a
//! probe root use that probe). An entity that resolves to no probe keeps whatever
//! `environment` you set (for example a skybox cubemap). If one material asset is shared by
//! entities that resolve to *different* probes, each further probe's entities get their own
//! copy of the material (logged once), since a material binds one cubemap. An image of your
//! own that is not a filterable cube texture, or a file that fails to load, is set aside with
//! an error ([`check_cube_texture`] says why) and put back once it is one; meanwhile the
//! material renders without it.

use bevy::asset::embedded_asset;
use bevy::mesh::MeshVertexBufferLayoutRef;
use bevy::pbr::{MaterialPipeline, MaterialPipelineKey};
use bevy::prelude::*;
use bevy::render::render_asset::RenderAssets;
use bevy::render::render_resource::{
    AsBindGroup, AsBindGroupShaderType, RenderPipelineDescriptor, ShaderType, SpecializedMeshPipelineError,
};
use bevy::render::storage::ShaderBuffer;
use bevy::render::texture::GpuImage;
use bevy::shader::{ShaderDefVal, ShaderRef, load_shader_library};

use crate::optics::lookup::DEFAULT_SEARCH_STEPS;
use crate::optics::{
    self, CubeLookup, DispersionSampling, ExitSurface, FresnelModel, MAX_SPECTRAL_SAMPLES, SurfaceOptics,
};
use crate::probe::ProbeSystems;

/// Internal reflections followed by default after the first exit (chosen on the accuracy
/// chart; see the README).
pub const DEFAULT_INTERNAL_BOUNCES: u32 = 2;

/// Most internal reflections a material may follow.
pub const MAX_INTERNAL_BOUNCES: u32 = 8;

/// A 1×1 cube image whose only job is its nearest-texel sampler, bound beside every
/// material's cubemap: the distance search must read each texel's own distance, never a blend
/// across a silhouette (AsBindGroup takes samplers from images).
pub const NEAREST_SAMPLER: Handle<Image> = bevy::asset::uuid_handle!("5b1e8f6a-2c47-4d93-8e0b-7a6c4f2d9e13");

fn nearest_sampler_image() -> Image {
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

mod capture_lod;
mod environment;
mod exit_map;
mod probes;

pub use capture_lod::{CAPTURE_MIRROR_SEARCH, CaptureShading};

pub use environment::check_cube_texture;

pub use exit_map::EXIT_MAP_RESOLUTION;

pub use probes::{PROBE_TABLE, ProbeRow};

/// A surface that reflects and refracts the cubemap of a [`ReflectionProbe`](crate::ReflectionProbe).
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_prism::prelude::*;
/// fn spawn(
///     mut commands: Commands,
///     mut meshes: ResMut<Assets<Mesh>>,
///     mut materials: ResMut<Assets<RefractiveMaterial>>,
/// ) {
///     commands.spawn((
///         Mesh3d(meshes.add(Sphere::new(0.5))),
///         MeshMaterial3d(materials.add(RefractiveMaterial {
///             tint: Color::srgb(0.9, 1.0, 0.9),
///             ..RefractiveMaterial::glass()
///         })),
///         ReflectionProbe::default(),
///     ));
/// }
/// ```
///
/// Out-of-range values are clamped for the GPU and reported once with a warning (see
/// [`RefractiveMaterial::sanitized`]).
#[derive(Asset, AsBindGroup, Reflect, Debug, Clone, PartialEq)]
#[reflect(Default, Debug, Clone)]
#[uniform(0, RefractiveMaterialUniform)]
#[bind_group_data(RefractiveMaterialKey)]
pub struct RefractiveMaterial {
    /// Unlit surface colour blended over the optics by `base_color_mix`.
    pub base_color: Color,
    /// 0: pure reflection/refraction; 1: only `base_color`. Range `[0, 1]`.
    pub base_color_mix: f32,
    /// Multiplies reflected and refracted light (a coloured mirror or glass). Linear, `>= 0`.
    pub tint: Color,
    /// Mirror reflectance `ρ` added on top of Fresnel: `F' = ρ + (1 − ρ)F`. 1 is a perfect
    /// mirror, 0 a bare dielectric. Range `[0, 1]`.
    pub reflectance: f32,
    /// Index of refraction `n_d` (at 587.6 nm). 1 is air: no bending, no Fresnel reflection.
    /// Range `[1, 4]`: values below 1 (which would need a denser outside medium), zero,
    /// negative or NaN values become 1, values above 4 become 4.
    pub ior: f32,
    /// Abbe number `V_d = (n_d − 1)/(n_F − n_C)`: lower means more dispersion (diamond 55,
    /// crown glass 64, flint glass 30). `f32::INFINITY` turns dispersion off. Range `>= 1`:
    /// zero, negative or NaN values turn dispersion off, values in `(0, 1)` become 1.
    pub abbe: f32,
    /// How dispersion is sampled (ignored when `abbe` is infinite).
    pub dispersion: DispersionSampling,
    /// Which Fresnel formula weights reflection against refraction.
    pub fresnel: FresnelModel,
    /// Colour that light keeps after travelling `attenuation_distance` inside (linear, each
    /// channel in `(0, 1]`; white: no absorption).
    pub attenuation_color: Color,
    /// Distance after which light keeps `attenuation_color`, in world units (`> 0`;
    /// `f32::INFINITY`: no absorption).
    pub attenuation_distance: f32,
    /// Path length through the object at normal incidence, in world units (`>= 0`); for a
    /// sphere, its diameter. Only used for absorption.
    pub thickness: f32,
    /// How reflected and refracted rays find their texel in the cubemap: by direction from
    /// the probe centre, or by searching the cubemap's distances along the ray (the default:
    /// [`CubeLookup::default`], and [`CubeLookup::mirror`] for [`mirror`](Self::mirror); see
    /// [`CubeLookup`]). A search needs a probe's cubemap: with an `environment` of your own it
    /// falls back to the centre lookup.
    pub lookup: CubeLookup,
    /// How refracted light leaves the object (see [`ExitSurface`]); [`ExitSurface::Auto`]
    /// (the default) lets the plugin pick the cheapest exact model for the entity's mesh.
    pub exit: ExitSurface,
    /// Internal reflections followed after the first exit (with an exit surface): the light
    /// Fresnel and total internal reflection send back inside. At most
    /// [`MAX_INTERNAL_BOUNCES`]. Gems and slabs, which trap light by total internal
    /// reflection, gain from 4; inside a sphere every exit after the first reads the cubemap by
    /// direction, so there more bounces cost little.
    pub internal_bounces: u32,
    /// Whether rays that search also trace through the nearest other probe's object when it
    /// is a glass sphere or box (for a dielectric: a glass or mirror sphere or box) — its
    /// exact shape, shaded from its own probe ([`optics::neighbour`]) — instead of reading
    /// what this probe's centre saw of it, which is wrong for glass (and mirrors) seen from
    /// anywhere else: a mirror's image of a glass ball. Needs a search
    /// ([`CubeLookup::Search`]); the neighbour must carry its own
    /// [`ReflectionProbe`](crate::ReflectionProbe) and a sphere or box exit. On for
    /// [`mirror`](Self::mirror), off for the dielectric presets: the rays that meet the
    /// neighbour are shaded through it, which costs (on llvmpipe the glass of `mirror_glass`
    /// shaded about twice as slowly with it, for no gain there; README).
    pub trace_neighbour: bool,
    /// The exit model in use: `exit` resolved for the entity's mesh; set by the plugin.
    pub exit_resolved: ExitSurface,
    /// The mesh's layered distance-and-normal cube map, for [`ExitSurface::Mesh`]
    /// ([`crate::optics::exit_map`]), as a 2D array texture of [`EXIT_MAP_RESOLUTION`]² faces:
    /// layer `face` holds each texel's four signed distances, layer `6 (k + 1) + face` the
    /// normal of crossing `k`; set by the plugin.
    #[texture(5, dimension = "2d_array")]
    pub exit_map: Option<Handle<Image>>,
    /// The sphere that holds the mesh, in its local space (`xyz` centre, `w` radius): where
    /// the exit map is seen from, and where its rays end; set by the plugin.
    pub exit_map_sphere: Vec4,
    /// The neighbour traced through ([`trace_neighbour`](Self::trace_neighbour)): its row in
    /// the probe table and its shape's model (a sphere or box; [`ExitSurface::None`]: none);
    /// set by the plugin.
    pub neighbour: Option<(u32, ExitSurface)>,
    /// The neighbour's probe cubemap, for the rays that leave it; set by the plugin.
    #[texture(8, dimension = "cube")]
    pub neighbour_environment: Option<Handle<Image>>,
    /// The neighbour's probe's skybox; set by the plugin.
    #[texture(9, dimension = "cube")]
    pub neighbour_sky: Option<Handle<Image>>,
    /// The cubemap sampled; set automatically from the entity's probe (see the module docs).
    /// With one of your own, light trapped in a mesh ([`ExitSurface::Mesh`]) sees the mean of
    /// its six faces at its coarsest mip level: give it a full mip chain, as
    /// [`equirect_to_cubemap`](crate::skybox::equirect_to_cubemap) does (without mips that
    /// mean is of the six texels at the faces' centres).
    #[texture(1, dimension = "cube")]
    #[sampler(2)]
    pub environment: Option<Handle<Image>>,
    /// The probe's skybox, for rays that escape everything the probe captured; set
    /// automatically with `environment`.
    #[texture(3, dimension = "cube")]
    pub sky: Option<Handle<Image>>,
    /// The probe's row in the probe table; set automatically with `environment` (`None`: no
    /// probe, lookups from the cubemap's centre).
    pub probe_slot: Option<u32>,
    /// The probe table (probe centres and backgrounds), shared by all materials; leave it as
    /// the presets set it.
    #[storage(4, read_only)]
    pub probe_table: Handle<ShaderBuffer>,
    /// Carries the nearest-texel sampler the distance search reads distances with (a tiny
    /// placeholder cube, [`NEAREST_SAMPLER`]); leave it as the presets set it.
    #[texture(6, dimension = "cube")]
    #[sampler(7)]
    pub nearest_sampler: Handle<Image>,
}

impl Default for RefractiveMaterial {
    fn default() -> Self {
        Self::glass()
    }
}

impl RefractiveMaterial {
    /// A perfect mirror (reflectance 1, no tint), searching with [`CubeLookup::mirror`].
    pub fn mirror() -> Self {
        Self {
            base_color: Color::WHITE,
            base_color_mix: 0.0,
            tint: Color::WHITE,
            reflectance: 1.0,
            ior: 1.0,
            abbe: f32::INFINITY,
            dispersion: DispersionSampling::PerChannel,
            fresnel: FresnelModel::Exact,
            attenuation_color: Color::WHITE,
            attenuation_distance: f32::INFINITY,
            thickness: 1.0,
            lookup: CubeLookup::mirror(),
            exit: ExitSurface::Auto,
            internal_bounces: DEFAULT_INTERNAL_BOUNCES,
            trace_neighbour: true,
            exit_resolved: ExitSurface::None,
            exit_map: None,
            exit_map_sphere: Vec4::ZERO,
            neighbour: None,
            neighbour_environment: None,
            neighbour_sky: None,
            environment: None,
            sky: None,
            probe_slot: None,
            probe_table: PROBE_TABLE,
            nearest_sampler: NEAREST_SAMPLER,
        }
    }

    /// Schott N-BK7 crown glass: `n_d = 1.5168`, `V_d = 64.17`.
    pub fn glass() -> Self {
        Self {
            reflectance: 0.0,
            ior: 1.5168,
            abbe: 64.17,
            lookup: CubeLookup::default(),
            trace_neighbour: false,
            ..Self::mirror()
        }
    }

    /// Water at 20 °C: `n_d = 1.3334`, `V_d = 55.6`.
    pub fn water() -> Self {
        Self { ior: 1.3334, abbe: 55.6, ..Self::glass() }
    }

    /// Diamond: `n_d = 2.4175`, `V_d = 55.4`.
    pub fn diamond() -> Self {
        Self { ior: 2.4175, abbe: 55.4, ..Self::glass() }
    }

    /// The material with every value inside its documented range, and a message for each
    /// value that had to change.
    pub fn sanitized(&self) -> (Self, Vec<String>) {
        let mut m = self.clone();
        let mut problems = Vec::new();
        let mut fix = |name: &str, value: &mut f32, ok: bool, fallback: f32| {
            if !ok {
                problems.push(format!("{name} {value} is out of range; using {fallback}"));
                *value = fallback;
            }
        };
        let ior = m.ior;
        fix(
            "ior",
            &mut m.ior,
            ior.is_finite() && ior >= 1.0,
            if ior.is_finite() && ior > 4.0 { 4.0 } else { 1.0 },
        );
        let abbe = m.abbe;
        fix(
            "abbe",
            &mut m.abbe,
            abbe >= 1.0 && !abbe.is_nan(),
            if abbe.is_nan() || abbe <= 0.0 { f32::INFINITY } else { 1.0 },
        );
        let r = m.reflectance;
        fix("reflectance", &mut m.reflectance, (0.0..=1.0).contains(&r), if r > 1.0 { 1.0 } else { 0.0 });
        let mix = m.base_color_mix;
        fix(
            "base_color_mix",
            &mut m.base_color_mix,
            (0.0..=1.0).contains(&mix),
            if mix > 1.0 { 1.0 } else { 0.0 },
        );
        let d = m.attenuation_distance;
        fix("attenuation_distance", &mut m.attenuation_distance, d > 0.0, f32::INFINITY);
        let t = m.thickness;
        fix("thickness", &mut m.thickness, t.is_finite() && t >= 0.0, 1.0);
        if let DispersionSampling::Spectral(n) = m.dispersion
            && !(2..=MAX_SPECTRAL_SAMPLES as u32).contains(&n)
        {
            let clamped = n.clamp(2, MAX_SPECTRAL_SAMPLES as u32);
            problems.push(format!("dispersion Spectral({n}) is out of range 2..=9; using {clamped}"));
            m.dispersion = DispersionSampling::Spectral(clamped);
        }
        if m.internal_bounces > MAX_INTERNAL_BOUNCES {
            problems.push(format!(
                "internal_bounces {} is above {MAX_INTERNAL_BOUNCES}; using {MAX_INTERNAL_BOUNCES}",
                m.internal_bounces
            ));
            m.internal_bounces = MAX_INTERNAL_BOUNCES;
        }
        let (lookup, problem) = m.lookup.sanitized();
        m.lookup = lookup;
        problems.extend(problem);
        let (exit, problem) = m.exit.sanitized();
        m.exit = exit;
        problems.extend(problem);
        for (name, color, max) in [
            ("tint", &mut m.tint, f32::INFINITY),
            ("base_color", &mut m.base_color, f32::INFINITY),
            ("attenuation_color", &mut m.attenuation_color, 1.0),
        ] {
            let c = color.to_linear();
            let ok = [c.red, c.green, c.blue].iter().all(|v| v.is_finite() && *v >= 0.0 && *v <= max);
            if !ok {
                problems.push(format!("{name} {c:?} is not a valid linear colour; using white"));
                *color = Color::WHITE;
            }
        }
        (m, problems)
    }

    /// The optical parameters the shader receives, after sanitising; its
    /// [`shade`](SurfaceOptics::shade) predicts what the material shows.
    pub fn optics(&self) -> SurfaceOptics {
        let m = self.sanitized().0;
        let samples = if !m.abbe.is_finite() {
            vec![(Vec3::ONE, m.ior)]
        } else {
            match m.dispersion {
                DispersionSampling::PerChannel => [Vec3::X, Vec3::Y, Vec3::Z]
                    .into_iter()
                    .zip(optics::CHANNEL_WAVELENGTHS)
                    .map(|(w, l)| (w, optics::dispersed_ior(m.ior, m.abbe, l)))
                    .collect(),
                DispersionSampling::Spectral(n) => optics::spectral_samples(n as usize)
                    .into_iter()
                    .map(|(l, w)| (w, optics::dispersed_ior(m.ior, m.abbe, l)))
                    .collect(),
            }
        };
        let keep = m.attenuation_color.to_linear().to_vec3().max(Vec3::splat(1e-6));
        let absorption = if m.attenuation_distance.is_finite() {
            -Vec3::new(keep.x.ln(), keep.y.ln(), keep.z.ln()) / m.attenuation_distance
        } else {
            Vec3::ZERO
        };
        SurfaceOptics {
            tint: m.tint.to_linear().to_vec3(),
            base_color: m.base_color.to_linear().to_vec3(),
            base_color_mix: m.base_color_mix,
            reflectance: m.reflectance,
            fresnel: m.fresnel,
            samples,
            absorption,
            thickness: m.thickness,
            internal_bounces: m.internal_bounces,
            environment_mean: Vec3::ZERO,
        }
    }
}

/// Uniform data of a [`RefractiveMaterial`], laid out as the shader's `RefractiveMaterial`.
#[derive(Clone, Default, ShaderType)]
pub struct RefractiveMaterialUniform {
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
    /// Per sample: `xyz` RGB weight, `w` index of refraction (the first
    /// [`RefractiveMaterialKey::samples`] are used).
    pub samples: [Vec4; MAX_SPECTRAL_SAMPLES],
}

impl AsBindGroupShaderType<RefractiveMaterialUniform> for RefractiveMaterial {
    fn as_bind_group_shader_type(&self, _: &RenderAssets<GpuImage>) -> RefractiveMaterialUniform {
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
            probe_slot: self.probe_slot.unwrap_or(0),
            exit_a: match self.exit_resolved {
                ExitSurface::Sphere { centre, radius } => centre.extend(radius),
                ExitSurface::Box { centre, .. } => centre.extend(0.0),
                ExitSurface::Mesh => self.exit_map_sphere,
                _ => Vec4::ZERO,
            },
            exit_b: match self.exit_resolved {
                ExitSurface::Box { half_extents, .. } => half_extents.extend(0.0),
                _ => Vec4::ZERO,
            },
            neighbour_slot: self.neighbour.map_or(0, |(slot, _)| slot),
            samples,
        }
    }
}

/// The discrete settings of a [`RefractiveMaterial`] that select its shader variant (one
/// render pipeline per distinct key).
///
/// Every branch and loop bound of the fragment shader that depends only on the material is
/// decided here, at pipeline creation, instead of by a uniform at draw time. That makes the
/// shader cheaper everywhere, and it is what keeps Mesa's lavapipe (22.x) from leaking: that
/// driver re-inlines uniform values into a shader whose control flow depends on a uniform
/// buffer at *every draw*, compiling and keeping a new copy each time (issue 14; see
/// `bench/results/README.md`).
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
}

impl From<&RefractiveMaterial> for RefractiveMaterialKey {
    fn from(material: &RefractiveMaterial) -> Self {
        let o = material.optics();
        Self {
            mirror: o.reflectance >= 1.0,
            samples: o.samples.len().min(MAX_SPECTRAL_SAMPLES) as u8,
            fresnel: o.fresnel.shader_index() as u8,
            environment: material.environment.is_some(),
            probe_environment: material.environment.is_some() && material.probe_slot.is_some(),
            absorption: o.absorption != Vec3::ZERO,
            exit: {
                let model = material.exit_resolved;
                let usable = model != ExitSurface::Mesh || material.exit_map.is_some();
                let index = if usable && !(o.reflectance >= 1.0) { model.shader_index() as u8 } else { 0 };
                (index, o.internal_bounces.min(MAX_INTERNAL_BOUNCES) as u8)
            },
            search: match (material.lookup.sanitized().0, material.probe_slot) {
                (CubeLookup::Search { linear_steps, secant_steps }, Some(_)) => {
                    Some((linear_steps as u8, secant_steps as u8))
                }
                _ => None,
            },
            neighbour: match material.neighbour {
                Some((_, shape @ (ExitSurface::Sphere { .. } | ExitSurface::Box { .. })))
                    if material.trace_neighbour
                        && material.neighbour_environment.is_some()
                        && material.environment.is_some()
                        && matches!(material.lookup.sanitized().0, CubeLookup::Search { .. })
                        && material.probe_slot.is_some() =>
                {
                    shape.shader_index() as u8
                }
                _ => 0,
            },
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
        ];
        for (on, name) in [
            (self.mirror, "PRISM_MIRROR"),
            (self.environment, "PRISM_ENVIRONMENT"),
            (self.probe_environment, "PRISM_PROBE_ENVIRONMENT"),
            (self.absorption, "PRISM_ABSORPTION"),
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

/// Samples the cubemap of the named probe entity instead of the entity's own or an ancestor's.
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_prism::prelude::*;
/// fn spawn(mut commands: Commands, material: Handle<RefractiveMaterial>, mesh: Handle<Mesh>) {
///     let probe = commands.spawn(ReflectionProbe::default()).id();
///     for x in [-1.0, 1.0] {
///         commands.spawn((
///             Mesh3d(mesh.clone()),
///             MeshMaterial3d(material.clone()),
///             UseProbe(probe),
///             Transform::from_xyz(x, 0.0, 0.0),
///         ));
///     }
/// }
/// ```
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq, Reflect)]
#[reflect(Component, Debug, Clone)]
pub struct UseProbe(pub Entity);

/// Registers the material; added by [`PrismPlugin`](crate::PrismPlugin).
pub struct RefractiveMaterialPlugin;

impl Plugin for RefractiveMaterialPlugin {
    fn build(&self, app: &mut App) {
        load_shader_library!(app, "optics.wgsl");
        load_shader_library!(app, "lookup.wgsl");
        load_shader_library!(app, "exit.wgsl");
        load_shader_library!(app, "neighbour.wgsl");
        embedded_asset!(app, "refractive.wgsl");
        app.add_plugins(MaterialPlugin::<RefractiveMaterial>::default())
            .register_type::<RefractiveMaterial>()
            .register_type::<UseProbe>()
            .add_plugins((probes::plugin, exit_map::plugin, capture_lod::plugin, environment::plugin))
            .add_systems(
                PostUpdate,
                (
                    (
                        report_bad_materials,
                        recapture_on_material_edits,
                        (
                            probes::update_probe_table,
                            exit_map::update_exit_maps,
                            probes::bind_materials,
                            environment::set_aside_bad_cubemaps,
                            capture_lod::update_capture_twins,
                        )
                            .chain(),
                    )
                        .after(ProbeSystems::Update)
                        .before(bevy::camera::visibility::VisibilitySystems::CheckVisibility),
                    capture_lod::swap_twins_into_captures.after(ProbeSystems::ExcludeSelf),
                    probes::tag_samplers.after(ProbeSystems::Capture).before(ProbeSystems::Update),
                ),
            );
    }

    fn finish(&self, app: &mut App) {
        if let Some(mut images) = app.world_mut().get_resource_mut::<Assets<Image>>() {
            let _ = images.insert(NEAREST_SAMPLER.id(), nearest_sampler_image());
        }
    }
}

/// The vertex positions of a triangle mesh, if it has them as `Float32x3`; an error if its
/// data has left the main world ([`MESH_IN_RENDER_WORLD_ONLY`]).
fn mesh_positions(mesh: &Mesh) -> Result<Option<Vec<Vec3>>, &'static str> {
    match mesh.try_attribute_option(Mesh::ATTRIBUTE_POSITION) {
        Err(_) => Err(MESH_IN_RENDER_WORLD_ONLY),
        Ok(Some(bevy::mesh::VertexAttributeValues::Float32x3(p))) => {
            Ok(Some(p.iter().map(|p| Vec3::from(*p)).collect()))
        }
        Ok(_) => Ok(None),
    }
}

/// Why the plugin cannot read a mesh's vertices: Bevy drops a mesh's data from the main world
/// once it is on the GPU when its `asset_usage` is `RENDER_WORLD` only.
const MESH_IN_RENDER_WORLD_ONLY: &str =
    "its data is in the render world only (RenderAssetUsages::RENDER_WORLD; keep MAIN_WORLD too)";

/// Edited materials look different in captures: `OnChange` probes re-capture.
fn recapture_on_material_edits(
    mut events: MessageReader<AssetEvent<RefractiveMaterial>>,
    copies: Res<capture_lod::TwinMaterials>,
    mut recapture: MessageWriter<crate::probe::RecaptureProbes>,
) {
    let edited = events.read().fold(false, |any, e| {
        any | matches!(e, AssetEvent::Added { id } | AssetEvent::Modified { id } if !copies.is_copy(*id))
    });
    if edited {
        recapture.write(crate::probe::RecaptureProbes);
    }
}

/// Warns once per added or changed material about values outside their ranges, naming the
/// material and the entities that use it.
fn report_bad_materials(
    mut events: MessageReader<AssetEvent<RefractiveMaterial>>,
    materials: Res<Assets<RefractiveMaterial>>,
    users: Query<(Entity, &MeshMaterial3d<RefractiveMaterial>)>,
    copies: Res<capture_lod::TwinMaterials>,
) {
    for event in events.read() {
        if let AssetEvent::Added { id } | AssetEvent::Modified { id } = event
            && !copies.is_copy(*id)
            && let Some(material) = materials.get(*id)
        {
            let problems = material.sanitized().1;
            if problems.is_empty() {
                continue;
            }
            let entities: Vec<String> =
                users.iter().filter(|(_, m)| m.id() == *id).map(|(e, _)| e.to_string()).collect();
            for problem in problems {
                warn!("RefractiveMaterial {id} (entities [{}]): {problem}", entities.join(", "));
            }
        }
    }
}
