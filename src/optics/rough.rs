//! Rough surfaces: a GGX microfacet lobe read from a prefiltered cubemap (the split sum).
//!
//! A rough [`RefractiveMaterial`](crate::RefractiveMaterial) (perceptual `roughness` `r`,
//! GGX `α = r²` as Bevy's `StandardMaterial`; Walter et al. 2007, "Microfacet models for
//! refraction through rough surfaces") reads each ray's light from the probe cubemap
//! prefiltered with the GGX lobe (`light::prefilter`, level `r · (levels − 1)`), along the ray the
//! distance search found for the lobe's dominant direction. The light is weighted as the split
//! sum does (Karis 2013): the prefiltered radiance times the lobe's directional albedo
//! [`albedo`] (GGX with Fresnel 1 and height-correlated Smith masking, integrated here and
//! bound to the shader as a table: [`albedo_table`]), so a rough surface loses what single
//! scattering loses, as a path tracer's `roughconductor` does.
//!
//! - **Reflection**: the lobe around the mirror direction, read along
//!   [`dominant_direction`] (Bevy's `radiance_sample_direction`), weighted `F · E(μ, α)`.
//! - **Transmission** through each rough interface, weighted `(1 − F) · E(μ, α)`: a facet
//!   tilted by `δ` turns the refracted ray by `(η cos θi / cos θt − 1) · δ` ([`spread`],
//!   small-angle Snell) where it turns the reflected ray by `2δ`, so the transmitted lobe is
//!   read as a reflected lobe of `α · spread / 2` ([`transmitted_alpha`]); the lobes of the two
//!   interfaces a ray crosses through an object add in quadrature ([`combined_alpha`]).
//!
//! What the transmission approximates: the lobe is a cone of directions around the ray the
//! smooth surface refracts, read from the cubemap as if every direction of it left from the
//! exit point the smooth ray found (no spatial spread inside the object); widths are
//! small-angle (right for `r ≲ 0.5`, too narrow in the tails beyond); near the critical angle
//! the spread grows without the light that rough facets send back by total internal
//! reflection; the inner reflections stay smooth. Both lobes lose the same share of light
//! (the conductor's single-scattering loss), where a rough dielectric's reflected and
//! transmitted lobes lose different shares.

use bevy::math::Vec3;

/// Perceptual roughness to GGX `α` (Bevy's `perceptualRoughnessToRoughness`, without its
/// lower clamp: roughness 0 is the smooth material).
pub fn alpha(perceptual: f32) -> f32 {
    perceptual * perceptual
}

/// The direction a GGX lobe of `alpha` around the mirror direction `mirrored` at unit normal
/// `n` is read along (Bevy's `radiance_sample_direction`; Lagarde & de Rousiers 2014): the
/// lobe's peak moves towards the normal as it widens.
pub fn dominant_direction(n: Vec3, mirrored: Vec3, alpha: f32) -> Vec3 {
    let smoothness = (1.0 - alpha).clamp(0.0, 1.0);
    let k = smoothness * (smoothness.sqrt() + alpha);
    n.lerp(mirrored, k).normalize_or(mirrored)
}

/// How much a refracted ray turns per radian a facet tilts (small-angle Snell's law):
/// `|η cos θi / cos θt − 1|` with `η = n_i / n_t`; a reflected ray turns by 2.
pub fn spread(eta: f32, cos_i: f32, cos_t: f32) -> f32 {
    (eta * cos_i / cos_t.max(1e-3) - 1.0).abs()
}

/// The `α` of the reflected lobe that is as wide as the lobe a rough interface of `alpha`
/// gives a refracted ray whose [`spread`] is `spread`.
pub fn transmitted_alpha(alpha: f32, spread: f32) -> f32 {
    (alpha * spread * 0.5).min(1.0)
}

/// The `α` of a ray that crossed two rough interfaces with lobes `a` and `b`: widths add in
/// quadrature.
pub fn combined_alpha(a: f32, b: f32) -> f32 {
    (a * a + b * b).sqrt().min(1.0)
}

/// The median angle (radians) between the mirror direction and the directions of a GGX
/// reflected lobe of small `α`, per unit `α` (about 1.95: 4.55° at α = 0.04, 10.1° at 0.09,
/// by sampling the lobe): how wide a box-filtered mip level must be to stand for the lobe.
pub const LOBE_MEDIAN_PER_ALPHA: f32 = 1.95;

/// Smith's `Λ` of GGX for a direction at `cos` from the normal.
fn smith_lambda(cos: f32, alpha: f32) -> f32 {
    let c = cos.clamp(1e-6, 1.0);
    let tan2 = (1.0 - c * c) / (c * c);
    0.5 * (-1.0 + (1.0 + alpha * alpha * tan2).sqrt())
}

