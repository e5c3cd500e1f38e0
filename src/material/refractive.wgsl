// RefractiveMaterial: reflection and single-interface refraction from a probe cubemap.
// `fragment` is `optics::SurfaceOptics::shade` on the GPU, and each helper has a CPU twin in
// src/optics.rs; keep them in step.

#import bevy_pbr::forward_io::VertexOutput
#import bevy_pbr::mesh_view_bindings::view

const MAX_SAMPLES: u32 = 9u;

struct RefractiveMaterial {
    base_color: vec4<f32>,
    tint: vec4<f32>,
    // xyz: absorption coefficient per unit length; w: thickness at normal incidence.
    absorption: vec4<f32>,
    reflectance: f32,
    base_color_mix: f32,
    fresnel_model: u32,
    sample_count: u32,
    // Per wavelength sample: xyz = RGB weight, w = index of refraction.
    samples: array<vec4<f32>, 9>,
    flags: u32,
}

const FLAG_ENVIRONMENT: u32 = 1u;
const FRESNEL_EXACT: u32 = 0u;
const FRESNEL_SCHLICK: u32 = 1u;

@group(#{MATERIAL_BIND_GROUP}) @binding(0) var<uniform> material: RefractiveMaterial;
@group(#{MATERIAL_BIND_GROUP}) @binding(1) var environment: texture_cube<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(2) var environment_sampler: sampler;

// optics::cube_lookup: cube maps are left-handed, Bevy's world right-handed.
fn sample_environment(world_dir: vec3<f32>) -> vec3<f32> {
    if (material.flags & FLAG_ENVIRONMENT) == 0u {
        return vec3(0.0);
    }
    let d = vec3(world_dir.xy, -world_dir.z);
    return textureSampleLevel(environment, environment_sampler, d, 0.0).rgb;
}

// optics::fresnel_exact
fn fresnel_exact(cos_i: f32, n_i: f32, n_t: f32) -> f32 {
    if n_i == n_t {
        return 0.0;
    }
    let eta = n_i / n_t;
    let sin_t2 = eta * eta * (1.0 - cos_i * cos_i);
    if sin_t2 >= 1.0 {
        return 1.0;
    }
    let cos_t = sqrt(1.0 - sin_t2);
    let rs = (n_i * cos_i - n_t * cos_t) / (n_i * cos_i + n_t * cos_t);
    let rp = (n_i * cos_t - n_t * cos_i) / (n_i * cos_t + n_t * cos_i);
    return 0.5 * (rs * rs + rp * rp);
}

// optics::fresnel_schlick
fn fresnel_schlick(cos_i: f32, n_i: f32, n_t: f32) -> f32 {
    let r0 = pow((n_i - n_t) / (n_i + n_t), 2.0);
    var c = cos_i;
    if n_i > n_t {
        let eta = n_i / n_t;
        let sin_t2 = eta * eta * (1.0 - cos_i * cos_i);
        if sin_t2 >= 1.0 {
            return 1.0;
        }
        c = sqrt(1.0 - sin_t2);
    }
    return r0 + (1.0 - r0) * pow(1.0 - c, 5.0);
}

// optics::fresnel
fn fresnel(cos_i: f32, n_i: f32, n_t: f32) -> f32 {
    let c = clamp(cos_i, 0.0, 1.0);
    if material.fresnel_model == FRESNEL_EXACT {
        return fresnel_exact(c, n_i, n_t);
    } else if material.fresnel_model == FRESNEL_SCHLICK {
        return fresnel_schlick(c, n_i, n_t);
    }
    return 1.0 - c;
}

// optics::SurfaceOptics::shade
@fragment
fn fragment(in: VertexOutput) -> @location(0) vec4<f32> {
    let to_surface = in.world_position.xyz - view.world_position;
    let eye_distance = length(to_surface);
    let incident = to_surface / max(eye_distance, 1e-20);
    // A zero-length or non-finite normal (bad mesh data) counts as facing the eye.
    var n = in.world_normal;
    let len2 = dot(n, n);
    if len2 > 1e-12 && len2 < 1e30 {
        n = n * inverseSqrt(len2);
    } else {
        n = -incident;
    }
    // Seen from behind the surface (a back face: the eye is inside the medium).
    let inside = dot(n, incident) > 0.0;
    if inside {
        n = -n;
    }
    let cos_i = clamp(-dot(n, incident), 0.0, 1.0);
    let reflected = sample_environment(reflect(incident, n));

    var reflect_weight = vec3(0.0);
    var refracted = vec3(0.0);
    if material.reflectance >= 1.0 {
        reflect_weight = vec3(1.0);
    } else {
        for (var i = 0u; i < min(material.sample_count, MAX_SAMPLES); i++) {
            let weight = material.samples[i].xyz;
            let ior = material.samples[i].w;
            let n_i = select(1.0, ior, inside);
            let n_t = select(ior, 1.0, inside);
            // WGSL refract returns the zero vector on total internal reflection.
            let t = refract(incident, n, n_i / n_t);
            if dot(t, t) == 0.0 {
                reflect_weight += weight;
                continue;
            }
            let f = material.reflectance + (1.0 - material.reflectance) * fresnel(cos_i, n_i, n_t);
            reflect_weight += weight * f;
            var light = sample_environment(t);
            if !inside {
                let cos_t = max(-dot(n, t), 0.0);
                light *= exp(-material.absorption.xyz * material.absorption.w * cos_t);
            }
            refracted += weight * (1.0 - f) * light;
        }
    }

    var color = material.tint.rgb * (reflect_weight * reflected + refracted);
    if inside {
        color *= exp(-material.absorption.xyz * eye_distance);
    }
    return vec4(mix(color, material.base_color.rgb, material.base_color_mix), 1.0);
}
