//! The Robot Flow on-disk format, version 1 (`docs/specs/robot-flow-format.md`).
//!
//! [`Episode`] mirrors `episode.json` field for field; [`Dataset`] mirrors `dataset.json`.
//! Loading validates everything a model or the app relies on and names the file and the problem.
//! [`tracks`] holds the shape check of flow tracks and the reader of flow files (`{"tracks": ...}`).

mod dataset;
mod episode;
pub mod tracks;

pub use dataset::{Dataset, DatasetIndex, Split};
pub use episode::{EePose, Episode, EpisodeError, LoadedEpisode, PromptRecord};
pub use tracks::{check_tracks, read_flow_json, FlowFileError, TracksError};

/// The only format version this build reads and writes.
pub const FORMAT_VERSION: u32 = 1;
