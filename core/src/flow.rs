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
}

/// Why a prediction failed.
#[derive(Debug, thiserror::Error)]
pub enum FlowError {
    #[error("no query points given")]
    NoQueryPoints,
    #[error("horizon must be at least 2, got {0}")]
    BadHorizon(usize),
    #[error("model: {0}")]
    Model(String),
}

/// Anything that turns a [`FlowQuery`] into tracks.
pub trait FlowPredictor {
    /// A short name for tables (`zero`, `arrow`, `lilac`).
    fn name(&self) -> String;

    /// Predicts H steps of the query points.
    fn predict(&self, query: &FlowQuery<'_>) -> Result<Tracks, FlowError>;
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
