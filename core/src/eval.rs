//! Evaluates any [`FlowPredictor`] on a split of a Robot Flow set with the spec's metrics, overall
//! and per task tag.
//!
//! The grey-image ablation ([`EvalConfig::grey_images`]) replaces every image by a flat grey one of
//! the same size before the predictor sees it; the arrow is still given (and a model that draws it into
//! its visual-prompt channels draws it on the grey image). It measures how much a model relies on the
//! scene: one that follows the object has to lose accuracy without it, one that only reads the arrow
//! and the instruction does not.
//!
//! The imprecise-arrow ablation ([`EvalConfig::arrow_jitter_px`]) moves the given arrow's start and
//! end by Gaussian noise, the same for an episode in every run: a person's corrected arrow is right
//! but not pixel-exact, and the error-free arrow of the benchmark is exact, so this is how much of a
//! model's accuracy with trusted arrows survives a hand-drawn one.
//!
//! The word-swap ablation ([`EvalConfig::swap_words`]) does the same for the instruction: it swaps two
//! words in every instruction (e.g. `left` and `right`, [`swap_words`]) before the predictor sees it.
//! Where those words decide the motion (the pushes), a model that reads the instruction has to lose
//! accuracy; one that ignores it, or follows the arrow alone, does not.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::flow::{FlowError, FlowPredictor, FlowQuery, Tracks};
use crate::format::{Dataset, EpisodeError, LoadedEpisode, Split};
use crate::metrics::{FlowMetrics, MetricsError, TaggedMetrics, DEFAULT_DELTA_PX};
use crate::rng::{fnv1a, Rng};
use crate::triage::{
    snap_query_start, triage_candidates, triaged_flow, TriageCandidates, TriageConfig,
    TriageContext, TriageDecision,
};
use crate::visual_prompt::{jitter_arrow, oracle_arrow, Arrow};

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
    /// With `prompt: Mllm`: triage the MLLM's arrow first ([`crate::triage`]).
    pub triage: Option<TriageConfig>,
    /// With `prompt: Mllm`: move the MLLM arrow's start to the query points' centroid first
    /// ([`crate::triage::snap_start`]), before any triage.
    pub snap_start: bool,
    /// Swap these two words in every instruction before prediction (the language-reliance
    /// ablation, [`swap_words`]); the image, arrow and query points are unchanged.
    pub swap_words: Option<[String; 2]>,
    /// Add Gaussian noise of this standard deviation (px) to the given arrow's start and end
    /// ([`jitter_arrow`]), the same noise for an episode in every run (seeded by its id): the
    /// imprecise-arrow ablation. 0: the arrow as it is.
    pub arrow_jitter_px: f64,
}

/// The seed of [`EvalConfig::arrow_jitter_px`]'s noise (with the episode id's hash as the stream).
pub const ARROW_JITTER_SEED: u64 = 0x0A77_0317;

/// The tag name that slices by the episode's recorded prompt-error category (`visual_prompt_error`)
/// instead of one of its `tags`.
pub const PROMPT_ERROR_TAG: &str = "visual_prompt_error";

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
            triage: None,
            snap_start: false,
            swap_words: None,
            arrow_jitter_px: 0.0,
        }
    }
}

