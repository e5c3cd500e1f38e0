// The distance pass of a capture view: writes the face image, the view's colour with the
// radial distance from the probe centre to the surface each texel sees in alpha, or
// BACKGROUND where only the background was seen. Twin: `probe::render::distance` docs.

#import bevy_core_pipeline::fullscreen_vertex_shader::FullscreenVertexOutput

struct CaptureDistance {
    near: f32,
}

@group(0) @binding(0) var depth: texture_depth_2d;
@group(0) @binding(1) var<uniform> capture: CaptureDistance;
@group(0) @binding(2) var colour: texture_2d<f32>;

// cubemap::BACKGROUND_DISTANCE: the largest finite half float.
const BACKGROUND: f32 = 65504.0;

@fragment
fn fragment(in: FullscreenVertexOutput) -> @location(0) vec4<f32> {
    let texel = vec2<i32>(in.position.xy);
    let rgb = textureLoad(colour, texel, 0).rgb;
    let z = textureLoad(depth, texel, 0);
    // Infinite reverse-Z (Bevy's perspective): depth = near / view-space distance along the
    // view axis; 0 where nothing was drawn.
    if z <= 0.0 {
        return vec4(rgb, BACKGROUND);
    }
    // A 90° face: the ray through NDC (x, y) is (x, y, 1) in view space.
    let ndc = in.uv * 2.0 - 1.0;
    let distance = capture.near / z * sqrt(1.0 + dot(ndc, ndc));
    return vec4(rgb, min(distance, BACKGROUND));
}
