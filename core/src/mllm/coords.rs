//! Coordinate conventions of MLLM answers and their conversion to the episode's pixels.
//!
//! Models answer in one of three conventions, set per endpoint in `lilac.toml`:
//! - `pixels`: the image's own pixels (GPT-4o when told the size; Qwen2.5-VL, which was trained on
//!   absolute coordinates of the image as sent);
//! - `normalized`: 0–1 fractions of width and height;
//! - `normalized_1000`: 0–1000 of width and height (Gemini's documented convention; Qwen2-VL's
//!   `<|box_start|>` boxes).
//!
//! `x` is always scaled by the width and `y` by the height; the axis order (Gemini's `[y, x]`) is a
//! matter of the answer's shape and is undone by [`crate::mllm::parse`].

use serde::{Deserialize, Serialize};

/// How an endpoint's answers express positions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CoordConvention {
    /// Pixels of the image as sent.
    #[default]
    Pixels,
    /// Fractions 0–1 of width (x) and height (y).
    Normalized,
    /// 0–1000 of width (x) and height (y).
    #[serde(alias = "normalized1000", alias = "norm1000")]
    Normalized1000,
}

impl CoordConvention {
    pub fn as_str(self) -> &'static str {
        match self {
            CoordConvention::Pixels => "pixels",
            CoordConvention::Normalized => "normalized",
            CoordConvention::Normalized1000 => "normalized_1000",
        }
    }

    /// The sentence of the prompt template that tells the model which convention to use.
    pub fn instruction(self, width_px: u32, height_px: u32) -> String {
        match self {
            CoordConvention::Pixels => format!(
                "Give every coordinate in pixels of this image: x from 0 to {width_px}, y from 0 to {height_px}."
            ),
            CoordConvention::Normalized => {
                "Give every coordinate normalised to the image: x and y from 0.0 to 1.0.".into()
            }
            CoordConvention::Normalized1000 => {
                "Give every coordinate normalised to the image on a 0 to 1000 scale for x and for y."
                    .into()
            }
        }
    }

    /// Scale of x and y from this convention to pixels of a `width_px` × `height_px` image.
    fn scale(self, width_px: u32, height_px: u32) -> [f64; 2] {
        match self {
            CoordConvention::Pixels => [1.0, 1.0],
            CoordConvention::Normalized => [width_px as f64, height_px as f64],
            CoordConvention::Normalized1000 => {
                [width_px as f64 / 1000.0, height_px as f64 / 1000.0]
            }
        }
    }

    /// A point `[x, y]` in this convention → pixels.
    pub fn point_to_px(self, p: [f64; 2], width_px: u32, height_px: u32) -> [f64; 2] {
        let [sx, sy] = self.scale(width_px, height_px);
        [p[0] * sx, p[1] * sy]
    }

    /// A box `[x_min, y_min, x_max, y_max]` in this convention → pixels.
    pub fn bbox_to_px(self, b: [f64; 4], width_px: u32, height_px: u32) -> [f64; 4] {
        let [sx, sy] = self.scale(width_px, height_px);
        [b[0] * sx, b[1] * sy, b[2] * sx, b[3] * sy]
    }

    /// A point in pixels → this convention (what the test server answers).
    pub fn point_from_px(self, p: [f64; 2], width_px: u32, height_px: u32) -> [f64; 2] {
        let [sx, sy] = self.scale(width_px, height_px);
        [p[0] / sx, p[1] / sy]
    }

    /// A box in pixels → this convention.
    pub fn bbox_from_px(self, b: [f64; 4], width_px: u32, height_px: u32) -> [f64; 4] {
        let [sx, sy] = self.scale(width_px, height_px);
        [b[0] / sx, b[1] / sy, b[2] / sx, b[3] / sy]
    }
}

impl std::str::FromStr for CoordConvention {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "pixels" | "px" => Ok(Self::Pixels),
            "normalized" | "normalised" | "0-1" => Ok(Self::Normalized),
            "normalized_1000" | "normalised_1000" | "0-1000" => Ok(Self::Normalized1000),
            other => Err(format!(
                "unknown coordinate convention {other:?} (expected pixels, normalized or normalized_1000)"
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conventions_convert_to_pixels_and_back() {
        let (w, h) = (200, 100);
        assert_eq!(
            CoordConvention::Normalized.point_to_px([0.5, 0.25], w, h),
            [100.0, 25.0]
        );
        assert_eq!(
            CoordConvention::Normalized1000.point_to_px([500.0, 250.0], w, h),
            [100.0, 25.0]
        );
        assert_eq!(
            CoordConvention::Pixels.bbox_to_px([1.0, 2.0, 3.0, 4.0], w, h),
            [1.0, 2.0, 3.0, 4.0]
        );
        let b = [20.0, 10.0, 60.0, 90.0];
        for c in [
            CoordConvention::Pixels,
            CoordConvention::Normalized,
            CoordConvention::Normalized1000,
        ] {
            let back = c.bbox_to_px(c.bbox_from_px(b, w, h), w, h);
            for (x, y) in back.iter().zip(b) {
                assert!((x - y).abs() < 1e-9, "{c:?}: {back:?}");
            }
            assert_eq!(c.as_str().parse::<CoordConvention>(), Ok(c));
        }
    }
}