/// `text` with the words `a` and `b` swapped: every word (a run of letters) that is `a` or starts
/// with it, ignoring case, gets `b` in place of that part, and the other way round, so `left` ↔
/// `right` also turns "leftwards" into "rightwards". Everything else is kept as it is.
pub fn swap_words(text: &str, a: &str, b: &str) -> String {
    let (a_low, b_low) = (a.to_lowercase(), b.to_lowercase());
    let mut out = String::with_capacity(text.len() + 8);
    let mut word = String::new();
    let flush = |word: &mut String, out: &mut String| {
        let low = word.to_lowercase();
        let swapped = [(&a_low, b), (&b_low, a)]
            .into_iter()
            .find(|(from, _)| !from.is_empty() && low.starts_with(from.as_str()))
            .and_then(|(from, to)| word.get(from.len()..).map(|rest| format!("{to}{rest}")));
        out.push_str(swapped.as_deref().unwrap_or(word));
        word.clear();
    };
    for c in text.chars() {
        if c.is_alphabetic() {
            word.push(c);
        } else {
            flush(&mut word, &mut out);
            out.push(c);
        }
    }
    flush(&mut word, &mut out);
    out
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
    /// The tag the per-tag rows are sliced by ([`EvalConfig::tag`]).
    #[serde(default = "default_tag")]
    pub tag: String,
    /// The triage thresholds the MLLM's arrows went through, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub triage: Option<TriageConfig>,
    /// Whether the MLLM arrows' starts were snapped to the query points ([`EvalConfig::snap_start`]).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub snap_start: bool,
    /// The two words swapped in every instruction ([`EvalConfig::swap_words`]), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub swapped_words: Option<[String; 2]>,
    /// The standard deviation of the noise added to the arrows ([`EvalConfig::arrow_jitter_px`]).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub arrow_jitter_px: f64,
    /// With triage: how many episodes each decision got (`dropped`, `trusted`, `as_given`).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub triage_decisions: BTreeMap<TriageDecision, usize>,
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

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

fn default_tag() -> String {
    "task".into()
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

/// One configuration of a triage sweep, measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TriageSweepRow {
    pub triage: TriageConfig,
    pub overall: FlowMetrics,
    pub per_tag: BTreeMap<String, FlowMetrics>,
    /// How many episodes each decision got.
    pub decisions: BTreeMap<TriageDecision, usize>,
}

/// A triage sweep of a split ([`evaluate_triage_sweep`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TriageSweep {
    pub model: String,
    pub split: Split,
    pub delta_px: f64,
    pub episodes: usize,
    /// Episodes that could not be loaded, predicted or scored, with the reason (the others are
    /// measured, as in [`evaluate`]).
    pub rejected: Vec<crate::detok::eval::Rejection>,
    /// Every configuration of the grid, in the grid's order.
    pub rows: Vec<TriageSweepRow>,
}

/// Measures every triage configuration of `grid` on a split with the episodes' MLLM arrows, in one
/// pass: each episode's candidate flows (without the arrow, as given, trusted) are predicted once and
/// each configuration scores the one it chooses. `cfg.prompt`, `cfg.triage`, `cfg.grey_images` and
/// `cfg.swap_words` are ignored; `cfg.snap_start` applies.
pub fn evaluate_triage_sweep(
    dataset: &Dataset,
    predictor: &dyn FlowPredictor,
    cfg: &EvalConfig,
    grid: &[TriageConfig],
    mut progress: Option<&mut dyn FnMut(usize, usize)>,
) -> Result<TriageSweep, EvalError> {
    let ids = split_ids(dataset, cfg.split)?;
    let mut sums = vec![TaggedMetrics::default(); grid.len()];
    let mut decisions = vec![BTreeMap::<TriageDecision, usize>::new(); grid.len()];
    let mut episodes = 0;
    let mut rejected = Vec::new();
    let reject = |id: &str, reason: String| crate::detok::eval::Rejection {
        id: id.to_string(),
        reason,
    };
    for (i, id) in ids.iter().enumerate() {
        match dataset.load_episode(id) {
            Err(e) => rejected.push(reject(id, format!("cannot load: {e}"))),
            Ok(loaded) => {
                if let Some(query) = query_for(&loaded, PromptMode::Mllm, cfg.snap_start) {
                    // Scored into copies first, so a failure half-way leaves the sums untouched.
                    let scored =
                        triage_candidates(predictor, &query, &triage_context(&loaded), true)
                            .map_err(|source| EvalError::Flow {
                                id: id.clone(),
                                source,
                            })
                            .and_then(|c: TriageCandidates| {
                                let mut with = sums.clone();
                                let mut chosen = Vec::with_capacity(grid.len());
                                for (k, t) in grid.iter().enumerate() {
                                    let d = t.decide(c.suspicion, query.arrow.is_some());
                                    let flow = c.flow(d).unwrap_or(&c.without_arrow);
                                    score_into(&mut with[k], &loaded, cfg, flow)?;
                                    chosen.push(d);
                                }
                                Ok((with, chosen))
                            });
                    match scored {
                        Ok((with, chosen)) => {
                            sums = with;
                            for (k, d) in chosen.into_iter().enumerate() {
                                *decisions[k].entry(d).or_insert(0) += 1;
                            }
                            episodes += 1;
                        }
                        Err(e) => rejected.push(reject(id, e.to_string())),
                    }
                }
            }
        }
        if let Some(p) = progress.as_mut() {
            p(i + 1, ids.len());
        }
    }
    if episodes == 0 {
        return Err(no_tracks(dataset, cfg.split));
    }
    let rows = grid
        .iter()
        .zip(sums.iter().zip(decisions))
        .map(|(t, (s, decisions))| TriageSweepRow {
            triage: *t,
            overall: s.overall.finish(),
            per_tag: s.finish_per_tag(),
            decisions,
        })
        .collect();
    Ok(TriageSweep {
        model: predictor.name(),
        split: cfg.split,
        delta_px: cfg.delta_px,
        episodes,
        rejected,
        rows,
    })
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

/// The tag of `loaded` that `tag_name` slices by ([`PROMPT_ERROR_TAG`] or a key of its `tags`).
fn episode_tag<'a>(loaded: &'a LoadedEpisode, tag_name: &str) -> Option<&'a str> {
    let ep = &loaded.episode;
    if tag_name == PROMPT_ERROR_TAG {
        return ep.visual_prompt_error.as_deref();
    }
    ep.tags
        .as_ref()
        .and_then(|t| t.get(tag_name))
        .map(String::as_str)
}