/// The directional albedo `E(μ, α) = ∫ f(ω_o, ω_i) cos θi dω_i` of a GGX conductor with
/// Fresnel 1 and height-correlated Smith masking–shadowing (Heitz 2014), for a view at
/// `cos_o = μ` from the normal: the share of light single scattering keeps. Integrated by
/// sampling half vectors from the GGX distribution on an `n × n` stratified grid.
pub fn albedo_integral(cos_o: f32, alpha: f32, n: usize) -> f32 {
    let mu = cos_o.clamp(1e-4, 1.0);
    if alpha <= 0.0 {
        return 1.0;
    }
    let v = Vec3::new((1.0 - mu * mu).max(0.0).sqrt(), 0.0, mu);
    let lambda_v = smith_lambda(mu, alpha);
    let mut sum = 0.0f64;
    for_each_half_vector(alpha, n, |h| {
        let vh = v.dot(h);
        let nl = 2.0 * vh * h.z - mu;
        if vh > 0.0 && nl > 0.0 {
            // f cos / pdf with half vectors drawn ∝ D(h) (n·h): G vh / (μ nh).
            let g = 1.0 / (1.0 + lambda_v + smith_lambda(nl, alpha));
            sum += (g * vh / (mu * h.z)) as f64;
        }
    });
    (sum / (n * n) as f64) as f32
}

/// Calls `f` with `n × n` stratified GGX half vectors of `alpha` (drawn ∝ D(h) (n·h), the
/// normal +Z).
fn for_each_half_vector(alpha: f32, n: usize, mut f: impl FnMut(Vec3)) {
    for i in 0..n {
        let u = (i as f32 + 0.5) / n as f32;
        let theta = (alpha * (u / (1.0 - u)).sqrt()).atan();
        let (sin_t, cos_t) = theta.sin_cos();
        for j in 0..n {
            let phi = std::f32::consts::TAU * (j as f32 + 0.5) / n as f32;
            f(Vec3::new(sin_t * phi.cos(), sin_t * phi.sin(), cos_t));
        }
    }
}

/// Rows (perceptual roughness `0..=1`) and columns (`μ` in `0..=1`) of [`albedo_table`].
pub const ALBEDO_TABLE_SIZE: usize = 16;

/// [`albedo_integral`] on a grid of [`ALBEDO_TABLE_SIZE`]² texel centres: row `i` at
/// perceptual roughness `i / (N − 1)`, column `j` at `μ = j / (N − 1)`. The shader reads it
/// bilinearly ([`albedo`]).
pub fn albedo_table() -> Vec<f32> {
    let n = ALBEDO_TABLE_SIZE;
    let mut table = Vec::with_capacity(n * n);
    for i in 0..n {
        let r = i as f32 / (n - 1) as f32;
        for j in 0..n {
            let mu = j as f32 / (n - 1) as f32;
            table.push(albedo_integral(mu, alpha(r), 48));
        }
    }
    table
}

/// [`albedo_table`], made once.
pub fn table() -> &'static [f32] {
    static TABLE: std::sync::OnceLock<Vec<f32>> = std::sync::OnceLock::new();
    TABLE.get_or_init(albedo_table)
}

/// The albedo the shader reads for perceptual roughness `perceptual` at `cos_o`: [`albedo_table`]
/// interpolated bilinearly, as the GPU's filtering sampler reads it (`table` from
/// [`albedo_table`]).
pub fn albedo(table: &[f32], perceptual: f32, cos_o: f32) -> f32 {
    let n = ALBEDO_TABLE_SIZE;
    let x = cos_o.clamp(0.0, 1.0) * (n - 1) as f32;
    let y = perceptual.clamp(0.0, 1.0) * (n - 1) as f32;
    let (x0, y0) = ((x.floor() as usize).min(n - 2), (y.floor() as usize).min(n - 2));
    let (fx, fy) = (x - x0 as f32, y - y0 as f32);
    let at = |i: usize, j: usize| table[i * n + j];
    let top = at(y0, x0) * (1.0 - fx) + at(y0, x0 + 1) * fx;
    let bottom = at(y0 + 1, x0) * (1.0 - fx) + at(y0 + 1, x0 + 1) * fx;
    top * (1.0 - fy) + bottom * fy
}

