//! Filling a whole set with visual prompts (`lilac prompt`).
//!
//! Each episode is handled on its own: read `episode.json`, skip it when it needs no answer, get the
//! answer text (cache, else the endpoint; or the offline proposer), parse, check, pre-label, and
//! write `episode.json` back atomically (temporary file + rename). Because answers are cached as
//! soon as they arrive and episodes are written whole, a run killed at any point and started again
//! loses nothing and asks nothing that was answered.
//!
//! What is written into `episode.json` (the Robot Flow format's fields plus two extension fields
//! that readers ignore):
//! - `visual_prompt`: `{start, end, source}` with `source` = `model/prompt-id`, or `null`;
//! - `visual_prompt_error`: the automatic pre-label (`no_visual_prompt`, `invalid`), else absent;
//! - `mllm_bbox`: the answer's box in pixels, when usable;
//! - `mllm_answer_source` (extension): who answered, also when no arrow came back, so a rerun
//!   skips episodes this source already answered;
//! - `visual_prompt_previous` (extension): a list of the replaced `{visual_prompt,
//!   visual_prompt_error, mllm_bbox, mllm_answer_source}` records, appended to whenever an
//!   existing prompt is replaced (`--overwrite`), so its provenance is kept.
//!
//! Skipping: by default episodes that have an arrow, or that this source already answered, are
//! left alone. `all` asks every episode; an existing arrow is still only replaced with
//! `overwrite`.
//!
//! The episode JSON is edited as a JSON value, so fields this build does not know survive.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::cache::{cache_key, write_atomic, AnswerCache, CacheError};
use super::client::{ClientError, MllmClient};
use super::coords::CoordConvention;
use super::parse::parse_answer;
use super::request::{build_request, parameters, PROMPT_ID};
use super::validate::{check_answer, Proposal};
use crate::flow::FlowPredictor;
use crate::format::{Dataset, Episode, EpisodeError, LoadedEpisode};

/// Where answers come from.
pub enum AnswerSource<'a> {
    /// An OpenAI-compatible endpoint, through the cache.
    Remote {
        client: &'a MllmClient,
        cache: &'a AnswerCache,
    },
    /// The offline proposer on a flow model.
    Offline {
        predictor: &'a (dyn FlowPredictor + Sync),
        horizon: usize,
    },
}

impl AnswerSource<'_> {
    /// `visual_prompt.source` for this source's answers.
    pub fn source_label(&self) -> String {
        match self {
            AnswerSource::Remote { client, .. } => {
                super::source_label(&client.endpoint().model, PROMPT_ID)
            }
            AnswerSource::Offline { .. } => {
                super::source_label(super::offline::OFFLINE_MODEL, "flow-mean-v1")
            }
        }
    }

    fn coords(&self) -> CoordConvention {
        match self {
            AnswerSource::Remote { client, .. } => client.endpoint().coords,
            AnswerSource::Offline { .. } => CoordConvention::Pixels,
        }
    }
}

/// Options of a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PromptOptions {
    pub concurrency: usize,
    pub all: bool,
    pub overwrite: bool,
}

/// What a run did.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PromptSummary {
    pub episodes: usize,
    /// Answers that came from the endpoint (or the offline proposer) in this run.
    pub answered: usize,
    /// Answers that came from the cache.
    pub cached: usize,
    /// Episodes skipped: they had an arrow, or this source had answered them.
    pub skipped: usize,
    /// Episodes asked (`all`) whose existing arrow was kept because `overwrite` was off.
    pub kept_existing: usize,
    /// Existing prompts replaced (their provenance is in `visual_prompt_previous`).
    pub replaced: usize,
    /// Episodes written (an answer identical to the recorded one writes nothing).
    pub written: usize,
    /// Episodes now with an arrow from this run.
    pub with_arrow: usize,
    /// Corrupt cache entries found (each was asked again).
    pub corrupt_cache_entries: usize,
    /// Failures by reason (`timeout`, `rate_limited`, `server_error`, `connection`,
    /// `bad_response`, `http_status`, `episode`, `cache`, `model`); these episodes are unchanged.
    pub failed: BTreeMap<String, usize>,
    /// Automatic pre-labels given.
    pub labels: BTreeMap<String, usize>,
    /// The first few failure messages, for people.
    pub failure_examples: Vec<String>,
}

impl PromptSummary {
    pub fn failed_total(&self) -> usize {
        self.failed.values().sum()
    }
}

