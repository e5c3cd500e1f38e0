// Neighbours: a ray that meets the nearest other probe's glass sphere or box is
// traced through its exact shape and shaded from that object's own probe cubemap, instead of
// reading what this probe's centre saw of it. CPU twin: src/optics/neighbour.rs
// (`through_neighbour`, `Neighbour::shade`, with SurfaceOptics::shade_through and
// exit::InnerPath::radiance reduced to one sample and no internal bounce); keep them in step.
//
// Shader definitions: PRISM_HAS_NEIGHBOUR with PRISM_NEIGHBOUR (1 sphere, 2 box); it comes
// only with PRISM_SEARCH, so the search's PRISM_LINEAR_STEPS are defined.

#define_import_path bevy_prism::neighbour

#import bevy_prism::optics
#import bevy_prism::lookup
#import bevy_prism::exit

#ifdef PRISM_HAS_NEIGHBOUR
// optics::neighbour::OCCLUDER_MARGIN
const OCCLUDER_MARGIN: f32 = 0.9;

// optics::exit::SphereInterior::entry (local space)
fn sphere_entry(o: vec3<f32>, d: vec3<f32>, centre: vec3<f32>, radius: f32) -> exit::Exit {
    let oc = o - centre;
    let b = dot(oc, d);
    let disc = b * b - dot(oc, oc) + radius * radius;
    let t = -b - sqrt(max(disc, 0.0));
    let n = (oc + t * d) / max(radius, 1e-20);
    let len = length(n);
    return exit::Exit(t, select(-d, n / len, len > 1e-12), disc >= 0.0 && radius > 0.0 && t > 0.0);
}

// optics::exit::BoxInterior::entry (in the box's own frame): the farthest near slab plane,
// if before the nearest far one.
fn box_entry(o: vec3<f32>, d: vec3<f32>, centre: vec3<f32>, half: vec3<f32>) -> exit::Exit {
    let lo = o - centre;
    let s = sign(d);
    let moving = abs(d) > vec3(1e-12);
    let safe = select(vec3(1.0), d, moving);
    let t_near = select(vec3(-1e30), (-half * s - lo) / safe, moving);
    let t_far = select(vec3(1e30), (half * s - lo) / safe, moving);
    // A ray parallel to a slab and outside it misses.
    let outside = any(select(vec3(false), abs(lo) > half, !moving));
    var best = t_near.x;
    var n = vec3(-s.x, 0.0, 0.0);
    if t_near.y > best {
        best = t_near.y;
        n = vec3(0.0, -s.y, 0.0);
    }
    if t_near.z > best {
        best = t_near.z;
        n = vec3(0.0, 0.0, -s.z);
    }
    let far = min(t_far.x, min(t_far.y, t_far.z));
    let ok = !outside && best > 0.0 && best <= far && min(half.x, min(half.y, half.z)) > 0.0;
    return exit::Exit(best, n, ok);
}

// The neighbour's entry and exit in its local space.
fn entry_local(row: lookup::Probe, o: vec3<f32>, d: vec3<f32>) -> exit::Exit {
#if PRISM_NEIGHBOUR == 1
    return sphere_entry(o, d, row.object_a.xyz, row.object_a.w);
#else
    return box_entry(o, d, row.object_a.xyz, row.object_b.xyz);
#endif
}

fn exit_local(row: lookup::Probe, o: vec3<f32>, d: vec3<f32>) -> exit::Exit {
#if PRISM_NEIGHBOUR == 1
    return exit::sphere_exit(o, d, row.object_a.xyz, row.object_a.w);
#else
    return exit::box_exit(o, d, row.object_a.xyz, row.object_b.xyz);
#endif
}

// Where a ray meets the neighbour, in world space.
struct Meeting {
    t: f32,
    p: vec3<f32>,
    normal: vec3<f32>,
    ok: bool,
}

fn normal_to_world(row: lookup::Probe, n: vec3<f32>) -> vec3<f32> {
    let m = row.object_from_world;
    return normalize(transpose(mat3x3(m[0].xyz, m[1].xyz, m[2].xyz)) * n);
}

// A local-space point in world space.
fn to_world(row: lookup::Probe, o: vec3<f32>) -> vec3<f32> {
    return (row.world_from_object * vec4(o, 1.0)).xyz;
}

// Where the ray from world point `origin` along unit `dir` enters the neighbour (its
// `Interior::entry`).
fn meet(row: lookup::Probe, origin: vec3<f32>, dir: vec3<f32>) -> Meeting {
    let o = (row.object_from_world * vec4(origin, 1.0)).xyz;
    let d = normalize((row.object_from_world * vec4(dir, 0.0)).xyz);
    let e = entry_local(row, o, d);
    let p = to_world(row, o + e.t * d);
    return Meeting(length(p - origin), p, normal_to_world(row, e.normal), e.ok);
}

