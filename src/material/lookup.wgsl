// Cubemap lookups along a ray: the distance search of a probe cubemap (alpha = distance from
// the probe centre) and the background of rays that escape. CPU twin: src/optics/lookup.rs
// (`search`, step for step); keep them in step.
//
// Shader definitions: PRISM_SEARCH (with PRISM_LINEAR_STEPS, PRISM_SECANT_STEPS) makes
// `search` available.

#define_import_path bevy_prism::lookup

#import bevy_prism::optics::lookup_direction

// One row of the probe table (material::ProbeRow).
struct Probe {
    centre: vec4<f32>,
    // rgb: skybox texel -> cubemap texel factor; w: 1 with a skybox.
    sky: vec4<f32>,
    clear: vec4<f32>,
    sky_from_world: mat3x3<f32>,
}

// cubemap::is_background: half of the largest finite half float.
fn is_background(distance: f32) -> bool {
    return !(distance < 32752.0);
}

// The filtered texel (rgb radiance, a distance) at `p` relative to the probe centre, or
// along `dir` where `p` is the centre.
fn fetch(cube: texture_cube<f32>, s: sampler, p: vec3<f32>, dir: vec3<f32>) -> vec4<f32> {
    let q = select(dir, p, dot(p, p) > 1e-12);
    return textureSampleLevel(cube, s, lookup_direction(q), 0.0);
}

// Where the line through (t_a, f_a) and (t_b, f_b) crosses zero.
fn secant_step(t_a: f32, f_a: f32, t_b: f32, f_b: f32) -> f32 {
    let df = f_b - f_a;
    return select(t_b, t_a - f_a * (t_b - t_a) / df, df > 0.0);
}

struct Hit {
    // rgb radiance, a distance of the texel hit.
    texel: vec4<f32>,
    escaped: bool,
    // The ray parameter of the hit.
    t: f32,
}

#ifdef PRISM_LINEAR_STEPS
// optics::lookup::HIT_TOLERANCE
const HIT_TOLERANCE: f32 = 0.03;

// Where a bracket's refinement ended.
struct Refined {
    // Whether the bracket held a surface (false: a silhouette).
    surface: bool,
    // The texel there shows the background.
    escaped: bool,
    t: f32,
}

// optics::lookup::refine: regula falsi on the bracket xy (in front: t, f) .. zw (behind),
// over the distances of the nearest texels `n` samples.
fn refine(cube: texture_cube<f32>, n: sampler, o: vec3<f32>, dir: vec3<f32>, bracket: vec4<f32>) -> Refined {
    var t_a = bracket.x;
    var f_a = bracket.y;
    var t_b = bracket.z;
    var f_b = bracket.w;
    for (var k = 0u; k < #{PRISM_SECANT_STEPS}u; k++) {
        let t = secant_step(t_a, f_a, t_b, f_b);
        let p = o + t * dir;
        let ft = length(p) - fetch(cube, n, p, dir).a;
        if ft >= 0.0 {
            t_b = t;
            f_b = ft;
        } else {
            t_a = t;
            f_a = ft;
        }
    }
    let t = secant_step(t_a, f_a, t_b, f_b);
    let p = o + t * dir;
    let d = fetch(cube, n, p, dir).a;
    return Refined(abs(length(p) - d) <= HIT_TOLERANCE * min(abs(d), 1e4), is_background(d), t);
}

