use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::camera::{IntrinsicsError, PinholeCamera};
use crate::scene::{self, DepthMap, Scene, SceneError};
use crate::visual_prompt::{Arrow, PromptErrorLabel};

use super::tracks::{check_tracks, TracksError};
use super::FORMAT_VERSION;

/// The arrow as recorded in `episode.json`: start, end and who drew it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PromptRecord {
    pub start: [f64; 2],
    pub end: [f64; 2],
    #[serde(default)]
    pub source: String,
}

impl PromptRecord {
    pub fn arrow(&self) -> Arrow {
        Arrow::new(self.start, self.end)
    }
}

/// One end-effector pose in the camera frame: position in metres, rotation as `[x, y, z, w]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EePose {
    pub position: [f64; 3],
    pub rotation: [f64; 4],
}

fn default_depth_scale() -> Option<f64> {
    Some(0.001)
}

/// `episode.json`, field for field. Unknown fields are ignored so sets written elsewhere load.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    pub format: String,
    pub version: u32,
    pub id: String,
    #[serde(default)]
    pub source: String,
    #[serde(default)]
    pub instruction: String,
    pub image: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth: Option<String>,
    #[serde(
        default = "default_depth_scale",
        skip_serializing_if = "Option::is_none"
    )]
    pub depth_scale: Option<f64>,
    pub camera: PinholeCamera,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub world_from_camera: Option<[[f64; 4]; 4]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_bbox: Option<[f64; 4]>,
    /// H steps × N points × `[x, y]`; empty for episodes without tracks (e.g. imported from RLDS).
    #[serde(default)]
    pub tracks: crate::flow::Tracks,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub visibility: Option<Vec<Vec<bool>>>,
    #[serde(default)]
    pub visual_prompt: Option<PromptRecord>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub visual_prompt_error: Option<String>,
    /// Extension: the box of the target object the MLLM answered together with its arrow
    /// (`[x_min, y_min, x_max, y_max]` pixels); present even when it drew no arrow.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mllm_bbox: Option<[f64; 4]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ee_trajectory: Option<Vec<EePose>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tags: Option<BTreeMap<String, String>>,
    /// Fields this build does not know — extensions other tools wrote, e.g. `lilac prompt`'s
    /// `mllm_answer_source` and `visual_prompt_previous` — kept as they are, so that reading and
    /// writing an episode back loses nothing.
    #[serde(flatten, default)]
    pub extensions: BTreeMap<String, serde_json::Value>,
}

/// Everything that can be wrong with an episode, each naming the file.
#[derive(Debug, thiserror::Error)]
pub enum EpisodeError {
    #[error("{path}: cannot read: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not valid episode JSON: {source}")]
    Json {
        path: PathBuf,
        source: serde_json::Error,
    },
    #[error("{path}: format is {found:?}, expected \"robot-flow-episode\"")]
    WrongFormat { path: PathBuf, found: String },
    #[error(
        "{path}: version {found} is not supported (this build reads version {FORMAT_VERSION})"
    )]
    WrongVersion { path: PathBuf, found: u32 },
    #[error("{path}: camera: {source}")]
    Camera {
        path: PathBuf,
        source: IntrinsicsError,
    },
    #[error("{path}: {source}")]
    Tracks {
        path: PathBuf,
        #[source]
        source: TracksError,
    },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error(transparent)]
    Scene(#[from] SceneError),
}

impl Episode {
    /// Parses and validates `episode.json` text; `path` is only used in messages.
    pub fn from_json_str(text: &str, path: &Path) -> Result<Self, EpisodeError> {
        let ep: Episode = serde_json::from_str(text).map_err(|source| EpisodeError::Json {
            path: path.to_path_buf(),
            source,
        })?;
        ep.validate(path)?;
        Ok(ep)
    }

