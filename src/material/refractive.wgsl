// RefractiveMaterial: reflection and refraction from a probe cubemap, through one interface
// or through the object (an exit surface and internal reflections). `fragment` is
// `optics::SurfaceOptics::shade_through` on the GPU; the helpers it imports (optics.wgsl,
// lookup.wgsl, exit.wgsl) have their CPU twins in src/optics/. Keep them in step.

#import bevy_pbr::forward_io::VertexOutput
#import bevy_pbr::mesh_view_bindings::view
#import bevy_pbr::mesh_functions
#import bevy_prism::optics
#import bevy_prism::lookup
#import bevy_prism::exit

// The material's discrete settings are shader definitions (`RefractiveMaterialKey`), so no
// branch or loop bound depends on the uniform buffer: PRISM_SAMPLES, PRISM_FRESNEL,
// PRISM_MAX_SAMPLES, PRISM_EXIT (0 none, 1 sphere, 2 box, 3 mesh; PRISM_HAS_EXIT above 0)
// with PRISM_BOUNCES, the search
// steps PRISM_LINEAR_STEPS and PRISM_SECANT_STEPS, and the flags PRISM_MIRROR,
// PRISM_ENVIRONMENT, PRISM_ABSORPTION, PRISM_SEARCH (the environment is searched).

struct RefractiveMaterial {
    base_color: vec4<f32>,
    tint: vec4<f32>,
    // xyz: absorption coefficient per unit length; w: thickness at normal incidence.
    absorption: vec4<f32>,
    reflectance: f32,
    base_color_mix: f32,
    probe_slot: u32,
    // Exit surface (local space): sphere xyz centre, w radius; box xyz centre; mesh xyz the
    // exit map's centre.
    exit_a: vec4<f32>,
    // Box half extents.
    exit_b: vec4<f32>,
    // Per wavelength sample: xyz = RGB weight, w = index of refraction.
    samples: array<vec4<f32>, #{PRISM_MAX_SAMPLES}>,
}

