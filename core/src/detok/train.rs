//! Training and evaluation of the refinement decoder (L1 against the ground-truth `ee_trajectory`):
//! the samples of an episode or a split ([`prepare_sample`], [`prepare_split`]), the optimiser loop
//! ([`train`]), checkpoints and the validation summaries.
//!
//! The decoder can be trained on the tracks it will see at run time: [`SplitSamples::flow`] replaces
//! each episode's ground-truth tracks by a flow model's prediction (from the episode's image,
//! instruction, step-0 points and the arrow of a [`PromptMode`]), so the refinement learns to correct
//! the coarse trajectory of predicted flow instead of that of exact tracks. The targets stay the
//! episode's ground-truth `ee_trajectory`.

use candle_core::{DType, Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarBuilder, VarMap};
use nalgebra::Vector3;

use crate::eval::{episode_query, PromptMode};
use crate::flow::FlowPredictor;
use crate::format::{Dataset, EePose, LoadedEpisode, Split};
use crate::hsr::{isometry_from_pose, HsrConfiguration};
use crate::pipeline::hsr_up_in_camera;
use crate::rng::Rng;

use super::coarse::{
    coarse_trajectory, episode_up, DetokConfig, GraspKind, MotionKind, Observation,
};
use super::encoders::text_batch;
use super::eval::{
    add_track_noise, episode_task, summarize, ErrorSummary, Rejection, SplitEvalError,
};
use super::refine::{
    refine_input, target_residuals, RefineConfig, RefineDecoder, RefineInput, FLOW_FEATURES,
    POSE_FEATURES, RESIDUAL,
};
use super::DetokError;

/// One episode prepared for training or evaluation.
#[derive(Clone, Debug)]
pub struct DetokSample {
    pub id: String,
    /// The episode's `tags.task`, if any.
    pub task: String,
    pub input: RefineInput,
    pub coarse: Vec<EePose>,
    /// The coarse motion carrying the ground-truth step-0 grasp (isolates the motion estimate).
    pub carried_truth: Vec<EePose>,
    pub truth: Vec<EePose>,
    pub target: Vec<[f32; RESIDUAL]>,
}

/// Runs stage 1 on an episode with ground truth and builds its decoder input and target.
/// `tracks` overrides the episode's tracks (e.g. predicted flow); `fallback_up` is used when the
/// episode has no `world_from_camera`.
pub fn prepare_sample(
    ep: &LoadedEpisode,
    tracks: Option<&[Vec<[f64; 2]>]>,
    rcfg: &RefineConfig,
    dcfg: &DetokConfig,
    fallback_up: &Vector3<f64>,
) -> Result<DetokSample, DetokError> {
    let e = &ep.episode;
    let truth = e
        .ee_trajectory
        .clone()
        .ok_or_else(|| DetokError::Shape(format!("episode {} has no ee_trajectory", e.id)))?;
    let tracks = tracks.unwrap_or(&e.tracks);
    let vis = e.visibility.as_deref();
    let up = episode_up(e).unwrap_or(*fallback_up);
    let grasp = GraspKind::from_instruction(&e.instruction);
    let motion = MotionKind::from_instruction(&e.instruction);
    let coarse = coarse_trajectory(
        Observation {
            camera: &e.camera,
            depth: ep.scene.depth.as_ref(),
            rgb: Some(&ep.scene.rgb),
        },
        tracks,
        vis,
        &up,
        grasp,
        motion,
        dcfg,
    )?;
    let input = refine_input(
        rcfg,
        &coarse,
        tracks,
        vis,
        &e.camera,
        &e.instruction,
        &ep.scene.rgb,
    );
    let carried_truth = match truth.first() {
        Some(g0) => coarse.carry(&isometry_from_pose(g0)),
        None => Vec::new(),
    };
    let target = target_residuals(&coarse.poses, &truth);
    Ok(DetokSample {
        id: e.id.clone(),
        task: episode_task(e),
        input,
        coarse: coarse.poses,
        carried_truth,
        truth,
        target,
    })
}

