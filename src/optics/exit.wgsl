// Exit surfaces in the mesh's local space: where a ray travelling inside the object leaves
// it, and the outward normal there. CPU twins: src/optics/exit.rs (`SphereInterior`,
// `BoxInterior`) and src/optics/exit_map.rs (`LayeredExitMap`, the mesh model).

#define_import_path bevy_prism::exit

struct Exit {
    t: f32,
    normal: vec3<f32>,
    ok: bool,
}

// optics::exit::SphereInterior::exit
fn sphere_exit(o: vec3<f32>, d: vec3<f32>, centre: vec3<f32>, radius: f32) -> Exit {
    let oc = o - centre;
    let b = dot(oc, d);
    let disc = b * b - dot(oc, oc) + radius * radius;
    if disc < 0.0 || radius <= 0.0 {
        return Exit(0.0, vec3(0.0), false);
    }
    let t = max(-b + sqrt(disc), 0.0);
    let n = oc + t * d;
    let len = length(n);
    return Exit(t, select(d, n / len, len > 1e-12), true);
}

// optics::exit::BoxInterior::exit (in the box's own frame)
fn box_exit(o: vec3<f32>, d: vec3<f32>, centre: vec3<f32>, half: vec3<f32>) -> Exit {
    let lo = o - centre;
    let s = sign(d);
    let safe = select(vec3(1e-12), d, abs(d) > vec3(1e-12));
    let t = select(vec3(1e30), (half * s - lo) / safe, abs(d) > vec3(1e-12));
    var best = t.x;
    var n = vec3(s.x, 0.0, 0.0);
    if t.y < best {
        best = t.y;
        n = vec3(0.0, s.y, 0.0);
    }
    if t.z < best {
        best = t.z;
        n = vec3(0.0, 0.0, s.z);
    }
    return Exit(max(best, 0.0), n, best < 1e29 && min(half.x, min(half.y, half.z)) > 0.0);
}

// optics::exit_map::MARCH_STEPS, BISECTIONS; LAYERS is 4, one rgba texel of distances.
const EXIT_MAP_STEPS: u32 = 16u;
const EXIT_MAP_BISECTIONS: u32 = 4u;

// optics::exit_map::LayeredExitMap::texel (cubemap::face_uv): column, row and face of the
// direction of `p` in a map `size` texels wide.
fn exit_map_texel(p: vec3<f32>, size: i32) -> vec3<i32> {
    let d = vec3(p.x, p.y, -p.z);
    let a = abs(d);
    var face = select(5, 4, d.z > 0.0);
    var ma = a.z;
    var sc = select(-d.x, d.x, d.z > 0.0);
    var tc = -d.y;
    if a.x >= a.y && a.x >= a.z {
        ma = a.x;
        face = select(1, 0, d.x > 0.0);
        sc = select(d.z, -d.z, d.x > 0.0);
        tc = -d.y;
    } else if a.y >= a.z {
        ma = a.y;
        face = select(3, 2, d.y > 0.0);
        sc = d.x;
        tc = select(-d.z, d.z, d.y > 0.0);
    }
    let uv = 0.5 * (vec2(sc, tc) / ma + 1.0);
    let xy = clamp(vec2<i32>(floor(uv * f32(size))), vec2(0), vec2(size - 1));
    return vec3(xy, face);
}

// optics::exit_map::LayeredExitMap::classify: the texel of `p` (relative to the map's
// centre), its signed distances, how many of them lie nearer than |p|, and whether `p` is
// inside.
struct Classified {
    texel: vec3<i32>,
    distances: vec4<f32>,
    nearer: i32,
    inside: bool,
}

