//! Skyboxes from equirectangular (latitude–longitude) HDR images.
//!
//! [`equirect_to_cubemap`] resamples an equirectangular image (for example an `.exr` or `.hdr`
//! loaded by Bevy's image loaders, which produce `Rgba32Float`) into a 6-layer `Rgba16Float`
//! cube image on the CPU, bilinearly, once per image: a 512×256 HDRI into 256² faces takes a
//! few milliseconds and costs nothing per frame. The cubemap works as Bevy's `Skybox`, as a
//! probe background and as an environment map.
//!
//! Mapping (the convention of most HDRI tools): the image centre looks along −Z (Bevy's
//! forward), `u` grows towards +X, the top row is straight up:
//! `u = 1/2 + atan2(d.x, −d.z)/2π`, `v = arccos(d.y)/π`.
//!
//! Negative and non-finite texels (resized HDRIs often have a few negative ones) are clamped to
//! 0 and counted; the count is reported once per conversion, since a negative texel that
//! reaches a shader or a probe feedback loop becomes black speckles.
//!
//! [`EquirectSkybox`] on a camera does the loading, conversion and `Skybox` insertion; change
//! its `image` to switch skies at runtime (probes with the default background pick up the new
//! sky on the next frame). A missing or corrupt file logs an error naming the path and leaves
//! the camera's current sky (or clear colour) in place.

use core::f32::consts::PI;

use bevy::asset::{LoadState, RenderAssetUsages};
use bevy::core_pipeline::Skybox;
use bevy::prelude::*;
use bevy::render::render_resource::{
    Extent3d, TextureDimension, TextureFormat, TextureViewDescriptor, TextureViewDimension,
};

use crate::optics;

/// Equirectangular texture coordinates `(u, v)` in `[0, 1]²` of a world direction.
pub fn equirect_uv(dir: Vec3) -> Vec2 {
    let d = dir.normalize();
    Vec2::new(0.5 + d.x.atan2(-d.z) / (2.0 * PI), d.y.clamp(-1.0, 1.0).acos() / PI)
}

/// What a conversion found in the source image.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ConversionReport {
    /// Source texels that were negative or not finite and were clamped to 0.
    pub clamped_texels: usize,
}

