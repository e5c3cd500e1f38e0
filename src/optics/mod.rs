//! The optics of [`RefractiveMaterial`](crate::RefractiveMaterial), one technique per file:
//! each `.wgsl` shader library sits beside the Rust that mirrors it on the CPU (`optics.wgsl`
//! and this module: reflection, refraction, Fresnel, dispersion, absorption; `lookup`: the
//! cubemap distance search; `exit`: where light leaves the object; `neighbour`: tracing through
//! the next probe's object; `rough`: the GGX lobe of a rough surface). `plugin` loads the libraries; `material/refractive.wgsl` puts
//! them together. The render tests use the CPU twins to predict what a pixel must show, so
//! each pair must stay in step. Cubemap conventions (face order, lookup direction) live in
//! [`cubemap`](crate::cubemap). All directions are unit
//! vectors; `incident` points *towards* the surface (from the eye), `normal` points to the side
//! the incident ray comes from unless stated otherwise.
//!
//! Sources:
//! - reflection and refraction vectors: Snell's law in vector form, as in GLSL/WGSL `reflect`
//!   and `refract` (the WGSL specification, §17.5 "Numeric built-in functions");
//! - exact unpolarised dielectric Fresnel: Born & Wolf, *Principles of Optics*, §1.5.2;
//! - Schlick's approximation: C. Schlick, "An Inexpensive BRDF Model for Physically-based
//!   Rendering", Computer Graphics Forum 13(3), 1994;
//! - dispersion: a two-term Cauchy fit `n(λ) = A + B/λ²` through `n_d` (587.56 nm) whose
//!   `n_F − n_C` (486.13 nm, 656.27 nm) matches the Abbe number `V_d = (n_d − 1)/(n_F − n_C)`;
//! - absorption: the Beer–Lambert law in the `KHR_materials_volume` parameterisation
//!   (attenuation colour reached after the attenuation distance).
//! - rough surfaces: the GGX microfacet model (Walter, Marschner, Li & Torrance, "Microfacet
//!   Models for Refraction through Rough Surfaces", EGSR 2007) with height-correlated Smith
//!   masking (Heitz, "Understanding the Masking-Shadowing Function in Microfacet-Based BRDFs",
//!   JCGT 2014), read from a prefiltered cubemap by the split sum (Karis, "Real Shading in
//!   Unreal Engine 4", SIGGRAPH 2013).

pub mod exit;
pub mod exit_map;
pub mod lookup;
pub mod neighbour;
pub mod rough;

use bevy::app::App;
use bevy::math::{Vec3, Vec4};
use bevy::shader::load_shader_library;

pub use exit::ExitSurface;
pub use lookup::CubeLookup;

/// Loads the shader libraries of this module (`bevy_prism::optics`, `::lookup`, `::exit`,
/// `::neighbour`, `::rough`), which the material's fragment shader imports.
pub(crate) fn plugin(app: &mut App) {
    load_shader_library!(app, "optics.wgsl");
    load_shader_library!(app, "lookup.wgsl");
    load_shader_library!(app, "exit.wgsl");
    load_shader_library!(app, "neighbour.wgsl");
    load_shader_library!(app, "rough.wgsl");
}

/// Fraunhofer d line (helium), the wavelength `n_d` is quoted at, in nanometres.
pub const LAMBDA_D: f32 = 587.56;
/// Fraunhofer F line (hydrogen), in nanometres.
pub const LAMBDA_F: f32 = 486.13;
/// Fraunhofer C line (hydrogen), in nanometres.
pub const LAMBDA_C: f32 = 656.27;

/// Wavelengths (nm) at which the red, green and blue channels are refracted when dispersion is
/// evaluated per channel (the dominant wavelengths of the sRGB primaries, rounded).
pub const CHANNEL_WAVELENGTHS: [f32; 3] = [612.0, 549.0, 465.0];

/// Mirror reflection of `incident` about `normal` (`I − 2(N·I)N`), as WGSL `reflect`.
pub fn reflect(incident: Vec3, normal: Vec3) -> Vec3 {
    incident - 2.0 * normal.dot(incident) * normal
}

