//! Image error metrics, over the whole image or inside a mask.
//!
//! All three compare what a user would see without tone mapping: linear values clamped to
//! `[0, 1]` and sRGB-encoded (as the PNGs the tools write).
//! - **PSNR** `10 log10(1 / MSE)` over the three encoded channels (infinite for equal images).
//! - **SSIM** (Wang et al. 2004, "Image quality assessment: from error visibility to
//!   structural similarity") on Rec. 709 luma, 11×11 Gaussian window with σ = 1.5,
//!   `K1 = 0.01`, `K2 = 0.03`; the mean of the SSIM map.
//! - **FLIP** (Andersson et al. 2020, "FLIP: A Difference Evaluator for Alternating Images"),
//!   LDR-FLIP from NVIDIA's reference implementation (the `nv-flip` crate) at its default 67
//!   pixels per degree; the mean of the error map (0: identical, 1: maximal).
//!
//! And two that need no reference, for what no mean error shows:
//! - **Speckles** ([`speckles`]): isolated outliers, single pixels unlike all their
//!   neighbours while the neighbours agree with each other (the rule and its thresholds at
//!   [`speckle_mask`]). A path tracer's noise at 512+ samples per pixel is their floor.
//! - **Frame change** ([`frame_change`]): how many pixels jump between two frames, and by how
//!   much on average (flicker, when the scene is still and the camera moves slowly).

use bevy::math::Vec4;

use crate::headless::LinearImage;

/// Scores of a test image against a reference, whole image and inside a mask.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scores {
    /// Mean FLIP over the image.
    pub flip: f64,
    /// Mean FLIP inside the mask (NaN for an empty mask).
    pub flip_masked: f64,
    /// PSNR over the image, dB.
    pub psnr: f64,
    /// PSNR inside the mask, dB.
    pub psnr_masked: f64,
    /// Mean SSIM over the image.
    pub ssim: f64,
    /// Mean SSIM inside the mask.
    pub ssim_masked: f64,
}

/// Scores `test` against `reference`; `mask` selects the masked pixels (row-major).
pub fn score(reference: &LinearImage, test: &LinearImage, mask: &[bool]) -> Result<Scores, String> {
    check_sizes(reference, test)?;
    if mask.len() != reference.pixels.len() {
        return Err(format!("mask has {} pixels, the images {}", mask.len(), reference.pixels.len()));
    }
    let all = vec![true; mask.len()];
    let flip = flip_map(reference, test)?;
    let ssim = ssim_map(reference, test)?;
    Ok(Scores {
        flip: masked_mean(&flip, &all),
        flip_masked: masked_mean(&flip, mask),
        psnr: psnr(reference, test, &all)?,
        psnr_masked: psnr(reference, test, mask)?,
        ssim: masked_mean(&ssim, &all),
        ssim_masked: masked_mean(&ssim, mask),
    })
}

/// Mean FLIP inside `mask` (NaN where the mask is empty).
pub fn masked_flip(reference: &LinearImage, test: &LinearImage, mask: &[bool]) -> Result<f64, String> {
    Ok(masked_mean(&flip_map(reference, test)?, mask))
}

fn check_sizes(a: &LinearImage, b: &LinearImage) -> Result<(), String> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(format!("image sizes differ: {}×{} and {}×{}", a.width, a.height, b.width, b.height));
    }
    Ok(())
}

/// sRGB encoding of a linear value, clamped to `[0, 1]`.
pub fn encode(linear: f32) -> f32 {
    let c = if linear.is_nan() { 0.0 } else { linear.clamp(0.0, 1.0) };
    if c <= 0.003_130_8 { 12.92 * c } else { 1.055 * c.powf(1.0 / 2.4) - 0.055 }
}

/// The image as 8-bit sRGB RGB triples.
pub fn to_srgb8(image: &LinearImage) -> Vec<u8> {
    image.pixels.iter().flat_map(|p| [p.x, p.y, p.z].map(|c| (encode(c) * 255.0 + 0.5) as u8)).collect()
}