@group(#{MATERIAL_BIND_GROUP}) @binding(0) var<uniform> material: RefractiveMaterial;
@group(#{MATERIAL_BIND_GROUP}) @binding(1) var environment: texture_cube<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(2) var environment_sampler: sampler;
@group(#{MATERIAL_BIND_GROUP}) @binding(3) var sky: texture_cube<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(4) var<storage, read> probes: array<lookup::Probe>;
@group(#{MATERIAL_BIND_GROUP}) @binding(5) var exit_map: texture_cube<f32>;
// Binding 6 is a placeholder texture that carries the nearest-texel sampler 7.
@group(#{MATERIAL_BIND_GROUP}) @binding(7) var nearest_sampler: sampler;

// optics::lookup::SEARCH_MIN_THROUGHPUT
const SEARCH_MIN_THROUGHPUT: f32 = 0.15;

// The share of the pixel's light a path of RGB weight `w` carries (its strongest channel, as
// `Vec3::max_element` in the CPU twin).
fn carried(w: vec3<f32>) -> f32 {
    return max(w.x, max(w.y, w.z));
}

// What `radiance_unchecked` returns, with non-finite channels (a NaN or infinity that got into
// a cubemap) read as black: one bad texel then never spreads from probe to probe, and is gone
// when its face next renders. (The CPU twin's environments are finite by construction.)
fn radiance(origin: vec3<f32>, dir: vec3<f32>, throughput: f32) -> vec3<f32> {
    let c = radiance_unchecked(origin, dir, throughput);
    // Ordered comparisons: false for NaN.
    return select(vec3(0.0), c, abs(c) <= vec3(3.0e38));
}

// The radiance arriving along the ray from world point `origin` in unit direction `dir`
// (optics::lookup::lookup, escaped rays taking the probe's background); a ray carrying less
// than SEARCH_MIN_THROUGHPUT of the pixel's light reads the cubemap by direction
// (optics::lookup::by_throughput).
fn radiance_unchecked(origin: vec3<f32>, dir: vec3<f32>, throughput: f32) -> vec3<f32> {
#ifdef PRISM_ENVIRONMENT
#ifdef PRISM_SEARCH
    if throughput < SEARCH_MIN_THROUGHPUT {
        return textureSampleLevel(environment, environment_sampler, optics::lookup_direction(dir), 0.0).rgb;
    }
    let probe = probes[material.probe_slot];
    let hit = lookup::search(environment, environment_sampler, nearest_sampler, origin - probe.centre.xyz, dir);
    if hit.escaped {
        return lookup::background(probe, sky, environment_sampler, dir);
    }
    return hit.texel.rgb;
#else
    return textureSampleLevel(environment, environment_sampler, optics::lookup_direction(dir), 0.0).rgb;
#endif
#else
    return vec3(0.0);
#endif
}

#ifdef PRISM_HAS_EXIT
// Where the ray from `o` along unit `d` (local space) leaves the object.
fn exit_local(o: vec3<f32>, d: vec3<f32>) -> exit::Exit {
#if PRISM_EXIT == 1
    return exit::sphere_exit(o, d, material.exit_a.xyz, material.exit_a.w);
#else if PRISM_EXIT == 2
    return exit::box_exit(o, d, material.exit_a.xyz, material.exit_b.xyz);
#else
    // The object's own distance map, searched from inside: alpha is the distance from its
    // centre to the surface, rgb the local outward normal there.
    let hit = lookup::search(exit_map, environment_sampler, nearest_sampler, o - material.exit_a.xyz, d);
    let normal = hit.texel.rgb;
    let len = length(normal);
    return exit::Exit(hit.t, select(d, normal / max(len, 1e-12), len > 0.1), !hit.escaped);
#endif
}

// optics::exit::InnerPath::radiance: the light that leaves the object for a ray travelling
// inside it from world point `origin` along unit `dir`, carrying `throughput` of the pixel's
// light; `bounces` exits are followed.
fn inner_radiance(origin: vec3<f32>, dir: vec3<f32>, ior: f32, bounces: u32, throughput: f32, instance: u32) -> vec3<f32> {
    let world_from_local = mesh_functions::get_world_from_local(instance);
    let local_from_world = mesh_functions::get_local_from_world(instance);
    // Normals go from local to world with the inverse transpose.
    let normal_to_world = transpose(mat3x3(local_from_world[0].xyz, local_from_world[1].xyz, local_from_world[2].xyz));
    var o = origin;
    var d = dir;
    var weight = vec3(1.0);
    var out = vec3(0.0);
    for (var k = 0u; k <= bounces; k++) {
        let o_local = (local_from_world * vec4(o, 1.0)).xyz;
        let d_local = normalize((local_from_world * vec4(d, 0.0)).xyz);
        let e = exit_local(o_local, d_local);
        // The ray this exit looks up: the transmitted one, or, with no exit (a degenerate
        // proxy), the ray going on as if the object were not there. One lookup per exit in the
        // code: software rasterisers run every branch, so each search written costs a search.
        var ray_o = o;
        var ray_d = d;
        var share = 1.0;
        var f = 1.0;
        var inner = d;
        if e.ok {
            ray_o = (world_from_local * vec4(o_local + e.t * d_local, 1.0)).xyz;
#ifdef PRISM_ABSORPTION
            weight *= exp(-material.absorption.xyz * length(ray_o - o));
#endif
            let outward = normalize(normal_to_world * e.normal);
            // optics::exit::InnerPath::split
            inner = reflect(d, -outward);
            ray_d = refract(d, -outward, ior);
            share = 0.0;
            if dot(ray_d, ray_d) > 0.0 {
                f = optics::fresnel(dot(d, outward), ior, 1.0);
                share = 1.0 - f;
            }
        }
        if share > 0.0 {
            out += weight * share * radiance(ray_o, ray_d, throughput * carried(weight) * share);
        }
        if !e.ok {
            return out;
        }
        weight *= f;
        o = ray_o;
        d = inner;
    }
    return out;
}
#endif

// optics::SurfaceOptics::shade_through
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
    let position = in.world_position.xyz;

    var reflect_weight = vec3(0.0);
    var refracted = vec3(0.0);
#ifdef PRISM_MIRROR
    reflect_weight = vec3(1.0);
#else
    for (var i = 0u; i < #{PRISM_SAMPLES}u; i++) {
        let weight = material.samples[i].xyz;
        let ior = material.samples[i].w;
#ifdef PRISM_HAS_EXIT
        // The light that goes inside: refracted here, or (the eye inside: this point is an
        // exit) reflected here. One inner path per sample in the code, for the reason above.
        var start = reflect(incident, n);
        var bounces = max(#{PRISM_BOUNCES}u, 1u) - 1u;
        var into = 0.0;
        var light = vec3(0.0);
        if inside {
            let outward = -n;
            let t_out = refract(incident, n, ior);
            let leaves = dot(t_out, t_out) > 0.0;
            var f = 1.0;
            if leaves {
                f = optics::fresnel(dot(incident, outward), ior, 1.0);
            }
            f = material.reflectance + (1.0 - material.reflectance) * f;
            if leaves {
                light = (1.0 - f) * radiance(position, t_out, 1.0 - f);
            }
            into = f;
        } else {
            // WGSL refract returns the zero vector on total internal reflection.
            let t = refract(incident, n, 1.0 / ior);
            if dot(t, t) == 0.0 {
                reflect_weight += weight;
                continue;
            }
            let f = material.reflectance + (1.0 - material.reflectance) * optics::fresnel(cos_i, 1.0, ior);
            reflect_weight += weight * f;
            start = t;
            bounces = #{PRISM_BOUNCES}u;
            into = 1.0 - f;
        }
        refracted += weight * (light + into * inner_radiance(position, start, ior, bounces, into, in.instance_index));
#else
        let n_i = select(1.0, ior, inside);
        let n_t = select(ior, 1.0, inside);
        // WGSL refract returns the zero vector on total internal reflection.
        let t = refract(incident, n, n_i / n_t);
        if dot(t, t) == 0.0 {
            reflect_weight += weight;
            continue;
        }
        let f = material.reflectance + (1.0 - material.reflectance) * optics::fresnel(cos_i, n_i, n_t);
        reflect_weight += weight * f;
        var light = radiance(position, t, 1.0 - f);
#ifdef PRISM_ABSORPTION
        if !inside {
            let cos_t = max(-dot(n, t), 0.0);
            light *= exp(-material.absorption.xyz * material.absorption.w * cos_t);
        }
#endif
        refracted += weight * (1.0 - f) * light;
#endif
    }
#endif

    let reflected = radiance(position, reflect(incident, n), carried(reflect_weight));
    var color = material.tint.rgb * (reflect_weight * reflected + refracted);
#ifdef PRISM_ABSORPTION
    if inside {
        color *= exp(-material.absorption.xyz * eye_distance);
    }
#endif
    return vec4(mix(color, material.base_color.rgb, material.base_color_mix), 1.0);
}
