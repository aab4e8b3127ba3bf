//! The visual prompt: the arrow an MLLM (or a person) draws from the object towards its goal.
//!
//! The arrow is stored as start and end points in pixels; [`render_arrow`] draws it onto the RGB image,
//! giving the paper's `x_vp`.

use serde::{Deserialize, Serialize};

/// The paper's six failure categories of MLLM visual prompts, plus `ok`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum PromptErrorLabel {
    Ok,
    IncorrectEndPoint,
    OverlyShort,
    IncorrectStartPoint,
    Invalid,
    ReversedDirection,
    NoVisualPrompt,
}

impl PromptErrorLabel {
    /// All labels in the order of the spec.
    pub const ALL: [PromptErrorLabel; 7] = [
        PromptErrorLabel::Ok,
        PromptErrorLabel::IncorrectEndPoint,
        PromptErrorLabel::OverlyShort,
        PromptErrorLabel::IncorrectStartPoint,
        PromptErrorLabel::Invalid,
        PromptErrorLabel::ReversedDirection,
        PromptErrorLabel::NoVisualPrompt,
    ];

    /// The label as written on disk (`incorrect_end_point`, ...).
    pub fn as_str(self) -> &'static str {
        match self {
            PromptErrorLabel::Ok => "ok",
            PromptErrorLabel::IncorrectEndPoint => "incorrect_end_point",
            PromptErrorLabel::OverlyShort => "overly_short",
            PromptErrorLabel::IncorrectStartPoint => "incorrect_start_point",
            PromptErrorLabel::Invalid => "invalid",
            PromptErrorLabel::ReversedDirection => "reversed_direction",
            PromptErrorLabel::NoVisualPrompt => "no_visual_prompt",
        }
    }

    /// Parses an on-disk label.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|e| e.as_str() == s)
    }
}

/// An arrow in pixel coordinates of the episode's image.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Arrow {
    pub start: [f64; 2],
    pub end: [f64; 2],
}

impl Arrow {
    pub fn new(start: [f64; 2], end: [f64; 2]) -> Self {
        Self { start, end }
    }

    /// Length in pixels.
    pub fn length_px(&self) -> f64 {
        let dx = self.end[0] - self.start[0];
        let dy = self.end[1] - self.start[1];
        (dx * dx + dy * dy).sqrt()
    }

    /// Both endpoints finite and within ±[`crate::limits::MAX_ABS_PIXEL`]: what files may hold.
    pub fn is_in_range(&self) -> bool {
        self.start
            .iter()
            .chain(self.end.iter())
            .all(|v| crate::limits::pixel_ok(*v))
    }

    /// Both endpoints finite.
    pub fn is_finite(&self) -> bool {
        self.start
            .iter()
            .chain(self.end.iter())
            .all(|v| v.is_finite())
    }
}

/// The error-free ("oracle") arrow of an episode with ground-truth tracks: from the centroid of the
/// visible step-0 points to the centroid of the same points at the last step. `None` without tracks.
pub fn oracle_arrow(tracks: &[Vec<[f64; 2]>]) -> Option<Arrow> {
    let first = tracks.first()?;
    let last = tracks.last()?;
    if first.is_empty() || first.len() != last.len() {
        return None;
    }
    Some(Arrow::new(mean_point(first)?, mean_point(last)?))
}

/// The largest arrow jitter the CLI accepts (px): beyond it the arrow no longer says where to go.
pub const MAX_ARROW_JITTER_PX: f64 = 32.0;

/// `arrow` with independent Gaussian noise of standard deviation `sigma_px` added to each coordinate
/// of its start and its end: a person's arrow, drawn by hand on a screen, is right but not
/// pixel-exact. Training with it (`lilac train --trusted-arrow-jitter`) makes a trusted arrow a strong
/// hint rather than the answer, so the model has to find the exact motion in the image; evaluating with
/// it (`lilac eval --arrow-jitter`) measures how much a model suffers from an imprecise arrow. A
/// non-positive or non-finite `sigma_px` returns the arrow unchanged.
pub fn jitter_arrow(arrow: &Arrow, sigma_px: f64, rng: &mut crate::rng::Rng) -> Arrow {
    if !(sigma_px.is_finite() && sigma_px > 0.0) {
        return *arrow;
    }
    let mut shift = |v: f64| v + sigma_px * rng.normal();
    Arrow::new(
        [shift(arrow.start[0]), shift(arrow.start[1])],
        [shift(arrow.end[0]), shift(arrow.end[1])],
    )
}

