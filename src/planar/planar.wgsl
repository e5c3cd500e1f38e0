// Planar reflections: where a flat mirror's point lands in the mirrored view of the camera that
// sees it. CPU twin: src/planar/mod.rs (`PlanarRow::screen_uv`, `same_eye`). Keep them in step.

#define_import_path bevy_prism::planar

// One row of the planar table, as `PlanarRow` in src/planar/mod.rs.
struct PlanarRow {
    // The planar view's clip space from world space.
    clip_from_world: mat4x4<f32>,
    // xyz: the world position of the camera the view mirrors; w: 1 when the view rendered
    // this frame.
    eye: vec4<f32>,
    // xy: the view's share of the array texture's extent; z: its layer; w: how far (world
    // units) a point may be from the mirror's plane and still read the view.
    extent: vec4<f32>,
    // The mirror's plane: xyz its unit normal (out of the mirror), w -normal·point.
    plane: vec4<f32>,
}

// Whether the camera drawing this fragment (at `eye`) is the one `row` mirrors.
fn same_eye(row: PlanarRow, eye: vec3<f32>) -> bool {
    let tolerance = 1e-4 * (1.0 + max(max(abs(eye.x), abs(eye.y)), abs(eye.z)));
    return row.eye.w > 0.5 && all(abs(row.eye.xyz - eye) <= vec3(tolerance));
}

// Whether a fragment at `p` with geometric normal `normal` is part of the reflecting face (not
// a slab's edge, nor its other face).
fn on_plane(row: PlanarRow, p: vec3<f32>, normal: vec3<f32>) -> bool {
    return abs(dot(row.plane.xyz, p) + row.plane.w) <= row.extent.w && dot(normal, row.plane.xyz) >= 0.99;
}

// The texture coordinate of world point `p` in the row's view (`xy`), and 1 in `z` where `p`
// lies inside that view (0 outside: the caller reads the cubemap instead).
fn screen_uv(row: PlanarRow, p: vec3<f32>) -> vec3<f32> {
    let clip = row.clip_from_world * vec4(p, 1.0);
    if clip.w <= 0.0 {
        return vec3(0.0);
    }
    let ndc = clip.xy / clip.w;
    let inside = all(abs(ndc) <= vec2(1.0));
    let uv = vec2(ndc.x * 0.5 + 0.5, 0.5 - ndc.y * 0.5) * row.extent.xy;
    return vec3(uv, select(0.0, 1.0, inside));
}
