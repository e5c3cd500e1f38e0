//! Cubemap conventions, in one place: face order, lookup direction, face coordinates, the
//! orientation of the camera that renders each face, and the texel format of probe cubemaps.
//!
//! Bevy's world is right-handed; cube maps are left-handed. Bevy's shaders flip Z when they
//! sample a cube (`environment_map.wgsl`, `skybox.wgsl`), and so does everything in this crate:
//! the *lookup* direction of a world direction `d` is `(d.x, d.y, −d.z)` ([`lookup_direction`]).
//! Faces are numbered in the order +X, −X, +Y, −Y, +Z, −Z of the lookup direction (Bevy's
//! [`CUBE_MAP_FACES`], the layer order of a cube texture), and texel `(u, v)` of a face follows
//! the Vulkan/WebGPU cube selection rules ([`face_uv`], [`face_direction`]).
//!
//! A probe renders face `i` with a 90° camera looking along `CUBE_MAP_FACES[i].target` with up
//! `CUBE_MAP_FACES[i].up` ([`face_rotation`]): then the lookup lands exactly on the texel that
//! camera rendered.

use bevy::camera::primitives::CUBE_MAP_FACES;
use bevy::math::{Quat, Vec3};
use bevy::render::render_resource::TextureFormat;
use bevy::transform::components::Transform;

/// Texel format of face images and probe cubemaps: half-float HDR, filterable everywhere.
pub const FORMAT: TextureFormat = TextureFormat::Rgba16Float;

/// A render target of `layers` layers in [`FORMAT`] that can also be sampled and copied from
/// and to: a capture face, a planar view.
pub(crate) fn view_target(width: u32, height: u32, layers: u32) -> bevy::image::Image {
    use bevy::render::render_resource::{Extent3d, TextureDimension, TextureUsages};
    let mut image = bevy::image::Image::new_uninit(
        Extent3d { width, height, depth_or_array_layers: layers },
        TextureDimension::D2,
        FORMAT,
        bevy::asset::RenderAssetUsages::default(),
    );
    image.texture_descriptor.usage = TextureUsages::TEXTURE_BINDING
        | TextureUsages::COPY_SRC
        | TextureUsages::COPY_DST
        | TextureUsages::RENDER_ATTACHMENT;
    image
}

/// Distance stored in a probe cubemap's alpha channel where a texel saw only the background:
/// the largest finite half float (not infinity, so that bilinear filtering stays finite).
pub const BACKGROUND_DISTANCE: f32 = 65504.0;

/// Whether a (possibly filtered) stored distance means "background": anything beyond half of
/// [`BACKGROUND_DISTANCE`] (filtering a surface texel with a background texel lands above it).
pub fn is_background(distance: f32) -> bool {
    !(distance < 0.5 * BACKGROUND_DISTANCE)
}

/// The mip levels below a `size`² face of texels `T` (RGB, RGBA): each texel the mean of the
/// 2×2 above it, down to 1² (level sizes halve rounding down, as wgpu's do, so an odd size's
/// last row and column are left out of the level below).
pub fn mip_levels<T>(face: &[T], size: u32) -> Vec<(u32, Vec<T>)>
where
    T: Copy + core::ops::Add<Output = T> + core::ops::Mul<f32, Output = T>,
{
    let mut levels: Vec<(u32, Vec<T>)> = Vec::new();
    let mut n = size as usize;
    while n > 1 {
        let m = (n / 2).max(1);
        let above = levels.last().map_or(face, |(_, level)| level.as_slice());
        let at = |x: usize, y: usize| above[y * n + x];
        let level: Vec<T> = (0..m * m)
            .map(|i| {
                let (x, y) = (2 * (i % m), 2 * (i / m));
                (at(x, y) + at(x + 1, y) + at(x, y + 1) + at(x + 1, y + 1)) * 0.25
            })
            .collect();
        levels.push((m as u32, level));
        n = m;
    }
    levels
}

