// The exit map's material: each face of an object's distance-and-normal cubemap stores the
// outward normal (local space: the object is captured with no transform) in rgb; the distance
// pass of its capture views adds the distance in alpha.

#import bevy_pbr::forward_io::VertexOutput

@fragment
fn fragment(in: VertexOutput) -> @location(0) vec4<f32> {
    let n = in.world_normal;
    let len = length(n);
    return vec4(select(vec3(0.0), n / len, len > 1e-12), 1.0);
}
