//! Training the LILAC flow model: AdamW with warm-up and cosine decay, seeded shuffling, per-epoch
//! validation ADE (both decodings, the better one is kept), the best checkpoint written to `out`, and
//! resumable state (weights, optimizer moments, epoch, history) in `<out stem>.train/` beside it.
//!
//! The frozen teacher is passed in as a closure so this module needs no `teacher` feature; its
//! embeddings of all instructions are computed once and cached in the state folder.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use candle_core::{backprop::GradStore, DType, Device, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use serde::{Deserialize, Serialize};

use crate::format::{Dataset, Split};
use crate::metrics::MetricsAccumulator;
use crate::rng::Rng;
use crate::visual_prompt::{jitter_arrow, oracle_arrow};

use super::augment::PhotometricAugment;
use super::batch::{make_batch, ArrowChoice, Example};
use super::checkpoint::{self, CheckpointError};
use super::config::{DecodeMode, LilacConfig};
use super::lilac::LilacModel;
use super::loss;

/// The frozen teacher: unit sentence embeddings of the given sentences, or a message.
pub type TeacherFn<'a> = dyn FnMut(&[String]) -> Result<Vec<Vec<f32>>, String> + 'a;

/// Hyper-parameters of one training run (stored in the state so a resumed run continues alike).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    pub model: LilacConfig,
    pub epochs: usize,
    pub batch_size: usize,
    pub lr: f64,
    pub weight_decay: f64,
    pub warmup_steps: usize,
    pub seed: u64,
    /// Train with `L_sem` (false: the `w/o L_sem` ablation).
    pub use_sem: bool,
    /// Weight of `L_sem` (mean L1 over the 384 dimensions, so small in magnitude).
    pub sem_weight: f64,
    /// Weight of the text encoder's distillation loss.
    pub distill_weight: f64,
    /// Probability of showing the oracle arrow instead of the MLLM's during training.
    pub oracle_arrow_prob: f64,
    /// Probability of showing no arrow at all (drawn before the oracle/MLLM choice), so the model's
    /// answer without an arrow, which the arrow triage falls back to, is trained more often than the
    /// MLLM's own "no visual prompt" rate.
    #[serde(default)]
    pub no_arrow_prob: f64,
    /// Gaussian noise (px, at the episode's resolution) added to a trusted (error-free) arrow's start
    /// and end in training ([`crate::visual_prompt::jitter_arrow`]): a person's arrow is right but not
    /// pixel-exact, and an exact one lets the model read the motion off the arrow without the image.
    /// 0: the error-free arrow as it is.
    #[serde(default)]
    pub trusted_arrow_jitter_px: f64,
    /// Gaussian noise (input px) added to teacher-forcing inputs of steps ≥ 1.
    pub point_noise_px: f32,
    /// Validation uses at most this many episodes of the val split.
    pub val_max_episodes: usize,
    /// Use at most this many training episodes (all when `None`).
    pub max_train_episodes: Option<usize>,
    /// Global gradient-norm clip.
    pub grad_clip: f64,
    /// Random photometric changes of the training images (`None`: the images as rendered).
    #[serde(default)]
    pub photometric: Option<PhotometricAugment>,
    /// Decay of an exponential moving average of the weights, updated after every optimiser step;
    /// with it, validation and the checkpoint use the averaged weights (see [`WeightAverage`]).
    #[serde(default)]
    pub ema_decay: Option<f64>,
}

impl TrainConfig {
    /// Defaults for a model config.
    pub fn new(model: LilacConfig) -> Self {
        Self {
            model,
            epochs: 12,
            batch_size: 32,
            lr: 1e-3,
            weight_decay: 0.01,
            warmup_steps: 100,
            seed: 0,
            use_sem: true,
            sem_weight: 10.0,
            distill_weight: 1.0,
            oracle_arrow_prob: 0.5,
            no_arrow_prob: 0.0,
            trusted_arrow_jitter_px: 0.0,
            point_noise_px: 0.5,
            val_max_episodes: 300,
            max_train_episodes: None,
            grad_clip: 1.0,
            photometric: None,
            ema_decay: None,
        }
    }
}

