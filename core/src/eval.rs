//! Evaluates any [`FlowPredictor`] on a split of a Robot Flow set with the spec's metrics, overall
//! and per task tag.
//!
//! The grey-image ablation ([`EvalConfig::grey_images`]) replaces every image by a flat grey one of
//! the same size before the predictor sees it; the arrow is still given (and a model that draws it into
//! its visual-prompt channels draws it on the grey image). It measures how much a model relies on the
//! scene: one that follows the object has to lose accuracy without it, one that only reads the arrow
//! and the instruction does not.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::flow::{FlowError, FlowPredictor, FlowQuery};
use crate::format::{Dataset, EpisodeError, LoadedEpisode, Split};
use crate::metrics::{FlowMetrics, MetricsError, TaggedMetrics, DEFAULT_DELTA_PX};
use crate::visual_prompt::{oracle_arrow, Arrow};

/// Which arrow the predictor is given.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PromptMode {
    /// The episode's recorded `visual_prompt` (the MLLM's; may be null).
    Mllm,
    /// The error-free arrow of the ground-truth tracks.
    Oracle,
    /// No arrow at all.
    None,
}

impl PromptMode {
    pub fn as_str(self) -> &'static str {
        match self {
            PromptMode::Mllm => "mllm",
            PromptMode::Oracle => "oracle",
            PromptMode::None => "none",
        }
    }
}

impl std::str::FromStr for PromptMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "mllm" => Ok(PromptMode::Mllm),
            "oracle" => Ok(PromptMode::Oracle),
            "none" => Ok(PromptMode::None),
            other => Err(format!(
                "unknown prompt mode {other:?} (expected mllm, oracle or none)"
            )),
        }
    }
}

/// Evaluation settings.
#[derive(Clone, Debug, PartialEq)]
pub struct EvalConfig {
    pub split: Split,
    pub prompt: PromptMode,
    /// Motion threshold δ, pixels.
    pub delta_px: f64,
    /// The tag results are sliced by.
    pub tag: String,
    /// Replace every image by flat grey ([`GREY_LEVEL`]) before prediction (the image-reliance
    /// ablation); the arrow, instruction and query points are unchanged.
    pub grey_images: bool,
}

/// The grey value (all three channels) of the grey-image ablation: the middle of the 8-bit range.
pub const GREY_LEVEL: u8 = 128;

/// A flat grey image of `width` × `height` pixels.
pub fn grey_image(width: u32, height: u32) -> crate::scene::RgbImage {
    crate::scene::RgbImage::from_pixel(width, height, image::Rgb([GREY_LEVEL; 3]))
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            split: Split::Test,
            prompt: PromptMode::Mllm,
            delta_px: DEFAULT_DELTA_PX,
            tag: "task".into(),
            grey_images: false,
        }
    }
}

/// The result of an evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    pub model: String,
    pub split: Split,
    pub prompt: PromptMode,
    pub delta_px: f64,
    /// Whether the images were replaced by flat grey (the image-reliance ablation).
    #[serde(default)]
    pub grey_images: bool,
    /// Distinct image sizes of the evaluated episodes, e.g. `["128x128"]` (pixel errors are at these).
    pub resolutions: Vec<String>,
    /// Episodes scored.
    pub episodes: usize,
    /// Episodes of the split without tracks (e.g. imported from RLDS), not scored.
    pub skipped_without_tracks: usize,
    /// Episodes that could not be loaded or scored, each with its reason (the others are scored).
    #[serde(default)]
    pub rejected: Vec<crate::detok::eval::Rejection>,
    /// |M|: evaluated (episode, n, t) entries.
    pub points: u64,
    pub overall: FlowMetrics,
    pub per_tag: BTreeMap<String, FlowMetrics>,
    /// Raw sums, so reports of disjoint parts can be merged.
    pub sums: TaggedMetrics,
}

