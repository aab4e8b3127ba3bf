//! Photometric augmentation of training images.
//!
//! The synthetic generator renders every scene with one shading model, one sensor noise and one kind
//! of colour response. A model trained on it alone can come to rely on exactly those: on a set drawn
//! by another renderer (`scripts/mujoco-set.sh`) the objects keep their shapes and motions but not
//! their brightness, contrast, colour balance or noise. Augmentation changes those at random in
//! training, so the model has to find the object by what stays: its outline, its place and the arrow.
//!
//! Each augmented image gets, in this order, with the ranges of [`PhotometricAugment`]:
//! 1. a 3 × 3 box blur with probability `blur_prob` (a softer lens, or a resized frame);
//! 2. contrast about the image's mean grey, `c ∈ [1 − contrast, 1 + contrast]`;
//! 3. a global gain times a per-channel tint (exposure and white balance);
//! 4. an additive offset, the same on all channels;
//! 5. Gaussian pixel noise with a standard deviation drawn in `[0, noise_max]` (8-bit levels).
//!
//! Geometry is untouched, so the tracks, the arrow and the depth stay exact. The arrow is drawn onto
//! the augmented image afterwards (by [`super::batch::make_batch`]), as in the app, where the arrow is
//! always drawn in its own colour on whatever the camera saw.

use serde::{Deserialize, Serialize};

use crate::rng::Rng;
use crate::scene::RgbImage;

/// Ranges of the random photometric changes (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhotometricAugment {
    /// Probability that an example is augmented at all.
    pub prob: f64,
    /// Contrast factor range half-width.
    pub contrast: f64,
    /// Global gain range half-width (gain in `[1 − gain, 1 + gain]`).
    pub gain: f64,
    /// Per-channel tint range half-width.
    pub tint: f64,
    /// Largest additive offset, 8-bit levels.
    pub offset: f64,
    /// Largest standard deviation of the pixel noise, 8-bit levels.
    pub noise_max: f64,
    /// Probability of a 3 × 3 box blur.
    pub blur_prob: f64,
}

impl Default for PhotometricAugment {
    fn default() -> Self {
        Self {
            prob: 0.8,
            contrast: 0.3,
            gain: 0.3,
            tint: 0.15,
            offset: 20.0,
            noise_max: 8.0,
            blur_prob: 0.3,
        }
    }
}

impl PhotometricAugment {
    /// A randomly changed copy of `image` (or an unchanged one, with probability `1 − prob`).
    pub fn apply(&self, image: &RgbImage, rng: &mut Rng) -> RgbImage {
        if !rng.chance(self.prob) {
            return image.clone();
        }
        let blurred = if rng.chance(self.blur_prob) {
            box_blur3(image)
        } else {
            image.clone()
        };
        let contrast = rng.range(1.0 - self.contrast, 1.0 + self.contrast);
        let gain = rng.range(1.0 - self.gain, 1.0 + self.gain);
        let tint = [0; 3].map(|_| rng.range(1.0 - self.tint, 1.0 + self.tint));
        let offset = rng.range(-self.offset, self.offset);
        let noise_sd = rng.range(0.0, self.noise_max);
        let raw = blurred.as_raw();
        let mean = if raw.is_empty() {
            0.0
        } else {
            raw.iter().map(|&v| v as f64).sum::<f64>() / raw.len() as f64
        };
        let mut out = blurred.clone();
        for px in out.pixels_mut() {
            for (k, v) in px.0.iter_mut().enumerate() {
                let c = (mean + (*v as f64 - mean) * contrast) * gain * tint[k]
                    + offset
                    + rng.normal() * noise_sd;
                *v = c.round().clamp(0.0, 255.0) as u8;
            }
        }
        out
    }
}

/// Mean over each pixel's 3 × 3 neighbourhood (clamped at the borders).
fn box_blur3(image: &RgbImage) -> RgbImage {
    let (w, h) = image.dimensions();
    let mut out = image.clone();
    if w == 0 || h == 0 {
        return out;
    }
    for y in 0..h {
        for x in 0..w {
            let mut sum = [0u32; 3];
            let mut count = 0u32;
            for yy in y.saturating_sub(1)..=(y + 1).min(h - 1) {
                for xx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
                    let p = image.get_pixel(xx, yy).0;
                    for k in 0..3 {
                        sum[k] += p[k] as u32;
                    }
                    count += 1;
                }
            }
            out.put_pixel(
                x,
                y,
                image::Rgb(sum.map(|s| ((s + count / 2) / count) as u8)),
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp() -> RgbImage {
        RgbImage::from_fn(16, 12, |x, y| {
            image::Rgb([(x * 15) as u8, (y * 20) as u8, ((x + y) * 7) as u8])
        })
    }

    #[test]
    fn augmentation_changes_colours_but_is_reproducible_and_can_be_off() {
        let img = ramp();
        let aug = PhotometricAugment {
            prob: 1.0,
            ..Default::default()
        };
        let a = aug.apply(&img, &mut Rng::new(7));
        let b = aug.apply(&img, &mut Rng::new(7));
        assert_eq!(a, b, "the same seed gives the same image");
        assert_eq!(a.dimensions(), img.dimensions());
        let diff: u64 = a
            .as_raw()
            .iter()
            .zip(img.as_raw())
            .map(|(&p, &q)| (p as i64 - q as i64).unsigned_abs())
            .sum();
        assert!(diff > 0, "an augmented image differs from the original");
        let off = PhotometricAugment {
            prob: 0.0,
            ..Default::default()
        };
        assert_eq!(off.apply(&img, &mut Rng::new(7)), img);
    }

    #[test]
    fn a_box_blur_averages_neighbours_and_keeps_flat_images() {
        let flat = RgbImage::from_pixel(5, 4, image::Rgb([40, 80, 120]));
        assert_eq!(box_blur3(&flat), flat);
        let mut dot = RgbImage::from_pixel(5, 5, image::Rgb([0, 0, 0]));
        dot.put_pixel(2, 2, image::Rgb([90, 90, 90]));
        let b = box_blur3(&dot);
        assert_eq!(b.get_pixel(2, 2).0, [10, 10, 10]);
        assert_eq!(b.get_pixel(1, 1).0, [10, 10, 10]);
        assert_eq!(b.get_pixel(0, 0).0, [0, 0, 0]);
    }
}
