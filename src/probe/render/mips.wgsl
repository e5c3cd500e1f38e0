// A probe cubemap's mip chain, each level from the one above (mips.rs): `downsample`, each
// texel the mean of the 2×2 it covers, all six faces at once (array layers); `sphere_mean`
// for the last level.

@group(0) @binding(0) var above: texture_2d_array<f32>;
@group(0) @binding(1) var level: texture_storage_2d_array<rgba16float, write>;

@compute @workgroup_size(8, 8, 1)
fn downsample(@builtin(global_invocation_id) id: vec3<u32>) {
    let size = textureDimensions(level);
    if id.x >= size.x || id.y >= size.y {
        return;
    }
    let p = vec2<i32>(id.xy) * 2;
    let face = i32(id.z);
    let sum = textureLoad(above, p, face, 0) + textureLoad(above, p + vec2(1, 0), face, 0)
        + textureLoad(above, p + vec2(0, 1), face, 0) + textureLoad(above, p + vec2(1, 1), face, 0);
    textureStore(level, vec2<i32>(id.xy), face, 0.25 * sum);
}

// The last level (1 × 1 per face, from the 2 × 2 above): the mean over all six faces, written
// into every face, so that one texel read in any direction is the environment's mean
// (refractive.wgsl's `environment_mean`). One invocation.
@compute @workgroup_size(1, 1, 1)
fn sphere_mean() {
    var sum = vec4(0.0);
    for (var face = 0; face < 6; face++) {
        for (var i = 0; i < 4; i++) {
            sum += textureLoad(above, vec2(i % 2, i / 2), face, 0);
        }
    }
    for (var face = 0; face < 6; face++) {
        textureStore(level, vec2(0, 0), face, sum / 24.0);
    }
}