/// Refraction of `incident` through a surface with unit `normal` facing the incident side, for
/// the ratio of indices `eta = n_incident / n_transmitted`, as WGSL `refract`.
///
/// Returns `None` on total internal reflection (`sin θt > 1`).
pub fn refract(incident: Vec3, normal: Vec3, eta: f32) -> Option<Vec3> {
    let cos_i = -normal.dot(incident);
    let k = 1.0 - eta * eta * (1.0 - cos_i * cos_i);
    if k < 0.0 { None } else { Some(eta * incident + (eta * cos_i - k.sqrt()) * normal) }
}

/// The normal a tangent-space normal map gives: `texel` (the map's RGB in `[0, 1]`, linear)
/// decoded to `2·texel − 1` (its green flipped for maps authored for DirectX), in the frame of
/// the interpolated `normal` and the mesh's `tangent` (`w`: the bitangent's sign), as
/// `StandardMaterial`'s mikktspace normal mapping (neither is renormalised first, so the map
/// inverts the baker exactly). A degenerate result (zero or non-finite) keeps `normal`,
/// normalised.
pub fn mapped_normal(normal: Vec3, tangent: Vec4, texel: Vec3, flip_y: bool) -> Vec3 {
    let mut nt = texel * 2.0 - Vec3::ONE;
    if flip_y {
        nt.y = -nt.y;
    }
    let bitangent = tangent.w * normal.cross(tangent.truncate());
    let m = nt.x * tangent.truncate() + nt.y * bitangent + nt.z * normal;
    let len2 = m.length_squared();
    if len2 > 1e-12 && len2 < 1e30 { m / len2.sqrt() } else { normal.normalize_or(Vec3::Z) }
}

/// Critical angle (radians) for light going from index `n_inside` into `n_outside`
/// (`n_inside > n_outside`); `None` when there is no total internal reflection.
pub fn critical_angle(n_inside: f32, n_outside: f32) -> Option<f32> {
    (n_inside > n_outside).then(|| (n_outside / n_inside).asin())
}

/// Which Fresnel reflectance formula a material uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, bevy::reflect::Reflect)]
pub enum FresnelModel {
    /// Exact unpolarised dielectric Fresnel equations (average of s and p reflectances).
    #[default]
    Exact,
    /// Schlick's approximation `R0 + (1 − R0)(1 − cos θ)^5`, with `cos θ` taken on the
    /// less dense side so that it also handles the ray leaving a denser medium.
    Schlick,
    /// The seed report's approximation: reflectance `1 − N·V`, independent of the index.
    /// Kept so that the accuracy chart can compare it; not physically based.
    Ratio,
}

impl FresnelModel {
    /// Index of the model as the shader sees it.
    pub fn shader_index(self) -> u32 {
        match self {
            FresnelModel::Exact => 0,
            FresnelModel::Schlick => 1,
            FresnelModel::Ratio => 2,
        }
    }
}

/// Fraction of light reflected at an interface, with `cos_i` the cosine between the incident
/// ray and the normal (on the incident side, in `[0, 1]`), `n_i` the index on the incident side
/// and `n_t` the index on the other side. Returns 1 on total internal reflection.
pub fn fresnel(model: FresnelModel, cos_i: f32, n_i: f32, n_t: f32) -> f32 {
    let cos_i = cos_i.clamp(0.0, 1.0);
    match model {
        FresnelModel::Exact => fresnel_exact(cos_i, n_i, n_t),
        FresnelModel::Schlick => fresnel_schlick(cos_i, n_i, n_t),
        FresnelModel::Ratio => 1.0 - cos_i,
    }
}

