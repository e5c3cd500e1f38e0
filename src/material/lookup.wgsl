// Cubemap lookups along a ray: the distance search of a probe cubemap (alpha = distance from
// the probe centre) and the background of rays that escape. CPU twin: src/optics/lookup.rs
// (`search`, step for step); keep them in step.
//
// Shader definitions: PRISM_LINEAR_STEPS and PRISM_SECANT_STEPS (set with PRISM_SEARCH, and
// for a mesh exit) make `march` and `radiance_found` available.

#define_import_path bevy_prism::lookup

#import bevy_prism::optics::lookup_direction

// One row of the probe table (material::ProbeRow).
struct Probe {
    centre: vec4<f32>,
    // rgb: skybox texel -> cubemap texel factor; w: 1 with a skybox.
    sky: vec4<f32>,
    clear: vec4<f32>,
    sky_from_world: mat3x3<f32>,
    // The object at the probe, for other materials' rays that meet it (neighbour.wgsl): its
    // transforms, shape (sphere: a = centre, radius; box: a = centre, b = half extents) and
    // optics (x: n_d, y: reflectance, z: base colour blend).
    object_from_world: mat4x4<f32>,
    world_from_object: mat4x4<f32>,
    object_a: vec4<f32>,
    object_b: vec4<f32>,
    object_optics: vec4<f32>,
    object_tint: vec4<f32>,
    object_base: vec4<f32>,
    object_absorption: vec4<f32>,
}

// optics::lookup::SEARCH_MIN_THROUGHPUT: rays carrying less of the pixel's light read by
// direction.
const SEARCH_MIN_THROUGHPUT: f32 = 0.15;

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

#ifdef PRISM_LINEAR_STEPS
// optics::lookup::HIT_TOLERANCE
const HIT_TOLERANCE: f32 = 0.03;

// Where the search of a ray ended: the ray parameter of its hit, or escaped.
struct Found {
    escaped: bool,
    t: f32,
}

// The search's states; each turn of its loop reads one nearest texel.
const START: u32 = 0u;
const MARCH: u32 = 1u;
const REFINE: u32 = 2u;
const TAIL_FAR: u32 = 3u;
const TAIL: u32 = 4u;
const DONE: u32 = 5u;