/// Mean of `values` where `mask` is set; NaN if none is.
pub fn masked_mean(values: &[f32], mask: &[bool]) -> f64 {
    let (sum, n) = values
        .iter()
        .zip(mask)
        .filter(|(_, m)| **m)
        .fold((0.0f64, 0usize), |(s, n), (v, _)| (s + *v as f64, n + 1));
    if n == 0 { f64::NAN } else { sum / n as f64 }
}

/// PSNR in dB of the sRGB-encoded images inside `mask` (infinite when they are equal there).
pub fn psnr(reference: &LinearImage, test: &LinearImage, mask: &[bool]) -> Result<f64, String> {
    check_sizes(reference, test)?;
    let (mut sum, mut n) = (0.0f64, 0usize);
    for ((a, b), m) in reference.pixels.iter().zip(&test.pixels).zip(mask) {
        if *m {
            for (x, y) in [(a.x, b.x), (a.y, b.y), (a.z, b.z)] {
                let d = (encode(x) - encode(y)) as f64;
                sum += d * d;
                n += 1;
            }
        }
    }
    if n == 0 {
        return Ok(f64::NAN);
    }
    let mse = sum / n as f64;
    Ok(if mse == 0.0 { f64::INFINITY } else { 10.0 * (1.0 / mse).log10() })
}

fn luma(image: &LinearImage) -> Vec<f32> {
    image.pixels.iter().map(|p| 0.2126 * encode(p.x) + 0.7152 * encode(p.y) + 0.0722 * encode(p.z)).collect()
}

/// Per-pixel SSIM map of the images' luma (window clipped at the borders).
pub fn ssim_map(reference: &LinearImage, test: &LinearImage) -> Result<Vec<f32>, String> {
    check_sizes(reference, test)?;
    const RADIUS: i32 = 5;
    const SIGMA: f32 = 1.5;
    const C1: f32 = 0.01 * 0.01;
    const C2: f32 = 0.03 * 0.03;
    let (w, h) = (reference.width as i32, reference.height as i32);
    let (x, y) = (luma(reference), luma(test));
    let kernel: Vec<f32> =
        (-RADIUS..=RADIUS).map(|i| (-(i * i) as f32 / (2.0 * SIGMA * SIGMA)).exp()).collect();
    // One 1-D Gaussian pass along X or Y, normalised by the kernel weight inside the image.
    let pass = |src: &[f32], horizontal: bool| -> Vec<f32> {
        let mut out = vec![0.0; (w * h) as usize];
        for py in 0..h {
            for px in 0..w {
                let (mut s, mut k) = (0.0, 0.0);
                for (j, g) in kernel.iter().enumerate() {
                    let o = j as i32 - RADIUS;
                    let (qx, qy) = if horizontal { (px + o, py) } else { (px, py + o) };
                    if (0..w).contains(&qx) && (0..h).contains(&qy) {
                        s += g * src[(qy * w + qx) as usize];
                        k += g;
                    }
                }
                out[(py * w + px) as usize] = s / k;
            }
        }
        out
    };
    // The separable blur of a field.
    let blur = |f: &dyn Fn(usize) -> f32| -> Vec<f32> {
        let field: Vec<f32> = (0..(w * h) as usize).map(f).collect();
        pass(&pass(&field, true), false)
    };
    let mx = blur(&|i| x[i]);
    let my = blur(&|i| y[i]);
    let mxx = blur(&|i| x[i] * x[i]);
    let myy = blur(&|i| y[i] * y[i]);
    let mxy = blur(&|i| x[i] * y[i]);
    Ok((0..(w * h) as usize)
        .map(|i| {
            let (vx, vy, cov) = (mxx[i] - mx[i] * mx[i], myy[i] - my[i] * my[i], mxy[i] - mx[i] * my[i]);
            ((2.0 * mx[i] * my[i] + C1) * (2.0 * cov + C2))
                / ((mx[i] * mx[i] + my[i] * my[i] + C1) * (vx.max(0.0) + vy.max(0.0) + C2))
        })
        .collect())
}