// The neighbour probe's lookup along the ray from world point `origin` (by_throughput: a
// search from rays of at least SEARCH_MIN_THROUGHPUT, the texel by direction for the others),
// as refractive.wgsl's `radiance` reads this material's probe.
fn look(row: lookup::Probe, cube: texture_cube<f32>, sky: texture_cube<f32>, s: sampler, ns: sampler, origin: vec3<f32>, dir: vec3<f32>, throughput: f32, f: lookup::Footprint) -> vec3<f32> {
    let o = origin - row.centre.xyz;
    let searched = throughput >= lookup::SEARCH_MIN_THROUGHPUT;
    let found = lookup::march(cube, ns, o, dir, searched);
    return optics::finite(lookup::radiance_found(row, cube, sky, s, o, dir, found, searched, f));
}

// exit::InnerPath::radiance with no bounce after the first exit, the eye outside: the light
// that leaves the neighbour for a ray refracted into it at world point `p` along unit `dir`.
fn through(row: lookup::Probe, cube: texture_cube<f32>, sky: texture_cube<f32>, s: sampler, ns: sampler, p: vec3<f32>, dir: vec3<f32>, ior: f32, throughput: f32, f: lookup::Footprint) -> vec3<f32> {
    let o = (row.object_from_world * vec4(p, 1.0)).xyz;
    let d = normalize((row.object_from_world * vec4(dir, 0.0)).xyz);
    let e = exit_local(row, o, d);
    if !e.ok {
        // A degenerate shape: the ray goes on as if it were not there.
        return look(row, cube, sky, s, ns, p, dir, throughput, f);
    }
    let o2 = o + e.t * d;
    let q = to_world(row, o2);
    var w = exp(-row.object_absorption.xyz * length(q - p));
    let outward = normal_to_world(row, e.normal);
    let inner = reflect(dir, -outward);
    let leaving = refract(dir, -outward, ior);
    var out = vec3(0.0);
    var fx = 1.0;
    if dot(leaving, leaving) > 0.0 {
        fx = optics::fresnel_exact(clamp(dot(dir, outward), 0.0, 1.0), ior, 1.0);
        let carried = throughput * max(w.x, max(w.y, w.z)) * (1.0 - fx);
        out += w * (1.0 - fx) * look(row, cube, sky, s, ns, q, leaving, carried, f);
    }
    w *= fx;
    // The rest leaves through one more exit, by direction (refracted there, or reflected
    // under total internal reflection).
    let d2 = normalize((row.object_from_world * vec4(inner, 0.0)).xyz);
    let e2 = exit_local(row, o2, d2);
    var last = inner;
    if e2.ok {
        let q2 = to_world(row, o2 + e2.t * d2);
        w *= exp(-row.object_absorption.xyz * length(q2 - q));
        let outward2 = normal_to_world(row, e2.normal);
        let t2 = refract(inner, -outward2, ior);
        last = select(reflect(inner, -outward2), t2, dot(t2, t2) > 0.0);
    }
    return out + w * optics::finite(lookup::fetch(cube, s, last, last).rgb);
}

// optics::neighbour::Neighbour::shade: what the neighbour sends back along unit `dir` for a
// ray that meets it at world point `p` with outward unit `normal`, carrying `throughput` of
// the pixel's light (SurfaceOptics::shade_through, one sample at n_d, exact Fresnel).
fn shade(row: lookup::Probe, cube: texture_cube<f32>, sky: texture_cube<f32>, s: sampler, ns: sampler, p: vec3<f32>, dir: vec3<f32>, normal: vec3<f32>, throughput: f32, f: lookup::Footprint) -> vec3<f32> {
    let ior = row.object_optics.x;
    let reflectance = row.object_optics.y;
    let cos_i = clamp(-dot(normal, dir), 0.0, 1.0);
    var reflect_weight = 1.0;
    var refracted = vec3(0.0);
    if reflectance < 1.0 {
        let fr = reflectance + (1.0 - reflectance) * optics::fresnel_exact(cos_i, 1.0, ior);
        reflect_weight = fr;
        let t = refract(dir, normal, 1.0 / ior);
        refracted = (1.0 - fr) * through(row, cube, sky, s, ns, p, t, ior, throughput * (1.0 - fr), f);
    }
    let reflected = look(row, cube, sky, s, ns, p, reflect(dir, normal), throughput * reflect_weight, f);
    let c = row.object_tint.rgb * (reflect_weight * reflected + refracted);
    return mix(c, row.object_base.rgb, row.object_optics.z);
}
#endif
