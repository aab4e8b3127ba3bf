//! `lilac train-detok`: trains the action de-tokenizer's refinement decoder on a set's train split
//! and reports it on the val split. Arguments and printing only: sample preparation, training and the
//! summaries are `lilac_core::detok::train`. With `--flow-model` it trains (and validates) on that
//! model's predicted flow instead of the ground-truth tracks.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use lilac_core::detok::eval::Rejection;
use lilac_core::detok::refine::RefineConfig;
use lilac_core::detok::train::{self, DetokSample, SplitSamples, TrainConfig, TrainLog};
use lilac_core::format::{Dataset, Split};
use lilac_core::pipeline::default_hsr_start;

use crate::cmd_trajectory::print_summary;

#[derive(Args)]
pub struct TrainDetokArgs {
    /// Robot Flow set with depth and ee_trajectory (e.g. from `lilac synth`).
    #[arg(long)]
    data: PathBuf,
    /// Output weights (.safetensors); the config is written next to it as .json.
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 3000)]
    steps: usize,
    #[arg(long, default_value_t = 64)]
    batch: usize,
    #[arg(long, default_value_t = 2e-3)]
    lr: f64,
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// At most this many training episodes.
    #[arg(long)]
    limit: Option<usize>,
    /// Also train on copies with this much track noise (px) on steps ≥ 1 (0 = off).
    #[arg(long, default_value_t = 0.0)]
    flow_noise_px: f64,
    /// Train on this flow model's predicted tracks instead of the ground truth (checkpoint path).
    #[arg(long)]
    flow_model: Option<PathBuf>,
    /// Arrows the flow model is given (with --flow-model): mllm, oracle or none; repeat to train on
    /// the predictions with each (validation uses the first).
    #[arg(long = "flow-prompt", default_values = ["mllm"])]
    flow_prompts: Vec<lilac_core::eval::PromptMode>,
    /// Train on the coarse trajectories of `lilac trajectory --free-motion` (every motion fitted
    /// with six degrees of freedom).
    #[arg(long)]
    free_motion: bool,
    /// Print one JSON object (counts, the logged steps, the val summaries) instead of text.
    #[arg(long)]
    json: bool,
}

/// Validation episodes used at most.
const VAL_LIMIT: usize = 500;

/// Training steps between printed losses.
const PRINT_EVERY: usize = 500;

pub fn run(a: TrainDetokArgs) -> anyhow::Result<()> {
    let ds = Dataset::open(&a.data)?;
    let rcfg = RefineConfig::default();
    // Synthetic sets record world_from_camera; others take "up" from the default HSR head camera.
    let start = default_hsr_start();
    let flow_model = match &a.flow_model {
        Some(p) => Some(
            lilac_core::model::LilacModel::load(p).with_context(|| format!("{}", p.display()))?,
        ),
        None => None,
    };
    let flow = |i: usize| {
        flow_model.as_ref().map(|m| {
            let mode = a
                .flow_prompts
                .get(i)
                .copied()
                .unwrap_or(lilac_core::eval::PromptMode::Mllm);
            (m as &dyn lilac_core::flow::FlowPredictor, mode)
        })
    };
    let prepare = |split: Split,
                   limit: Option<usize>,
                   noise_px: f64,
                   noise_seed: u64,
                   flow: Option<(&dyn lilac_core::flow::FlowPredictor, _)>,
                   what: &str|
     -> anyhow::Result<(Vec<DetokSample>, Vec<Rejection>)> {
        let bar = crate::progress::bar(0, what);
        let mut on_progress = |done: usize, total: usize| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        };
        let which = SplitSamples {
            split,
            limit,
            noise_px,
            noise_seed,
            flow,
            detok: crate::cmd_trajectory::detok_config(a.free_motion),
        };
        let prepared = train::prepare_split(&ds, &which, &rcfg, &start, Some(&mut on_progress))?;
        bar.finish_and_clear();
        Ok(prepared)
    };
    let (mut train_set, mut rejected) =
        prepare(Split::Train, a.limit, 0.0, a.seed, flow(0), "train")?;
    if flow_model.is_some() {
        for i in 1..a.flow_prompts.len() {
            let (more, rej) = prepare(Split::Train, a.limit, 0.0, a.seed, flow(i), "train")?;
            train_set.extend(more);
            rejected.extend(rej);
        }
    }
    if a.flow_noise_px > 0.0 {
        let (noisy, _) = prepare(
            Split::Train,
            a.limit,
            a.flow_noise_px,
            a.seed + 1,
            flow(0),
            "train+noise",
        )?;
        train_set.extend(noisy);
    }
    let (val_set, _) = prepare(Split::Val, Some(VAL_LIMIT), 0.0, a.seed, flow(0), "val")?;
    if !a.json {
        println!(
            "train-detok: {} training samples ({} episodes rejected), {} val samples",
            train_set.len(),
            rejected.len(),
            val_set.len()
        );
    }
    let tcfg = TrainConfig {
        steps: a.steps,
        batch: a.batch,
        learning_rate: a.lr,
        seed: a.seed,
        ..Default::default()
    };
    let t0 = Instant::now();
    let bar = crate::progress::bar(a.steps as u64, "train");
    let mut printed: Vec<TrainLog> = Vec::new();
    let (varmap, model) = train::train(&rcfg, &tcfg, &train_set, &val_set, 100, |log| {
        bar.set_position(log.step as u64);
        if log.step % PRINT_EVERY == 0 || log.step == a.steps {
            if a.json {
                printed.push(log);
            } else {
                bar.suspend(|| {
                    println!(
                        "step {:>5}  train L1 {:.4}  val L1 {:.4} (cm / 0.1 rad units)",
                        log.step, log.train_l1, log.val_l1
                    )
                });
            }
        }
    })?;
    bar.finish_and_clear();
    if let Some(dir) = a.out.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("{}: cannot create", dir.display()))?;
        }
    }
    let cfg_path = train::save_checkpoint(&varmap, &rcfg, &a.out)?;
    let elapsed_s = t0.elapsed().as_secs_f64();
    if !a.json {
        println!(
            "trained {} steps in {:.1} s; wrote {} and {}",
            a.steps,
            elapsed_s,
            a.out.display(),
            cfg_path.display()
        );
    }
    let val = train::refinement_summary(&model, &val_set)?;
    if a.json {
        let out = serde_json::json!({
            "data": a.data.display().to_string(),
            "train_samples": train_set.len(),
            "rejected_episodes": rejected,
            "val_samples": val_set.len(),
            "steps": a.steps,
            "log": printed,
            "train_s": elapsed_s,
            "weights": a.out.display().to_string(),
            "config": cfg_path.display().to_string(),
            "val_coarse": val.coarse,
            "val_refined": val.refined,
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    print_summary("val coarse", &val.coarse);
    print_summary("val refined (autoregressive)", &val.refined);
    Ok(())
}
