//! The [`RefractiveMaterial`] asset: what you set, its presets and ranges, and what the plugin
//! binds for it ([`MaterialBinding`]).

use bevy::prelude::*;

use crate::optics::{
    self, CubeLookup, DispersionSampling, ExitSurface, FresnelModel, MAX_SPECTRAL_SAMPLES, SurfaceOptics,
};

/// Internal reflections followed by default after the first exit (chosen on the accuracy
/// chart, docs/accuracy.md).
pub const DEFAULT_INTERNAL_BOUNCES: u32 = 2;

/// Most internal reflections a material may follow.
pub const MAX_INTERNAL_BOUNCES: u32 = 8;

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
#[derive(Asset, Reflect, Debug, Clone, PartialEq)]
#[reflect(Default, Debug, Clone)]
pub struct RefractiveMaterial {
    /// Unlit surface colour blended over the optics by `base_color_mix`.
    pub base_color: Color,
    /// Multiplies `base_color` per texel (sRGB, read at the mesh's first UVs).
    pub base_color_texture: Option<Handle<Image>>,
    /// 0: pure reflection/refraction; 1: only `base_color`. Range `[0, 1]`.
    pub base_color_mix: f32,
    /// Multiplies reflected and refracted light (a coloured mirror or glass). Linear, `>= 0`.
    pub tint: Color,
    /// Multiplies `tint` per texel (sRGB, read at the mesh's first UVs): a stained or printed
    /// mirror or glass, glTF's base colour texture of a transmissive or metal material.
    pub tint_texture: Option<Handle<Image>>,
    /// Mirror reflectance `ρ` added on top of Fresnel: `F' = ρ + (1 − ρ)F`. 1 is a perfect
    /// mirror, 0 a bare dielectric. Range `[0, 1]`.
    pub reflectance: f32,
    /// Perceptual roughness, as `StandardMaterial`'s (GGX `α = roughness²`): 0 is a perfect
    /// mirror or clear glass, higher values blur reflection and refraction (brushed metal,
    /// frosted glass). A rough material reads its probe's cubemap prefiltered with the GGX lobe
    /// (filtered on the frames the cubemap changed; see the [module docs](crate::optics::rough)
    /// for what rough transmission approximates). Range `[0, 1]`: NaN and negative values
    /// become 0, values above 1 become 1.
    pub roughness: f32,
    /// Multiplies `roughness` per texel by its green channel (linear), as glTF's and
    /// `StandardMaterial`'s metallic-roughness texture does, so the same image can be used. A
    /// material whose `roughness` is 0 stays smooth whatever the texture says: set the
    /// roughness the texture's white stands for.
    pub roughness_texture: Option<Handle<Image>>,
    /// A tangent-space normal map (linear, not sRGB: load it with `is_srgb: false`, as for
    /// `StandardMaterial`), read at the mesh's first UVs with the mesh's tangents
    /// (`Mesh::generate_tangents`): the reflection, the refraction into the object, the search
    /// and the lights use the mapped normal; the exits inside keep the exit surface's own. A
    /// mesh without UVs or tangents is drawn with its own normals, with a warning.
    pub normal_map_texture: Option<Handle<Image>>,
    /// Flips the normal map's green channel: for maps authored for DirectX (`-Y`), as
    /// `StandardMaterial::flip_normal_map_y`.
    pub flip_normal_map_y: bool,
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
    /// exact shape, shaded from its own probe — instead of reading
    /// what this probe's centre saw of it, which is wrong for glass (and mirrors) seen from
    /// anywhere else: a mirror's image of a glass ball. Needs a search
    /// ([`CubeLookup::Search`]); the neighbour must carry its own
    /// [`ReflectionProbe`](crate::ReflectionProbe) and a sphere or box exit. On for
    /// [`mirror`](Self::mirror), off for the dielectric presets: the rays that meet the
    /// neighbour are shaded through it, which costs, and glass seen by glass gained nothing
    /// from it on the accuracy chart (docs/accuracy.md).
    pub trace_neighbour: bool,
    /// A cubemap of your own, for an entity that has no probe (one that is not a filterable
    /// cube texture is not bound, with an error: [`check_cube_texture`](crate::check_cube_texture)
    /// says why); with a probe, the probe's cubemap is sampled instead. With one of your own,
    /// light trapped in a mesh ([`ExitSurface::Mesh`]) sees the mean of its six faces at its coarsest mip level: give it a full mip chain, as
    /// [`equirect_to_cubemap`](crate::equirect_to_cubemap) does (without mips that
    /// mean is of the six texels at the faces' centres).
    pub environment: Option<Handle<Image>>,
    /// What the plugin binds for this material: the probe's cubemap, sky and table row, the
    /// resolved exit surface, the neighbour (kept apart from the settings above, and out of
    /// reflection, so editors show only what you set).
    #[doc(hidden)]
    #[reflect(ignore)]
    pub binding: MaterialBinding,
}