    /// Reads and validates `episode.json` (the images are not read).
    pub fn read(path: &Path) -> Result<Self, EpisodeError> {
        let text = crate::limits::read_text(path).map_err(|source| EpisodeError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_json_str(&text, path)
    }

    /// Horizon H (number of steps in `tracks`); 0 when the episode has no tracks.
    pub fn horizon(&self) -> usize {
        self.tracks.len()
    }

    /// Number of tracked points N; 0 when the episode has no tracks.
    pub fn num_points(&self) -> usize {
        self.tracks.first().map_or(0, |s| s.len())
    }

    /// The MLLM's arrow, if it drew one.
    pub fn mllm_arrow(&self) -> Option<Arrow> {
        self.visual_prompt.as_ref().map(PromptRecord::arrow)
    }

    /// The parsed error label (`None` when absent).
    pub fn prompt_error(&self) -> Option<PromptErrorLabel> {
        self.visual_prompt_error
            .as_deref()
            .and_then(PromptErrorLabel::parse)
    }

    /// Whether [`Self::visual_prompt_error`] is an automatic pre-label that `lilac prompt` wrote
    /// with a model's answer (`mllm_answer_source` is present) rather than a category recorded with
    /// the set (the synthetic benchmark's ground truth, or a team's earlier labels).
    pub fn prompt_error_is_automatic(&self) -> bool {
        self.extensions.contains_key("mllm_answer_source")
    }

    /// Visibility of point `n` at step `t` (absent visibility means visible).
    pub fn visible(&self, t: usize, n: usize) -> bool {
        self.visibility
            .as_ref()
            .and_then(|v| v.get(t))
            .and_then(|row| row.get(n))
            .copied()
            .unwrap_or(true)
    }

    /// Checks every structural rule of the spec.
    pub fn validate(&self, path: &Path) -> Result<(), EpisodeError> {
        let invalid = |message: String| EpisodeError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        if self.format != "robot-flow-episode" {
            return Err(EpisodeError::WrongFormat {
                path: path.to_path_buf(),
                found: self.format.clone(),
            });
        }
        if self.version != FORMAT_VERSION {
            return Err(EpisodeError::WrongVersion {
                path: path.to_path_buf(),
                found: self.version,
            });
        }
        self.camera
            .validate()
            .map_err(|source| EpisodeError::Camera {
                path: path.to_path_buf(),
                source,
            })?;
        if let Some(s) = self.depth_scale {
            if !(s.is_finite() && s > 0.0) {
                return Err(invalid(format!("depth_scale must be positive, got {s}")));
            }
        }
        let names = [("image", Some(&self.image)), ("depth", self.depth.as_ref())];
        for (field, name) in names {
            if let Some(name) = name {
                crate::limits::check_relative_name(name)
                    .map_err(|message| invalid(format!("{field} {message}")))?;
            }
        }
        let (w, h) = (self.camera.width as f64, self.camera.height as f64);
        if let Some(b) = self.target_bbox {
            if b.iter().any(|v| !v.is_finite()) || b[0] > b[2] || b[1] > b[3] {
                return Err(invalid(format!(
                    "target_bbox {b:?} is not [x_min, y_min, x_max, y_max]"
                )));
            }
            if b[2] < -0.5 || b[3] < -0.5 || b[0] > w - 0.5 || b[1] > h - 0.5 {
                return Err(invalid(format!(
                    "target_bbox {b:?} lies outside the {w}x{h} image"
                )));
            }
        }
        check_tracks(&self.tracks).map_err(|source| EpisodeError::Tracks {
            path: path.to_path_buf(),
            source,
        })?;
        let n = self.num_points();
        if let Some(vis) = &self.visibility {
            if vis.len() != self.tracks.len() || vis.iter().any(|row| row.len() != n) {
                return Err(invalid(format!(
                    "visibility must be {} x {n} like tracks, got {} rows",
                    self.tracks.len(),
                    vis.len()
                )));
            }
        }
        if let Some(vp) = &self.visual_prompt {
            if !vp.arrow().is_in_range() {
                return Err(invalid(format!(
                    "visual_prompt {:?} -> {:?} has a non-finite point or one beyond ±1e6 px",
                    vp.start, vp.end
                )));
            }
        }
        if let Some(label) = &self.visual_prompt_error {
            if PromptErrorLabel::parse(label).is_none() {
                let known: Vec<_> = PromptErrorLabel::ALL.iter().map(|e| e.as_str()).collect();
                return Err(invalid(format!(
                    "visual_prompt_error {label:?} is not one of {}",
                    known.join(", ")
                )));
            }
        }
        if let Some(b) = self.mllm_bbox {
            if b.iter().any(|v| !crate::limits::pixel_ok(*v)) || b[0] > b[2] || b[1] > b[3] {
                return Err(invalid(format!(
                    "mllm_bbox {b:?} is not [x_min, y_min, x_max, y_max] within ±1e6 px"
                )));
            }
        }
        if let Some(traj) = &self.ee_trajectory {
            if !self.tracks.is_empty() && traj.len() != self.tracks.len() {
                return Err(invalid(format!(
                    "ee_trajectory has {} poses but tracks has {} steps",
                    traj.len(),
                    self.tracks.len()
                )));
            }
            for (t, pose) in traj.iter().enumerate() {
                let q = pose.rotation;
                let norm = (q.iter().map(|v| v * v).sum::<f64>()).sqrt();
                if (norm - 1.0).abs() >= 1e-3 || pose.position.iter().any(|v| !v.is_finite()) {
                    return Err(invalid(format!(
                        "ee_trajectory[{t}] must have a finite position and a unit quaternion (norm {norm:.4})"
                    )));
                }
            }
        }
        Ok(())
    }

    /// Writes `episode.json` into `dir` (pretty, stable field order).
    pub fn write(&self, dir: &Path) -> Result<(), EpisodeError> {
        let path = dir.join("episode.json");
        let text = serde_json::to_string_pretty(self).map_err(|source| EpisodeError::Json {
            path: path.clone(),
            source,
        })?;
        std::fs::write(&path, text).map_err(|source| EpisodeError::Io { path, source })
    }
}

/// An episode with its images read and checked against the camera.
#[derive(Clone, Debug)]
pub struct LoadedEpisode {
    pub episode: Episode,
    /// Folder holding `episode.json`.
    pub dir: PathBuf,
    pub scene: Scene,
}

impl LoadedEpisode {
    /// Loads `dir/episode.json` and its images from disk.
    pub fn load(dir: &Path) -> Result<Self, EpisodeError> {
        let json = dir.join("episode.json");
        let text = crate::limits::read_text(&json).map_err(|source| EpisodeError::Io {
            path: json.clone(),
            source,
        })?;
        Self::from_parts(dir, &text, |name| {
            let path = crate::limits::resolve_inside(dir, name).map_err(|message| {
                SceneError::Invalid {
                    path: json.clone(),
                    message: format!("file {message}"),
                }
            })?;
            crate::limits::read_capped(&path, crate::limits::MAX_FILE_BYTES)
                .map_err(|source| SceneError::Io { path, source })
        })
    }