/// Which episodes of a set [`prepare_split`] prepares, and with what tracks.
#[derive(Clone, Copy)]
pub struct SplitSamples<'a> {
    pub split: Split,
    /// At most this many episodes (the split's first).
    pub limit: Option<usize>,
    /// Gaussian noise (px) added to the ground-truth tracks of steps ≥ 1; 0 = none.
    pub noise_px: f64,
    /// Seed of that noise.
    pub noise_seed: u64,
    /// Use this flow model's predicted tracks (with the arrows of the mode) instead of the
    /// ground-truth tracks (the noise, if any, is added to the prediction).
    pub flow: Option<(&'a dyn FlowPredictor, PromptMode)>,
    /// Settings of the first stage (the coarse trajectories the decoder learns to refine). The
    /// decoder is trained on every motion, also those the pipeline does not refine
    /// ([`DetokConfig::refine_planar_motion`]): on the val split that was as good.
    pub detok: DetokConfig,
}

/// Prepares the samples of a split from its ground-truth tracks (with noise as `which` says),
/// skipping (and listing) the episodes stage 1 rejects. Episodes without `world_from_camera` take
/// "up" from the HSR head camera at `start`. `progress(done, total)` after each episode.
pub fn prepare_split(
    ds: &Dataset,
    which: &SplitSamples,
    rcfg: &RefineConfig,
    start: &HsrConfiguration,
    mut progress: Option<&mut dyn FnMut(usize, usize)>,
) -> Result<(Vec<DetokSample>, Vec<Rejection>), SplitEvalError> {
    let ids: Vec<&String> = ds
        .ids(which.split)
        .iter()
        .take(which.limit.unwrap_or(usize::MAX))
        .collect();
    if ids.is_empty() {
        return Err(SplitEvalError::EmptySplit {
            root: ds.root.clone(),
            split: which.split.as_str(),
        });
    }
    let dcfg = which.detok;
    let fallback_up = hsr_up_in_camera(start);
    let mut rng = Rng::new(which.noise_seed);
    let mut samples = Vec::with_capacity(ids.len());
    let mut rejected = Vec::new();
    for (k, id) in ids.iter().enumerate() {
        if let Some(p) = progress.as_mut() {
            p(k, ids.len());
        }
        let ep = ds.load_episode(id).map_err(|source| SplitEvalError::Load {
            id: id.to_string(),
            source,
        })?;
        let predicted = match which.flow {
            None => None,
            Some((model, mode)) => {
                let Some(query) = episode_query(&ep, mode) else {
                    rejected.push(Rejection {
                        id: id.to_string(),
                        reason: "no tracks to take the query points from".into(),
                    });
                    continue;
                };
                match model.predict(&query) {
                    Ok(t) => Some(t),
                    Err(e) => {
                        rejected.push(Rejection {
                            id: id.to_string(),
                            reason: format!("flow prediction failed: {e}"),
                        });
                        continue;
                    }
                }
            }
        };
        let base = predicted.as_ref().unwrap_or(&ep.episode.tracks);
        let noisy = (which.noise_px > 0.0).then(|| add_track_noise(base, which.noise_px, &mut rng));
        let tracks = noisy.as_deref().or(predicted.as_deref());
        match prepare_sample(&ep, tracks, rcfg, &dcfg, &fallback_up) {
            Ok(s) => samples.push(s),
            Err(e) => rejected.push(Rejection::new(id, &e.into())),
        }
    }
    if let Some(p) = progress.as_mut() {
        p(ids.len(), ids.len());
    }
    Ok((samples, rejected))
}

/// Optimiser settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrainConfig {
    pub steps: usize,
    pub batch: usize,
    pub learning_rate: f64,
    pub seed: u64,
    /// Std of the noise added to the teacher-forced previous residual (model units).
    pub residual_noise: f64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            steps: 3000,
            batch: 64,
            learning_rate: 2e-3,
            seed: 7,
            residual_noise: 0.1,
        }
    }
}

struct Batch {
    flow: Tensor,
    pose: Tensor,
    prev: Tensor,
    text: Tensor,
    patches: Tensor,
    target: Tensor,
}