/// Why training failed.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Data(#[from] crate::format::EpisodeError),
    #[error("{0}")]
    Invalid(String),
    #[error(transparent)]
    Config(#[from] crate::model::ConfigError),
    #[error("teacher: {0}")]
    Teacher(String),
    #[error("{path}: {message}")]
    State { path: PathBuf, message: String },
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("model: {0}")]
    Candle(#[from] candle_core::Error),
}

/// The losses of one step (or an epoch mean).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Losses {
    pub total: f64,
    pub flow: f64,
    pub sem: f64,
    pub distill: f64,
}

/// One finished epoch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    pub epoch: usize,
    pub train: Losses,
    /// Validation ADE (px at the episodes' resolution, δ = 1 px, error-free arrows; states written
    /// before that hold the MLLM arrows' ADE) with argmax, expected-value and local expected-value
    /// decoding (NaN in states written before the last existed).
    pub val_ade_argmax: f64,
    pub val_ade_expected: f64,
    #[serde(default = "nan")]
    pub val_ade_local: f64,
    pub samples_per_s: f64,
    /// Wall time of the run so far, seconds.
    pub elapsed_s: f64,
}

fn nan() -> f64 {
    f64::NAN
}

/// What a progress callback is told.
#[derive(Debug)]
pub enum TrainEvent<'a> {
    Started {
        train_episodes: usize,
        val_episodes: usize,
        steps_per_epoch: usize,
        start_epoch: usize,
        epochs: usize,
    },
    Step {
        epoch: usize,
        step: usize,
        steps_per_epoch: usize,
        losses: Losses,
        samples_per_s: f64,
    },
    Epoch(&'a EpochRecord),
}

/// The resumable state (`state.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrainState {
    pub config: TrainConfig,
    /// Epochs finished.
    pub epochs_done: usize,
    pub optimizer_step: usize,
    pub best_val_ade: Option<f64>,
    pub best_epoch: Option<usize>,
    pub best_decode: Option<DecodeMode>,
    pub history: Vec<EpochRecord>,
    pub train_episodes: usize,
    pub val_episodes: usize,
    pub elapsed_s: f64,
}

/// The result of a run.
pub type TrainReport = TrainState;

/// The state folder of a checkpoint path: `<dir>/<stem>.train/`.
pub fn state_dir(out: &Path) -> PathBuf {
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "lilac".into());
    out.with_file_name(format!("{stem}.train"))
}

/// AdamW whose moments can be saved and restored.
struct AdamW {
    vars: Vec<(String, Var)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    decay: Vec<bool>,
    step: usize,
    beta1: f64,
    beta2: f64,
    eps: f64,
    weight_decay: f64,
}

/// An exponential moving average of the trained weights (Polyak averaging).
///
/// After every optimiser step `avg ← d·avg + (1 − d)·w`, with the decay warmed up as
/// `d_t = min(d, (1 + t) / (10 + t))` so the first steps do not tie the average to the random
/// initialisation. The average of the last ~`1 / (1 − d)` steps sits nearer the centre of the
/// region the noisy optimiser wanders in than any one step's weights, which matters for a small
/// model trained briefly with a large learning rate: its per-point outputs jitter from step to step
/// (most visibly on the straight-line tasks, where the right answer is "follow the arrow").
struct WeightAverage {
    decay: f64,
    avg: Vec<Tensor>,
}

impl WeightAverage {
    fn new(decay: f64, vars: &[(String, Var)]) -> candle_core::Result<Self> {
        let avg = vars
            .iter()
            .map(|(_, v)| Ok(v.as_tensor().copy()?.detach()))
            .collect::<candle_core::Result<_>>()?;
        Ok(Self { decay, avg })
    }

    fn update(&mut self, vars: &[(String, Var)], step: usize) -> candle_core::Result<()> {
        let d = self.decay.min((1.0 + step as f64) / (10.0 + step as f64));
        for (a, (_, v)) in self.avg.iter_mut().zip(vars) {
            // Detached: the average must not keep the autograd graph of every step alive.
            *a = ((&*a * d)? + (v.as_tensor().detach() * (1.0 - d))?)?.detach();
        }
        Ok(())
    }