/// A speckle's eight neighbours agree: on each channel their largest and smallest
/// sRGB-encoded values differ by at most this.
pub const SPECKLE_SPREAD: f32 = 0.1;

/// A speckle is far from each of its neighbours: some channel differs by at least this
/// (sRGB-encoded, twice [`SPECKLE_SPREAD`]: farther from every neighbour than they are from
/// each other).
pub const SPECKLE_GAP: f32 = 0.2;

/// Largest difference over the three sRGB-encoded channels.
fn channel_gap(a: Vec4, b: Vec4) -> f32 {
    (0..3).map(|c| (encode(a[c]) - encode(b[c])).abs()).fold(0.0, f32::max)
}

/// Which pixels of `image` are speckles: a pixel inside `mask` whose eight neighbours are all
/// inside the image and the mask (so an object's outline never counts), where the neighbours
/// agree (per channel, max − min ≤ [`SPECKLE_SPREAD`]) and the pixel is far from every one of
/// them (largest channel difference ≥ [`SPECKLE_GAP`]), all in sRGB-encoded values clamped to
/// `[0, 1]`. A pixel on a sharp edge or in a texture has neighbours that disagree, so only a
/// lone pixel in a smooth region counts: the dark or off-colour dots a failed lookup leaves.
pub fn speckle_mask(image: &LinearImage, mask: &[bool]) -> Vec<bool> {
    let (w, h) = (image.width as i64, image.height as i64);
    let at = |x: i64, y: i64| (y * w + x) as usize;
    let mut out = vec![false; image.pixels.len()];
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let i = at(x, y);
            if !mask.get(i).copied().unwrap_or(false) {
                continue;
            }
            let neighbours: Vec<usize> = (-1..=1)
                .flat_map(|dy| (-1..=1).map(move |dx| (dx, dy)))
                .filter(|&d| d != (0, 0))
                .map(|(dx, dy)| at(x + dx, y + dy))
                .collect();
            if !neighbours.iter().all(|&j| mask.get(j).copied().unwrap_or(false)) {
                continue;
            }
            let spread = (0..3)
                .map(|c| {
                    let v = neighbours.iter().map(|&j| encode(image.pixels[j][c]));
                    let (lo, hi) =
                        v.fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
                    hi - lo
                })
                .fold(0.0, f32::max);
            out[i] = spread <= SPECKLE_SPREAD
                && neighbours.iter().all(|&j| channel_gap(image.pixels[i], image.pixels[j]) >= SPECKLE_GAP);
        }
    }
    out
}

/// The number of speckles of `image` inside `mask` ([`speckle_mask`]).
pub fn speckles(image: &LinearImage, mask: &[bool]) -> usize {
    speckle_mask(image, mask).iter().filter(|s| **s).count()
}

/// How two frames differ inside `mask`: the share of its pixels whose largest sRGB-encoded
/// channel difference is at least [`SPECKLE_GAP`] (pixels that visibly jump), and the mean of
/// that difference (NaN, NaN for an empty mask).
pub fn frame_change(a: &LinearImage, b: &LinearImage, mask: &[bool]) -> Result<(f64, f64), String> {
    check_sizes(a, b)?;
    let (mut jumps, mut sum, mut n) = (0usize, 0.0f64, 0usize);
    for ((p, q), m) in a.pixels.iter().zip(&b.pixels).zip(mask) {
        if *m {
            let g = channel_gap(*p, *q);
            jumps += (g >= SPECKLE_GAP) as usize;
            sum += g as f64;
            n += 1;
        }
    }
    if n == 0 {
        return Ok((f64::NAN, f64::NAN));
    }
    Ok((jumps as f64 / n as f64, sum / n as f64))
}

/// Per-pixel LDR-FLIP error map (row-major, values in `[0, 1]`).
pub fn flip_map(reference: &LinearImage, test: &LinearImage) -> Result<Vec<f32>, String> {
    Ok(flip_image(reference, test)?.to_vec())
}