    /// Loads an episode from its JSON text and a function that reads the files it names (relative to
    /// the episode folder). Used for bundled assets and the web build, where there is no filesystem.
    pub fn from_parts(
        dir: &Path,
        episode_json: &str,
        read_file: impl Fn(&str) -> Result<Vec<u8>, SceneError>,
    ) -> Result<Self, EpisodeError> {
        let json = dir.join("episode.json");
        let episode = Episode::from_json_str(episode_json, &json)?;
        let rgb_path = dir.join(&episode.image);
        let rgb = scene::decode_rgb(&read_file(&episode.image)?, &rgb_path)?;
        let cam = episode.camera;
        if rgb.width() != cam.width || rgb.height() != cam.height {
            return Err(EpisodeError::Invalid {
                path: json,
                message: format!(
                    "camera is {}x{} but {} is {}x{}",
                    cam.width,
                    cam.height,
                    episode.image,
                    rgb.width(),
                    rgb.height()
                ),
            });
        }
        let depth = match &episode.depth {
            Some(name) => {
                let scale = episode.depth_scale.unwrap_or(0.001);
                let depth_path = dir.join(name);
                let d: DepthMap = scene::decode_depth_png(&read_file(name)?, scale, &depth_path)?;
                scene::check_same_size(&rgb, &d, &rgb_path, &depth_path)?;
                Some(d)
            }
            None => None,
        };
        let scene = Scene {
            name: episode.id.clone(),
            rgb,
            depth,
            camera: cam,
        };
        Ok(Self {
            episode,
            dir: dir.to_path_buf(),
            scene,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::Episode;

    #[test]
    fn an_answer_source_marks_the_category_as_automatic() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../assets/default-set/episodes/synth-000000/episode.json"
        );
        let text = std::fs::read_to_string(path).expect("the bundled episode is there");
        let mut ep: Episode = serde_json::from_str(&text).expect("a valid episode");
        assert!(ep.visual_prompt_error.is_some());
        assert!(!ep.prompt_error_is_automatic(), "recorded with the set");
        ep.extensions.insert(
            "mllm_answer_source".into(),
            serde_json::json!("test-model/arrow-v1"),
        );
        assert!(ep.prompt_error_is_automatic());
    }
}