/// Why a run could not start.
#[derive(Debug, thiserror::Error)]
pub enum RunnerError {
    #[error(transparent)]
    Episode(#[from] EpisodeError),
}

enum Outcome {
    Skipped,
    Done {
        from_cache: bool,
        corrupt: bool,
        proposal: Proposal,
        applied: bool,
        written: bool,
        replaced: bool,
    },
    Failed {
        reason: &'static str,
        message: String,
        corrupt: bool,
    },
}

fn read_json(path: &Path) -> Result<(Episode, Value), EpisodeError> {
    let text = std::fs::read_to_string(path).map_err(|source| EpisodeError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let ep = Episode::from_json_str(&text, path)?;
    let v: Value = serde_json::from_str(&text).map_err(|source| EpisodeError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    Ok((ep, v))
}

/// An answer text and where it came from.
#[derive(Clone, Debug, PartialEq)]
pub struct CachedAnswer {
    pub content: String,
    /// It came from the cache (no request was made).
    pub from_cache: bool,
    /// The cache held a corrupt entry for this question (it was asked again and overwritten).
    pub corrupt_entry: bool,
}

/// The answer to (image, instruction) from `client`'s endpoint through `cache`: a cached answer
/// when there is one, else a request whose answer is then cached. `width`/`height` are the
/// image's size in pixels. The error carries whether a corrupt entry was met on the way. Used by
/// `lilac prompt` and by the app's "Ask MLLM", so both share one cache.
pub fn ask_cached(
    client: &MllmClient,
    cache: &AnswerCache,
    image: &[u8],
    instruction: &str,
    width: u32,
    height: u32,
) -> Result<CachedAnswer, (ClientError, bool)> {
    let endpoint = client.endpoint();
    let key = cache_key(
        image,
        instruction,
        &endpoint.model,
        PROMPT_ID,
        &parameters(endpoint),
    );
    let mut corrupt_entry = false;
    match cache.get(&key) {
        Ok(Some(entry)) => {
            return Ok(CachedAnswer {
                content: entry.content,
                from_cache: true,
                corrupt_entry: false,
            })
        }
        Ok(None) => {}
        Err(CacheError::Corrupt { .. }) => corrupt_entry = true,
        Err(CacheError::Io { .. }) => {}
    }
    let body = build_request(endpoint, image, instruction, width, height);
    let completion = client.complete(&body).map_err(|e| (e, corrupt_entry))?;
    // A cache that cannot be written costs a request next time, nothing more.
    let _ = cache.put(&key, &endpoint.model, PROMPT_ID, &completion.content);
    Ok(CachedAnswer {
        content: completion.content,
        from_cache: false,
        corrupt_entry,
    })
}

/// The answer text for an episode from a remote source: cache, else the endpoint.
fn remote_text(
    client: &MllmClient,
    cache: &AnswerCache,
    ep: &Episode,
    image: &[u8],
) -> Result<(String, bool, bool), (ClientError, bool)> {
    ask_cached(
        client,
        cache,
        image,
        &ep.instruction,
        ep.camera.width,
        ep.camera.height,
    )
    .map(|a| (a.content, a.from_cache, a.corrupt_entry))
}

fn has_prompt_record(v: &Value) -> bool {
    ["visual_prompt", "visual_prompt_error", "mllm_bbox"]
        .iter()
        .any(|k| v.get(k).is_some_and(|x| !x.is_null()))
}

fn apply(v: &mut Value, proposal: &Proposal, source: &str, overwrite: bool) -> (bool, bool) {
    let Some(obj) = v.as_object_mut() else {
        return (false, false);
    };
    let has_arrow = obj.get("visual_prompt").is_some_and(|x| !x.is_null());
    let same_source = obj.get("mllm_answer_source").and_then(Value::as_str) == Some(source);
    if has_arrow && !overwrite && !same_source {
        return (false, false);
    }
    let mut replaced = false;
    if !same_source && has_prompt_record(&Value::Object(obj.clone())) {
        let old = json!({
            "visual_prompt": obj.get("visual_prompt").cloned().unwrap_or(Value::Null),
            "visual_prompt_error": obj.get("visual_prompt_error").cloned().unwrap_or(Value::Null),
            "mllm_bbox": obj.get("mllm_bbox").cloned().unwrap_or(Value::Null),
            "mllm_answer_source": obj.get("mllm_answer_source").cloned().unwrap_or(Value::Null),
        });
        let prev = obj
            .entry("visual_prompt_previous")
            .or_insert_with(|| Value::Array(Vec::new()));
        if let Value::Array(list) = prev {
            list.push(old);
        }
        replaced = has_arrow;
    }
    obj.insert(
        "visual_prompt".into(),
        proposal.arrow.map_or(
            Value::Null,
            |a| json!({"start": a.start, "end": a.end, "source": source}),
        ),
    );
    match proposal.label {
        Some(l) => obj.insert("visual_prompt_error".into(), json!(l.as_str())),
        None => obj.remove("visual_prompt_error"),
    };
    match proposal.bbox {
        Some(b) => obj.insert("mllm_bbox".into(), json!(b)),
        None => obj.remove("mllm_bbox"),
    };
    obj.insert("mllm_answer_source".into(), json!(source));
    (true, replaced)
}

fn one(
    dataset: &Dataset,
    id: &str,
    source: &AnswerSource<'_>,
    label: &str,
    opts: &PromptOptions,
) -> Outcome {
    let dir = dataset.episode_dir(id);
    let path = dir.join("episode.json");
    let fail = |reason: &'static str, message: String| Outcome::Failed {
        reason,
        message,
        corrupt: false,
    };
    let (ep, mut v) = match read_json(&path) {
        Ok(x) => x,
        Err(e) => return fail("episode", e.to_string()),
    };
    let answered_by_us = v.get("mllm_answer_source").and_then(Value::as_str) == Some(label);
    if !opts.all && (ep.visual_prompt.is_some() || answered_by_us) {
        return Outcome::Skipped;
    }
    let (text, from_cache, corrupt) = match source {
        AnswerSource::Remote { client, cache } => {
            let image_path: PathBuf = dir.join(&ep.image);
            let image = match std::fs::read(&image_path) {
                Ok(b) => b,
                Err(e) => return fail("episode", format!("{}: {e}", image_path.display())),
            };
            match remote_text(client, cache, &ep, &image) {
                Ok(x) => x,
                Err((e, corrupt)) => {
                    return Outcome::Failed {
                        reason: e.reason(),
                        message: format!("{id}: {e}"),
                        corrupt,
                    }
                }
            }
        }
        AnswerSource::Offline { predictor, horizon } => {
            let loaded = match LoadedEpisode::load(&dir) {
                Ok(l) => l,
                Err(e) => return fail("episode", e.to_string()),
            };
            match super::offline::offline_answer(*predictor, &loaded, *horizon) {
                Ok(t) => (t, false, false),
                Err(e) => return fail("model", format!("{id}: {e}")),
            }
        }
    };
    let parsed = parse_answer(&text);
    let proposal = check_answer(
        parsed.as_ref(),
        source.coords(),
        ep.camera.width,
        ep.camera.height,
    );
    let before = v.clone();
    let (applied, replaced) = apply(&mut v, &proposal, label, opts.overwrite);
    // A rerun that changes nothing (same source, same answer) writes nothing.
    let write = applied && v != before;
    if write {
        let bytes = match serde_json::to_vec_pretty(&v) {
            Ok(b) => b,
            Err(e) => return fail("episode", format!("{id}: {e}")),
        };
        if let Err(e) = write_atomic(&path, &bytes) {
            return fail("episode", format!("{}: {e}", path.display()));
        }
    }
    Outcome::Done {
        from_cache,
        corrupt,
        proposal,
        applied,
        written: write,
        replaced,
    }
}

/// Fills the set's episodes (`ids`, or all) with answers from `source`. `on_progress(done, total)`
/// is called from the workers after each episode.
pub fn prompt_set(
    dataset: &Dataset,
    ids: Option<&[String]>,
    source: &AnswerSource<'_>,
    opts: &PromptOptions,
    on_progress: &(dyn Fn(usize, usize) + Sync),
) -> PromptSummary {
    let all_ids;
    let ids: &[String] = match ids {
        Some(i) => i,
        None => {
            all_ids = dataset.all_ids();
            &all_ids
        }
    };
    let label = source.source_label();
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let summary = Mutex::new(PromptSummary {
        episodes: ids.len(),
        ..Default::default()
    });
    let workers = opts.concurrency.clamp(1, 256).min(ids.len().max(1));
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(id) = ids.get(i) else { break };
                let outcome = one(dataset, id, source, &label, opts);
                if let Ok(mut sum) = summary.lock() {
                    match outcome {
                        Outcome::Skipped => sum.skipped += 1,
                        Outcome::Done {
                            from_cache,
                            corrupt,
                            proposal,
                            applied,
                            written,
                            replaced,
                        } => {
                            if from_cache {
                                sum.cached += 1;
                            } else {
                                sum.answered += 1;
                            }
                            sum.corrupt_cache_entries += corrupt as usize;
                            sum.written += written as usize;
                            sum.replaced += replaced as usize;
                            sum.kept_existing += !applied as usize;
                            if applied {
                                sum.with_arrow += proposal.arrow.is_some() as usize;
                                if let Some(l) = proposal.label {
                                    *sum.labels.entry(l.as_str().to_string()).or_insert(0) += 1;
                                }
                            }
                        }
                        Outcome::Failed {
                            reason,
                            message,
                            corrupt,
                        } => {
                            *sum.failed.entry(reason.to_string()).or_insert(0) += 1;
                            sum.corrupt_cache_entries += corrupt as usize;
                            if sum.failure_examples.len() < 5 {
                                sum.failure_examples.push(message);
                            }
                        }
                    }
                }
                let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                on_progress(d, ids.len());
            });
        }
    });
    summary.into_inner().unwrap_or_default()
}
