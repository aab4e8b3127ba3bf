//! The synthetic Robot Flow benchmark: procedurally generated tabletop scenes rendered by CPU ray
//! casting, with exact object-centric point tracks, visibility, end-effector poses and a simulated
//! MLLM that draws visual prompts with the paper's error rates.
//!
//! - [`objects`]: the primitive object library (names, colours, sizes),
//! - [`scene`]: table, wall, lighting, object placement and camera,
//! - [`raycast`]: RGB, depth, sensor simulation and visibility,
//! - [`tasks`]: instructions and 6-DoF motions,
//! - [`mllm`]: the simulated MLLM,
//! - [`generate`]: episodes and sets on disk.

pub mod generate;
pub mod mllm;
pub mod objects;
pub mod raycast;
pub mod scene;
pub mod tasks;

pub use generate::{
    encode_episode, episode_id, generate_episode, write_set, EncodedEpisode, SynthConfig,
    SynthEpisode, SynthError,
};
pub use mllm::SimulatedMllm;