/// The FLIP error map as a viewable image (NVIDIA's magma colour map), RGB8 row-major.
pub fn flip_heatmap(reference: &LinearImage, test: &LinearImage) -> Result<Vec<u8>, String> {
    Ok(flip_image(reference, test)?.apply_color_lut(&nv_flip::magma_lut()).to_vec())
}

fn flip_image(reference: &LinearImage, test: &LinearImage) -> Result<nv_flip::FlipImageFloat, String> {
    check_sizes(reference, test)?;
    let (w, h) = (reference.width, reference.height);
    let a = nv_flip::FlipImageRgb8::with_data(w, h, &to_srgb8(reference));
    let b = nv_flip::FlipImageRgb8::with_data(w, h, &to_srgb8(test));
    Ok(nv_flip::flip(a, b, nv_flip::DEFAULT_PIXELS_PER_DEGREE))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: u32, h: u32, f: impl Fn(u32, u32) -> f32) -> LinearImage {
        let pixels = (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .map(|(x, y)| Vec4::splat(f(x, y)).with_w(1.0))
            .collect();
        LinearImage { width: w, height: h, pixels }
    }

    /// A 64² image with structure: a smooth ramp and a checker of 8-pixel squares.
    fn textured() -> LinearImage {
        image(64, 64, |x, y| 0.2 + 0.3 * x as f32 / 63.0 + if (x / 8 + y / 8) % 2 == 0 { 0.3 } else { 0.0 })
    }

    #[test]
    fn identical_images_score_perfectly() {
        let a = textured();
        let s = score(&a, &a, &vec![true; a.pixels.len()]).unwrap();
        assert_eq!(s.psnr, f64::INFINITY);
        assert!((s.ssim - 1.0).abs() < 1e-6, "{}", s.ssim);
        assert_eq!(s.flip, 0.0);
    }

    #[test]
    fn psnr_of_a_known_offset() {
        // Encoded 0.5 and 0.6 (pick linear values that encode exactly to them).
        let lin = |e: f32| ((e + 0.055) / 1.055).powf(2.4);
        let a = image(8, 8, |_, _| lin(0.5));
        let b = image(8, 8, |_, _| lin(0.6));
        let p = psnr(&a, &b, &[true; 64]).unwrap();
        assert!((p - 20.0).abs() < 1e-3, "{p}"); // 10 log10(1 / 0.1²)
    }

    #[test]
    fn ssim_of_constant_images_is_the_luminance_term() {
        let lin = |e: f32| ((e + 0.055) / 1.055).powf(2.4);
        let (a, b) = (0.3f32, 0.7f32);
        let s = ssim_map(&image(16, 16, |_, _| lin(a)), &image(16, 16, |_, _| lin(b))).unwrap();
        let c1 = 1e-4;
        let expected = (2.0 * a * b + c1) / (a * a + b * b + c1);
        assert!(s.iter().all(|v| (v - expected).abs() < 1e-4), "{} vs {expected}", s[0]);
    }

    #[test]
    fn ssim_falls_with_structure_lost() {
        let a = textured();
        let flat = image(64, 64, |_, _| 0.45);
        let noisy = image(64, 64, |x, y| {
            let base = a.get(x, y).x;
            base + if (x * 7 + y * 13) % 5 == 0 { 0.1 } else { 0.0 }
        });
        let s_noisy = masked_mean(&ssim_map(&a, &noisy).unwrap(), &[true; 4096]);
        let s_flat = masked_mean(&ssim_map(&a, &flat).unwrap(), &[true; 4096]);
        assert!(s_noisy < 0.99 && s_flat < s_noisy, "noisy {s_noisy}, flat {s_flat}");
    }

    #[test]
    fn flip_grows_with_the_difference_and_is_maximal_for_black_and_white() {
        let a = textured();
        let all = [true; 4096];
        let mean = |b: &LinearImage| masked_mean(&flip_map(&a, b).unwrap(), &all);
        let small = mean(&image(64, 64, |x, y| a.get(x, y).x * 1.05));
        let large = mean(&image(64, 64, |x, y| a.get(x, y).x * 1.6));
        assert!(small > 0.0 && small < 0.1 && large > 2.0 * small, "{small} {large}");
        let black = image(64, 64, |_, _| 0.0);
        let white = image(64, 64, |_, _| 1.0);
        let bw = masked_mean(&flip_map(&black, &white).unwrap(), &all);
        assert!(bw > 0.9, "black vs white {bw}");
    }

    /// A lone dark pixel in a smooth ramp is a speckle; the same pixel on a checker's edge,
    /// at the mask's border, or as part of a 2-pixel blot is not; noise below the thresholds
    /// is not.
    #[test]
    fn speckles_are_lone_pixels_in_smooth_regions() {
        let lin = |e: f32| ((e + 0.055) / 1.055).powf(2.4);
        let ramp = |x: u32, y: u32| lin(0.5 + 0.002 * x as f32 + 0.001 * y as f32);
        let all = vec![true; 32 * 32];
        let mut a = image(32, 32, ramp);
        assert_eq!(speckles(&a, &all), 0);
        // One dark pixel, and one with a single channel off (a dispersed ray's channel).
        a.pixels[10 * 32 + 10] = Vec4::new(0.03, 0.03, 0.03, 1.0);
        a.pixels[20 * 32 + 20].y = 0.0;
        let found = speckle_mask(&a, &all);
        assert!(found[10 * 32 + 10] && found[20 * 32 + 20]);
        assert_eq!(speckles(&a, &all), 2);
        // Outside the mask, or next to its border: not counted.
        let inner: Vec<bool> = (0..32 * 32).map(|i| i % 32 < 11).collect();
        assert_eq!(speckles(&a, &inner), 0);
        // A blot of two pixels: each has a neighbour like itself.
        a.pixels[10 * 32 + 11] = a.pixels[10 * 32 + 10];
        assert_eq!(speckles(&a, &all), 1);
        // A checker: every pixel's neighbours disagree.
        let checker = image(32, 32, |x, y| if (x + y) % 2 == 0 { 0.1 } else { 0.9 });
        assert_eq!(speckles(&checker, &all), 0);
        // Noise of ±0.04 (encoded) around a grey: none.
        let noisy = image(32, 32, |x, y| lin(0.5 + 0.04 * (((x * 7 + y * 13) % 5) as f32 / 2.0 - 1.0)));
        assert_eq!(speckles(&noisy, &all), 0);
    }

    #[test]
    fn frame_change_counts_jumps() {
        let lin = |e: f32| ((e + 0.055) / 1.055).powf(2.4);
        let a = image(10, 10, |_, _| lin(0.5));
        let b = image(10, 10, |x, _| if x == 0 { lin(0.9) } else { lin(0.55) });
        let (jumps, mean) = frame_change(&a, &b, &[true; 100]).unwrap();
        assert!((jumps - 0.1).abs() < 1e-9, "{jumps}");
        assert!((mean - (0.1 * 0.4 + 0.9 * 0.05)).abs() < 1e-4, "{mean}");
        assert!(frame_change(&a, &b, &[false; 100]).unwrap().0.is_nan());
    }

    #[test]
    fn masks_select_pixels() {
        let a = image(8, 8, |_, _| 0.5);
        let b = image(8, 8, |x, _| if x < 4 { 0.5 } else { 0.9 });
        let left: Vec<bool> = (0..64).map(|i| i % 8 < 4).collect();
        let right: Vec<bool> = left.iter().map(|m| !m).collect();
        assert_eq!(psnr(&a, &b, &left).unwrap(), f64::INFINITY);
        assert!(psnr(&a, &b, &right).unwrap() < 20.0);
        assert!(psnr(&a, &b, &[false; 64]).unwrap().is_nan());
        assert!(score(&a, &b, &[true; 3]).unwrap_err().contains("mask"));
    }
}
