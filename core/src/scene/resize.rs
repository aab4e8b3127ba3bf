//! The models' square input images, resized once per image rather than once per prediction.
//!
//! The flow model (128 px) and the de-tokenizer's refinement encoder both shrink the episode image
//! with a triangle filter before every prediction. While a person drags the arrow, the image does
//! not change, only the arrow does, so the same resize was recomputed for every regenerated flow
//! (about a tenth of the time from a drag to the updated robot pose). [`resize_square`] keeps the
//! last few results per thread and returns a copy when the *pixels* (not merely the pointer) are
//! the same as a remembered input: the result is identical to resizing again, for any caller.

use std::cell::RefCell;

use image::imageops::FilterType;

use super::RgbImage;

/// Remembered inputs per thread (one per output size in use: the flow model and the refiner).
const REMEMBERED: usize = 2;

struct Remembered {
    side: u32,
    input: RgbImage,
    output: RgbImage,
}

thread_local! {
    static LAST: RefCell<Vec<Remembered>> = const { RefCell::new(Vec::new()) };
}

/// `rgb` resized to `side × side` with a triangle filter (a plain copy when it already has that
/// size); the same pixels as `image::imageops::resize`, remembered for the next call.
pub fn resize_square(rgb: &RgbImage, side: u32) -> RgbImage {
    if rgb.width() == side && rgb.height() == side {
        return rgb.clone();
    }
    let hit = LAST.with_borrow(|last| {
        last.iter()
            .find(|r| {
                r.side == side
                    && r.input.dimensions() == rgb.dimensions()
                    && r.input.as_raw() == rgb.as_raw()
            })
            .map(|r| r.output.clone())
    });
    if let Some(out) = hit {
        return out;
    }
    let output = image::imageops::resize(rgb, side, side, FilterType::Triangle);
    LAST.with_borrow_mut(|last| {
        last.retain(|r| r.side != side);
        if last.len() >= REMEMBERED {
            last.remove(0);
        }
        last.push(Remembered {
            side,
            input: rgb.clone(),
            output: output.clone(),
        });
    });
    output
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: u32, h: u32, seed: u8) -> RgbImage {
        RgbImage::from_fn(w, h, |x, y| {
            image::Rgb([
                (x as u8).wrapping_mul(7).wrapping_add(seed),
                (y as u8).wrapping_mul(13),
                ((x + y) as u8) ^ seed,
            ])
        })
    }

    #[test]
    fn remembered_results_equal_a_fresh_resize() {
        let a = image(96, 64, 1);
        let b = image(96, 64, 2);
        for _ in 0..2 {
            for img in [&a, &b] {
                for side in [32, 16] {
                    let fresh = image::imageops::resize(img, side, side, FilterType::Triangle);
                    assert_eq!(resize_square(img, side), fresh);
                }
            }
        }
        // The same size as the input: a copy.
        let sq = image(32, 32, 3);
        assert_eq!(resize_square(&sq, 32), sq);
    }

    #[test]
    fn an_image_changed_in_place_is_resized_again() {
        let mut a = image(80, 80, 5);
        let before = resize_square(&a, 20);
        a.put_pixel(40, 40, image::Rgb([255, 255, 255]));
        let after = resize_square(&a, 20);
        assert_ne!(before, after);
        assert_eq!(
            after,
            image::imageops::resize(&a, 20, 20, FilterType::Triangle)
        );
    }
}
