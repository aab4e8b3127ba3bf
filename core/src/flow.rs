//! The flow-prediction interface shared by baselines and the LILAC model, so evaluation, the CLI
//! and the app treat every predictor alike.

use crate::camera::PinholeCamera;
use crate::scene::RgbImage;
use crate::visual_prompt::Arrow;

/// Flow for H steps: `tracks[t][n] = [x, y]` in pixels of the query image; step 0 equals the query points.
pub type Tracks = Vec<Vec<[f64; 2]>>;

/// What a predictor is given: one image, the instruction, the (optional) arrow and the step-0 points.
#[derive(Clone, Copy, Debug)]
pub struct FlowQuery<'a> {
    pub rgb: &'a RgbImage,
    pub camera: &'a PinholeCamera,
    pub instruction: &'a str,
    /// The visual prompt; `None` when there is none (no MLLM arrow, or the "no prompt" condition).
    pub arrow: Option<Arrow>,
    /// Step-0 query points, `[x, y]` pixels.
    pub query_points: &'a [[f64; 2]],
    /// Number of steps H to produce (including step 0).
    pub horizon: usize,
    /// Whether a person drew or checked the arrow (true), or it comes from an MLLM and may be wrong
    /// (false). A model trained with a trust input follows a trusted arrow instead of hedging
    /// against the MLLM's error habits; other predictors ignore it.
    pub arrow_trusted: bool,
}

/// Why a prediction failed.
#[derive(Debug, thiserror::Error)]
pub enum FlowError {
    #[error("no query points given")]
    NoQueryPoints,
    #[error("horizon must be at least 2, got {0}")]
    BadHorizon(usize),
    /// The model's computation failed (shapes, a kernel).
    #[error("model: {0}")]
    Candle(#[from] candle_core::Error),
}

/// Anything that turns a [`FlowQuery`] into tracks.
pub trait FlowPredictor {
    /// A short name for tables (`zero`, `arrow`, `lilac`).
    fn name(&self) -> String;

    /// Predicts H steps of the query points.
    fn predict(&self, query: &FlowQuery<'_>) -> Result<Tracks, FlowError>;
}

impl<P: FlowPredictor + ?Sized> FlowPredictor for Box<P> {
    fn name(&self) -> String {
        (**self).name()
    }

    fn predict(&self, query: &FlowQuery<'_>) -> Result<Tracks, FlowError> {
        (**self).predict(query)
    }
}

/// Checks the parts of a query every predictor relies on.
pub fn check_query(query: &FlowQuery<'_>) -> Result<(), FlowError> {
    if query.query_points.is_empty() {
        return Err(FlowError::NoQueryPoints);
    }
    if query.horizon < 2 {
        return Err(FlowError::BadHorizon(query.horizon));
    }
    Ok(())
}

/// The query points of an episode: its ground-truth step-0 points when it has tracks, else an
/// `n`-point grid inside the target box, else a small grid around the arrow's start. Empty when the
/// episode has none of these.
pub fn default_query_points(episode: &crate::format::Episode, n: usize) -> Vec<[f64; 2]> {
    if let Some(first) = episode.tracks.first() {
        if !first.is_empty() {
            return first.clone();
        }
    }
    let grid = |b: [f64; 4]| -> Vec<[f64; 2]> {
        let side = (n as f64).sqrt().ceil().max(1.0) as usize;
        let mut pts = Vec::with_capacity(side * side);
        for j in 0..side {
            for i in 0..side {
                let fx = (i as f64 + 0.5) / side as f64;
                let fy = (j as f64 + 0.5) / side as f64;
                pts.push([b[0] + fx * (b[2] - b[0]), b[1] + fy * (b[3] - b[1])]);
            }
        }
        pts.truncate(n.max(1));
        pts
    };
    if let Some(b) = episode.target_bbox {
        return grid(b);
    }
    if let Some(a) = episode.mllm_arrow() {
        let r = 0.04 * episode.camera.width.max(episode.camera.height) as f64;
        return grid([
            a.start[0] - r,
            a.start[1] - r,
            a.start[0] + r,
            a.start[1] + r,
        ]);
    }
    Vec::new()
}
