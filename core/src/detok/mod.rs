//! The action de-tokenizer (paper §III-D): 2D flow + depth + intrinsics → 6-DoF end-effector trajectory.
//!
//! Stage 1 ([`coarse`]): lift the step-0 track points with depth ([`lift`]), fit the object's rigid
//! motion per step from the 2D tracks ([`rigid`]; as a planar motion for objects that slide on their
//! support, [`planar`]), and carry a grasp pose with it.
//! Stage 2 ([`refine`]): an autoregressive transformer decoder over coarse-pose and flow tokens,
//! cross-attending to text and image features, predicts residuals on the coarse poses ([`train`] fits it).
//! [`eval`] scores the whole pipeline against ground-truth end-effector trajectories, per episode or split.

pub mod coarse;
pub mod encoders;
pub mod eval;
pub mod lift;
pub mod planar;
pub mod refine;
pub mod rigid;
pub mod surface;
pub mod train;

pub use coarse::{coarse_trajectory, CoarseTrajectory, DetokConfig};
pub use lift::{LiftConfig, LiftedPoints};
pub use rigid::{RigidConfig, RigidFit};

/// Why a trajectory could not be produced.
#[derive(Debug, thiserror::Error)]
pub enum DetokError {
    #[error("no depth map: the action de-tokenizer needs depth to lift the flow to 3D")]
    NoDepth,
    #[error("no track points given")]
    NoPoints,
    #[error("none of the {points} step-0 track points has a valid depth reading (holes, or outside the image)")]
    NoValidDepth { points: usize },
    #[error("depth map is {depth_w}x{depth_h} but the camera is {cam_w}x{cam_h}")]
    DepthSize {
        depth_w: u32,
        depth_h: u32,
        cam_w: u32,
        cam_h: u32,
    },
    #[error("step {step}: only {usable} usable points (visible at this step, with depth at step 0); the rigid fit needs at least {needed}")]
    TooFewPoints {
        step: usize,
        usable: usize,
        needed: usize,
    },
    #[error("step {step}: no rigid motion explains the tracks ({usable} usable points, fewer than 3 inliers)")]
    NoConsensus { step: usize, usable: usize },
    #[error("bad input: {0}")]
    Shape(String),
    /// The refinement decoder's computation failed (shapes, a kernel).
    #[error("refinement model: {0}")]
    Candle(#[from] candle_core::Error),
    #[error("refinement model: refinement config is not valid JSON: {0}")]
    ConfigJson(#[source] serde_json::Error),
    /// A config field that sizes memory or divides lies outside its range.
    #[error("refinement model: refinement config is not usable: {0}")]
    BadConfig(#[source] crate::model::ConfigError),
    /// A file of the checkpoint could not be read or is not usable; names the file.
    #[error("{}: {source}", path.display())]
    File {
        path: std::path::PathBuf,
        #[source]
        source: Box<DetokError>,
    },
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("refinement model: refinement weights are not valid safetensors: {0}")]
    NotSafetensors(#[source] candle_core::Error),
    #[error("refinement model: refinement weights do not match the config: {0}")]
    Weights(#[source] candle_core::Error),
    /// The config could not be written as JSON.
    #[error("refinement model: {0}")]
    SerializeConfig(#[source] serde_json::Error),
    #[error("refinement model: {}: cannot write weights: {source}", path.display())]
    WriteWeights {
        path: std::path::PathBuf,
        #[source]
        source: candle_core::Error,
    },
    #[error("refinement model: {}: cannot write config: {source}", path.display())]
    WriteConfig {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
}