    /// Puts the averaged weights into `vars` and returns the trained ones, for [`Self::restore`].
    fn swap_in(&self, vars: &[(String, Var)]) -> candle_core::Result<Vec<Tensor>> {
        let mut trained = Vec::with_capacity(vars.len());
        for (a, (_, v)) in self.avg.iter().zip(vars) {
            trained.push(v.as_tensor().copy()?.detach());
            v.set(a)?;
        }
        Ok(trained)
    }

    fn restore(vars: &[(String, Var)], trained: &[Tensor]) -> candle_core::Result<()> {
        for ((_, v), t) in vars.iter().zip(trained) {
            v.set(t)?;
        }
        Ok(())
    }
}

impl AdamW {
    fn new(vars: Vec<(String, Var)>, weight_decay: f64) -> candle_core::Result<Self> {
        let m = vars
            .iter()
            .map(|(_, v)| v.as_tensor().zeros_like())
            .collect::<candle_core::Result<Vec<_>>>()?;
        let v = m.clone();
        let decay = vars
            .iter()
            .map(|(name, var)| {
                var.as_tensor().rank() >= 2
                    && !["pos", "cls", "modality", "words", "trigrams"]
                        .iter()
                        .any(|k| name.ends_with(k) || name.contains(&format!("{k}.")))
            })
            .collect();
        Ok(Self {
            vars,
            m,
            v,
            decay,
            step: 0,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay,
        })
    }

    fn step(&mut self, grads: &GradStore, lr: f64, clip: f64) -> candle_core::Result<()> {
        let mut sq = 0f64;
        for (_, var) in &self.vars {
            if let Some(g) = grads.get(var.as_tensor()) {
                sq += g.sqr()?.sum_all()?.to_scalar::<f32>()? as f64;
            }
        }
        let norm = sq.sqrt();
        let scale = if clip > 0.0 && norm > clip {
            clip / norm
        } else {
            1.0
        };
        self.step += 1;
        let t = self.step as i32;
        let (bc1, bc2) = (1.0 - self.beta1.powi(t), 1.0 - self.beta2.powi(t));
        for (i, (_, var)) in self.vars.iter().enumerate() {
            let Some(g) = grads.get(var.as_tensor()) else {
                continue;
            };
            let g = (g * scale)?;
            let m = ((&self.m[i] * self.beta1)? + (&g * (1.0 - self.beta1))?)?;
            let v = ((&self.v[i] * self.beta2)? + (g.sqr()? * (1.0 - self.beta2))?)?;
            let update = ((&m / bc1)? / ((&v / bc2)?.sqrt()? + self.eps)?)?;
            let mut theta = var.as_tensor().clone();
            if self.decay[i] && self.weight_decay > 0.0 {
                theta = (theta * (1.0 - lr * self.weight_decay))?;
            }
            var.set(&(theta - (update * lr)?)?)?;
            self.m[i] = m;
            self.v[i] = v;
        }
        Ok(())
    }
}

/// The model's variables sorted by name (a deterministic order).
fn sorted_vars(varmap: &VarMap) -> Vec<(String, Var)> {
    let data = match varmap.data().lock() {
        Ok(d) => d,
        Err(p) => p.into_inner(),
    };
    let mut vars: Vec<(String, Var)> = data.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    vars
}

/// Re-draws every non-constant variable from the seeded RNG (uniform with the spread candle's initialiser
/// gave it), so a run is reproducible from its seed; LayerNorm weights and biases keep their constants.
fn seeded_init(vars: &[(String, Var)], seed: u64) -> candle_core::Result<()> {
    for (i, (_, var)) in vars.iter().enumerate() {
        let t = var.as_tensor();
        let values = t.flatten_all()?.to_vec1::<f32>()?;
        let n = values.len().max(1) as f64;
        let mean = values.iter().map(|v| *v as f64).sum::<f64>() / n;
        let std = (values
            .iter()
            .map(|v| (*v as f64 - mean).powi(2))
            .sum::<f64>()
            / n)
            .sqrt();
        if std < 1e-12 {
            continue;
        }
        let a = 3f64.sqrt() * std;
        let mut rng = Rng::derived(seed, i as u64);
        let fresh: Vec<f32> = (0..values.len()).map(|_| rng.range(-a, a) as f32).collect();
        var.set(&Tensor::from_vec(fresh, t.shape(), t.device())?)?;
    }
    Ok(())
}

