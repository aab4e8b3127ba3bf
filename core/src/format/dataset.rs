use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// Largest horizon a set may declare (the paper uses 8).
pub const MAX_HORIZON: usize = 1024;

use super::{Episode, EpisodeError, LoadedEpisode, FORMAT_VERSION};

/// A named split of a set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    Train,
    Val,
    Test,
}

impl Split {
    pub fn as_str(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
        }
    }
}

impl std::str::FromStr for Split {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "train" => Ok(Split::Train),
            "val" => Ok(Split::Val),
            "test" => Ok(Split::Test),
            other => Err(format!(
                "unknown split {other:?} (expected train, val or test)"
            )),
        }
    }
}

/// `dataset.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetIndex {
    pub format: String,
    pub version: u32,
    pub horizon: usize,
    pub splits: BTreeMap<String, Vec<String>>,
}

/// A Robot Flow set on disk: its root and its index.
#[derive(Clone, Debug)]
pub struct Dataset {
    pub root: PathBuf,
    pub index: DatasetIndex,
}

impl Dataset {
    /// Opens `root/dataset.json` and validates it.
    pub fn open(root: &Path) -> Result<Self, EpisodeError> {
        let path = root.join("dataset.json");
        let text = crate::limits::read_text(&path).map_err(|source| EpisodeError::Io {
            path: path.clone(),
            source,
        })?;
        Self::from_json_str(root, &text)
    }

    /// Parses and checks `dataset.json` text of the set at `root` (nothing else is read).
    pub fn from_json_str(root: &Path, text: &str) -> Result<Self, EpisodeError> {
        let path = root.join("dataset.json");
        let index: DatasetIndex =
            serde_json::from_str(text).map_err(|source| EpisodeError::Json {
                path: path.clone(),
                source,
            })?;
        if index.format != "robot-flow" {
            return Err(EpisodeError::WrongFormat {
                path,
                found: index.format,
            });
        }
        if index.version != FORMAT_VERSION {
            return Err(EpisodeError::WrongVersion {
                path,
                found: index.version,
            });
        }
        if index.horizon == 0 || index.horizon > MAX_HORIZON {
            return Err(EpisodeError::Invalid {
                path,
                message: format!("horizon {} must lie in 1..={MAX_HORIZON}", index.horizon),
            });
        }
        for (split, ids) in &index.splits {
            for id in ids {
                // One plain folder name under episodes/: no separators, no "..", not absolute.
                let plain = !id.is_empty()
                    && id != "."
                    && id != ".."
                    && !id.contains(['/', '\\'])
                    && crate::limits::check_relative_name(id).is_ok();
                if !plain {
                    return Err(EpisodeError::Invalid {
                        path,
                        message: format!(
                            "splits.{split}: episode id {id:?} must be one folder name under episodes/, not a path outside it"
                        ),
                    });
                }
            }
        }
        Ok(Self {
            root: root.to_path_buf(),
            index,
        })
    }

    /// Episode ids of a split (empty when the set has no such split).
    pub fn ids(&self, split: Split) -> &[String] {
        self.index
            .splits
            .get(split.as_str())
            .map_or(&[], |v| v.as_slice())
    }

    /// All episode ids over all splits, in split order train, val, test, then any others.
    pub fn all_ids(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        for s in ["train", "val", "test"] {
            if let Some(v) = self.index.splits.get(s) {
                out.extend(v.iter().cloned());
            }
        }
        for (k, v) in &self.index.splits {
            if !["train", "val", "test"].contains(&k.as_str()) {
                out.extend(v.iter().cloned());
            }
        }
        out
    }

    /// Folder of an episode.
    pub fn episode_dir(&self, id: &str) -> PathBuf {
        self.root.join("episodes").join(id)
    }

    /// Reads one episode's JSON (no images).
    pub fn read_episode(&self, id: &str) -> Result<Episode, EpisodeError> {
        Episode::read(&self.episode_dir(id).join("episode.json"))
    }

    /// Loads one episode with its images.
    pub fn load_episode(&self, id: &str) -> Result<LoadedEpisode, EpisodeError> {
        LoadedEpisode::load(&self.episode_dir(id))
    }

    /// Writes `dataset.json` for `index` under `root`.
    pub fn write_index(root: &Path, index: &DatasetIndex) -> Result<(), EpisodeError> {
        let path = root.join("dataset.json");
        let text = serde_json::to_string_pretty(index).map_err(|source| EpisodeError::Json {
            path: path.clone(),
            source,
        })?;
        std::fs::write(&path, text).map_err(|source| EpisodeError::Io { path, source })
    }
}
