// Exit surfaces in the mesh's local space: where a ray travelling inside the object leaves
// it, and the outward normal there. CPU twins: src/optics/exit.rs (`SphereInterior`,
// `BoxInterior`; the mesh model is `lookup::search` in the object's own distance map).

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