/// Resamples an equirectangular image into a cube image with `face_size`² faces.
///
/// Accepts any uncompressed colour format Bevy can read pixel by pixel (the EXR and HDR
/// loaders give `Rgba32Float`). Errors name what is wrong with the image.
pub fn equirect_to_cubemap(source: &Image, face_size: u32) -> Result<(Image, ConversionReport), String> {
    let (w, h) = (source.width(), source.height());
    if w == 0 || h == 0 || source.data.is_none() {
        return Err(format!("image is empty ({w}×{h}, data on the CPU: {})", source.data.is_some()));
    }
    if source.texture_descriptor.size.depth_or_array_layers != 1 {
        return Err("image is not a single 2D layer".into());
    }
    if face_size == 0 {
        return Err("face size 0".into());
    }
    let mut report = ConversionReport::default();
    let mut texels = Vec::with_capacity((w * h) as usize);
    for y in 0..h {
        for x in 0..w {
            let c = source
                .get_color_at(x, y)
                .map_err(|e| format!("cannot read texel ({x}, {y}): {e}"))?
                .to_linear();
            let mut v = Vec3::new(c.red, c.green, c.blue);
            if !v.is_finite() || v.min_element() < 0.0 {
                report.clamped_texels += 1;
                v = Vec3::from_array(v.to_array().map(|c| if c.is_finite() { c.max(0.0) } else { 0.0 }));
            }
            texels.push(v);
        }
    }
    let fetch = |x: i64, y: i64| {
        let x = x.rem_euclid(w as i64) as u32; // wraps around in longitude
        let y = y.clamp(0, h as i64 - 1) as u32;
        texels[(y * w + x) as usize]
    };
    let sample = |uv: Vec2| {
        let p = uv * Vec2::new(w as f32, h as f32) - 0.5;
        let (x0, y0) = (p.x.floor(), p.y.floor());
        let (fx, fy) = (p.x - x0, p.y - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let top = fetch(x0, y0).lerp(fetch(x0 + 1, y0), fx);
        let bottom = fetch(x0, y0 + 1).lerp(fetch(x0 + 1, y0 + 1), fx);
        top.lerp(bottom, fy)
    };
    let n = face_size as usize;
    let mut data = Vec::with_capacity(6 * n * n * 8);
    for face in 0..6 {
        for y in 0..n {
            for x in 0..n {
                let u = (x as f32 + 0.5) / n as f32;
                let v = (y as f32 + 0.5) / n as f32;
                let c = sample(equirect_uv(optics::cube_face_direction(face, u, v)));
                for channel in [c.x, c.y, c.z, 1.0] {
                    data.extend_from_slice(&f32_to_f16(channel).to_le_bytes());
                }
            }
        }
    }
    let mut cube = Image::new(
        Extent3d { width: face_size, height: face_size, depth_or_array_layers: 6 },
        TextureDimension::D2,
        data,
        TextureFormat::Rgba16Float,
        RenderAssetUsages::default(),
    );
    cube.texture_view_descriptor =
        Some(TextureViewDescriptor { dimension: Some(TextureViewDimension::Cube), ..default() });
    Ok((cube, report))
}

/// IEEE 754 binary32 to binary16, rounding to nearest even; overflow saturates to infinity.
pub fn f32_to_f16(value: f32) -> u16 {
    let bits = value.to_bits();
    let sign = ((bits >> 16) & 0x8000) as u16;
    let exp = ((bits >> 23) & 0xff) as i32;
    let mant = bits & 0x7f_ffff;
    if exp == 0xff {
        return sign | 0x7c00 | if mant != 0 { 0x200 } else { 0 };
    }
    let e = exp - 127 + 15;
    if e >= 0x1f {
        return sign | 0x7c00;
    }
    if e <= 0 {
        if e < -10 {
            return sign;
        }
        // Subnormal half.
        let m = mant | 0x80_0000;
        let shift = (14 - e) as u32;
        let half = m >> shift;
        let rest = m & ((1 << shift) - 1);
        let halfway = 1 << (shift - 1);
        let round = (rest > halfway || (rest == halfway && half & 1 == 1)) as u32;
        return sign | (half + round) as u16;
    }
    let half = ((e as u32) << 10) | (mant >> 13);
    let rest = mant & 0x1fff;
    let round = (rest > 0x1000 || (rest == 0x1000 && half & 1 == 1)) as u32;
    sign | (half + round) as u16
}

/// On a camera: use this equirectangular image as the camera's `Skybox`.
///
/// ```no_run
/// # use bevy::prelude::*;
/// # use bevy_prism::skybox::EquirectSkybox;
/// fn spawn(mut commands: Commands, assets: Res<AssetServer>) {
///     commands.spawn((
///         Camera3d::default(),
///         EquirectSkybox::new(assets.load("hdri/sky.exr")),
///     ));
/// }
/// ```
#[derive(Component, Clone, Debug, Reflect)]
#[reflect(Component, Debug, Clone)]
pub struct EquirectSkybox {
    /// The equirectangular image.
    pub image: Handle<Image>,
    /// Face size of the generated cubemap, in texels.
    pub face_size: u32,
    /// Skybox brightness in cd/m² (Bevy's `Skybox::brightness`); with Bevy's default camera
    /// exposure, 1000 shows the image's values about as they are.
    pub brightness: f32,
}

impl EquirectSkybox {
    /// A skybox from `image`, 256² faces, brightness 1000.
    pub fn new(image: Handle<Image>) -> Self {
        Self { image, face_size: 256, brightness: 1000.0 }
    }
}

/// The cubemap generated for an [`EquirectSkybox`], and what it was made from.
#[derive(Component, Clone, Debug)]
pub struct EquirectSkyboxCubemap {
    /// The source image it was converted from.
    pub source: AssetId<Image>,
    /// The cube image.
    pub cubemap: Handle<Image>,
    /// What the conversion found.
    pub report: ConversionReport,
}

/// Converts [`EquirectSkybox`] images; added by [`PrismPlugin`](crate::PrismPlugin).
pub struct SkyboxPlugin;

impl Plugin for SkyboxPlugin {
    fn build(&self, app: &mut App) {
        app.register_type::<EquirectSkybox>().add_systems(PostUpdate, convert_equirect_skyboxes);
    }
}

fn convert_equirect_skyboxes(
    mut commands: Commands,
    cameras: Query<(Entity, Ref<EquirectSkybox>, Option<&EquirectSkyboxCubemap>, Option<&Skybox>)>,
    mut images: ResMut<Assets<Image>>,
    server: Res<AssetServer>,
    mut failed: Local<Vec<AssetId<Image>>>,
) {
    for (entity, sky, converted, skybox) in &cameras {
        let id = sky.image.id();
        let up_to_date = converted.is_some_and(|c| c.source == id) && !sky.is_changed();
        if up_to_date {
            // Keep the brightness in step without reconverting.
            if let (Some(c), Some(s)) = (converted, skybox)
                && s.brightness != sky.brightness
                && s.image.as_ref() == Some(&c.cubemap)
            {
                commands.entity(entity).insert(Skybox { brightness: sky.brightness, ..s.clone() });
            }
            continue;
        }
        if let Some(LoadState::Failed(e)) = server.get_load_state(id) {
            if !failed.contains(&id) {
                let path = sky.image.path().map_or_else(|| format!("{id}"), |p| p.to_string());
                error!("EquirectSkybox on {entity}: cannot load {path}: {e}; keeping the current sky");
                failed.push(id);
            }
            continue;
        }
        let Some(source) = images.get(id) else { continue };
        match equirect_to_cubemap(source, sky.face_size.max(1)) {
            Ok((cube, report)) => {
                if report.clamped_texels > 0 {
                    let path = sky.image.path().map_or_else(|| format!("{id}"), |p| p.to_string());
                    warn!(
                        "EquirectSkybox on {entity}: {} negative or non-finite texels in {path} clamped to 0",
                        report.clamped_texels
                    );
                }
                let cubemap = images.add(cube);
                commands.entity(entity).insert((
                    Skybox { image: Some(cubemap.clone()), brightness: sky.brightness, ..default() },
                    EquirectSkyboxCubemap { source: id, cubemap, report },
                ));
            }
            Err(e) => {
                if !failed.contains(&id) {
                    error!("EquirectSkybox on {entity}: {e}; keeping the current sky");
                    failed.push(id);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::headless::f16_to_f32;

    #[test]
    fn half_float_round_trip() {
        for v in [0.0f32, 1.0, -2.0, 0.5, 0.1, 65504.0, 1e-5, 3.14159] {
            let back = f16_to_f32(f32_to_f16(v));
            assert!((back - v).abs() <= v.abs() * 1e-3 + 1e-7, "{v} -> {back}");
        }
        assert!(f16_to_f32(f32_to_f16(1e6)).is_infinite());
        assert!(f16_to_f32(f32_to_f16(f32::NAN)).is_nan());
    }

    #[test]
    fn equirect_mapping_convention() {
        assert!(equirect_uv(Vec3::NEG_Z).abs_diff_eq(Vec2::new(0.5, 0.5), 1e-6));
        assert!(equirect_uv(Vec3::X).abs_diff_eq(Vec2::new(0.75, 0.5), 1e-6));
        assert!(equirect_uv(Vec3::NEG_X).abs_diff_eq(Vec2::new(0.25, 0.5), 1e-6));
        assert!((equirect_uv(Vec3::Y).y).abs() < 1e-6);
        assert!((equirect_uv(Vec3::NEG_Y).y - 1.0).abs() < 1e-6);
    }

    /// An equirect image whose every texel encodes its own direction converts to a cubemap
    /// whose every texel encodes the direction it looks along; bad texels are clamped.
    #[test]
    fn conversion_puts_each_direction_on_its_texel() {
        let (w, h) = (256u32, 128u32);
        let mut data = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let phi = ((x as f32 + 0.5) / w as f32 - 0.5) * 2.0 * PI;
                let theta = (y as f32 + 0.5) / h as f32 * PI;
                let d = Vec3::new(theta.sin() * phi.sin(), theta.cos(), -theta.sin() * phi.cos());
                let c = d * 0.5 + 0.5;
                for v in [c.x, c.y, c.z, 1.0] {
                    data.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
        // Two bad texels.
        data[0..4].copy_from_slice(&(-1.0f32).to_le_bytes());
        data[16..20].copy_from_slice(&f32::NAN.to_le_bytes());
        let source = Image::new(
            Extent3d { width: w, height: h, depth_or_array_layers: 1 },
            TextureDimension::D2,
            data,
            TextureFormat::Rgba32Float,
            RenderAssetUsages::default(),
        );
        let (cube, report) = equirect_to_cubemap(&source, 16).unwrap();
        assert_eq!(report.clamped_texels, 2);
        let bytes = cube.data.as_ref().unwrap();
        for face in 0..6 {
            for (x, y) in [(8, 8), (2, 13), (14, 3)] {
                let at = ((face * 16 * 16) + y * 16 + x) * 8;
                let c: Vec<f32> = (0..3)
                    .map(|i| f16_to_f32(u16::from_le_bytes([bytes[at + 2 * i], bytes[at + 2 * i + 1]])))
                    .collect();
                let got = Vec3::new(c[0], c[1], c[2]) * 2.0 - 1.0;
                let (u, v) = ((x as f32 + 0.5) / 16.0, (y as f32 + 0.5) / 16.0);
                let want = optics::cube_face_direction(face, u, v).normalize();
                assert!(got.distance(want) < 0.03, "face {face} ({x}, {y}): {got} vs {want}");
            }
        }
        assert!(equirect_to_cubemap(&source, 0).is_err());
    }
}
