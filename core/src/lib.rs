//! LILAC core: everything the app and the CLI share, with no GUI dependency.
//!
//! Data flows one way: scene → prompt → flow → 3D → trajectory → robot → view.
//! The paper's boxes are files:
//! - [`visual_prompt`]: the MLLM's arrow (and its rendering into `x_vp`),
//! - [`mllm`]: asking a real MLLM (or the offline proposer) for that arrow,
//! - [`model::cross_modal_adapter`], [`model::semantic_alignment_decoder`]: the flow generation module,
//! - [`nn`]: the transformer layers of the flow model and of the de-tokenizer's refiner,
//! - [`detok`]: the action de-tokenizer (3D lifting, rigid fit, refinement),
//! - [`hsr`]: Toyota HSR-B kinematics and whole-body IK,
//! - [`metrics`]: the Robot Flow evaluation protocol,
//! - [`recording`]: an episode, its flow, plan and edit history as a Rerun recording.

pub mod baselines;
pub mod byte_planes;
pub mod camera;
pub mod compute;
pub mod detok;
pub mod eval;
pub mod flow;
pub mod format;
pub mod geometry;
pub mod hsr;
pub mod labels;
pub mod limits;
pub mod metrics;
pub mod mllm;
pub mod model;
pub mod nn;
pub mod pipeline;
pub mod query_points;
pub mod recording;
pub mod rlds;
pub mod rng;
pub mod scene;
pub mod session;
pub mod stats;
pub mod synth;
#[cfg(feature = "teacher")]
pub mod teacher;
pub mod triage;
pub mod visual_prompt;

pub use camera::PinholeCamera;
pub use format::{Dataset, Episode, EpisodeError, Split};
/// Re-exported so the CLI and the app name the same geometry types as core.
pub use nalgebra;
pub use visual_prompt::{Arrow, PromptErrorLabel};

/// Number of flow steps H used throughout the paper.
pub const DEFAULT_HORIZON: usize = 8;