/// A validation example: the model input plus the ground truth at the episode's resolution.
struct ValExample {
    example: Example,
    tracks: crate::flow::Tracks,
    visibility: Vec<Vec<bool>>,
}

/// Loads the episodes of a split that have tracks of the model's horizon; returns them and how many
/// were skipped.
fn load_split(
    dataset: &Dataset,
    split: Split,
    cfg: &LilacConfig,
    limit: Option<usize>,
    instructions: &mut Vec<String>,
    index: &mut HashMap<String, usize>,
) -> Result<(Vec<ValExample>, usize), TrainError> {
    let mut out = Vec::new();
    let mut skipped = 0;
    for id in dataset.ids(split).iter().take(limit.unwrap_or(usize::MAX)) {
        let ep = dataset.load_episode(id)?;
        let e = &ep.episode;
        if e.horizon() != cfg.decoder.horizon || e.num_points() == 0 {
            skipped += 1;
            continue;
        }
        let idx = *index.entry(e.instruction.clone()).or_insert_with(|| {
            instructions.push(e.instruction.clone());
            instructions.len() - 1
        });
        let visibility: Vec<Vec<bool>> = (0..e.horizon())
            .map(|t| (0..e.num_points()).map(|n| e.visible(t, n)).collect())
            .collect();
        let example = Example::new(
            cfg,
            &ep.scene.rgb,
            &e.instruction,
            idx,
            e.mllm_arrow(),
            oracle_arrow(&e.tracks),
            &e.tracks,
            Some(&visibility),
        );
        out.push(ValExample {
            example,
            tracks: e.tracks.clone(),
            visibility,
        });
    }
    Ok((out, skipped))
}

/// Teacher embeddings for `instructions`, from `cache` where present, else computed and cached.
fn teacher_embeddings(
    instructions: &[String],
    cache_path: &Path,
    embed: &mut TeacherFn<'_>,
) -> Result<Vec<Vec<f32>>, TrainError> {
    // A cache that cannot be read or parsed (a run killed mid-write by an older build) is
    // recomputed and rewritten: it only saves time.
    let mut cache: BTreeMap<String, Vec<f32>> = std::fs::read_to_string(cache_path)
        .ok()
        .and_then(|text| serde_json::from_str(&text).ok())
        .unwrap_or_default();
    let missing: Vec<String> = instructions
        .iter()
        .filter(|s| !cache.contains_key(*s))
        .cloned()
        .collect();
    if !missing.is_empty() {
        let got = embed(&missing).map_err(TrainError::Teacher)?;
        if got.len() != missing.len() {
            return Err(TrainError::Teacher(format!(
                "asked for {} embeddings, got {}",
                missing.len(),
                got.len()
            )));
        }
        cache.extend(missing.into_iter().zip(got));
        let text = serde_json::to_string(&cache).map_err(|e| TrainError::Invalid(e.to_string()))?;
        std::fs::write(cache_path, text).map_err(|e| TrainError::State {
            path: cache_path.to_path_buf(),
            message: e.to_string(),
        })?;
    }
    Ok(instructions
        .iter()
        .map(|s| cache.get(s).cloned().unwrap_or_default())
        .collect())
}

fn lr_at(cfg: &TrainConfig, step: usize, total: usize) -> f64 {
    if step < cfg.warmup_steps {
        return cfg.lr * (step + 1) as f64 / cfg.warmup_steps as f64;
    }
    let span = total.saturating_sub(cfg.warmup_steps).max(1) as f64;
    let progress = ((step - cfg.warmup_steps) as f64 / span).min(1.0);
    let floor = 0.05 * cfg.lr;
    floor + (cfg.lr - floor) * 0.5 * (1.0 + (std::f64::consts::PI * progress).cos())
}