// optics::lookup::search: the texel the ray from `o` (relative to the probe centre) along
// unit `dir` hits, or escaped. The march and refinement read exact distances through the
// nearest-texel sampler `n` (a filtered distance blends the two sides of a silhouette into a
// surface that is not there, and costs four texels); the hit's colour is filtered through
// `s`. The refinement runs after the march, at most twice, so its cost adds to the linear
// steps' instead of multiplying it.
fn search(cube: texture_cube<f32>, s: sampler, n: sampler, o: vec3<f32>, dir: vec3<f32>) -> Hit {
    let scale = max(length(o), 1e-3);
    var t_a = 0.0;
    var f_a = min(length(o) - fetch(cube, n, o, dir).a, -1e-4);
    // The first two crossings, each (t, f) in front then (t, f) behind.
    var crossings = 0u;
    var first = vec4(0.0);
    var second = vec4(0.0);
    for (var k = 1u; k <= #{PRISM_LINEAR_STEPS}u; k++) {
        let step = f32(k) / f32(#{PRISM_LINEAR_STEPS}u + 1u);
        let t = scale * step / (1.0 - step);
        let p = o + t * dir;
        let fk = length(p) - fetch(cube, n, p, dir).a;
        if fk >= 0.0 && f_a < 0.0 {
            if crossings == 0u {
                first = vec4(t_a, f_a, t, fk);
            } else if crossings == 1u {
                second = vec4(t_a, f_a, t, fk);
            }
            crossings += 1u;
        }
        t_a = t;
        f_a = fk;
    }
    // Beyond the last step the surface the centre sees along `dir` bounds the ray: a hit in
    // front of it, a bracket, or nothing (hidden behind an occluder at the last step, or only
    // background that way).
    var tail = Refined(false, true, 0.0);
    var tail_bracket = vec4(0.0);
    var has_tail_bracket = false;
    if f_a < 0.0 {
        let far = fetch(cube, n, dir, dir).a;
        let b = dot(o, dir);
        let disc = b * b - dot(o, o) + far * far;
        if !is_background(far) && disc >= 0.0 {
            let t = max(-b + sqrt(disc), t_a);
            let p = o + t * dir;
            let d = fetch(cube, n, p, dir).a;
            let ft = length(p) - d;
            if ft < 0.0 {
                tail = Refined(true, is_background(d), t);
            } else {
                has_tail_bracket = true;
                tail_bracket = vec4(t_a, f_a, t, ft);
            }
        }
    }
    // Refine the first crossing, then the second (or the tail's bracket); a bracket that
    // straddles a silhouette is not a hit.
    let brackets = min(crossings, 2u) + select(0u, 1u, has_tail_bracket && crossings < 2u);
    var found = tail;
    var done = false;
    if brackets >= 1u {
        let r = refine(cube, n, o, dir, select(tail_bracket, first, crossings >= 1u));
        if r.surface {
            found = r;
            done = true;
        }
    }
    if brackets >= 2u && !done {
        let r = refine(cube, n, o, dir, select(tail_bracket, second, crossings >= 2u));
        if r.surface {
            found = r;
        }
    }
    if found.escaped {
        return Hit(vec4(0.0), true, 0.0);
    }
    return Hit(fetch(cube, s, o + found.t * dir, dir), false, found.t);
}
#endif

// How a ray's direction changes from one pixel to the next (its derivatives along the screen's
// x and y): the footprint its background is filtered over, as a texture lookup filters over a
// pixel. Zero reads the finest level, which is the CPU twin's lookup (optics::lookup has no
// pixels).
struct Footprint {
    dx: vec3<f32>,
    dy: vec3<f32>,
}

// The footprint of direction `d`. Derivatives are only defined where every pixel of a 2×2
// quad runs the same code: call it before any branch that differs within one primitive.
fn footprint(d: vec3<f32>) -> Footprint {
    let dx = dpdx(d);
    let dy = dpdy(d);
    let minor = min(length(dx), length(dy));
    return Footprint(dx * minor / max(length(dx), 1e-20), dy * minor / max(length(dy), 1e-20));
}

// What a probe's captures show behind everything, in world direction `dir`, filtered over the
// ray's footprint (the sky's mip chain; a sky with one level reads that level).
fn background(probe: Probe, sky: texture_cube<f32>, s: sampler, dir: vec3<f32>, f: Footprint) -> vec3<f32> {
    let m = probe.sky_from_world;
    let sky_dir = lookup_direction(m * dir);
    let from_sky = textureSampleGrad(sky, s, sky_dir, lookup_direction(m * f.dx), lookup_direction(m * f.dy)).rgb
        * probe.sky.rgb;
    return select(probe.clear.rgb, from_sky, probe.sky.w > 0.5);
}