fn make_batch(
    cfg: &RefineConfig,
    samples: &[&DetokSample],
    noise: f64,
    rng: &mut Rng,
    dev: &Device,
) -> candle_core::Result<Batch> {
    let h = cfg.horizon;
    let b = samples.len();
    let mut flow: Vec<f32> = Vec::with_capacity(b * h * FLOW_FEATURES);
    let mut pose: Vec<f32> = Vec::with_capacity(b * h * POSE_FEATURES);
    let mut prev: Vec<f32> = Vec::with_capacity(b * h * RESIDUAL);
    let mut target: Vec<f32> = Vec::with_capacity(b * h * RESIDUAL);
    let mut patches: Vec<f32> =
        Vec::with_capacity(b * cfg.image.num_patches() * cfg.image.patch_dim());
    let mut ids = Vec::with_capacity(b);
    for s in samples {
        flow.extend(s.input.flow.iter().flatten());
        pose.extend(s.input.pose.iter().flatten());
        for t in 0..h {
            if t == 0 {
                prev.extend([0f32; RESIDUAL]);
            } else {
                prev.extend(
                    s.target[t - 1]
                        .iter()
                        .map(|v| v + (noise * rng.normal()) as f32),
                );
            }
        }
        target.extend(s.target.iter().flatten());
        patches.extend(&s.input.patches);
        ids.push(s.input.text_ids.clone());
    }
    Ok(Batch {
        flow: Tensor::from_vec(flow, (b, h, FLOW_FEATURES), dev)?,
        pose: Tensor::from_vec(pose, (b, h, POSE_FEATURES), dev)?,
        prev: Tensor::from_vec(prev, (b, h, RESIDUAL), dev)?,
        text: text_batch(&cfg.text, &ids, dev)?,
        patches: Tensor::from_vec(
            patches,
            (b, cfg.image.num_patches(), cfg.image.patch_dim()),
            dev,
        )?,
        target: Tensor::from_vec(target, (b, h, RESIDUAL), dev)?,
    })
}

/// Progress of one logged step.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct TrainLog {
    pub step: usize,
    pub train_l1: f64,
    /// Two-pass L1 on the validation samples (model units: cm and 0.1 rad).
    pub val_l1: f64,
}

/// Trains a fresh decoder; `on_log` is called every `log_every` steps. Returns the weights and model.
pub fn train(
    rcfg: &RefineConfig,
    tcfg: &TrainConfig,
    train_set: &[DetokSample],
    val_set: &[DetokSample],
    log_every: usize,
    mut on_log: impl FnMut(TrainLog),
) -> Result<(VarMap, RefineDecoder), DetokError> {
    if train_set.is_empty() {
        return Err(DetokError::Shape("no training samples".into()));
    }
    let h = rcfg.horizon;
    if let Some(bad) = train_set
        .iter()
        .chain(val_set)
        .find(|s| s.target.len() != h)
    {
        return Err(DetokError::Shape(format!(
            "episode {} has {} steps, the decoder is configured for H = {h}",
            bad.id,
            bad.target.len()
        )));
    }
    let dev = Device::Cpu;
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &dev);
    let model = RefineDecoder::new(*rcfg, vb)?;
    let params = ParamsAdamW {
        lr: tcfg.learning_rate,
        weight_decay: 1e-4,
        ..Default::default()
    };
    let mut opt = AdamW::new(varmap.all_vars(), params)?;
    let mut rng = Rng::new(tcfg.seed);
    // Step 0: the untrained (identity) decoder, i.e. the coarse poses' own L1.
    if !val_set.is_empty() {
        on_log(TrainLog {
            step: 0,
            train_l1: f64::NAN,
            val_l1: two_pass_val_l1(&model, rcfg, val_set)?,
        });
    }
    let mut running = 0.0;
    let mut count = 0usize;
    for step in 1..=tcfg.steps {
        // Cosine decay of the learning rate.
        let lr = tcfg.learning_rate
            * 0.5
            * (1.0 + (std::f64::consts::PI * step as f64 / tcfg.steps as f64).cos());
        opt.set_learning_rate(lr.max(tcfg.learning_rate * 0.02));
        let picks: Vec<&DetokSample> = (0..tcfg.batch.min(train_set.len()).max(1))
            .map(|_| &train_set[rng.below(train_set.len())])
            .collect();
        let b = make_batch(rcfg, &picks, tcfg.residual_noise, &mut rng, &dev)?;
        let loss = two_pass_l1(&model, &b, tcfg.residual_noise, &mut rng)?;
        opt.backward_step(&loss)?;
        running += loss.to_scalar::<f32>()? as f64;
        count += 1;
        if step % log_every.max(1) == 0 || step == tcfg.steps {
            let val_l1 = if val_set.is_empty() {
                f64::NAN
            } else {
                two_pass_val_l1(&model, rcfg, val_set)?
            };
            on_log(TrainLog {
                step,
                train_l1: running / count as f64,
                val_l1,
            });
            running = 0.0;
            count = 0;
        }
    }
    Ok((varmap, model))
}