/// Exact unpolarised dielectric reflectance.
pub fn fresnel_exact(cos_i: f32, n_i: f32, n_t: f32) -> f32 {
    if n_i == n_t {
        // No interface (also avoids 0/0 at grazing incidence).
        return 0.0;
    }
    let eta = n_i / n_t;
    let sin_t2 = eta * eta * (1.0 - cos_i * cos_i);
    if sin_t2 >= 1.0 {
        return 1.0;
    }
    let cos_t = (1.0 - sin_t2).sqrt();
    let rs = (n_i * cos_i - n_t * cos_t) / (n_i * cos_i + n_t * cos_t);
    let rp = (n_i * cos_t - n_t * cos_i) / (n_i * cos_t + n_t * cos_i);
    0.5 * (rs * rs + rp * rp)
}

/// Schlick's approximation of the reflectance.
pub fn fresnel_schlick(cos_i: f32, n_i: f32, n_t: f32) -> f32 {
    let r0 = ((n_i - n_t) / (n_i + n_t)).powi(2);
    let mut cos = cos_i;
    if n_i > n_t {
        // Leaving the denser medium: Schlick's curve is in the angle on the rare side.
        let eta = n_i / n_t;
        let sin_t2 = eta * eta * (1.0 - cos_i * cos_i);
        if sin_t2 >= 1.0 {
            return 1.0;
        }
        cos = (1.0 - sin_t2).sqrt();
    }
    r0 + (1.0 - r0) * (1.0 - cos).powi(5)
}

/// Cauchy coefficients `(A, B)` with `B` in nm², such that `n(λ) = A + B/λ²` passes through
/// `n_d` and has Abbe number `abbe`.
pub fn cauchy_coefficients(n_d: f32, abbe: f32) -> (f32, f32) {
    let inv2 = |l: f32| 1.0 / (l * l);
    let b = (n_d - 1.0) / (abbe * (inv2(LAMBDA_F) - inv2(LAMBDA_C)));
    (n_d - b * inv2(LAMBDA_D), b)
}

/// Index of refraction at wavelength `lambda_nm` of a material with index `n_d` and Abbe
/// number `abbe` (no dispersion when `abbe` is infinite). Never below 1.
pub fn dispersed_ior(n_d: f32, abbe: f32, lambda_nm: f32) -> f32 {
    if !abbe.is_finite() {
        return n_d;
    }
    let (a, b) = cauchy_coefficients(n_d, abbe);
    (a + b / (lambda_nm * lambda_nm)).max(1.0)
}

/// Beer–Lambert transmittance after travelling `distance` through a medium that reaches
/// `attenuation_color` after `attenuation_distance`.
pub fn beer_lambert(attenuation_color: Vec3, attenuation_distance: f32, distance: f32) -> Vec3 {
    if !attenuation_distance.is_finite() || attenuation_distance <= 0.0 {
        return Vec3::ONE;
    }
    let t = distance / attenuation_distance;
    Vec3::new(attenuation_color.x.powf(t), attenuation_color.y.powf(t), attenuation_color.z.powf(t))
}

/// Most wavelength samples a material may use ([`spectral_samples`]).
pub const MAX_SPECTRAL_SAMPLES: usize = 9;

/// CIE 1931 2° colour matching functions `(x̄, ȳ, z̄)` at `lambda_nm`, by the multi-lobe
/// Gaussian fit of Wyman, Sloan and Shirley, "Simple Analytic Approximations to the CIE XYZ
/// Color Matching Functions", JCGT 2(2), 2013.
pub fn cie_xyz(lambda_nm: f32) -> Vec3 {
    let g = |mu: f32, s1: f32, s2: f32| {
        let t = (lambda_nm - mu) / if lambda_nm < mu { s1 } else { s2 };
        (-0.5 * t * t).exp()
    };
    Vec3::new(
        1.056 * g(599.8, 37.9, 31.0) + 0.362 * g(442.0, 16.0, 26.7) - 0.065 * g(501.1, 20.4, 26.2),
        0.821 * g(568.8, 46.9, 40.5) + 0.286 * g(530.9, 16.3, 31.1),
        1.217 * g(437.0, 11.8, 36.0) + 0.681 * g(459.0, 26.0, 13.8),
    )
}

