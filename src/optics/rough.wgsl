// Rough surfaces: the GGX lobe read from a prefiltered cubemap. CPU twin: src/optics/rough.rs
// (each function names its twin); keep them in step.

#define_import_path bevy_prism::rough

// optics::rough::dominant_direction
fn dominant_direction(n: vec3<f32>, mirrored: vec3<f32>, alpha: f32) -> vec3<f32> {
    let smoothness = clamp(1.0 - alpha, 0.0, 1.0);
    let k = smoothness * (sqrt(smoothness) + alpha);
    let d = mix(n, mirrored, k);
    let len2 = dot(d, d);
    return select(mirrored, d * inverseSqrt(len2), len2 > 1e-12);
}

// optics::rough::spread
fn spread(eta: f32, cos_i: f32, cos_t: f32) -> f32 {
    return abs(eta * cos_i / max(cos_t, 1e-3) - 1.0);
}

// optics::rough::transmitted_alpha
fn transmitted_alpha(alpha: f32, s: f32) -> f32 {
    return min(alpha * s * 0.5, 1.0);
}

// optics::rough::combined_alpha
fn combined_alpha(a: f32, b: f32) -> f32 {
    return min(sqrt(a * a + b * b), 1.0);
}

// optics::rough::albedo: the table of optics::rough::albedo_table (ALBEDO_TABLE_SIZE² texels,
// rows by perceptual roughness, columns by cos θ), read bilinearly between texel centres.
const ALBEDO_TABLE_SIZE: f32 = 16.0;
fn albedo(table: texture_2d<f32>, s: sampler, perceptual: f32, cos_o: f32) -> f32 {
    let uv = (vec2(clamp(cos_o, 0.0, 1.0), clamp(perceptual, 0.0, 1.0)) * (ALBEDO_TABLE_SIZE - 1.0) + 0.5)
        / ALBEDO_TABLE_SIZE;
    return textureSampleLevel(table, s, uv, 0.0).r;
}

// optics::rough::LOBE_MEDIAN_PER_ALPHA
const LOBE_MEDIAN_PER_ALPHA: f32 = 1.95;

// The level of a cubemap with box-filtered mips (`texels`² faces, `levels` levels) whose
// texels are as wide as a GGX lobe of `alpha`: twice its median angle
// (LOBE_MEDIAN_PER_ALPHA · α) per texel.
fn box_level(alpha: f32, texels: f32, levels: u32) -> f32 {
    let per_texel = 2.0 * LOBE_MEDIAN_PER_ALPHA * alpha * texels / 1.5707964;
    return clamp(log2(max(per_texel, 1.0)), 0.0, f32(max(levels, 1u) - 1u));
}

// The level of a GGX-prefiltered chain of `levels` levels (light::prefilter: level k holds
// perceptual roughness k / (levels − 1)) for a lobe of GGX `alpha`.
fn chain_level(alpha: f32, levels: u32) -> f32 {
    return sqrt(clamp(alpha, 0.0, 1.0)) * f32(max(levels, 1u) - 1u);
}