/// What triage reads of an episode besides the query: the MLLM's box (never the ground-truth box),
/// the depth map and `world_from_camera`.
pub fn triage_context(loaded: &LoadedEpisode) -> TriageContext<'_> {
    TriageContext {
        mllm_bbox: loaded.episode.mllm_bbox,
        depth: loaded.scene.depth.as_ref(),
        world_from_camera: loaded.episode.world_from_camera.as_ref(),
    }
}

/// Scores one loaded episode into `sums`; returns |M| of the episode and, with triage, its decision.
/// Episodes without tracks give 0.
pub fn evaluate_episode(
    loaded: &LoadedEpisode,
    predictor: &dyn FlowPredictor,
    cfg: &EvalConfig,
    sums: &mut TaggedMetrics,
) -> Result<(u64, Option<TriageDecision>), EvalError> {
    let Some(mut query) = query_for(loaded, cfg.prompt, cfg.snap_start) else {
        return Ok((0, None));
    };
    if cfg.arrow_jitter_px > 0.0 {
        let mut rng = Rng::derived(ARROW_JITTER_SEED, fnv1a(loaded.episode.id.as_bytes()));
        query.arrow = query
            .arrow
            .map(|a| jitter_arrow(&a, cfg.arrow_jitter_px, &mut rng));
    }
    let grey;
    if cfg.grey_images {
        grey = grey_image(loaded.scene.rgb.width(), loaded.scene.rgb.height());
        query.rgb = &grey;
    }
    let swapped;
    if let Some([a, b]) = &cfg.swap_words {
        swapped = swap_words(query.instruction, a, b);
        query.instruction = &swapped;
    }
    let flow_error = |source| EvalError::Flow {
        id: loaded.episode.id.clone(),
        source,
    };
    let (pred, decision) = match cfg.triage.filter(|_| cfg.prompt == PromptMode::Mllm) {
        Some(t) => {
            let triaged =
                triaged_flow(predictor, &query, &triage_context(loaded), &t).map_err(flow_error)?;
            (triaged.flow, Some(triaged.decision))
        }
        None => (predictor.predict(&query).map_err(flow_error)?, None),
    };
    Ok((score_into(sums, loaded, cfg, &pred)?, decision))
}

