// RefractiveMaterial: reflection and single-interface refraction from a probe cubemap.
// Every function here has a CPU twin in src/optics.rs; keep them in step.

#import bevy_pbr::forward_io::VertexOutput
#import bevy_pbr::mesh_view_bindings::view

struct RefractiveMaterial {
    base_color: vec4<f32>,
    tint: vec4<f32>,
    // Indices of refraction of the red, green and blue channels; w = n_d.
    iors: vec4<f32>,
    reflectance: f32,
    base_color_mix: f32,
    fresnel_model: u32,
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

@fragment
fn fragment(in: VertexOutput) -> @location(0) vec4<f32> {
    let incident = normalize(in.world_position.xyz - view.world_position);
    // A zero-length or NaN normal (bad mesh data) is treated as facing the viewer.
    var n = in.world_normal;
    let len2 = dot(n, n);
    if !(len2 > 1e-12) || !(len2 < 1e30) {
        n = -incident;
    } else {
        n = n * inverseSqrt(len2);
    }
    // Seen from behind the surface (a back face, the camera inside): inside the medium.
    let inside = dot(n, incident) > 0.0;
    if inside {
        n = -n;
    }
    let cos_i = clamp(-dot(n, incident), 0.0, 1.0);
    let reflected = sample_environment(reflect(incident, n));

    var f = vec3(1.0);
    var refracted = vec3(0.0);
    if material.reflectance < 1.0 {
        let same_ior = material.iors.x == material.iors.y && material.iors.y == material.iors.z;
        var transmitted_rgb = vec3(0.0);
        for (var c = 0; c < 3; c++) {
            let n_mat = material.iors[c];
            let n_i = select(1.0, n_mat, inside);
            let n_t = select(n_mat, 1.0, inside);
            let fc = fresnel(cos_i, n_i, n_t);
            f[c] = material.reflectance + (1.0 - material.reflectance) * fc;
            // WGSL refract returns the zero vector on total internal reflection.
            let t = refract(incident, n, n_i / n_t);
            if dot(t, t) > 0.0 && fc < 1.0 {
                if c == 0 || !same_ior {
                    transmitted_rgb = sample_environment(t);
                }
                refracted[c] = transmitted_rgb[c];
            }
        }
    }

    let optics = material.tint.rgb * (f * reflected + (1.0 - f) * refracted);
    let color = mix(optics, material.base_color.rgb, material.base_color_mix);
    return vec4(color, 1.0);
}