// optics::lookup::search, without the colour: where the ray from `o` (relative to the probe
// centre) along unit `dir` hits, or escaped; a ray that is not `needed` reads nothing. The
// march and refinement read exact distances through the nearest-texel sampler `n` (a filtered
// distance blends the two sides of a silhouette into a surface that is not there).
//
// Same texels, same arithmetic, same answer as the CPU twin, step for step: at most two
// brackets are refined (the first crossing, then the second or the bracket past the last
// step), each as soon as the march reaches it, and the search stops at its first hit (before
// 2026-12-16 it marched every step, then refined: the same answer). Written as one loop with one texel read per turn, because a SIMD
// lane that has its answer leaves a loop, and the loop ends when its group's lanes have all
// left: software rasterisers (llvmpipe) run both sides of every `if` for every lane, so a
// search written as straight code costs every step of it on every pixel, even one whose
// throughput needs none. Every turn advances the march, the refinement or the tail, so the
// loop ends after at most 1 + linear + 2 (secant + 1) + 2 turns.
fn march(cube: texture_cube<f32>, n: sampler, o: vec3<f32>, dir: vec3<f32>, needed: bool) -> Found {
    let scale = max(length(o), 1e-3);
    var state = select(DONE, START, needed);
    var found = Found(true, 0.0);
    // The march: its step, and the last point (t, f) it reached.
    var k = 1u;
    var t_a = 0.0;
    var f_a = 0.0;
    var open_a = false;
    var crossings = 0u;
    // The bracket being refined ((t, f) in front, then behind) and whether its front texel is
    // background, its secant step, how many brackets were refined, and whether the march goes
    // on if this one is a silhouette.
    var bracket = vec4(0.0);
    var open = false;
    var j = 0u;
    var refined = 0u;
    var resume = true;
    var tail_t = 0.0;
    loop {
        if state == DONE {
            break;
        }
        var t = 0.0;
        if state == MARCH {
            let step = f32(k) / f32(#{PRISM_LINEAR_STEPS}u + 1u);
            t = scale * step / (1.0 - step);
        } else if state == REFINE {
            // Halving while the front sees the background (optics::lookup::refine).
            t = select(secant_step(bracket.x, bracket.y, bracket.z, bracket.w), 0.5 * (bracket.x + bracket.z), open);
        } else if state == TAIL {
            t = tail_t;
        }
        // TAIL_FAR reads the surface the centre sees along `dir`.
        let p = select(o + t * dir, dir, state == TAIL_FAR);
        let d = fetch(cube, n, p, dir).a;
        let ft = length(p) - d;
        var to_tail = false;
        if state == START {
            // Start in front of the stored surface (the object's own point, excluded from its
            // probe).
            f_a = min(ft, -1e-4);
            open_a = is_background(d);
            state = MARCH;
            to_tail = true;
        } else if state == MARCH {
            if ft >= 0.0 && f_a < 0.0 && crossings < 2u {
                crossings += 1u;
                bracket = vec4(t_a, f_a, t, ft);
                open = open_a;
                j = 0u;
                resume = true;
                state = REFINE;
            }
            t_a = t;
            f_a = ft;
            open_a = is_background(d);
            k += 1u;
            to_tail = state == MARCH;
        } else if state == REFINE {
            if j < #{PRISM_SECANT_STEPS}u {
                if ft >= 0.0 {
                    bracket = vec4(bracket.xy, t, ft);
                } else {
                    bracket = vec4(t, ft, bracket.zw);
                    open = is_background(d);
                }
                j += 1u;
            } else {
                refined += 1u;
                if abs(ft) <= HIT_TOLERANCE * min(abs(d), 1e4) {
                    found = Found(is_background(d), t);
                    state = DONE;
                } else if resume {
                    // A silhouette: the march goes on to the next crossing.
                    state = MARCH;
                    to_tail = true;
                } else {
                    state = DONE;
                }
            }
        } else if state == TAIL_FAR {
            let b = dot(o, dir);
            let disc = b * b - dot(o, o) + d * d;
            state = DONE;
            if !is_background(d) && disc >= 0.0 {
                tail_t = max(-b + sqrt(disc), t_a);
                state = TAIL;
            }
        } else if state == TAIL {
            state = DONE;
            if ft < 0.0 {
                found = Found(is_background(d), t);
            } else if crossings < 2u && refined < 2u {
                bracket = vec4(t_a, f_a, t, ft);
                open = open_a;
                j = 0u;
                resume = false;
                state = REFINE;
            }
        }
        // Past the last step the surface the centre sees along `dir` bounds the ray (nothing
        // if the last step is still behind an occluder, or only background lies that way).
        if to_tail && k > #{PRISM_LINEAR_STEPS}u {
            state = select(DONE, TAIL_FAR, f_a < 0.0);
        }
    }
    return found;
}

// The radiance the `march` from `o` (relative to `probe`'s centre) along unit world `dir`
// found (optics::lookup::lookup): `probe`'s background where the ray escaped, else the texel
// it hit through the filtering sampler `s`, or the texel along `dir` itself where it did not
// search (`searched` false). Both kinds read their colour at one site.
fn radiance_found(probe: Probe, cube: texture_cube<f32>, sky: texture_cube<f32>, s: sampler, o: vec3<f32>, dir: vec3<f32>, found: Found, searched: bool, f: Footprint) -> vec3<f32> {
    if searched && found.escaped {
        return background(probe, sky, s, dir, f);
    }
    let at = select(dir, o + found.t * dir, searched);
    return fetch(cube, s, at, dir).rgb;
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
