//! The visual prompt: the arrow an MLLM (or a person) draws from the object towards its goal.
//!
//! The arrow is stored as start and end points in pixels; [`render_arrow`] draws it onto the RGB image,
//! giving the paper's `x_vp`.

use serde::{Deserialize, Serialize};

/// The paper's six failure categories of MLLM visual prompts, plus `ok`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum PromptError {
    Ok,
    IncorrectEndPoint,
    OverlyShort,
    IncorrectStartPoint,
    Invalid,
    ReversedDirection,
    NoVisualPrompt,
}

impl PromptError {
    /// All labels in the order of the spec.
    pub const ALL: [PromptError; 7] = [
        PromptError::Ok,
        PromptError::IncorrectEndPoint,
        PromptError::OverlyShort,
        PromptError::IncorrectStartPoint,
        PromptError::Invalid,
        PromptError::ReversedDirection,
        PromptError::NoVisualPrompt,
    ];

    /// The label as written on disk (`incorrect_end_point`, ...).
    pub fn as_str(self) -> &'static str {
        match self {
            PromptError::Ok => "ok",
            PromptError::IncorrectEndPoint => "incorrect_end_point",
            PromptError::OverlyShort => "overly_short",
            PromptError::IncorrectStartPoint => "incorrect_start_point",
            PromptError::Invalid => "invalid",
            PromptError::ReversedDirection => "reversed_direction",
            PromptError::NoVisualPrompt => "no_visual_prompt",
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

    /// Both endpoints finite.
    pub fn is_finite(&self) -> bool {
        self.start.iter().chain(self.end.iter()).all(|v| v.is_finite())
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
    let n = first.len() as f64;
    let mean = |pts: &[[f64; 2]]| {
        let s = pts.iter().fold([0.0, 0.0], |a, p| [a[0] + p[0], a[1] + p[1]]);
        [s[0] / n, s[1] / n]
    };
    Some(Arrow::new(mean(first), mean(last)))
}