/// Linear sRGB (D65) of a CIE XYZ colour.
pub fn xyz_to_linear_srgb(xyz: Vec3) -> Vec3 {
    Vec3::new(
        3.2406 * xyz.x - 1.5372 * xyz.y - 0.4986 * xyz.z,
        -0.9689 * xyz.x + 1.8758 * xyz.y + 0.0415 * xyz.z,
        0.0557 * xyz.x - 0.2040 * xyz.y + 1.0570 * xyz.z,
    )
}

/// `n` wavelengths spread evenly over 400–700 nm with RGB weights: each sample's weight is the
/// linear-sRGB response to that wavelength (negative lobes clamped to 0), normalised so that
/// every channel's weights sum to 1 (white light with no dispersion stays white). `n` is
/// clamped to `1..=MAX_SPECTRAL_SAMPLES`; returns `(wavelength_nm, weight)` pairs.
pub fn spectral_samples(n: usize) -> Vec<(f32, Vec3)> {
    let n = n.clamp(1, MAX_SPECTRAL_SAMPLES);
    if n == 1 {
        return vec![(LAMBDA_D, Vec3::ONE)];
    }
    let mut samples: Vec<(f32, Vec3)> = (0..n)
        .map(|i| {
            let lambda = 400.0 + (i as f32 + 0.5) * 300.0 / n as f32;
            (lambda, xyz_to_linear_srgb(cie_xyz(lambda)).max(Vec3::ZERO))
        })
        .collect();
    let total = samples.iter().fold(Vec3::ZERO, |acc, (_, w)| acc + *w);
    for (_, w) in &mut samples {
        *w /= total.max(Vec3::splat(1e-6));
    }
    samples
}

/// How a dielectric's dispersion is sampled.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, bevy::reflect::Reflect)]
pub enum DispersionSampling {
    /// One refracted ray per colour channel, at 612, 549 and 465 nm (3 cubemap lookups).
    #[default]
    PerChannel,
    /// `n` wavelengths (clamped to `2..=9`) weighted to RGB by the CIE colour matching
    /// functions: smoother rainbows, `n` lookups.
    Spectral(u32),
}

/// The optical parameters of a surface, exactly as the shader receives them, with the
/// shading model on the CPU ([`SurfaceOptics::shade`]) for predictions.
#[derive(Clone, Debug, PartialEq)]
pub struct SurfaceOptics {
    /// Linear tint of reflected and refracted light.
    pub tint: Vec3,
    /// Linear unlit base colour, blended by `base_color_mix`.
    pub base_color: Vec3,
    /// Blend towards `base_color`, in `[0, 1]`.
    pub base_color_mix: f32,
    /// Mirror reflectance `ρ`: `F' = ρ + (1 − ρ)F`.
    pub reflectance: f32,
    /// Fresnel formula.
    pub fresnel: FresnelModel,
    /// Wavelength samples: RGB weight (summing to 1 per channel over all samples) and index
    /// of refraction. One sample with weight 1 means no dispersion.
    pub samples: Vec<(Vec3, f32)>,
    /// Absorption coefficient per unit length (Beer–Lambert), per channel.
    pub absorption: Vec3,
    /// Path length through the medium at normal incidence (a sphere's diameter); the path of
    /// a ray refracted at angle θt is `thickness · cos θt`, exact for spheres.
    pub thickness: f32,
    /// Internal reflections followed after the first exit (with an exit surface).
    pub internal_bounces: u32,
    /// The environment's mean radiance over all directions: what light still inside a mesh
    /// after the last bounce sees as it leaves ([`exit::InnerPath::environment_mean`]). The
    /// shader reads it from the environment cubemap's coarsest mip level, the mean of its six
    /// faces there (a probe's holds the mean of all six in each); zero from
    /// [`RefractiveMaterial::optics`](crate::RefractiveMaterial::optics), which knows no
    /// environment.
    pub environment_mean: Vec3,
    /// Perceptual roughness in `[0, 1]` (GGX `α = roughness²`, [`rough`]): rays are read along
    /// the lobe's dominant direction and the surface keeps [`rough::albedo`] of the light.
    /// The environment `env` of [`shade_through`](Self::shade_through) is taken as already
    /// filtered with the lobe (the shader reads a prefiltered cubemap).
    pub roughness: f32,
}