fn exit_map_classify(map: texture_2d_array<f32>, p: vec3<f32>) -> Classified {
    let texel = exit_map_texel(p, i32(textureDimensions(map).x));
    let d = textureLoad(map, texel.xy, texel.z, 0);
    // Sorted by |distance|, unused layers at 65504: the nearer ones are a prefix.
    let below = select(vec4(0.0), vec4(1.0), abs(d) < vec4(length(p)));
    let nearer = i32(dot(below, vec4(1.0)));
    let last = select(select(select(d.x, d.y, nearer >= 2), d.z, nearer >= 3), d.w, nearer >= 4);
    // With no crossing nearer, inside if the first one is left (none at all: outside).
    let first_left = d.x >= 0.0 && d.x < 32752.0;
    let inside = select(last < 0.0, first_left, nearer == 0);
    return Classified(texel, d, nearer, inside);
}

// A crossing that may be the exit: its texel, layer, distance from the centre, and how far
// that is from the exit's.
struct Candidate {
    texel: vec3<i32>,
    k: i32,
    rho: f32,
    miss: f32,
}

// `best`, or one of the two crossings that bound the interval of `at`, whichever lies nearest
// distance `r` (the earlier one on ties, as the CPU twin).
fn exit_map_nearer(best: Candidate, at: Classified, r: f32) -> Candidate {
    var out = best;
    let x = at.distances;
    for (var j = -1; j <= 0; j++) {
        let k = at.nearer + j;
        let rho = abs(select(select(select(x.x, x.y, k >= 1), x.z, k >= 2), x.w, k >= 3));
        let miss = abs(rho - r);
        if k >= 0 && k <= 3 && rho < 32752.0 && miss < out.miss {
            out = Candidate(at.texel, k, rho, miss);
        }
    }
    return out;
}

// optics::exit_map::LayeredExitMap::exit: the ray from `o` (relative to the map's centre)
// along unit `d`, inside the sphere of `radius` that holds the mesh.
fn exit_map_exit(map: texture_2d_array<f32>, o: vec3<f32>, d: vec3<f32>, radius: f32) -> Exit {
    let b = dot(o, d);
    let c = dot(o, o);
    let disc = b * b - c + radius * radius;
    let t_max = -b + sqrt(max(disc, 0.0));
    var lo = 0.0;
    var hi = -1.0;
    if disc >= 0.0 && t_max > 0.0 {
        let step = t_max / f32(EXIT_MAP_STEPS);
        for (var i = 1u; i <= EXIT_MAP_STEPS; i++) {
            let t = step * f32(i);
            if !exit_map_classify(map, o + t * d).inside {
                hi = t;
                break;
            }
            lo = t;
        }
    }
    if !(hi >= 0.0) {
        return Exit(0.0, vec3(0.0), false);
    }
    for (var k = 0u; k < EXIT_MAP_BISECTIONS; k++) {
        let mid = 0.5 * (lo + hi);
        if exit_map_classify(map, o + mid * d).inside {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    // The crossing passed: of those that bound the interval of either end of the bracket,
    // the one nearest the exit's distance from the centre (a ray can leave through a surface
    // the centre sees edge-on, where only the texel changes).
    let p_lo = o + lo * d;
    let p = o + hi * d;
    let r = 0.5 * (length(p_lo) + length(p));
    var best = Candidate(vec3(0), -1, 65504.0, 3.0e38);
    best = exit_map_nearer(best, exit_map_classify(map, p), r);
    best = exit_map_nearer(best, exit_map_classify(map, p_lo), r);
    if best.k < 0 {
        // None there (the centre itself is outside along this direction).
        let len = length(p);
        return Exit(hi, select(d, p / len, len > 1e-12), true);
    }
    // Where the ray meets the sphere of the crossing's distance, on the way it is going
    // (away from the centre or towards it).
    let rho = best.rho;
    let disc_rho = b * b - c + rho * rho;
    let inward = dot(p, d) < 0.0;
    let root = -b + select(1.0, -1.0, inward) * sqrt(max(disc_rho, 0.0));
    let t = select(hi, clamp(root, lo, hi), disc_rho >= 0.0);
    let n = textureLoad(map, best.texel.xy, best.texel.z + 6 * (best.k + 1), 0).xyz;
    let len = length(n);
    return Exit(t, select(d, n / len, len > 0.1), true);
}
