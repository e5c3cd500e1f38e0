//! Skyboxes from equirectangular (latitude–longitude) HDR images.
//!
//! [`equirect_to_cubemap`] resamples an equirectangular image (for example an `.exr` or `.hdr`
//! loaded by Bevy's image loaders, which produce `Rgba32Float`) into a 6-layer `Rgba16Float`
//! cube image on the CPU, bilinearly, once per image: a 512×256 HDRI into 256² faces takes a
//! few milliseconds and costs nothing per frame. The cubemap works as Bevy's `Skybox`, as a
//! probe background and as an environment map. It carries a full mip chain (2×2 box averages,
//! a third more memory): a curved mirror squeezes many sky texels into one pixel, and a lookup
//! that reads one of them per pixel shimmers where a camera (and the path tracer) sees their
//! average; [`RefractiveMaterial`](crate::material::RefractiveMaterial) reads the level of each
//! ray's pixel footprint.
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
use bevy::light::EnvironmentMapLight;
use bevy::prelude::*;
use bevy::render::render_resource::{
    Extent3d, TextureDimension, TextureFormat, TextureViewDescriptor, TextureViewDimension,
};
use bevy::render::renderer::RenderDevice;

use half::f16;

use crate::cubemap;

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

/// Linear texels of an equirectangular image, negative and non-finite values clamped to 0.
struct Equirect {
    width: u32,
    height: u32,
    texels: Vec<Vec3>,
}

impl Equirect {
    fn read(source: &Image, report: &mut ConversionReport) -> Result<Self, String> {
        let (w, h) = (source.width(), source.height());
        if w == 0 || h == 0 || source.data.is_none() {
            return Err(format!("image is empty ({w}×{h}, data on the CPU: {})", source.data.is_some()));
        }
        if source.texture_descriptor.size.depth_or_array_layers != 1 {
            return Err("image is not a single 2D layer".into());
        }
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
        Ok(Self { width: w, height: h, texels })
    }

    fn fetch(&self, x: i64, y: i64) -> Vec3 {
        let x = x.rem_euclid(self.width as i64) as u32; // wraps around in longitude
        let y = y.clamp(0, self.height as i64 - 1) as u32;
        self.texels[(y * self.width + x) as usize]
    }

    /// Bilinear radiance in a world direction.
    fn sample(&self, dir: Vec3) -> Vec3 {
        let p = equirect_uv(dir) * Vec2::new(self.width as f32, self.height as f32) - 0.5;
        let (x0, y0) = (p.x.floor(), p.y.floor());
        let (fx, fy) = (p.x - x0, p.y - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let top = self.fetch(x0, y0).lerp(self.fetch(x0 + 1, y0), fx);
        let bottom = self.fetch(x0, y0 + 1).lerp(self.fetch(x0 + 1, y0 + 1), fx);
        top.lerp(bottom, fy)
    }
}

/// Six `size`² faces of linear RGB, face-major, texel rows top to bottom.
fn cube_faces(size: u32, texel: impl Fn(Vec3) -> Vec3) -> Vec<Vec3> {
    let n = size as usize;
    let mut faces = Vec::with_capacity(6 * n * n);
    for face in 0..6 {
        for y in 0..n {
            for x in 0..n {
                let (u, v) = ((x as f32 + 0.5) / n as f32, (y as f32 + 0.5) / n as f32);
                faces.push(texel(cubemap::face_direction(face, u, v).normalize()));
            }
        }
    }
    faces
}

/// The byte offset of face `face`'s texel `(x, y)` at mip level 0 in the data of
/// [`equirect_to_cubemap`]'s image (faces are stored one after another, each with its mip
/// chain: wgpu's layer-major order).
#[cfg(test)]
fn texel_offset(face_size: u32, face: u32, x: u32, y: u32) -> usize {
    let per_face: usize =
        (0..face_size.max(1).ilog2() + 1).map(|k| ((face_size >> k).max(1) as usize).pow(2)).sum();
    (face as usize * per_face + y as usize * face_size as usize + x as usize) * 8
}

/// An `Rgba16Float` cube image from [`cube_faces`] data, with its mip chain.
fn cube_image(faces: &[Vec3], size: u32) -> Image {
    let n = (size * size) as usize;
    let mut texels = Vec::new();
    for face in faces.chunks(n) {
        texels.extend_from_slice(face);
        for (_, level) in cubemap::mip_levels(face, size) {
            texels.extend(level);
        }
    }
    let data = texels
        .iter()
        .flat_map(|c| [c.x, c.y, c.z, 1.0])
        .flat_map(|channel| f16::from_f32(channel).to_le_bytes())
        .collect();
    let mut image = Image::new_uninit(
        Extent3d { width: size, height: size, depth_or_array_layers: 6 },
        TextureDimension::D2,
        TextureFormat::Rgba16Float,
        RenderAssetUsages::default(),
    );
    image.texture_descriptor.mip_level_count = size.ilog2() + 1;
    image.data = Some(data);
    image.texture_view_descriptor =
        Some(TextureViewDescriptor { dimension: Some(TextureViewDimension::Cube), ..default() });
    image
}

/// The largest face [`equirect_to_cubemap`] makes: a 16384 × 8192 HDRI's own resolution (the
/// conversion holds about 3.5 GB at this size on the CPU, a quarter of that at 2048).
pub const MAX_FACE_SIZE: u32 = 4096;

/// Resamples an equirectangular image into a cube image with `face_size`² faces (at most
/// [`MAX_FACE_SIZE`]).
///
/// Accepts any uncompressed colour format Bevy can read pixel by pixel (the EXR and HDR
/// loaders give `Rgba32Float`). Errors name what is wrong with the image.
pub fn equirect_to_cubemap(source: &Image, face_size: u32) -> Result<(Image, ConversionReport), String> {
    if face_size == 0 {
        return Err("face size 0".into());
    }
    if face_size > MAX_FACE_SIZE {
        return Err(format!("face size {face_size} is above {MAX_FACE_SIZE}"));
    }
    let mut report = ConversionReport::default();
    let equirect = Equirect::read(source, &mut report)?;
    let faces = cube_faces(face_size, |d| equirect.sample(d));
    Ok((cube_image(&faces, face_size), report))
}

/// On a camera: use this equirectangular image as the camera's `Skybox`.
///
/// ```no_run
/// # use bevy::prelude::*;
/// # use bevy_prism::EquirectSkybox;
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
    /// Face size of the generated cubemap, in texels: at least 1, at most [`MAX_FACE_SIZE`]
    /// and the GPU's largest texture (a size outside is clamped, with a warning).
    pub face_size: u32,
    /// Skybox brightness in cd/m² (Bevy's `Skybox::brightness`); with Bevy's default camera
    /// exposure, 1000 shows the image's values about as they are.
    pub brightness: f32,
    /// Also light the scene with the sky: an `EnvironmentMapLight` of this intensity on the
    /// camera, filtered once per sky on the GPU by Bevy's GGX filter
    /// ([`environment_light`](crate::environment_light); faces of `face_size`
    /// rounded up to a power of two); `None`: the sky is only a background.
    pub environment_light: Option<f32>,
}