/// What the plugin binds for a [`RefractiveMaterial`] (set by `binding::bind_materials`; the
/// way Bevy keeps `EnvironmentMapLight` apart from the render world's `EnvironmentMapIds`).
#[doc(hidden)]
#[derive(Clone, Debug, PartialEq)]
pub struct MaterialBinding {
    /// The cubemap sampled: the probe's, or your own `environment` while it is a usable cube
    /// texture.
    pub environment: Option<Handle<Image>>,
    /// The probe's skybox, for rays that escape everything the probe captured.
    pub sky: Option<Handle<Image>>,
    /// For a rough material: the cubemap prefiltered with the GGX lobe (the probe's, filtered
    /// once it was; until then, and for a cubemap of your own, `environment` and its mips:
    /// [`reads_box_mips`](Self::reads_box_mips)).
    pub rough_environment: Option<Handle<Image>>,
    /// The probe's row in the probe table (`None`: no probe, lookups from the cubemap's
    /// centre).
    pub probe_slot: Option<u32>,
    /// The exit model in use: `exit` resolved for the entity's mesh.
    pub exit: ExitSurface,
    /// The mesh's layered distance-and-normal cube map, for [`ExitSurface::Mesh`]
    /// (`optics::exit_map`), as a 2D array texture of `EXIT_MAP_RESOLUTION`² faces: layer
    /// `face` holds each texel's four signed distances, layer `6 (k + 1) + face` the normal of
    /// crossing `k`.
    pub exit_map: Option<Handle<Image>>,
    /// The sphere that holds the mesh, in its local space (`xyz` centre, `w` radius): where
    /// the exit map is seen from, and where its rays end.
    pub exit_map_sphere: Vec4,
    /// The neighbour traced through: its row in the probe table and its shape's model (a
    /// sphere or box).
    pub neighbour: Option<(u32, ExitSurface)>,
    /// The neighbour's probe cubemap, for the rays that leave it.
    pub neighbour_environment: Option<Handle<Image>>,
    /// The neighbour's probe's skybox.
    pub neighbour_sky: Option<Handle<Image>>,
    /// A planar mirror's array texture of planar views and its first row in the planar table
    /// (`crate::planar`).
    pub planar: Option<(Handle<Image>, u32)>,
}

impl MaterialBinding {
    /// Whether a rough material reads `environment` itself, with its box-filtered mips, rather
    /// than a GGX-filtered chain (a new probe before its first filter pass, or your own
    /// cubemap).
    pub fn reads_box_mips(&self) -> bool {
        self.rough_environment.is_some() && self.rough_environment == self.environment
    }
}

impl Default for MaterialBinding {
    fn default() -> Self {
        Self {
            environment: None,
            sky: None,
            rough_environment: None,
            probe_slot: None,
            exit: ExitSurface::None,
            exit_map: None,
            exit_map_sphere: Vec4::ZERO,
            neighbour: None,
            neighbour_environment: None,
            neighbour_sky: None,
            planar: None,
        }
    }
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
            base_color_texture: None,
            base_color_mix: 0.0,
            tint: Color::WHITE,
            tint_texture: None,
            reflectance: 1.0,
            roughness: 0.0,
            roughness_texture: None,
            normal_map_texture: None,
            flip_normal_map_y: false,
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
            environment: None,
            binding: MaterialBinding::default(),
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

    /// Whether the material is rough: roughness above 0, as it is after sanitising (NaN and
    /// negative values are smooth). The one test of it, for the shader variant, the binding
    /// and the probe's filtering alike.
    pub(crate) fn is_rough(&self) -> bool {
        self.roughness > 0.0
    }

    /// Whether the material reads any texture (which its mesh must have UVs for).
    pub(crate) fn reads_textures(&self) -> bool {
        self.tint_texture.is_some()
            || self.base_color_texture.is_some()
            || self.roughness_texture.is_some()
            || self.normal_map_texture.is_some()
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
        let rough = m.roughness;
        fix("roughness", &mut m.roughness, (0.0..=1.0).contains(&rough), if rough > 1.0 { 1.0 } else { 0.0 });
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

    /// The optical parameters the shader receives, after sanitising; its `shade` predicts
    /// what the material shows (the crate's tests use it).
    #[doc(hidden)]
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
            roughness: m.roughness,
        }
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
