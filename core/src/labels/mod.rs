//! The error-analysis labelling workflow on top of [`crate::session`]: agreement between annotators
//! ([`agreement`]), merging annotators' session files ([`merge`]), the paper's error table
//! ([`summary`]), the labelling queue ([`queue`]) and a ranking of MLLM arrows by how likely they are
//! wrong ([`suspicion`]).
//!
//! Entries of different session files are matched by [`EntryKey`]: the set folder's *name* (the last
//! component of `set_path`, since annotators open the same set from different places) and the episode
//! id.

pub mod agreement;
pub mod cues;
pub mod merge;
pub mod queue;
pub mod summary;
pub mod suspicion;

use std::collections::BTreeMap;

use crate::session::{EpisodeSession, Session};
use crate::visual_prompt::PromptErrorLabel;

/// The categories in the order of the paper's error table (failures by frequency, then correct).
pub const PAPER_ORDER: [PromptErrorLabel; 7] = [
    PromptErrorLabel::IncorrectEndPoint,
    PromptErrorLabel::OverlyShort,
    PromptErrorLabel::IncorrectStartPoint,
    PromptErrorLabel::Invalid,
    PromptErrorLabel::ReversedDirection,
    PromptErrorLabel::NoVisualPrompt,
    PromptErrorLabel::Ok,
];

/// Index of a label in [`PAPER_ORDER`].
pub fn paper_index(label: PromptErrorLabel) -> usize {
    PAPER_ORDER
        .iter()
        .position(|l| *l == label)
        .unwrap_or(PAPER_ORDER.len() - 1)
}

/// The paper's name of a category, as printed in tables.
pub fn display_name(label: PromptErrorLabel) -> &'static str {
    match label {
        PromptErrorLabel::IncorrectEndPoint => "incorrect end point",
        PromptErrorLabel::OverlyShort => "overly short",
        PromptErrorLabel::IncorrectStartPoint => "incorrect start point",
        PromptErrorLabel::Invalid => "invalid",
        PromptErrorLabel::ReversedDirection => "reversed direction",
        PromptErrorLabel::NoVisualPrompt => "no visual prompt",
        PromptErrorLabel::Ok => "correct",
    }
}

/// How entries of different files are matched: set folder name and episode id.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct EntryKey {
    pub set_name: String,
    pub episode_id: String,
}

impl EntryKey {
    pub fn of(e: &EpisodeSession) -> Self {
        Self {
            set_name: set_name(&e.set_path),
            episode_id: e.episode_id.clone(),
        }
    }
}

/// The last component of a set path (`/data/sets/a/` → `a`); the whole string when it has none.
pub fn set_name(set_path: &str) -> String {
    let trimmed = set_path.trim_end_matches(['/', '\\']);
    trimmed
        .rsplit(['/', '\\'])
        .next()
        .filter(|s| !s.is_empty())
        .unwrap_or(trimmed)
        .to_string()
}

/// The labelled entries of a session by key (an entry without a label is left out).
pub fn labels_by_key(session: &Session) -> BTreeMap<EntryKey, PromptErrorLabel> {
    session
        .episodes
        .iter()
        .filter_map(|e| Some((EntryKey::of(e), e.error_label?)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_names_ignore_the_folder_it_lives_in() {
        assert_eq!(set_name("/data/sets/a/"), "a");
        assert_eq!(set_name("C:\\sets\\b"), "b");
        assert_eq!(set_name("c"), "c");
        assert_eq!(paper_index(PromptErrorLabel::Ok), 6);
        assert_eq!(paper_index(PromptErrorLabel::IncorrectEndPoint), 0);
    }
}