/// Validation ADE with every decoding, in the order of [`DecodeMode::ALL`], with the episodes'
/// error-free arrows given as trusted: the app regenerates the flow from an arrow a person corrected,
/// so the stored epoch and decoding are the ones that follow a correct arrow best.
fn validate(
    model: &LilacModel,
    val: &[ValExample],
    batch_size: usize,
) -> Result<[f64; 3], TrainError> {
    let cfg = model.config();
    let mut rng = Rng::new(0);
    let mut acc = DecodeMode::ALL.map(|_| MetricsAccumulator::new());
    for chunk in val.chunks(batch_size.max(1)) {
        let exs: Vec<&Example> = chunk.iter().map(|v| &v.example).collect();
        let arrows = vec![ArrowChoice::Oracle; exs.len()];
        let batch = make_batch(cfg, &exs, &arrows, false, 0.0, &mut rng, model.device())?;
        for (m, mode) in DecodeMode::ALL.into_iter().enumerate() {
            let pred = model.predict_batch(&batch, cfg.decoder.horizon, mode)?;
            for (v, p) in chunk.iter().zip(pred) {
                let n = v.tracks.first().map_or(0, Vec::len);
                let p: crate::flow::Tracks = p
                    .iter()
                    .map(|s| {
                        s.iter()
                            .take(n)
                            .map(|q| v.example.frame.image_from_input([q[0] as f64, q[1] as f64]))
                            .collect()
                    })
                    .collect();
                acc[m]
                    .add_episode(&p, &v.tracks, Some(&v.visibility), 1.0)
                    .map_err(|e| TrainError::Invalid(format!("validation: {e}")))?;
            }
        }
    }
    Ok(acc.map(|a| a.finish().ade_px))
}