/// The share of a GGX lobe of `alpha` around unit `axis` that lies on the positive side of
/// the plane through the origin with unit normal `edge_normal` (a black/white edge's white
/// side seen by a rough mirror: how far the edge is blurred). The lobe is the one the
/// prefiltered cubemap holds for `alpha`: half vectors from GGX around `axis` taken as the
/// normal, the view along it, weighted by `n·l` as the filter weights them.
pub fn lobe_share(axis: Vec3, alpha: f32, edge_normal: Vec3, n: usize) -> f32 {
    let (t1, t2) = axis.any_orthonormal_pair();
    let mut inside = 0.0f64;
    let mut total = 0.0f64;
    for_each_half_vector(alpha, n, |local| {
        let h = t1 * local.x + t2 * local.y + axis * local.z;
        let l = 2.0 * axis.dot(h) * h - axis;
        let nl = l.dot(axis);
        if nl > 0.0 {
            total += nl as f64;
            if l.dot(edge_normal) > 0.0 {
                inside += nl as f64;
            }
        }
    });
    if total > 0.0 { (inside / total) as f32 } else { 0.5 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smooth_keeps_everything_and_rough_loses_more_head_on() {
        assert_eq!(albedo_integral(0.7, 0.0, 32), 1.0);
        // Single scattering keeps nearly all at low roughness and loses most at α = 1 head on.
        assert!(albedo_integral(1.0, alpha(0.2), 64) > 0.99);
        let rough = albedo_integral(1.0, 1.0, 96);
        assert!((0.25..0.4).contains(&rough), "{rough}");
        // Energy is never created.
        for r in [0.1, 0.4, 0.7, 1.0] {
            for mu in [0.05, 0.3, 0.6, 1.0] {
                let e = albedo_integral(mu, alpha(r), 48);
                assert!(e > 0.0 && e <= 1.001, "E({mu}, {r}) = {e}");
            }
        }
    }

    #[test]
    fn the_table_reads_back_the_integral() {
        let table = albedo_table();
        for (r, mu) in [(0.0, 0.5), (0.33, 0.81), (0.6, 0.42), (1.0, 1.0), (0.85, 0.2)] {
            let read = albedo(&table, r, mu);
            let exact = albedo_integral(mu, alpha(r), 96);
            assert!((read - exact).abs() < 0.02, "E({mu}, {r}): table {read}, integral {exact}");
        }
    }

    #[test]
    fn transmitted_lobes_are_narrower_entering_glass_and_add_up() {
        // Head on into glass: the refracted ray turns by a third of the tilt, a sixth of what
        // the reflected ray turns.
        let s = spread(1.0 / 1.5, 1.0, 1.0);
        assert!((s - 1.0 / 3.0).abs() < 1e-6);
        assert!((transmitted_alpha(0.3, s) - 0.05).abs() < 1e-6);
        // Leaving glass head on: half the tilt.
        assert!((spread(1.5, 1.0, 1.0) - 0.5).abs() < 1e-6);
        assert!((combined_alpha(0.3, 0.4) - 0.5).abs() < 1e-6);
        // A smooth surface reads along the mirror direction; a rough one bends to the normal.
        let n = Vec3::Y;
        let m = Vec3::new(1.0, 1.0, 0.0).normalize();
        assert!(dominant_direction(n, m, 0.0).distance(m) < 1e-6);
        assert!(dominant_direction(n, m, 0.5).dot(n) > m.dot(n));
    }

    #[test]
    fn the_lobes_median_angle_grows_with_alpha_as_stated() {
        // The share of the lobe within LOBE_MEDIAN_PER_ALPHA · α of its axis is a half.
        for alpha in [0.02, 0.05, 0.1] {
            let cone = (LOBE_MEDIAN_PER_ALPHA * alpha).cos();
            let (mut inside, mut total) = (0.0, 0.0);
            for_each_half_vector(alpha, 128, |h| {
                let l = 2.0 * h.z * h - Vec3::Z;
                if l.z > 0.0 {
                    total += l.z;
                    if l.z > cone {
                        inside += l.z;
                    }
                }
            });
            let share = inside / total;
            assert!((share - 0.5).abs() < 0.06, "α {alpha}: {share} of the lobe within the stated median");
        }
    }

    #[test]
    fn a_lobe_straddling_an_edge_is_split_evenly_and_narrow_lobes_sharply() {
        let axis = Vec3::Z;
        assert!((lobe_share(axis, 0.3, Vec3::X, 64) - 0.5).abs() < 0.01);
        let tilted = Vec3::new(1.0, 0.0, 0.3).normalize();
        let wide = lobe_share(axis, alpha(0.7), tilted, 64);
        let narrow = lobe_share(axis, alpha(0.2), tilted, 64);
        assert!(narrow > wide && wide > 0.5, "{narrow} {wide}");
    }
}