/// An image's asset path for logs, or its id when it has none.
pub(crate) fn image_name(handle: &bevy::asset::Handle<bevy::image::Image>) -> String {
    handle.path().map_or_else(|| format!("{:?}", handle.id()), |p| p.to_string())
}

/// Names of the faces in layer order, for logs.
pub const FACE_NAMES: [&str; 6] = ["+X", "-X", "+Y", "-Y", "+Z", "-Z"];

/// The direction a cube texture is sampled with to see world direction `world_dir` (Z flipped).
pub fn lookup_direction(world_dir: Vec3) -> Vec3 {
    Vec3::new(world_dir.x, world_dir.y, -world_dir.z)
}

/// Which face (0..6 in layer order) and which `(u, v)` in `[0, 1]²` (u to the right, v
/// downwards: texel rows top to bottom) a world direction samples.
pub fn face_uv(world_dir: Vec3) -> (usize, f32, f32) {
    let d = lookup_direction(world_dir);
    let a = d.abs();
    let (face, ma, sc, tc) = if a.x >= a.y && a.x >= a.z {
        if d.x > 0.0 { (0, a.x, -d.z, -d.y) } else { (1, a.x, d.z, -d.y) }
    } else if a.y >= a.z {
        if d.y > 0.0 { (2, a.y, d.x, d.z) } else { (3, a.y, d.x, -d.z) }
    } else if d.z > 0.0 {
        (4, a.z, d.x, -d.y)
    } else {
        (5, a.z, -d.x, -d.y)
    };
    (face, 0.5 * (sc / ma + 1.0), 0.5 * (tc / ma + 1.0))
}

/// Inverse of [`face_uv`]: the (unnormalised) world direction through `(u, v)` of `face`.
pub fn face_direction(face: usize, u: f32, v: f32) -> Vec3 {
    let sc = 2.0 * u - 1.0;
    let tc = 2.0 * v - 1.0;
    let d = match face {
        0 => Vec3::new(1.0, -tc, -sc),
        1 => Vec3::new(-1.0, -tc, sc),
        2 => Vec3::new(sc, 1.0, tc),
        3 => Vec3::new(sc, -1.0, -tc),
        4 => Vec3::new(sc, -tc, 1.0),
        _ => Vec3::new(-sc, -tc, -1.0),
    };
    lookup_direction(d)
}

/// World rotation of the camera that renders `face`.
pub fn face_rotation(face: usize) -> Quat {
    let f = &CUBE_MAP_FACES[face];
    Transform::IDENTITY.looking_at(f.target, f.up).rotation
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faces_round_trip() {
        let dirs = [Vec3::X, Vec3::NEG_X, Vec3::Y, Vec3::NEG_Y, Vec3::NEG_Z, Vec3::Z];
        for (face, d) in dirs.iter().enumerate() {
            let (f, u, v) = face_uv(*d);
            assert_eq!(f, face, "{d}");
            assert!((u - 0.5).abs() < 1e-6 && (v - 0.5).abs() < 1e-6);
        }
        for face in 0..6 {
            for (u, v) in [(0.1, 0.2), (0.9, 0.4), (0.5, 0.95)] {
                let (f, u2, v2) = face_uv(face_direction(face, u, v));
                assert_eq!(f, face);
                assert!((u - u2).abs() < 1e-5 && (v - v2).abs() < 1e-5);
            }
        }
        // The top rows of the side faces look up.
        assert!(face_direction(0, 0.5, 0.0).y > 0.0);
        assert!(face_direction(4, 0.5, 0.0).y > 0.0);
    }

    #[test]
    fn face_cameras_look_where_the_lookup_lands() {
        for face in 0..6 {
            let forward = face_rotation(face) * Vec3::NEG_Z;
            let centre = face_direction(face, 0.5, 0.5).normalize();
            assert!(forward.abs_diff_eq(centre, 1e-5), "face {face}: {forward} vs {centre}");
        }
    }
}