/// The training objective, close to autoregressive inference without H passes: pass 1 sees no previous
/// residuals; pass 2 sees pass 1's own (detached, jittered) predictions shifted by one step. Teacher
/// forcing with the true previous residual would let the decoder copy it (residuals change slowly over
/// t) and fail at inference, where it only has its own.
fn two_pass_l1(
    model: &RefineDecoder,
    b: &Batch,
    noise: f64,
    rng: &mut Rng,
) -> candle_core::Result<Tensor> {
    let zeros = b.prev.zeros_like()?;
    let pred1 = model.forward(&b.flow, &b.pose, &zeros, &b.text, &b.patches)?; // (b, H, 6)
    let (bs, h, r) = pred1.dims3()?;
    let mut prev = Tensor::cat(
        &[zeros.narrow(1, 0, 1)?, pred1.detach().narrow(1, 0, h - 1)?],
        1,
    )?;
    if noise > 0.0 {
        let jitter: Vec<f32> = (0..bs * h * r)
            .map(|_| (noise * rng.normal()) as f32)
            .collect();
        prev = (prev + Tensor::from_vec(jitter, (bs, h, r), b.prev.device())?)?;
    }
    let pred2 = model.forward(&b.flow, &b.pose, &prev, &b.text, &b.patches)?;
    let l1 = (&pred1 - &b.target)?.abs()?.mean_all()?;
    let l2 = (&pred2 - &b.target)?.abs()?.mean_all()?;
    (l1 + l2)? / 2.0
}

/// Mean L1 (model units) of the two-pass objective over `samples` (no jitter).
pub fn two_pass_val_l1(
    model: &RefineDecoder,
    rcfg: &RefineConfig,
    samples: &[DetokSample],
) -> Result<f64, DetokError> {
    let dev = Device::Cpu;
    let mut rng = Rng::new(0);
    let mut total = 0.0;
    let mut n = 0usize;
    for chunk in samples.chunks(128) {
        let refs: Vec<&DetokSample> = chunk.iter().collect();
        let b = make_batch(rcfg, &refs, 0.0, &mut rng, &dev)?;
        total +=
            two_pass_l1(model, &b, 0.0, &mut rng)?.to_scalar::<f32>()? as f64 * chunk.len() as f64;
        n += chunk.len();
    }
    Ok(total / n.max(1) as f64)
}

/// Writes `weights.safetensors` and its config as `<same stem>.json`.
pub fn save_checkpoint(
    varmap: &VarMap,
    rcfg: &RefineConfig,
    weights_path: &std::path::Path,
) -> Result<std::path::PathBuf, DetokError> {
    varmap
        .save(weights_path)
        .map_err(|source| DetokError::WriteWeights {
            path: weights_path.to_path_buf(),
            source,
        })?;
    let cfg_path = weights_path.with_extension("json");
    let text = serde_json::to_string_pretty(rcfg).map_err(DetokError::SerializeConfig)?;
    std::fs::write(&cfg_path, text).map_err(|source| DetokError::WriteConfig {
        path: cfg_path.clone(),
        source,
    })?;
    Ok(cfg_path)
}

/// Error summaries of samples' coarse poses and of a decoder's (autoregressive) refinement of them.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct RefinementSummary {
    pub coarse: ErrorSummary,
    pub refined: ErrorSummary,
}

/// Refines every sample with `model` and summarises the errors before and after.
pub fn refinement_summary(
    model: &RefineDecoder,
    samples: &[DetokSample],
) -> Result<RefinementSummary, DetokError> {
    let refined: Vec<Vec<EePose>> = samples
        .iter()
        .map(|s| model.refine(&s.input, &s.coarse))
        .collect::<Result<_, _>>()?;
    Ok(RefinementSummary {
        coarse: summarize(
            samples
                .iter()
                .map(|s| (s.coarse.as_slice(), s.truth.as_slice())),
        ),
        refined: summarize(
            samples
                .iter()
                .zip(&refined)
                .map(|(s, r)| (r.as_slice(), s.truth.as_slice())),
        ),
    })
}
