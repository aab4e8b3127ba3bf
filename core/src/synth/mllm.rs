//! The simulated MLLM: draws the visual-prompt arrow (and the target box) for an episode, starting
//! from the error-free arrow and injecting the failure categories at the rates the paper measured on
//! 100 GPT-4o prompts (Table "Error categories"): 37 failures, of which incorrect end point 12,
//! overly short 6, incorrect start point 5, invalid 5, reversed direction 5, no prompt 4.

use crate::rng::Rng;
use crate::visual_prompt::{oracle_arrow, Arrow, PromptErrorLabel};

/// The paper's counts per 100 prompts, in the order of [`PromptErrorLabel::ALL`].
pub const PAPER_RATES_PER_100: [(PromptErrorLabel, u32); 7] = [
    (PromptErrorLabel::Ok, 63),
    (PromptErrorLabel::IncorrectEndPoint, 12),
    (PromptErrorLabel::OverlyShort, 6),
    (PromptErrorLabel::IncorrectStartPoint, 5),
    (PromptErrorLabel::Invalid, 5),
    (PromptErrorLabel::ReversedDirection, 5),
    (PromptErrorLabel::NoVisualPrompt, 4),
];

/// What the simulated MLLM answered.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MllmAnswer {
    /// `None` for `no_visual_prompt`.
    pub arrow: Option<Arrow>,
    pub label: PromptErrorLabel,
    /// The MLLM's box of the target object, `[x_min, y_min, x_max, y_max]`.
    pub bbox: [f64; 4],
}

/// Samples a label at the paper's rates.
pub fn sample_label(rng: &mut Rng) -> PromptErrorLabel {
    let mut u = rng.below(100) as u32;
    for (label, count) in PAPER_RATES_PER_100 {
        if u < count {
            return label;
        }
        u -= count;
    }
    PromptErrorLabel::Ok
}

/// The simulated MLLM. `image_size` is `(width, height)` in pixels.
#[derive(Clone, Copy, Debug)]
pub struct SimulatedMllm {
    /// Inject errors at the paper's rates; `false` always answers the (slightly noisy) correct arrow.
    pub inject_errors: bool,
    /// Standard deviation of endpoint noise on correct arrows, as a fraction of the image width.
    pub noise_frac: f64,
}

impl Default for SimulatedMllm {
    fn default() -> Self {
        Self {
            inject_errors: true,
            noise_frac: 0.015,
        }
    }
}