fn state_err(path: &Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::State {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Trains on `data` (its train split; val split for validation) and writes the best checkpoint to `out`.
/// A run whose state folder exists continues from the last finished epoch.
pub fn train(
    data: &Path,
    out: &Path,
    cfg: &TrainConfig,
    embed: &mut TeacherFn<'_>,
    progress: &mut dyn FnMut(TrainEvent<'_>),
) -> Result<TrainReport, TrainError> {
    cfg.model.validate()?;
    if cfg.batch_size == 0 || cfg.epochs == 0 {
        return Err(TrainError::Invalid(
            "batch size and epochs must be positive".into(),
        ));
    }
    let device = Device::Cpu;
    let dataset = Dataset::open(data)?;
    let dir = state_dir(out);
    std::fs::create_dir_all(&dir).map_err(|e| state_err(&dir, e))?;
    let state_json = dir.join("state.json");
    let state_weights = dir.join("state.safetensors");

    let mut instructions = Vec::new();
    let mut index = HashMap::new();
    let (train_set, skipped_train) = load_split(
        &dataset,
        Split::Train,
        &cfg.model,
        cfg.max_train_episodes,
        &mut instructions,
        &mut index,
    )?;
    let (val_set, _) = load_split(
        &dataset,
        Split::Val,
        &cfg.model,
        Some(cfg.val_max_episodes),
        &mut instructions,
        &mut index,
    )?;
    if train_set.is_empty() {
        return Err(TrainError::Invalid(format!(
            "{}: no training episode with {}-step tracks ({skipped_train} skipped)",
            data.display(),
            cfg.model.decoder.horizon
        )));
    }
    let teacher = teacher_embeddings(&instructions, &dir.join("teacher_cache.json"), embed)?;
    let dim = cfg.model.decoder.sentence_dim;
    if let Some(bad) = teacher.iter().find(|e| e.len() != dim) {
        return Err(TrainError::Teacher(format!(
            "teacher embedding has {} values, the model expects {dim}",
            bad.len()
        )));
    }

    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &device);
    let mut model = LilacModel::new(cfg.model.clone(), vb)?;
    let vars = sorted_vars(&varmap);
    seeded_init(&vars, cfg.seed)?;
    let mut opt = AdamW::new(vars, cfg.weight_decay)?;
    let mut ema = match cfg.ema_decay {
        Some(d) if !(0.0..1.0).contains(&d) => {
            return Err(TrainError::Invalid(format!(
                "the weight average's decay must be in [0, 1), got {d}"
            )))
        }
        Some(d) => Some(WeightAverage::new(d, &opt.vars)?),
        None => None,
    };

    let mut state = TrainState {
        config: cfg.clone(),
        epochs_done: 0,
        optimizer_step: 0,
        best_val_ade: None,
        best_epoch: None,
        best_decode: None,
        history: Vec::new(),
        train_episodes: train_set.len(),
        val_episodes: val_set.len(),
        elapsed_s: 0.0,
    };
    if state_json.is_file() && state_weights.is_file() {
        let text = std::fs::read_to_string(&state_json).map_err(|e| state_err(&state_json, e))?;
        let old: TrainState = serde_json::from_str(&text).map_err(|e| state_err(&state_json, e))?;
        let mut a = old.config.clone();
        let mut b = cfg.clone();
        a.epochs = 0;
        b.epochs = 0;
        a.model.decode = DecodeMode::Expected;
        b.model.decode = DecodeMode::Expected;
        if a != b {
            return Err(state_err(
                &state_json,
                "this state was made with other settings; use another --out or delete the folder to start afresh",
            ));
        }
        let tensors = candle_core::safetensors::load(&state_weights, &device)
            .map_err(|e| state_err(&state_weights, e))?;
        for (i, (name, var)) in opt.vars.iter().enumerate() {
            let get = |k: String| {
                tensors
                    .get(&k)
                    .cloned()
                    .ok_or_else(|| state_err(&state_weights, format!("missing {k}")))
            };
            var.set(&get(format!("w/{name}"))?)?;
            opt.m[i] = get(format!("m/{name}"))?;
            opt.v[i] = get(format!("v/{name}"))?;
            if let Some(e) = ema.as_mut() {
                e.avg[i] = get(format!("ema/{name}"))?;
            }
        }
        opt.step = old.optimizer_step;
        state = TrainState {
            config: cfg.clone(),
            ..old
        };
        if let Some(mode) = state.best_decode {
            model.set_decode(mode);
        }
    }

    let steps_per_epoch = train_set.len().div_ceil(cfg.batch_size);
    let total_steps = steps_per_epoch * cfg.epochs;
    progress(TrainEvent::Started {
        train_episodes: train_set.len(),
        val_episodes: val_set.len(),
        steps_per_epoch,
        start_epoch: state.epochs_done,
        epochs: cfg.epochs,
    });
    let run_start = web_time::Instant::now();
    let elapsed_before = state.elapsed_s;

    for epoch in state.epochs_done..cfg.epochs {
        let mut order: Vec<usize> = (0..train_set.len()).collect();
        Rng::derived(cfg.seed, 1000 + epoch as u64).shuffle(&mut order);
        let mut rng = Rng::derived(cfg.seed ^ 0x5EED, epoch as u64);
        let mut sums = Losses::default();
        let epoch_start = web_time::Instant::now();
        let mut seen = 0usize;
        for (step, idx) in order.chunks(cfg.batch_size).enumerate() {
            let augmented: Vec<Example> = match &cfg.photometric {
                Some(aug) => idx
                    .iter()
                    .map(|&i| {
                        let ex = &train_set[i].example;
                        Example {
                            image: aug.apply(&ex.image, &mut rng),
                            ..ex.clone()
                        }
                    })
                    .collect(),
                None => Vec::new(),
            };
            let mut exs: Vec<&Example> = if cfg.photometric.is_some() {
                augmented.iter().collect()
            } else {
                idx.iter().map(|&i| &train_set[i].example).collect()
            };
            let arrows: Vec<ArrowChoice> = exs
                .iter()
                .map(|_| {
                    if cfg.no_arrow_prob > 0.0 && rng.chance(cfg.no_arrow_prob) {
                        ArrowChoice::None
                    } else if rng.chance(cfg.oracle_arrow_prob) {
                        ArrowChoice::Oracle
                    } else {
                        ArrowChoice::Mllm
                    }
                })
                .collect();
            // Trusted arrows moved by a hand's imprecision (drawn after the choices, so a run
            // without jitter draws the same stream as before).
            let jittered: Vec<Example>;
            if cfg.trusted_arrow_jitter_px > 0.0 {
                jittered = exs
                    .iter()
                    .zip(&arrows)
                    .map(|(&ex, choice)| {
                        let mut ex = ex.clone();
                        if *choice == ArrowChoice::Oracle {
                            ex.oracle_arrow = ex
                                .oracle_arrow
                                .map(|a| jitter_arrow(&a, cfg.trusted_arrow_jitter_px, &mut rng));
                        }
                        ex
                    })
                    .collect();
                exs = jittered.iter().collect();
            }
            let batch = make_batch(
                &cfg.model,
                &exs,
                &arrows,
                true,
                cfg.point_noise_px,
                &mut rng,
                &device,
            )?;
            let outs = model.forward_train(&batch)?;
            let (tx, ty, w) = batch
                .targets
                .as_ref()
                .ok_or_else(|| TrainError::Invalid("no targets".into()))?;
            let flow = match (&outs.displacements, &outs.logits_x, &outs.logits_y) {
                (Some(d), _, _) => loss::displacement_l1(d, tx, ty, w)?,
                (None, Some(lx), Some(ly)) => loss::flow_loss(lx, ly, tx, ty, w)?,
                _ => {
                    return Err(TrainError::Invalid(
                        "the model returned no flow output".into(),
                    ))
                }
            };
            let t_flat: Vec<f32> = batch
                .instruction_indices
                .iter()
                .flat_map(|&i| teacher[i].iter().copied())
                .collect();
            let t_emb = Tensor::from_vec(t_flat, (exs.len(), dim), &device)?;
            let distill = loss::distillation_loss(&outs.text_sentence, &t_emb)?;
            let mut total = (&flow + (&distill * cfg.distill_weight)?)?;
            let mut sem_v = 0.0;
            if cfg.use_sem {
                let sem = loss::semantic_loss(&outs.cls_sentence, &t_emb)?;
                sem_v = sem.to_scalar::<f32>()? as f64;
                total = (total + (sem * cfg.sem_weight)?)?;
            }
            let grads = total.backward()?;
            let lr = lr_at(cfg, opt.step, total_steps);
            opt.step(&grads, lr, cfg.grad_clip)?;
            if let Some(e) = ema.as_mut() {
                e.update(&opt.vars, opt.step)?;
            }
            let l = Losses {
                total: total.to_scalar::<f32>()? as f64,
                flow: flow.to_scalar::<f32>()? as f64,
                sem: sem_v,
                distill: distill.to_scalar::<f32>()? as f64,
            };
            sums.total += l.total;
            sums.flow += l.flow;
            sums.sem += l.sem;
            sums.distill += l.distill;
            seen += exs.len();
            let sps = seen as f64 / epoch_start.elapsed().as_secs_f64().max(1e-9);
            progress(TrainEvent::Step {
                epoch,
                step,
                steps_per_epoch,
                losses: l,
                samples_per_s: sps,
            });
        }
        let samples_per_s = seen as f64 / epoch_start.elapsed().as_secs_f64().max(1e-9);
        let k = steps_per_epoch.max(1) as f64;
        let mean = Losses {
            total: sums.total / k,
            flow: sums.flow / k,
            sem: sums.sem / k,
            distill: sums.distill / k,
        };
        // With a weight average, validation and the checkpoint see the averaged weights; the
        // trained ones go back for the next epoch.
        let trained = match &ema {
            Some(e) => Some(e.swap_in(&opt.vars)?),
            None => None,
        };
        let ades = if val_set.is_empty() {
            [f64::NAN; 3]
        } else {
            validate(&model, &val_set, 64)?
        };
        let [ade_argmax, ade_expected, ade_local] = ades;
        // The decoding with the lowest validation ADE (the first on ties or NaN).
        let (ade, mode) = ades.into_iter().zip(DecodeMode::ALL).fold(
            (ades[0], DecodeMode::ALL[0]),
            |best, cand| {
                if cand.0 < best.0 {
                    cand
                } else {
                    best
                }
            },
        );
        let improved = val_set.is_empty() || state.best_val_ade.is_none_or(|b| ade < b);
        if improved {
            model.set_decode(mode);
            state.best_val_ade = (!ade.is_nan()).then_some(ade);
            state.best_epoch = Some(epoch);
            state.best_decode = Some(mode);
            checkpoint::save(&varmap, model.config(), out)?;
        }
        if let Some(t) = &trained {
            WeightAverage::restore(&opt.vars, t)?;
        }
        state.epochs_done = epoch + 1;
        state.optimizer_step = opt.step;
        state.elapsed_s = elapsed_before + run_start.elapsed().as_secs_f64();
        let record = EpochRecord {
            epoch,
            train: mean,
            val_ade_argmax: ade_argmax,
            val_ade_expected: ade_expected,
            val_ade_local: ade_local,
            samples_per_s,
            elapsed_s: state.elapsed_s,
        };
        state.history.push(record.clone());
        save_state(&opt, ema.as_ref(), &state, &state_weights, &state_json)?;
        progress(TrainEvent::Epoch(&record));
    }
    Ok(state)
}

fn save_state(
    opt: &AdamW,
    ema: Option<&WeightAverage>,
    state: &TrainState,
    weights: &Path,
    json: &Path,
) -> Result<(), TrainError> {
    let mut map: HashMap<String, Tensor> = HashMap::new();
    for (i, (name, var)) in opt.vars.iter().enumerate() {
        map.insert(format!("w/{name}"), var.as_tensor().clone());
        map.insert(format!("m/{name}"), opt.m[i].clone());
        map.insert(format!("v/{name}"), opt.v[i].clone());
        if let Some(e) = ema {
            map.insert(format!("ema/{name}"), e.avg[i].clone());
        }
    }
    let tmp = weights.with_extension("safetensors.part");
    candle_core::safetensors::save(&map, &tmp).map_err(|e| state_err(&tmp, e))?;
    std::fs::rename(&tmp, weights).map_err(|e| state_err(weights, e))?;
    let text = serde_json::to_string_pretty(state).map_err(|e| state_err(json, e))?;
    std::fs::write(json, text).map_err(|e| state_err(json, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_weight_average_follows_the_weights_and_swaps_in_and_out() {
        let dev = Device::Cpu;
        let var = Var::from_tensor(&Tensor::new(&[0f32, 10.0], &dev).unwrap()).unwrap();
        let vars = vec![("w".to_string(), var.clone())];
        let mut ema = WeightAverage::new(0.5, &vars).unwrap();
        // The weights jump to (4, 2); after one step (warm-up decay min(0.5, 2/11)) the average
        // is 2/11 of the way from the new weights back to the old ones.
        var.set(&Tensor::new(&[4f32, 2.0], &dev).unwrap()).unwrap();
        ema.update(&vars, 1).unwrap();
        let d = 2.0 / 11.0;
        let want = [d * 0.0 + (1.0 - d) * 4.0, d * 10.0 + (1.0 - d) * 2.0];
        let got = ema.avg[0].to_vec1::<f32>().unwrap();
        for (g, w) in got.iter().zip(want) {
            assert!((*g as f64 - w).abs() < 1e-5, "{got:?} vs {want:?}");
        }
        // Many steps at the same weights converge to them (decay 0.5 once warmed up).
        for step in 2..60 {
            ema.update(&vars, step).unwrap();
        }
        let got = ema.avg[0].to_vec1::<f32>().unwrap();
        assert!(
            (got[0] - 4.0).abs() < 1e-4 && (got[1] - 2.0).abs() < 1e-4,
            "{got:?}"
        );
        // Validation swaps the average in and the trained weights back.
        var.set(&Tensor::new(&[7f32, 7.0], &dev).unwrap()).unwrap();
        let trained = ema.swap_in(&vars).unwrap();
        assert_eq!(var.as_tensor().to_vec1::<f32>().unwrap(), got);
        WeightAverage::restore(&vars, &trained).unwrap();
        assert_eq!(var.as_tensor().to_vec1::<f32>().unwrap(), vec![7.0, 7.0]);
        assert!(
            !ema.avg[0].track_op(),
            "the average keeps no autograd graph"
        );
    }
}