/// Why an evaluation failed.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Episode(#[from] EpisodeError),
    #[error("episode {id}: prediction failed: {source}")]
    Flow { id: String, source: FlowError },
    #[error("episode {id}: cannot score prediction: {source}")]
    Metrics { id: String, source: MetricsError },
    #[error("{root}: split {split} is empty")]
    EmptySplit { root: PathBuf, split: &'static str },
    #[error("{root}: no episode of split {split} has ground-truth tracks")]
    NoTracks { root: PathBuf, split: &'static str },
}

/// The arrow an episode gets under `mode`.
pub fn arrow_for(loaded: &LoadedEpisode, mode: PromptMode) -> Option<Arrow> {
    match mode {
        PromptMode::Mllm => loaded.episode.mllm_arrow(),
        PromptMode::Oracle => oracle_arrow(&loaded.episode.tracks),
        PromptMode::None => None,
    }
}

/// The query that asks a predictor for an episode's flow: its image, instruction and step-0 track
/// points over its horizon, with the arrow `mode` gives (the error-free arrow counts as trusted, like
/// an arrow a person corrected). `None` when the episode has no tracks.
pub fn episode_query(loaded: &LoadedEpisode, mode: PromptMode) -> Option<FlowQuery<'_>> {
    let ep = &loaded.episode;
    Some(FlowQuery {
        rgb: &loaded.scene.rgb,
        camera: &loaded.scene.camera,
        instruction: &ep.instruction,
        arrow: arrow_for(loaded, mode),
        query_points: ep.tracks.first()?,
        horizon: ep.tracks.len(),
        arrow_trusted: mode == PromptMode::Oracle,
    })
}

/// Scores one loaded episode into `sums`; returns |M| of the episode. Episodes without tracks give 0.
pub fn evaluate_episode(
    loaded: &LoadedEpisode,
    predictor: &dyn FlowPredictor,
    cfg: &EvalConfig,
    sums: &mut TaggedMetrics,
) -> Result<u64, EvalError> {
    let ep = &loaded.episode;
    let id = ep.id.clone();
    let Some(mut query) = episode_query(loaded, cfg.prompt) else {
        return Ok(0);
    };
    let grey;
    if cfg.grey_images {
        grey = grey_image(loaded.scene.rgb.width(), loaded.scene.rgb.height());
        query.rgb = &grey;
    }
    let pred = predictor
        .predict(&query)
        .map_err(|source| EvalError::Flow {
            id: id.clone(),
            source,
        })?;
    let tag = ep
        .tags
        .as_ref()
        .and_then(|t| t.get(&cfg.tag))
        .map(String::as_str);
    sums.add_episode(
        tag,
        &pred,
        &ep.tracks,
        ep.visibility.as_deref(),
        cfg.delta_px,
    )
    .map_err(|source| EvalError::Metrics { id, source })
}

/// Evaluates `predictor` on a split. `progress(done, total)` is called after each episode.
pub fn evaluate(
    dataset: &Dataset,
    predictor: &dyn FlowPredictor,
    cfg: &EvalConfig,
    mut progress: Option<&mut dyn FnMut(usize, usize)>,
) -> Result<EvalReport, EvalError> {
    let ids = dataset.ids(cfg.split);
    if ids.is_empty() {
        return Err(EvalError::EmptySplit {
            root: dataset.root.clone(),
            split: cfg.split.as_str(),
        });
    }
    let mut sums = TaggedMetrics::default();
    let mut resolutions = BTreeSet::new();
    let (mut episodes, mut skipped) = (0, 0);
    let mut rejected = Vec::new();
    let reject = |id: &str, reason: String| crate::detok::eval::Rejection {
        id: id.to_string(),
        reason,
    };
    for (i, id) in ids.iter().enumerate() {
        match dataset.load_episode(id) {
            Err(e) => rejected.push(reject(id, format!("cannot load: {e}"))),
            Ok(loaded) if loaded.episode.tracks.is_empty() => skipped += 1,
            Ok(loaded) => {
                // Scored into a copy first, so a failure half-way leaves the sums untouched.
                let mut with = sums.clone();
                match evaluate_episode(&loaded, predictor, cfg, &mut with) {
                    Ok(_) => {
                        sums = with;
                        episodes += 1;
                        resolutions.insert(format!(
                            "{}x{}",
                            loaded.scene.camera.width, loaded.scene.camera.height
                        ));
                    }
                    Err(e) => rejected.push(reject(id, e.to_string())),
                }
            }
        }
        if let Some(p) = progress.as_mut() {
            p(i + 1, ids.len());
        }
    }
    if episodes == 0 {
        return Err(EvalError::NoTracks {
            root: dataset.root.clone(),
            split: cfg.split.as_str(),
        });
    }
    Ok(EvalReport {
        model: predictor.name(),
        split: cfg.split,
        prompt: cfg.prompt,
        delta_px: cfg.delta_px,
        grey_images: cfg.grey_images,
        resolutions: resolutions.into_iter().collect(),
        episodes,
        skipped_without_tracks: skipped,
        rejected,
        points: sums.overall.count,
        overall: sums.overall.finish(),
        per_tag: sums
            .per_tag
            .iter()
            .map(|(k, v)| (k.clone(), v.finish()))
            .collect(),
        sums,
    })
}