impl SurfaceOptics {
    /// The colour the surface shows along `incident` (unit, from the eye), with geometric
    /// `normal` (any orientation, any length: a zero or non-finite normal counts as facing the
    /// eye), where the eye is `eye_distance` from the surface point and `env` gives the
    /// radiance of the environment in a world direction. Mirrors `fragment` in
    /// `refractive.wgsl`.
    pub fn shade(&self, incident: Vec3, normal: Vec3, eye_distance: f32, env: impl Fn(Vec3) -> Vec3) -> Vec3 {
        self.shade_at(Vec3::ZERO, incident, normal, eye_distance, |_, d| env(d))
    }

    /// [`shade`](Self::shade) at surface point `position`, where `env(origin, direction)`
    /// gives the radiance arriving along the ray from `origin` (the lookups of
    /// [`lookup`](lookup::lookup) with the background of escaped rays), with one refracting
    /// interface and every ray looked up alike.
    pub fn shade_at(
        &self,
        position: Vec3,
        incident: Vec3,
        normal: Vec3,
        eye_distance: f32,
        env: impl Fn(Vec3, Vec3) -> Vec3,
    ) -> Vec3 {
        self.shade_through(position, incident, normal, eye_distance, None, &|o, d, _| env(o, d))
    }

    /// The whole fragment shader: [`shade_at`](Self::shade_at), and with an `interior` (the
    /// exit surface, [`exit`]) the refracted light followed through the object, out of it
    /// and through [`internal_bounces`](Self::internal_bounces) internal reflections.
    /// `env(origin, direction, throughput)` also gets the fraction of the pixel's light the
    /// ray carries: the shader searches only rays of at least
    /// [`SEARCH_MIN_THROUGHPUT`](lookup::SEARCH_MIN_THROUGHPUT) and reads the others by
    /// direction ([`lookup::by_throughput`] builds such an `env`). The eye is inside where
    /// `normal` faces away from it: give the surface's true normal. (The shader also asks the
    /// rasteriser whether it sees a back face, and treats a front face whose interpolated
    /// normal turns away as seen from outside, with that normal mirrored about the view
    /// plane; for true normals the two agree.)
    pub fn shade_through(
        &self,
        position: Vec3,
        incident: Vec3,
        normal: Vec3,
        eye_distance: f32,
        interior: Option<&dyn exit::Interior>,
        env: &dyn Fn(Vec3, Vec3, f32) -> Vec3,
    ) -> Vec3 {
        let len2 = normal.length_squared();
        let mut n = if len2 > 1e-12 && len2 < 1e30 { normal / len2.sqrt() } else { -incident };
        let inside = n.dot(incident) > 0.0;
        if inside {
            n = -n;
        }
        let cos_i = (-n.dot(incident)).clamp(0.0, 1.0);
        let mut reflect_weight = Vec3::ZERO;
        let mut refracted = Vec3::ZERO;
        if self.reflectance >= 1.0 {
            reflect_weight = Vec3::ONE;
        } else {
            for (weight, ior) in &self.samples {
                let path = exit::InnerPath {
                    ior: *ior,
                    fresnel: self.fresnel,
                    bounces: self.internal_bounces,
                    absorption: self.absorption,
                    entered: !inside,
                    environment_mean: self.environment_mean,
                };
                if inside && let Some(interior) = interior {
                    // The eye is inside: this point is an exit; what reflects stays inside.
                    let (out, f, inner) = path.split(incident, -n);
                    let f = self.reflectance + (1.0 - self.reflectance) * f;
                    let leaving = out.map_or(Vec3::ZERO, |t| env(position, t, 1.0 - f));
                    let staying =
                        exit::InnerPath { bounces: self.internal_bounces.saturating_sub(1), ..path }
                            .radiance(interior, position, inner, f, env);
                    refracted += *weight * ((1.0 - f) * leaving + f * staying);
                    continue;
                }
                let (n_i, n_t) = if inside { (*ior, 1.0) } else { (1.0, *ior) };
                // Total internal reflection reflects everything, whatever the Fresnel model.
                let Some(t) = refract(incident, n, n_i / n_t) else {
                    reflect_weight += *weight;
                    continue;
                };
                let f = fresnel(self.fresnel, cos_i, n_i, n_t);
                let f = self.reflectance + (1.0 - self.reflectance) * f;
                reflect_weight += *weight * f;
                let light = match interior {
                    Some(interior) if !inside => path.radiance(interior, position, t, 1.0 - f, env),
                    _ => {
                        let mut light = env(position, t, 1.0 - f);
                        if !inside {
                            let cos_t = (-n.dot(t)).max(0.0);
                            light *= (-self.absorption * self.thickness * cos_t).exp();
                        }
                        light
                    }
                };
                refracted += *weight * (1.0 - f) * light;
            }
        }
        let alpha = rough::alpha(self.roughness);
        let mirrored = reflect(incident, n);
        let reflect_dir = if alpha > 0.0 { rough::dominant_direction(n, mirrored, alpha) } else { mirrored };
        let reflected = env(position, reflect_dir, reflect_weight.max_element());
        let mut color = self.tint * (reflect_weight * reflected + refracted);
        if alpha > 0.0 {
            // Single scattering keeps this share of what the rough interface the eye sees
            // reflects and transmits alike (the split sum's DFG term with Fresnel 1).
            color *= rough::albedo(rough::table(), self.roughness, cos_i);
        }
        if inside {
            // All light reaching the eye crossed the medium from this point.
            color *= (-self.absorption * eye_distance).exp();
        }
        color.lerp(self.base_color, self.base_color_mix)
    }
}

