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

// optics::lookup::towards: the direction from the probe centre to `p`, or `dir` where `p` is
// the centre.
fn towards(p: vec3<f32>, dir: vec3<f32>) -> vec3<f32> {
    return select(dir, p, dot(p, p) > 1e-12);
}

// The filtered texel (rgb radiance, a distance) at `p` relative to the probe centre, or
// along `dir` where `p` is the centre.
fn fetch(cube: texture_cube<f32>, s: sampler, p: vec3<f32>, dir: vec3<f32>) -> vec4<f32> {
    return textureSampleLevel(cube, s, lookup_direction(towards(p, dir)), 0.0);
}

// Where the line through (t_a, f_a) and (t_b, f_b) crosses zero.
fn secant_step(t_a: f32, f_a: f32, t_b: f32, f_b: f32) -> f32 {
    let df = f_b - f_a;
    return select(t_b, t_a - f_a * (t_b - t_a) / df, df > 0.0);
}

#ifdef PRISM_LINEAR_STEPS
// optics::lookup::HIT_TOLERANCE, MAX_JUMP_RATIO and EXTENSION_FACTOR
const HIT_TOLERANCE: f32 = 0.03;
const MAX_JUMP_RATIO: f32 = 2.0;
const EXTENSION_FACTOR: f32 = 2.0;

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
// optics::lookup::crossing_holds_a_surface: the texels outside a refined crossing's two.
const CHECK_FRONT: u32 = 6u;
const CHECK_BACK: u32 = 7u;

// optics::lookup::texel_centre: the direction of the centre of the texel `q` reads in a cube
// of `n`² faces, snapped on the face's plane (symmetric in each axis: world and lookup space
// give the same texel).
fn texel_centre(q: vec3<f32>, n: f32) -> vec3<f32> {
    let a = abs(q);
    var major = vec3(0.0, 0.0, 1.0);
    if a.x >= a.y && a.x >= a.z {
        major = vec3(1.0, 0.0, 0.0);
    } else if a.y >= a.z {
        major = vec3(0.0, 1.0, 0.0);
    }
    let c = q / dot(a, major);
    let snapped = (clamp(floor((c + 1.0) * 0.5 * n), vec3(0.0), vec3(n - 1.0)) + 0.5) * 2.0 / n - 1.0;
    return select(snapped, sign(c), major > vec3(0.5));
}