impl EquirectSkybox {
    /// A skybox from `image`, 256² faces, brightness 1000.
    pub fn new(image: Handle<Image>) -> Self {
        Self { image, face_size: 256, brightness: 1000.0, environment_light: None }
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
        app.register_type::<EquirectSkybox>().add_systems(
            PostUpdate,
            // Before the probes read the scene's sky and the probe lights the cameras' lights.
            convert_equirect_skyboxes.before(crate::probe::ProbeSystems::Capture),
        );
    }
}

fn convert_equirect_skyboxes(
    mut commands: Commands,
    cameras: Query<(Entity, Ref<EquirectSkybox>, Option<&EquirectSkyboxCubemap>, Option<&Skybox>)>,
    mut images: ResMut<Assets<Image>>,
    server: Res<AssetServer>,
    device: Option<Res<RenderDevice>>,
    mut events: MessageReader<AssetEvent<Image>>,
    mut failed: Local<Vec<AssetId<Image>>>,
) {
    // A source that failed is tried again once it changes (or its EquirectSkybox does).
    for event in events.read() {
        if let AssetEvent::Modified { id } | AssetEvent::LoadedWithDependencies { id } = event {
            failed.retain(|f| f != id);
        }
    }
    let largest = device.map_or(MAX_FACE_SIZE, |d| d.limits().max_texture_dimension_2d.min(MAX_FACE_SIZE));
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
                let path = cubemap::image_name(&sky.image);
                error!("EquirectSkybox on {entity}: cannot load {path}: {e}; keeping the current sky");
                failed.push(id);
            }
            continue;
        }
        if failed.contains(&id) && !sky.is_changed() {
            continue;
        }
        let face_size = sky.face_size.clamp(1, largest);
        if face_size != sky.face_size && sky.is_changed() {
            warn!(
                "EquirectSkybox on {entity}: face_size {} is out of range 1..={largest}; using {face_size}",
                sky.face_size
            );
        }
        // A copy (once per conversion): `images` receives the new cubemaps below.
        let Some(source) = images.get(id).cloned() else { continue };
        match equirect_to_cubemap(&source, face_size) {
            Ok((cube, report)) => {
                if report.clamped_texels > 0 {
                    let path = cubemap::image_name(&sky.image);
                    warn!(
                        "EquirectSkybox on {entity}: {} negative or non-finite texels in {path} clamped to 0",
                        report.clamped_texels
                    );
                }
                let size = face_size.next_power_of_two().min(largest);
                let square = size == cube.texture_descriptor.size.width;
                let cubemap = images.add(cube);
                let light = sky.environment_light.map(|intensity| {
                    // The prefilter's full mip chain needs power-of-two faces.
                    let light_cube = match square {
                        true => cubemap.clone(),
                        false => images.add(equirect_to_cubemap(&source, size)?.0),
                    };
                    crate::light::environment_light(&mut images, light_cube, size, intensity, Quat::IDENTITY)
                });
                commands.entity(entity).insert((
                    Skybox { image: Some(cubemap.clone()), brightness: sky.brightness, ..default() },
                    EquirectSkyboxCubemap { source: id, cubemap, report },
                ));
                match light {
                    Some(Ok((light, filter))) => {
                        commands.entity(entity).insert(light);
                        commands.spawn(filter);
                    }
                    Some(Err(e)) => error!("EquirectSkybox on {entity}: no environment light: {e}"),
                    None => {
                        commands.entity(entity).remove::<EnvironmentMapLight>();
                    }
                }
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
    use half::f16;

    fn f16_to_f32(bits: u16) -> f32 {
        f16::from_bits(bits).to_f32()
    }

    /// An `Rgba32Float` image of `w × h` texels, row by row.
    fn rgba32f(w: u32, h: u32, texels: impl IntoIterator<Item = Vec3>) -> Image {
        let data: Vec<u8> =
            texels.into_iter().flat_map(|c| [c.x, c.y, c.z, 1.0]).flat_map(f32::to_le_bytes).collect();
        Image::new(
            Extent3d { width: w, height: h, depth_or_array_layers: 1 },
            TextureDimension::D2,
            data,
            TextureFormat::Rgba32Float,
            RenderAssetUsages::default(),
        )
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
        let texels = (0..w * h).map(|i| {
            let (x, y) = (i % w, i / w);
            let phi = ((x as f32 + 0.5) / w as f32 - 0.5) * 2.0 * PI;
            let theta = (y as f32 + 0.5) / h as f32 * PI;
            let d = Vec3::new(theta.sin() * phi.sin(), theta.cos(), -theta.sin() * phi.cos());
            // Two bad texels.
            match i {
                0 => Vec3::new(-1.0, 0.5, 0.5),
                1 => Vec3::new(f32::NAN, 0.5, 0.5),
                _ => d * 0.5 + 0.5,
            }
        });
        let source = rgba32f(w, h, texels);
        let (cube, report) = equirect_to_cubemap(&source, 16).unwrap();
        assert_eq!(report.clamped_texels, 2);
        let bytes = cube.data.as_ref().unwrap();
        for face in 0..6 {
            for (x, y) in [(8, 8), (2, 13), (14, 3)] {
                let at = texel_offset(16, face as u32, x, y);
                let c: Vec<f32> = (0..3)
                    .map(|i| f16_to_f32(u16::from_le_bytes([bytes[at + 2 * i], bytes[at + 2 * i + 1]])))
                    .collect();
                let got = Vec3::new(c[0], c[1], c[2]) * 2.0 - 1.0;
                let (u, v) = ((x as f32 + 0.5) / 16.0, (y as f32 + 0.5) / 16.0);
                let want = cubemap::face_direction(face, u, v).normalize();
                assert!(got.distance(want) < 0.03, "face {face} ({x}, {y}): {got} vs {want}");
            }
        }
        assert!(equirect_to_cubemap(&source, 0).is_err());
    }

    /// Each mip level is the 2×2 mean of the one above, down to 1² (odd sizes included, their
    /// last row and column left out), so a level of an even size keeps the face's mean; the
    /// image declares as many levels as it stores.
    #[test]
    fn mip_levels_average_the_level_above() {
        let face: Vec<Vec3> = (0..36).map(|i| Vec3::new(i as f32, (i % 6) as f32, 1.0)).collect();
        let chain = cubemap::mip_levels(&face, 6);
        assert_eq!(chain.iter().map(|(n, l)| (*n, l.len())).collect::<Vec<_>>(), [(3, 9), (1, 1)]);
        // Level 1, texel (1, 0): face texels (2, 0), (3, 0), (2, 1), (3, 1).
        assert_eq!(chain[0].1[1], (face[2] + face[3] + face[8] + face[9]) * 0.25);
        let mean = face.iter().sum::<Vec3>() / 36.0;
        let level1_mean = chain[0].1.iter().sum::<Vec3>() / 9.0;
        assert!(level1_mean.distance(mean) < 1e-4, "{level1_mean} vs {mean}");

        let source = rgba32f(8, 4, (0..32).map(|i| Vec3::splat(i as f32 / 32.0)));
        let (cube, _) = equirect_to_cubemap(&source, 16).unwrap();
        assert_eq!(cube.texture_descriptor.mip_level_count, 5);
        let per_face = 16 * 16 + 8 * 8 + 4 * 4 + 2 * 2 + 1;
        assert_eq!(cube.data.as_ref().unwrap().len(), 6 * per_face * 8);
        assert_eq!(texel_offset(16, 1, 0, 0), per_face * 8);
    }
}