/// The episode's query under `mode`; with `snap` and MLLM arrows, the arrow's start snapped to the
/// query points ([`crate::triage::snap_start`]).
fn query_for(loaded: &LoadedEpisode, mode: PromptMode, snap: bool) -> Option<FlowQuery<'_>> {
    let mut query = episode_query(loaded, mode)?;
    if snap && mode == PromptMode::Mllm {
        snap_query_start(&mut query);
    }
    Some(query)
}

/// Scores `pred` of `loaded` into `sums` under its tag; returns |M| of the episode.
fn score_into(
    sums: &mut TaggedMetrics,
    loaded: &LoadedEpisode,
    cfg: &EvalConfig,
    pred: &Tracks,
) -> Result<u64, EvalError> {
    let ep = &loaded.episode;
    sums.add_episode(
        episode_tag(loaded, &cfg.tag),
        pred,
        &ep.tracks,
        ep.visibility.as_deref(),
        cfg.delta_px,
    )
    .map_err(|source| EvalError::Metrics {
        id: ep.id.clone(),
        source,
    })
}

/// The ids of a split, or [`EvalError::EmptySplit`].
fn split_ids(dataset: &Dataset, split: Split) -> Result<&[String], EvalError> {
    let ids = dataset.ids(split);
    if ids.is_empty() {
        return Err(EvalError::EmptySplit {
            root: dataset.root.clone(),
            split: split.as_str(),
        });
    }
    Ok(ids)
}

fn no_tracks(dataset: &Dataset, split: Split) -> EvalError {
    EvalError::NoTracks {
        root: dataset.root.clone(),
        split: split.as_str(),
    }
}

/// Evaluates `predictor` on a split. `progress(done, total)` is called after each episode.
pub fn evaluate(
    dataset: &Dataset,
    predictor: &dyn FlowPredictor,
    cfg: &EvalConfig,
    mut progress: Option<&mut dyn FnMut(usize, usize)>,
) -> Result<EvalReport, EvalError> {
    let ids = split_ids(dataset, cfg.split)?;
    let mut sums = TaggedMetrics::default();
    let mut resolutions = BTreeSet::new();
    let (mut episodes, mut skipped) = (0, 0);
    let mut rejected = Vec::new();
    let mut decisions = BTreeMap::new();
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
                    Ok((_, decision)) => {
                        sums = with;
                        episodes += 1;
                        if let Some(d) = decision {
                            *decisions.entry(d).or_insert(0) += 1;
                        }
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
        return Err(no_tracks(dataset, cfg.split));
    }
    Ok(EvalReport {
        model: predictor.name(),
        split: cfg.split,
        prompt: cfg.prompt,
        delta_px: cfg.delta_px,
        grey_images: cfg.grey_images,
        tag: cfg.tag.clone(),
        triage: cfg.triage.filter(|_| cfg.prompt == PromptMode::Mllm),
        snap_start: cfg.snap_start && cfg.prompt == PromptMode::Mllm,
        swapped_words: cfg.swap_words.clone(),
        arrow_jitter_px: cfg.arrow_jitter_px,
        triage_decisions: decisions,
        resolutions: resolutions.into_iter().collect(),
        episodes,
        skipped_without_tracks: skipped,
        rejected,
        points: sums.overall.count,
        overall: sums.overall.finish(),
        per_tag: sums.finish_per_tag(),
        sums,
    })
}

#[cfg(test)]
mod tests {
    use super::swap_words;

    #[test]
    fn swap_words_swaps_whole_words_and_their_extensions_both_ways() {
        assert_eq!(
            swap_words("Push the cup to the Left, then right.", "left", "right"),
            "Push the cup to the right, then left."
        );
        assert_eq!(
            swap_words("move it leftwards by pushing it", "left", "right"),
            "move it rightwards by pushing it"
        );
        // Only a word's start: "bright" and "cleft" stay.
        assert_eq!(
            swap_words("the bright cleft", "left", "right"),
            "the bright cleft"
        );
        assert_eq!(swap_words("", "left", "right"), "");
        assert_eq!(swap_words("open it", "", "right"), "open it");
    }
}
