// Optics helpers shared by the crate's shaders. Each function has a CPU twin in
// src/optics.rs (named in its comment); keep them in step.
//
// PRISM_FRESNEL (a shader definition) selects the model of `fresnel`:
// 0 exact, 1 Schlick, 2 the seed report's ratio (optics::FresnelModel::shader_index).

#define_import_path bevy_prism::optics

// cubemap::lookup_direction: cube maps are left-handed, Bevy's world right-handed.
fn lookup_direction(world_dir: vec3<f32>) -> vec3<f32> {
    return vec3(world_dir.xy, -world_dir.z);
}

// `c` with its non-finite channels as black (ordered comparisons: false for NaN): a NaN or
// infinity that got into a cubemap never spreads from probe to probe.
fn finite(c: vec3<f32>) -> vec3<f32> {
    return select(vec3(0.0), c, abs(c) <= vec3(3.0e38));
}

// optics::mapped_normal: the tangent-space normal map's `texel` in the frame of the
// interpolated `normal` and the mesh's `tangent` (mikktspace, as bevy_pbr's
// apply_normal_mapping); `flip_y` for maps authored for DirectX.
fn mapped_normal(normal: vec3<f32>, tangent: vec4<f32>, texel: vec3<f32>, flip_y: bool) -> vec3<f32> {
    var nt = texel * 2.0 - 1.0;
    nt.y = select(nt.y, -nt.y, flip_y);
    let bitangent = tangent.w * cross(normal, tangent.xyz);
    let m = nt.x * tangent.xyz + nt.y * bitangent + nt.z * normal;
    let len2 = dot(m, m);
    let n2 = max(dot(normal, normal), 1e-20);
    return select(normal * inverseSqrt(n2), m * inverseSqrt(max(len2, 1e-20)), len2 > 1e-12 && len2 < 1e30);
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
#if PRISM_FRESNEL == 0
    return fresnel_exact(c, n_i, n_t);
#else if PRISM_FRESNEL == 1
    return fresnel_schlick(c, n_i, n_t);
#else
    return 1.0 - c;
#endif
}