// optics::lookup::search, without the colour: where the ray from `o` (relative to the probe
// centre) along unit `dir` hits, or escaped; a ray that is not `needed` reads nothing. The
// march and refinement read exact distances through the nearest-texel sampler `n` (a filtered
// distance blends the two sides of a silhouette into a surface that is not there).
//
// Same texels, same arithmetic, same answer as the CPU twin, step for step: at most two
// brackets are refined (the first crossing, then the second or the bracket past the last
// step), each as soon as the march reaches it, and the search stops at its first hit; past
// the last linear step one more step (EXTENSION_FACTOR times the last) before the tail; a
// refinement that ends farther than HIT_TOLERANCE from both texels reads the texel beyond
// each (CHECK_FRONT, CHECK_BACK) to tell a grazing surface from a silhouette. Written as one
// loop with one texel read per turn, because a SIMD lane that has its answer leaves a loop,
// and the loop ends when its group's lanes have all left: software rasterisers (llvmpipe) run
// both sides of every `if` for every lane, so a search written as straight code costs every
// step of it on every pixel, even one whose throughput needs none. Every turn advances the
// march, the refinement, the check or the tail, so the loop ends after at most
// 1 + linear + 2 + 2 (secant + 1 + 2) + 1 turns.
fn march(cube: texture_cube<f32>, n: sampler, o: vec3<f32>, dir: vec3<f32>, needed: bool) -> Found {
    let scale = max(length(o), 1e-3);
    let size = f32(textureDimensions(cube).x);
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
    var far_d = 0.0;
    // The check of a refined crossing: its last step's t, the two texels' distances and
    // directions (in front, behind), and the distance beyond the front one.
    var hit_t = 0.0;
    var d_f = 0.0;
    var d_b = 0.0;
    var c_f = vec3(0.0);
    var c_b = vec3(0.0);
    var d_ff = 0.0;
    loop {
        if state == DONE {
            break;
        }
        var t = 0.0;
        if state == MARCH {
            if k > #{PRISM_LINEAR_STEPS}u {
                t = EXTENSION_FACTOR * t_a;
            } else {
                let step = f32(k) / f32(#{PRISM_LINEAR_STEPS}u + 1u);
                t = scale * step / (1.0 - step);
            }
        } else if state == REFINE {
            // Halving while the front sees the background (optics::lookup::refine).
            t = select(secant_step(bracket.x, bracket.y, bracket.z, bracket.w), 0.5 * (bracket.x + bracket.z), open);
        } else if state == TAIL {
            t = tail_t;
        }
        // TAIL_FAR reads the surface the centre sees along `dir`; the checks the texels
        // beyond the crossing's.
        var p = o + t * dir;
        if state == TAIL_FAR {
            p = dir;
        } else if state == CHECK_FRONT {
            p = 2.0 * c_f - c_b;
        } else if state == CHECK_BACK {
            p = 2.0 * c_b - c_f;
        }
        let d = fetch(cube, n, p, dir).a;
        let ft = length(p) - d;
        var to_tail = false;
        var silhouette = false;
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
                // The bracket with this step in it: in front, then behind.
                let ends = select(vec4(t, ft, bracket.zw), vec4(bracket.xy, t, ft), ft >= 0.0);
                let p_f = o + ends.x * dir;
                let p_b = o + ends.z * dir;
                d_f = length(p_f) - ends.y;
                d_b = length(p_b) - ends.w;
                if abs(ft) <= HIT_TOLERANCE * min(abs(d), 1e4) {
                    found = Found(is_background(d), t);
                    state = DONE;
                } else if is_background(d) || is_background(d_f) || is_background(d_b) {
                    silhouette = true;
                } else {
                    // The two texels, found 0.5 % of a texel beyond each end (away from the
                    // other): a converged bracket's ends lie within rounding of their edge.
                    hit_t = t;
                    let u_f = normalize(towards(p_f, dir));
                    let u_b = normalize(towards(p_b, dir));
                    let apart = u_b - u_f;
                    let w = select(vec3(0.0), apart * (0.01 / size) / length(apart), dot(apart, apart) > 0.0);
                    c_f = texel_centre(u_f - w, size);
                    c_b = texel_centre(u_b + w, size);
                    state = CHECK_FRONT;
                }
            }
        } else if state == CHECK_FRONT {
            d_ff = d;
            state = CHECK_BACK;
        } else if state == CHECK_BACK {
            let front_open = is_background(d_ff);
            let back_open = is_background(d);
            var slope = min(d_ff - d_f, d_b - d);
            if front_open {
                slope = d_b - d;
            } else if back_open {
                slope = d_ff - d_f;
            }
            if !(front_open && back_open) && d_f - d_b <= MAX_JUMP_RATIO * slope {
                found = Found(false, hit_t);
                state = DONE;
            } else {
                silhouette = true;
            }
        } else if state == TAIL_FAR {
            far_d = d;
            state = DONE;
            if !is_background(d) {
                // One more step before the tail.
                state = MARCH;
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
        if silhouette {
            if resume {
                // A silhouette: the march goes on to the next crossing.
                state = MARCH;
                to_tail = true;
            } else {
                state = DONE;
            }
        }
        // Past the last linear step the ray goes on only while in front: one more step (once
        // the distance along `dir` is read), then the surface the centre sees along `dir`
        // bounds it (nothing if only background lies that way).
        if to_tail && k > #{PRISM_LINEAR_STEPS}u {
            if f_a >= 0.0 {
                state = DONE;
            } else if k == #{PRISM_LINEAR_STEPS}u + 1u {
                state = TAIL_FAR;
            } else {
                let b = dot(o, dir);
                let disc = b * b - dot(o, o) + far_d * far_d;
                state = DONE;
                if disc >= 0.0 {
                    tail_t = max(-b + sqrt(disc), t_a);
                    state = TAIL;
                }
            }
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
    // The GGX α of the lobe the ray stands for on a rough material (optics::rough; 0: one
    // sharp ray). Read only by the rough variant, which reads a prefiltered cubemap.
    alpha: f32,
}

// The footprint of direction `d`. Derivatives are only defined where every pixel of a 2×2
// quad runs the same code: call it before any branch that differs within one primitive.
fn footprint(d: vec3<f32>) -> Footprint {
    let dx = dpdx(d);
    let dy = dpdy(d);
    let minor = min(length(dx), length(dy));
    return Footprint(dx * minor / max(length(dx), 1e-20), dy * minor / max(length(dy), 1e-20), 0.0);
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