impl SimulatedMllm {
    /// Draws the arrow for ground-truth `tracks` (H × N) of the target in box `bbox`.
    /// Returns `None` when the tracks are empty (no arrow can be derived).
    pub fn answer(
        &self,
        tracks: &[Vec<[f64; 2]>],
        bbox: [f64; 4],
        image_size: (u32, u32),
        rng: &mut Rng,
    ) -> Option<MllmAnswer> {
        let truth = oracle_arrow(tracks)?;
        let (w, h) = (image_size.0 as f64, image_size.1 as f64);
        if !self.inject_errors {
            return Some(MllmAnswer {
                arrow: Some(truth),
                label: PromptErrorLabel::Ok,
                bbox,
            });
        }
        let sigma = self.noise_frac * w;
        let jitter =
            |p: [f64; 2], rng: &mut Rng| [p[0] + sigma * rng.normal(), p[1] + sigma * rng.normal()];
        let start = jitter(truth.start, rng);
        let end = jitter(truth.end, rng);
        let v = [end[0] - start[0], end[1] - start[1]];
        let len = (v[0] * v[0] + v[1] * v[1]).sqrt();
        let diag = ((bbox[2] - bbox[0]).powi(2) + (bbox[3] - bbox[1]).powi(2)).sqrt();
        let label = sample_label(rng);
        // A point at least `min_px` away from `p`, inside the image.
        let far_from = |p: [f64; 2], min_px: f64, rng: &mut Rng| -> [f64; 2] {
            let r = min_px * rng.range(1.0, 2.0);
            let a = rng.range(0.0, std::f64::consts::TAU);
            let q = [p[0] + r * a.cos(), p[1] + r * a.sin()];
            // Reflect into the image so the point stays plausible but wrong.
            let fold = |v: f64, hi: f64| {
                if v < 0.0 {
                    -v
                } else if v > hi {
                    2.0 * hi - v
                } else {
                    v
                }
            };
            [
                fold(q[0], w - 1.0).clamp(0.0, w - 1.0),
                fold(q[1], h - 1.0).clamp(0.0, h - 1.0),
            ]
        };
        let arrow = match label {
            PromptErrorLabel::Ok => Some(Arrow::new(start, end)),
            PromptErrorLabel::IncorrectEndPoint => {
                let wrong = far_from(end, (0.5 * len).max(0.2 * w), rng);
                Some(Arrow::new(start, wrong))
            }
            PromptErrorLabel::OverlyShort => {
                let f = rng.range(0.08, 0.3);
                Some(Arrow::new(
                    start,
                    [start[0] + f * v[0], start[1] + f * v[1]],
                ))
            }
            PromptErrorLabel::IncorrectStartPoint => {
                let wrong = far_from(start, diag.max(0.15 * w), rng);
                Some(Arrow::new(wrong, end))
            }
            PromptErrorLabel::Invalid => match rng.below(3) {
                // Degenerate: start and end coincide.
                0 => Some(Arrow::new(start, start)),
                // Outside the image.
                1 => {
                    let s = [w * rng.range(1.1, 1.6), h * rng.range(-0.6, -0.1)];
                    Some(Arrow::new(
                        s,
                        [
                            s[0] + rng.range(-0.3, 0.3) * w,
                            s[1] + rng.range(-0.3, 0.3) * h,
                        ],
                    ))
                }
                // Unrelated to the scene: corner to corner.
                _ => {
                    let s = [rng.range(0.0, 0.1) * w, rng.range(0.0, 0.1) * h];
                    Some(Arrow::new(s, [w - 1.0 - s[0], h - 1.0 - s[1]]))
                }
            },
            PromptErrorLabel::ReversedDirection => {
                Some(Arrow::new(start, [start[0] - v[0], start[1] - v[1]]))
            }
            PromptErrorLabel::NoVisualPrompt => None,
        };
        Some(MllmAnswer { arrow, label, bbox })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tracks() -> crate::flow::Tracks {
        vec![
            vec![[40.0, 60.0], [44.0, 62.0]],
            vec![[60.0, 50.0], [64.0, 52.0]],
            vec![[90.0, 40.0], [94.0, 42.0]],
        ]
    }

    #[test]
    fn oracle_mode_returns_the_true_arrow() {
        let mllm = SimulatedMllm {
            inject_errors: false,
            ..Default::default()
        };
        let a = mllm
            .answer(
                &tracks(),
                [38.0, 58.0, 46.0, 64.0],
                (128, 128),
                &mut Rng::new(1),
            )
            .unwrap();
        assert_eq!(a.label, PromptErrorLabel::Ok);
        assert_eq!(a.arrow, oracle_arrow(&tracks()));
    }

    #[test]
    fn labels_change_the_arrow_as_described() {
        let mllm = SimulatedMllm::default();
        let truth = oracle_arrow(&tracks()).unwrap();
        let mut rng = Rng::new(9);
        let mut seen = std::collections::BTreeSet::new();
        for _ in 0..400 {
            let a = mllm
                .answer(&tracks(), [38.0, 58.0, 46.0, 64.0], (128, 128), &mut rng)
                .unwrap();
            seen.insert(a.label);
            match a.label {
                PromptErrorLabel::NoVisualPrompt => assert!(a.arrow.is_none()),
                PromptErrorLabel::OverlyShort => {
                    assert!(a.arrow.unwrap().length_px() < 0.5 * truth.length_px())
                }
                PromptErrorLabel::ReversedDirection => {
                    let arrow = a.arrow.unwrap();
                    let dot = (arrow.end[0] - arrow.start[0]) * (truth.end[0] - truth.start[0])
                        + (arrow.end[1] - arrow.start[1]) * (truth.end[1] - truth.start[1]);
                    assert!(dot < 0.0);
                }
                _ => assert!(a.arrow.is_some()),
            }
        }
        assert_eq!(seen.len(), 7);
    }
}
