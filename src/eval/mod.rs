//! The measuring instrument: scene files that both bevy_prism and a Mitsuba 3 path tracer
//! render, image metrics against the path-traced reference, and frame timings, so that speed
//! and accuracy can be charted against each other (feature `eval`).
//!
//! - [`scene`]: the scene file schema (`assets/scenes/*.json`), parsed strictly.
//! - [`method`]: the configuration under test (technique and every knob).
//! - [`stage`]: puts a scene on a [`HeadlessRenderer`](crate::headless::HeadlessRenderer),
//!   calibrated so that linear pixel values match Mitsuba's, renders and times it.
//! - [`metrics`]: PSNR, SSIM and FLIP, per image and inside an object mask; speckles and
//!   frame-to-frame change, which need no reference.
//! - [`first_scene`]: the scene a Bevy user makes first (a lit floor, a sun, the default clear
//!   colour, a mirror and a glass ball), for the stability set.
//!
//! The reference renderer is `reference/render.py`; `examples/tools/render_scene.rs` renders
//! one scene, `examples/tools/sweep.rs` renders every canonical scene under many methods and writes the
//! speed-vs-accuracy table.
//!
//! ```no_run
//! use bevy_prism::eval::{method::Method, metrics, read_exr, scene::SceneFile, stage};
//!
//! let assets = stage::default_assets_dir();
//! let scene = SceneFile::load(assets.join("scenes/mirror_glass.json"), &assets).unwrap();
//! let rendered = stage::render(&scene, &Method::default(), &assets, 5).unwrap();
//! let reference = read_exr("reference/images/mirror_glass.exr").unwrap();
//! let mask = stage::object_mask(&scene, &assets).unwrap();
//! let scores = metrics::score(&reference, &rendered.image, &mask).unwrap();
//! println!("FLIP {:.3} (objects {:.3}), {:.1} ms", scores.flip, scores.flip_masked, rendered.frame_ms);
//! ```

pub mod first_scene;
pub mod method;
pub mod metrics;
pub mod scene;
pub mod stage;

use std::path::Path;

use bevy::math::Vec4;

use crate::headless::LinearImage;

/// Reads an OpenEXR (or any format the `image` crate reads) as linear RGBA.
pub fn read_exr(path: impl AsRef<Path>) -> Result<LinearImage, String> {
    let path = path.as_ref();
    let image = image::open(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?.into_rgba32f();
    let (width, height) = image.dimensions();
    let pixels = image.pixels().map(|p| Vec4::from_array(p.0)).collect();
    Ok(LinearImage { width, height, pixels })
}

/// Writes linear RGBA as a 32-bit float OpenEXR.
pub fn write_exr(image: &LinearImage, path: impl AsRef<Path>) -> Result<(), String> {
    let path = path.as_ref();
    let data: Vec<f32> = image.pixels.iter().flat_map(|p| p.to_array()).collect();
    let buffer = image::Rgba32FImage::from_raw(image.width, image.height, data)
        .ok_or_else(|| "image size does not match its pixels".to_string())?;
    create_parent(path)?;
    image::DynamicImage::ImageRgba32F(buffer)
        .save_with_format(path, image::ImageFormat::OpenExr)
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// Writes 8-bit RGB triples as a PNG.
pub fn write_rgb8_png(width: u32, height: u32, rgb: Vec<u8>, path: impl AsRef<Path>) -> Result<(), String> {
    let path = path.as_ref();
    let buffer =
        image::RgbImage::from_raw(width, height, rgb).ok_or("image size does not match its pixels")?;
    create_parent(path)?;
    buffer.save(path).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

fn create_parent(path: &Path) -> Result<(), String> {
    match path.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(dir) => {
            std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))
        }
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exr_round_trip() {
        let pixels = (0..12).map(|i| Vec4::new(i as f32 * 0.25, 2.0, 1e-3, 1.0)).collect();
        let image = LinearImage { width: 4, height: 3, pixels };
        let path = std::env::temp_dir().join(format!("bevy_prism_exr_{}.exr", std::process::id()));
        write_exr(&image, &path).unwrap();
        assert_eq!(read_exr(&path).unwrap(), image);
        let _ = std::fs::remove_file(path);
    }
}
