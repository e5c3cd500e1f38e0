// The GGX prefilter of a probe's cubemap: a specular mip chain (level k: perceptual roughness
// k / (levels − 1)) and a diffuse irradiance cube, both read from the source cubemap's own
// mip chain by filtered importance sampling. Driver and documentation: `light::prefilter`.

#import bevy_render::maths::PI
#import bevy_pbr::utils::{sample_cube_dir, hammersley_2d}

struct Constants {
    // Perceptual roughness of the level written (radiance only).
    roughness: f32,
    // Samples per texel.
    samples: u32,
    // Face size of the source's level 0, and its last level.
    source_size: f32,
    source_last_level: f32,
}

@group(0) @binding(0) var source: texture_cube<f32>;
@group(0) @binding(1) var source_sampler: sampler;
@group(0) @binding(2) var output: texture_storage_2d_array<rgba16float, write>;
@group(0) @binding(3) var<uniform> constants: Constants;

// An orthonormal basis around `n` (Duff et al. 2017).
fn basis(n: vec3<f32>) -> mat3x3<f32> {
    let s = select(-1.0, 1.0, n.z >= 0.0);
    let a = -1.0 / (s + n.z);
    let b = n.x * n.y * a;
    return mat3x3(vec3(1.0 + s * n.x * n.x * a, s * b, -s * n.x), vec3(b, s + n.y * n.y * a, -n.y), n);
}

// Filtered importance sampling (Křivánek & Colbert 2008): the source level whose texels are as
// large as the solid angle one sample of density `pdf` stands for, plus one level of bias.
fn sample_level(pdf: f32) -> f32 {
    let omega_s = 1.0 / (f32(constants.samples) * max(pdf, 1e-6));
    let omega_p = 4.0 * PI / (6.0 * constants.source_size * constants.source_size);
    return clamp(0.5 * log2(omega_s / omega_p) + 1.0, 0.0, constants.source_last_level);
}

fn texel_direction(id: vec3<u32>) -> vec3<f32> {
    let size = textureDimensions(output).xy;
    return sample_cube_dir((vec2<f32>(id.xy) + 0.5) / vec2<f32>(size), id.z);
}

@compute @workgroup_size(8, 8, 1)
fn radiance(@builtin(global_invocation_id) id: vec3<u32>) {
    if any(id.xy >= textureDimensions(output).xy) {
        return;
    }
    let n = texel_direction(id);
    let alpha = constants.roughness * constants.roughness;
    if alpha < 1e-4 {
        textureStore(output, id.xy, id.z, vec4(textureSampleLevel(source, source_sampler, n, 0.0).rgb, 1.0));
        return;
    }
    // Split sum (Karis 2013): view = normal, GGX half vectors, weights n·l.
    let frame = basis(n);
    let a2 = alpha * alpha;
    var sum = vec3(0.0);
    var weight = 0.0;
    for (var i = 0u; i < constants.samples; i++) {
        let xi = hammersley_2d(i, constants.samples);
        let cos_h = sqrt((1.0 - xi.x) / (1.0 + (a2 - 1.0) * xi.x));
        let sin_h = sqrt(max(1.0 - cos_h * cos_h, 0.0));
        let phi = 2.0 * PI * xi.y;
        let h = frame * vec3(sin_h * cos(phi), sin_h * sin(phi), cos_h);
        let l = 2.0 * dot(n, h) * h - n;
        let n_dot_l = dot(n, l);
        if n_dot_l > 0.0 {
            // D(h) / 4: the density of l when v = n.
            let d = (cos_h * cos_h) * (a2 - 1.0) + 1.0;
            let pdf = a2 / (PI * d * d) * 0.25;
            sum += textureSampleLevel(source, source_sampler, l, sample_level(pdf)).rgb * n_dot_l;
            weight += n_dot_l;
        }
    }
    textureStore(output, id.xy, id.z, vec4(sum / max(weight, 1e-6), 1.0));
}

// Irradiance over π (what Bevy's diffuse environment map holds): the mean of cosine-weighted
// samples.
@compute @workgroup_size(8, 8, 1)
fn irradiance(@builtin(global_invocation_id) id: vec3<u32>) {
    if any(id.xy >= textureDimensions(output).xy) {
        return;
    }
    let n = texel_direction(id);
    let frame = basis(n);
    var sum = vec3(0.0);
    for (var i = 0u; i < constants.samples; i++) {
        let xi = hammersley_2d(i, constants.samples);
        let cos_t = sqrt(1.0 - xi.x);
        let sin_t = sqrt(xi.x);
        let phi = 2.0 * PI * xi.y;
        let l = frame * vec3(sin_t * cos(phi), sin_t * sin(phi), cos_t);
        sum += textureSampleLevel(source, source_sampler, l, sample_level(cos_t / PI)).rgb;
    }
    textureStore(output, id.xy, id.z, vec4(sum / f32(constants.samples), 1.0));
}