/// Rec. 709 relative luminance of a linear RGB colour.
pub fn luminance(rgb: Vec3) -> f32 {
    rgb.dot(Vec3::new(0.2126, 0.7152, 0.0722))
}

/// Linear RGB of a colour given as a `Vec4` (alpha dropped).
pub fn rgb(c: Vec4) -> Vec3 {
    c.truncate()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f32, b: f32, tol: f32) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn a_normal_map_turns_the_normal_in_the_tangent_frame() {
        let (n, t) = (Vec3::Z, Vec4::new(1.0, 0.0, 0.0, 1.0));
        // A flat texel keeps the normal; one tilted toward +u turns it toward the tangent.
        assert!(mapped_normal(n, t, Vec3::new(0.5, 0.5, 1.0), false).abs_diff_eq(n, 1e-6));
        let a = 0.3f32;
        let tilted = mapped_normal(n, t, (Vec3::new(a.sin(), 0.0, a.cos()) + Vec3::ONE) * 0.5, false);
        assert!(tilted.abs_diff_eq(Vec3::new(a.sin(), 0.0, a.cos()), 1e-5), "{tilted}");
        // Green tilts along the bitangent `w · (n × t)` (up, −v in Bevy's UVs): +Y here, −Y with
        // the flip or a mirrored frame.
        let up = (Vec3::new(0.0, a.sin(), a.cos()) + Vec3::ONE) * 0.5;
        assert!(mapped_normal(n, t, up, false).y > 0.29);
        assert!(mapped_normal(n, t, up, true).y < -0.29);
        assert!(mapped_normal(n, t.truncate().extend(-1.0), up, false).y < -0.29);
        // An unnormalised frame gives a unit normal; a degenerate texel keeps the normal.
        assert!((mapped_normal(2.0 * n, 3.0 * t, up, false).length() - 1.0).abs() < 1e-5);
        assert!(mapped_normal(2.0 * n, t, Vec3::splat(0.5), false).abs_diff_eq(n, 1e-6));
    }

    #[test]
    fn dispersion_matches_catalogue_glasses() {
        // (n_C, n_d, n_F) from the Schott catalogue and standard tables, and the Abbe numbers
        // of the material presets.
        for (n_c, n_d, n_f, abbe) in [
            (1.5143, 1.5168, 1.5224, 64.17), // BK7
            (1.3315, 1.3334, 1.3375, 55.6),  // water
            (2.4099, 2.4175, 2.4355, 55.4),  // diamond
        ] {
            let (c, d, f) = (
                dispersed_ior(n_d, abbe, LAMBDA_C),
                dispersed_ior(n_d, abbe, LAMBDA_D),
                dispersed_ior(n_d, abbe, LAMBDA_F),
            );
            assert!(close(c, n_c, 3e-4), "n_C {c} vs {n_c}");
            assert!(close(d, n_d, 1e-5), "n_d {d} vs {n_d}");
            assert!(close(f, n_f, 3e-4), "n_F {f} vs {n_f}");
            // Red bends least, blue most.
            let [r, g, b] = CHANNEL_WAVELENGTHS.map(|l| dispersed_ior(n_d, abbe, l));
            assert!(r < g && g < b);
        }
        // Schott's unrounded BK7 data give V_d = 64.17; the rounded table values ≈ 63.8.
        let bk7_abbe = (1.5168_f32 - 1.0) / (1.5224 - 1.5143);
        assert!(close(bk7_abbe, 64.2, 0.5), "{bk7_abbe}");
        assert_eq!(dispersed_ior(1.5, f32::INFINITY, 400.0), 1.5);
    }

    #[test]
    fn critical_angle_of_glass() {
        let deg = critical_angle(1.5, 1.0).unwrap().to_degrees();
        assert!(close(deg, 41.81, 0.01), "{deg}");
        assert!(critical_angle(1.0, 1.5).is_none());
        // refract agrees: just below the critical angle it transmits, just above it reflects.
        let n = Vec3::Z;
        let dir = |deg: f32| {
            let t = deg.to_radians();
            Vec3::new(t.sin(), 0.0, -t.cos())
        };
        assert!(refract(dir(41.7), n, 1.5).is_some());
        assert!(refract(dir(41.9), n, 1.5).is_none());
    }

    #[test]
    fn fresnel_known_values() {
        assert!(close(fresnel_exact(1.0, 1.0, 1.5), 0.04, 1e-6));
        assert!(close(fresnel_schlick(1.0, 1.0, 1.5), 0.04, 1e-6));
        // Exact Fresnel vanishes at IOR 1 for every angle; Schlick does not at grazing angles.
        for i in 0..=90 {
            let c = (i as f32).to_radians().cos();
            assert!(fresnel_exact(c, 1.0, 1.0).abs() < 1e-6);
        }
        assert!(fresnel_schlick(85f32.to_radians().cos(), 1.0, 1.0) > 0.5);
        // Grazing incidence reflects everything.
        assert!(close(fresnel_exact(0.0, 1.0, 1.5), 1.0, 1e-6));
        // Total internal reflection.
        assert_eq!(fresnel_exact(45f32.to_radians().cos(), 1.5, 1.0), 1.0);
        assert_eq!(fresnel_schlick(45f32.to_radians().cos(), 1.5, 1.0), 1.0);
    }

    #[test]
    fn schlick_worst_error_for_glass() {
        let (mut worst, mut at) = (0.0f32, 0.0f32);
        for i in 0..=9000 {
            let deg = i as f32 / 100.0;
            let c = deg.to_radians().cos();
            let e = (fresnel_schlick(c, 1.0, 1.5) - fresnel_exact(c, 1.0, 1.5)).abs();
            if e > worst {
                (worst, at) = (e, deg);
            }
        }
        assert!(close(worst, 0.036, 0.003), "worst {worst} at {at}");
        assert!((80.0..88.0).contains(&at), "worst at {at}");
    }

    #[test]
    fn reflect_and_refract_vectors() {
        let i = Vec3::new(1.0, -1.0, 0.0).normalize();
        assert!(reflect(i, Vec3::Y).abs_diff_eq(Vec3::new(1.0, 1.0, 0.0).normalize(), 1e-6));
        // Normal incidence goes straight through; IOR 1 never bends.
        assert!(refract(-Vec3::Y, Vec3::Y, 1.0 / 1.5).unwrap().abs_diff_eq(-Vec3::Y, 1e-6));
        assert!(refract(i, Vec3::Y, 1.0).unwrap().abs_diff_eq(i, 1e-6));
        // Snell: sin θt = sin θi / n.
        let t = refract(i, Vec3::Y, 1.0 / 1.5).unwrap();
        assert!(close(t.x, (45f32.to_radians().sin()) / 1.5, 1e-6));
    }

    #[test]
    fn beer_lambert_reaches_colour_at_distance() {
        let c = Vec3::new(0.5, 0.8, 1.0);
        assert!(beer_lambert(c, 2.0, 2.0).abs_diff_eq(c, 1e-6));
        assert!(beer_lambert(c, 2.0, 0.0).abs_diff_eq(Vec3::ONE, 1e-6));
        assert!(beer_lambert(c, f32::INFINITY, 5.0).abs_diff_eq(Vec3::ONE, 1e-6));
    }

    #[test]
    fn spectral_weights_keep_white_white() {
        for n in [2, 3, 6, 9] {
            let samples = spectral_samples(n);
            assert_eq!(samples.len(), n);
            let total = samples.iter().fold(Vec3::ZERO, |a, (_, w)| a + *w);
            assert!(total.abs_diff_eq(Vec3::ONE, 1e-5), "{n}: {total}");
            // Short wavelengths weigh on blue, long ones on red.
            let (first, last) = (samples[0].1, samples[n - 1].1);
            assert!(first.z > first.x && last.x > last.z, "{n}: {first} {last}");
        }
        // The CMF fit peaks where CIE's do.
        assert!(close(cie_xyz(555.0).y, 1.0, 0.03));
        assert!(cie_xyz(600.0).x > cie_xyz(650.0).x);
    }

    #[test]
    fn shade_energy_and_invisibility() {
        let glass = |ior: f32| SurfaceOptics {
            tint: Vec3::ONE,
            base_color: Vec3::ZERO,
            base_color_mix: 0.0,
            reflectance: 0.0,
            fresnel: FresnelModel::Exact,
            samples: vec![(Vec3::ONE, ior)],
            absorption: Vec3::ZERO,
            thickness: 1.0,
            internal_bounces: 0,
            environment_mean: Vec3::ZERO,
            roughness: 0.0,
        };
        let env = |d: Vec3| if d.z < 0.0 { Vec3::new(1.0, 0.0, 0.0) } else { Vec3::new(0.0, 0.0, 1.0) };
        let i = Vec3::new(0.3, 0.0, -1.0).normalize();
        // IOR 1: the ray goes straight through, nothing is reflected.
        assert!(glass(1.0).shade(i, Vec3::Z, 1.0, env).abs_diff_eq(env(i), 1e-6));
        // Normal incidence on glass: 4 % reflected.
        let c = glass(1.5).shade(-Vec3::Z, Vec3::Z, 1.0, env);
        assert!(c.abs_diff_eq(Vec3::new(0.96, 0.0, 0.04), 1e-5), "{c}");
        // From inside (the outward normal points along the ray) beyond the critical angle:
        // everything is reflected.
        let steep = Vec3::new(0.8, 0.0, 0.6).normalize(); // 53° from the normal
        let c = glass(1.5).shade(steep, Vec3::Z, 1.0, env);
        assert!(c.abs_diff_eq(env(reflect(steep, Vec3::Z)), 1e-6), "{c}");
        // A zero or NaN normal faces the eye.
        for bad in [Vec3::ZERO, Vec3::NAN] {
            assert!(glass(1.5).shade(i, bad, 1.0, env).is_finite());
        }
    }
}