/// The mean of 2-D points; `None` for none.
pub fn mean_point(points: &[[f64; 2]]) -> Option<[f64; 2]> {
    if points.is_empty() {
        return None;
    }
    let n = points.len() as f64;
    let (sx, sy) = points
        .iter()
        .fold((0.0, 0.0), |(x, y), p| (x + p[0], y + p[1]));
    Some([sx / n, sy / n])
}

/// The colour of a rendered visual prompt (pure red, as in the paper's figures).
pub const ARROW_RGB: [u8; 3] = [255, 0, 0];

/// Renders `arrow` onto a copy of `rgb`: a red, anti-aliased shaft with a filled triangular head, the
/// shaft `max(1, min(W, H) / 64)` px thick and the head scaled with it. This is the paper's `x_vp`.
/// A non-finite arrow leaves the image unchanged; a zero-length one draws a dot.
pub fn render_arrow(rgb: &crate::scene::RgbImage, arrow: &Arrow) -> crate::scene::RgbImage {
    let thickness_px = (rgb.width().min(rgb.height()) as f64 / 64.0).max(1.0);
    render_arrow_with_thickness(rgb, arrow, thickness_px)
}

/// [`render_arrow`] with an explicit shaft thickness in pixels (the head scales with it).
pub fn render_arrow_with_thickness(
    rgb: &crate::scene::RgbImage,
    arrow: &Arrow,
    thickness_px: f64,
) -> crate::scene::RgbImage {
    let mut out = rgb.clone();
    if !arrow.is_finite() || rgb.width() == 0 || rgb.height() == 0 || !thickness_px.is_finite() {
        return out;
    }
    let (w, h) = (rgb.width() as f64, rgb.height() as f64);
    let thickness_px = thickness_px.max(1.0);
    let half = thickness_px / 2.0;
    let [sx, sy] = arrow.start;
    let [ex, ey] = arrow.end;
    let len = arrow.length_px();
    let (dx, dy) = if len > 1e-9 {
        ((ex - sx) / len, (ey - sy) / len)
    } else {
        (1.0, 0.0)
    };
    let (px, py) = (-dy, dx);
    // Head: at most 40 % of the arrow, at least 3 shaft widths.
    let head_len = (4.0 * thickness_px).max(4.0).min(0.4 * len);
    let head_half_w = 0.6 * head_len.max(2.0 * thickness_px);
    let (bx, by) = (ex - head_len * dx, ey - head_len * dy);
    let tri = [
        [ex, ey],
        [bx + head_half_w * px, by + head_half_w * py],
        [bx - head_half_w * px, by - head_half_w * py],
    ];
    // Signed distance to the triangle's edges (negative inside), counter-clockwise or not.
    let orient = {
        let [a, b, c] = tri;
        ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])).signum()
    };
    let tri_sd = |x: f64, y: f64| {
        let mut sd = f64::NEG_INFINITY;
        for i in 0..3 {
            let a = tri[i];
            let b = tri[(i + 1) % 3];
            let (ux, uy) = (b[0] - a[0], b[1] - a[1]);
            let l = (ux * ux + uy * uy).sqrt().max(1e-9);
            // Outward normal distance.
            let d = -orient * (ux * (y - a[1]) - uy * (x - a[0])) / l;
            sd = sd.max(d);
        }
        sd
    };
    // Shaft from the start to the head's base.
    let shaft_end = if len > head_len { [bx, by] } else { [sx, sy] };
    let seg_dist = |x: f64, y: f64| {
        let (vx, vy) = (shaft_end[0] - sx, shaft_end[1] - sy);
        let l2 = vx * vx + vy * vy;
        let t = if l2 > 1e-12 {
            (((x - sx) * vx + (y - sy) * vy) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (cx, cy) = (sx + t * vx - x, sy + t * vy - y);
        (cx * cx + cy * cy).sqrt()
    };
    let margin = head_half_w + thickness_px + 2.0;
    let x0 = (sx.min(ex) - margin).floor().max(0.0) as u32;
    let y0 = (sy.min(ey) - margin).floor().max(0.0) as u32;
    let x1 = (sx.max(ex) + margin).ceil().min(w - 1.0).max(0.0) as u32;
    let y1 = (sy.max(ey) + margin).ceil().min(h - 1.0).max(0.0) as u32;
    if x0 > x1 || y0 > y1 {
        return out;
    }
    for y in y0..=y1 {
        for x in x0..=x1 {
            let (fx, fy) = (x as f64, y as f64);
            let shaft = (half + 0.5 - seg_dist(fx, fy)).clamp(0.0, 1.0);
            let head = if len > 1e-9 {
                (0.5 - tri_sd(fx, fy)).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let cover = shaft.max(head);
            if cover > 0.0 {
                let p = out.get_pixel_mut(x, y);
                for (channel, arrow_value) in p.0.iter_mut().zip(ARROW_RGB) {
                    let v = *channel as f64 * (1.0 - cover) + arrow_value as f64 * cover;
                    *channel = v.round().clamp(0.0, 255.0) as u8;
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod render_tests {
    use super::*;
    use crate::scene::RgbImage;

    #[test]
    fn arrow_is_red_along_the_shaft_and_at_the_head_only() {
        let img = RgbImage::from_pixel(128, 128, image::Rgb([200, 200, 200]));
        let out = render_arrow(&img, &Arrow::new([20.0, 64.0], [100.0, 64.0]));
        assert_eq!(out.get_pixel(40, 64).0, [255, 0, 0]);
        assert_eq!(out.get_pixel(99, 64).0, [255, 0, 0]);
        // The head is wider than the shaft.
        assert!(
            out.get_pixel(96, 66).0[1] < 100,
            "head not wider than shaft"
        );
        assert!(
            out.get_pixel(40, 68).0 == [200, 200, 200],
            "shaft too thick"
        );
        // Far away and behind the start: untouched.
        assert_eq!(out.get_pixel(10, 10).0, [200, 200, 200]);
        assert_eq!(out.get_pixel(10, 64).0, [200, 200, 200]);
        assert_eq!(out.get_pixel(110, 64).0, [200, 200, 200]);
    }

    #[test]
    fn non_finite_arrow_leaves_image_unchanged_and_outside_arrows_do_not_panic() {
        let img = RgbImage::from_pixel(32, 24, image::Rgb([1, 2, 3]));
        assert_eq!(
            render_arrow(&img, &Arrow::new([f64::NAN, 0.0], [1.0, 1.0])),
            img
        );
        let _ = render_arrow(&img, &Arrow::new([-500.0, -500.0], [-400.0, -450.0]));
        let _ = render_arrow(&img, &Arrow::new([5.0, 5.0], [5.0, 5.0]));
    }
}

#[cfg(test)]
mod jitter_tests {
    use super::*;
    use crate::rng::Rng;

    #[test]
    fn jitter_moves_both_ends_by_the_given_spread_and_zero_keeps_the_arrow() {
        let arrow = Arrow::new([40.0, 50.0], [80.0, 30.0]);
        let mut rng = Rng::new(3);
        assert_eq!(jitter_arrow(&arrow, 0.0, &mut rng), arrow);
        assert_eq!(jitter_arrow(&arrow, f64::NAN, &mut rng), arrow);
        let n = 4000;
        let (mut sum_sq, mut sum) = ([0.0f64; 4], [0.0f64; 4]);
        for _ in 0..n {
            let j = jitter_arrow(&arrow, 3.0, &mut rng);
            let d = [
                j.start[0] - arrow.start[0],
                j.start[1] - arrow.start[1],
                j.end[0] - arrow.end[0],
                j.end[1] - arrow.end[1],
            ];
            for k in 0..4 {
                sum[k] += d[k];
                sum_sq[k] += d[k] * d[k];
            }
        }
        for k in 0..4 {
            let mean = sum[k] / n as f64;
            let std = (sum_sq[k] / n as f64 - mean * mean).sqrt();
            assert!(mean.abs() < 0.2, "coordinate {k}: mean shift {mean}");
            assert!((std - 3.0).abs() < 0.2, "coordinate {k}: spread {std}");
        }
        // The same generator state gives the same arrow.
        let (mut a, mut b) = (Rng::new(9), Rng::new(9));
        assert_eq!(
            jitter_arrow(&arrow, 2.0, &mut a),
            jitter_arrow(&arrow, 2.0, &mut b)
        );
    }
}
