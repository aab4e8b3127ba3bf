//! Checking an answer against the image and pre-labelling it with the paper's error categories.
//!
//! What the machine can tell on its own, without the ground truth:
//! - no parseable arrow (nothing parsed, an explicit `null`, a box without an arrow, an empty
//!   answer) → [`PromptErrorLabel::NoVisualPrompt`];
//! - an arrow with a non-finite coordinate, an endpoint off the image (more than half a pixel
//!   outside), or start and end closer than [`MIN_ARROW_PX`] → [`PromptErrorLabel::Invalid`].
//!
//! Anything else is left unlabelled: whether an arrow is correct, too short or reversed needs a
//! person (or the ground truth). A box that is degenerate (zero width or height), non-finite or
//! entirely off the image is dropped with a note; it does not make the arrow invalid.
//! The labels are pre-labels: a person confirms them.

use crate::visual_prompt::{Arrow, PromptErrorLabel};

use super::coords::CoordConvention;
use super::parse::ParsedAnswer;

/// Arrows shorter than this (pixels) are degenerate.
pub const MIN_ARROW_PX: f64 = 1.0;

/// A checked answer in the episode's pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct Proposal {
    /// The arrow, when the model gave one (kept even when `invalid`, so a person sees it).
    pub arrow: Option<Arrow>,
    /// The target's box, `[x_min, y_min, x_max, y_max]` pixels, when usable.
    pub bbox: Option<[f64; 4]>,
    /// The automatic pre-label, `None` when the machine cannot tell.
    pub label: Option<PromptErrorLabel>,
    /// Why the label (or a dropped box), for people.
    pub notes: Vec<String>,
}

fn inside(p: [f64; 2], w: f64, h: f64) -> bool {
    p[0] >= -0.5 && p[1] >= -0.5 && p[0] <= w - 0.5 && p[1] <= h - 0.5
}

/// Converts `answer` (in `coords`) to pixels of a `width_px` × `height_px` image and checks it.
pub fn check_answer(
    answer: Option<&ParsedAnswer>,
    coords: CoordConvention,
    width_px: u32,
    height_px: u32,
) -> Proposal {
    let (w, h) = (width_px as f64, height_px as f64);
    let mut notes = Vec::new();
    let Some(a) = answer else {
        return Proposal {
            arrow: None,
            bbox: None,
            label: Some(PromptErrorLabel::NoVisualPrompt),
            notes: vec!["no arrow could be parsed from the answer".into()],
        };
    };
    let bbox = a.bbox.and_then(|b| {
        let b = coords.bbox_to_px(b, width_px, height_px);
        if b.iter().any(|v| !v.is_finite()) {
            notes.push("box dropped: non-finite".into());
            None
        } else if b[2] - b[0] < 1e-6 || b[3] - b[1] < 1e-6 {
            notes.push("box dropped: zero width or height".into());
            None
        } else if b[2] < -0.5 || b[3] < -0.5 || b[0] > w - 0.5 || b[1] > h - 0.5 {
            notes.push("box dropped: outside the image".into());
            None
        } else {
            Some(b)
        }
    });
    let (Some(s), Some(e)) = (a.start, a.end) else {
        notes.push("the answer has no arrow".into());
        return Proposal {
            arrow: None,
            bbox,
            label: Some(PromptErrorLabel::NoVisualPrompt),
            notes,
        };
    };
    let arrow = Arrow::new(
        coords.point_to_px(s, width_px, height_px),
        coords.point_to_px(e, width_px, height_px),
    );
    let label = if !arrow.is_finite() {
        notes.push("arrow has a non-finite coordinate".into());
        Some(PromptErrorLabel::Invalid)
    } else if !inside(arrow.start, w, h) || !inside(arrow.end, w, h) {
        notes.push(format!(
            "arrow ({:.1}, {:.1}) → ({:.1}, {:.1}) leaves the {width_px}x{height_px} image",
            arrow.start[0], arrow.start[1], arrow.end[0], arrow.end[1]
        ));
        Some(PromptErrorLabel::Invalid)
    } else if arrow.length_px() < MIN_ARROW_PX {
        notes.push(format!(
            "arrow is degenerate ({:.2} px long)",
            arrow.length_px()
        ));
        Some(PromptErrorLabel::Invalid)
    } else {
        None
    };
    Proposal {
        // A non-finite arrow cannot be stored (the format requires finite points).
        arrow: arrow.is_finite().then_some(arrow),
        bbox,
        label,
        notes,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ans(s: [f64; 2], e: [f64; 2], b: Option<[f64; 4]>) -> ParsedAnswer {
        ParsedAnswer {
            start: Some(s),
            end: Some(e),
            bbox: b,
        }
    }

    #[test]
    fn labels_what_the_machine_can_tell() {
        let px = CoordConvention::Pixels;
        let ok = check_answer(
            Some(&ans(
                [10.0, 10.0],
                [50.0, 40.0],
                Some([5.0, 5.0, 20.0, 20.0]),
            )),
            px,
            64,
            48,
        );
        assert_eq!(ok.label, None);
        assert_eq!(ok.bbox, Some([5.0, 5.0, 20.0, 20.0]));
        assert_eq!(
            check_answer(None, px, 64, 48).label,
            Some(PromptErrorLabel::NoVisualPrompt)
        );
        let boxed_only = ParsedAnswer {
            bbox: Some([1.0, 1.0, 5.0, 5.0]),
            ..Default::default()
        };
        let p = check_answer(Some(&boxed_only), px, 64, 48);
        assert_eq!(p.label, Some(PromptErrorLabel::NoVisualPrompt));
        assert!(p.bbox.is_some());
        let off = check_answer(Some(&ans([10.0, 10.0], [70.0, 10.0], None)), px, 64, 48);
        assert_eq!(off.label, Some(PromptErrorLabel::Invalid));
        assert!(off.arrow.is_some());
        let dot = check_answer(Some(&ans([10.0, 10.0], [10.2, 10.0], None)), px, 64, 48);
        assert_eq!(dot.label, Some(PromptErrorLabel::Invalid));
        let nan = check_answer(Some(&ans([f64::NAN, 1.0], [2.0, 2.0], None)), px, 64, 48);
        assert_eq!(nan.label, Some(PromptErrorLabel::Invalid));
        assert_eq!(nan.arrow, None);
        let flat = check_answer(
            Some(&ans([1.0, 1.0], [9.0, 9.0], Some([3.0, 3.0, 3.0, 8.0]))),
            px,
            64,
            48,
        );
        assert_eq!((flat.label, flat.bbox), (None, None));
        // Normalised answers are scaled before the check: 0.5 of 64 px is inside.
        let n = check_answer(
            Some(&ans([0.1, 0.1], [0.5, 0.9], None)),
            CoordConvention::Normalized,
            64,
            48,
        );
        assert_eq!(n.label, None);
        assert_eq!(n.arrow.unwrap().end, [32.0, 43.2]);
    }
}
