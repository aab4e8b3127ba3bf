//! `lilac train`: trains the LILAC flow model; `lilac bench infer`: its inference latency.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use lilac_core::camera::PinholeCamera;
use lilac_core::flow::{FlowPredictor, FlowQuery};
use lilac_core::model::train::{self, TrainConfig, TrainEvent};
use lilac_core::model::{LilacConfig, LilacModel};
use lilac_core::scene::RgbImage;
use lilac_core::stats;
use lilac_core::teacher::{default_teacher_dir, EmbeddingCache, MiniLmTeacher};
use lilac_core::visual_prompt::Arrow;

/// With the progress bar hidden (output not a terminal), a progress line every this many steps.
const LOG_EVERY_STEPS: usize = 50;

#[derive(Args)]
pub struct TrainArgs {
    /// Robot Flow set with tracks (train split for training, val split for validation).
    #[arg(long)]
    data: PathBuf,
    /// Checkpoint to write (safetensors; the best epoch by validation ADE). Resumable state goes to
    /// `<stem>.train/` beside it; running the same command again continues from the last epoch.
    #[arg(long)]
    out: PathBuf,
    /// Model preset: small (the default and the bundled model's), medium or base (wider and slower;
    /// `lilac bench infer --config`), tiny (tests).
    #[arg(long, default_value = "small")]
    config: String,
    /// Epochs in total (a resumed run trains up to this many).
    #[arg(long, default_value_t = 12)]
    epochs: usize,
    /// Ablation: no visual prompt (the vp channels repeat the plain image).
    #[arg(long)]
    no_vp: bool,
    /// Ablation: no semantic alignment loss L_sem.
    #[arg(long)]
    no_sem: bool,
    /// Classify displacements relative to the arrow baseline's step (corrections to "follow the
    /// arrow") instead of relative to zero.
    #[arg(long)]
    arrow_residual: bool,
    /// Timing of the arrow baseline that --arrow-residual corrects: linear (constant speed, the
    /// paper's arrow baseline) or smoothstep (rest to rest: slow start and stop).
    #[arg(long, default_value = "linear", value_parser = parse_profile)]
    arrow_profile: lilac_core::baselines::ArrowProfile,
    /// With --arrow-residual: classify each step's position relative to the arrow baseline's
    /// position at that step rather than to the current position plus the arrow's step (step errors
    /// do not accumulate).
    #[arg(long)]
    arrow_anchor: bool,
    /// Give the decoder each point's offset from the arrow baseline's position at that step (two
    /// more point features).
    #[arg(long)]
    anchor_features: bool,
    /// With --trust-input and the class head: a second per-point head for trusted arrows (with
    /// --arrow-anchor their classes are in another frame of reference than the MLLM arrows').
    #[arg(long)]
    trusted_head: bool,
    /// Add the pooled instruction to every decoder token (a direct path from the words to the
    /// flow, next to the one the arrow features have).
    #[arg(long)]
    text_features: bool,
    /// Tell the model whether the arrow is trusted (the error-free arrow in training; at inference
    /// an arrow a person drew or corrected, or `lilac eval --prompt oracle`) or the MLLM's.
    #[arg(long)]
    trust_input: bool,
    /// Give the decoder each point's local image features (the visual tokens of h_mm sampled
    /// bilinearly at the point).
    #[arg(long)]
    local_features: bool,
    /// Output head: classes (the paper's per-point classes) or affine (a per-step affine map of the
    /// points about their centroid plus per-point residuals, regressed in pixels).
    #[arg(long, default_value = "classes", value_parser = parse_head)]
    head: lilac_core::model::HeadMode,
    /// Change the training images' contrast, exposure, colour balance, blur and noise at random
    /// (photometric augmentation, see `lilac_core::model::augment`), for scenes from other renderers.
    #[arg(long)]
    photometric_augment: bool,
    /// Validate and save an exponential moving average of the weights with this decay per step
    /// (e.g. 0.995) instead of the last step's weights.
    #[arg(long)]
    ema_decay: Option<f64>,
    /// Seed of initialisation, shuffling and augmentation.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Batch size.
    #[arg(long, default_value_t = 32)]
    batch_size: usize,
    /// Peak learning rate (AdamW, warm-up then cosine decay).
    #[arg(long, default_value_t = 1e-3)]
    lr: f64,
    /// Use at most this many training episodes.
    #[arg(long)]
    max_train: Option<usize>,
    /// Probability that a training example shows the error-free (oracle) arrow instead of the
    /// episode's simulated-MLLM arrow.
    #[arg(long, default_value_t = 0.5)]
    oracle_arrow_prob: f64,
    /// Probability that a training example shows no arrow at all (before the oracle/MLLM choice):
    /// trains the answer the arrow triage falls back to when it drops an arrow.
    #[arg(long, default_value_t = 0.0)]
    no_arrow_prob: f64,
    /// Move a trusted (error-free) arrow's start and end by Gaussian noise of this standard deviation
    /// in pixels during training, as a person's hand-drawn arrow would be (0: exact arrows).
    #[arg(long, value_name = "PX", default_value_t = 0.0, value_parser = crate::cmd_eval::parse_arrow_jitter)]
    trusted_arrow_jitter: f64,
    /// Validate on at most this many val episodes per epoch.
    #[arg(long, default_value_t = 300)]
    val_max: usize,
    /// Also write an f16 copy of the best checkpoint as `<out stem>-f16.safetensors` (half the size,
    /// for shipping). Re-running a finished training with this flag only exports.
    #[arg(long)]
    f16: bool,
    /// Folder with the MiniLM teacher (default: $LILAC_MINILM_DIR or ~/.cache/lilac/minilm).
    #[arg(long)]
    teacher: Option<PathBuf>,
    /// Print the final report (state, epoch history, checkpoint paths) as one JSON object instead
    /// of the closing text lines; progress still goes to stderr.
    #[arg(long)]
    json: bool,
}

pub fn run(a: TrainArgs) -> anyhow::Result<()> {
    let mut model_cfg = preset(&a.config)?;
    model_cfg.use_vp = !a.no_vp;
    model_cfg.arrow_residual = a.arrow_residual;
    model_cfg.arrow_profile = a.arrow_profile;
    model_cfg.arrow_anchor = a.arrow_anchor;
    model_cfg.set_trust_input(a.trust_input);
    model_cfg.decoder.local_features = a.local_features;
    model_cfg.decoder.anchor_features = a.anchor_features;
    model_cfg.decoder.head = a.head;
    model_cfg.decoder.trusted_head = a.trusted_head;
    model_cfg.decoder.text_features = if a.text_features {
        model_cfg.text.d_model
    } else {
        0
    };
    let mut cfg = TrainConfig::new(model_cfg);
    cfg.epochs = a.epochs;
    cfg.use_sem = !a.no_sem;
    cfg.seed = a.seed;
    cfg.batch_size = a.batch_size;
    cfg.lr = a.lr;
    cfg.max_train_episodes = a.max_train;
    cfg.ema_decay = a.ema_decay;
    cfg.photometric = a
        .photometric_augment
        .then(lilac_core::model::augment::PhotometricAugment::default);
    if !(0.0..=1.0).contains(&a.oracle_arrow_prob) {
        anyhow::bail!(
            "--oracle-arrow-prob must be in [0, 1], got {}",
            a.oracle_arrow_prob
        );
    }
    cfg.oracle_arrow_prob = a.oracle_arrow_prob;
    if !(0.0..1.0).contains(&a.no_arrow_prob) {
        anyhow::bail!("--no-arrow-prob must be in [0, 1), got {}", a.no_arrow_prob);
    }
    cfg.no_arrow_prob = a.no_arrow_prob;
    cfg.trusted_arrow_jitter_px = a.trusted_arrow_jitter;
    cfg.val_max_episodes = a.val_max;
    if let Some(parent) = a.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot create {}", parent.display()))?;
    }

    let teacher_dir = a.teacher.clone().unwrap_or_else(default_teacher_dir);
    // Embeddings any earlier run computed with this teacher are reused (see EmbeddingCache).
    let (mut shared, note) = EmbeddingCache::open(&teacher_dir);
    if let Some(note) = note {
        eprintln!("note: {note}");
    }
    let mut teacher: Option<MiniLmTeacher> = None;
    let mut embed = |sentences: &[String]| -> Result<Vec<Vec<f32>>, String> {
        let missing = shared.missing(sentences);
        if !missing.is_empty() {
            eprintln!(
                "computing MiniLM embeddings of {} instructions ({} remembered from earlier runs)",
                missing.len(),
                sentences.len() - missing.len()
            );
            if teacher.is_none() {
                teacher = Some(MiniLmTeacher::load(&teacher_dir).map_err(|e| e.to_string())?);
            }
            let t = teacher.as_ref().ok_or("teacher not loaded")?;
            let bar = crate::progress::bar(missing.len() as u64, "embed");
            let got = t
                .embed_all(&missing, || bar.inc(1))
                .map_err(|e| e.to_string())?;
            bar.finish_and_clear();
            shared.insert(&missing, got);
            if let Err(e) = shared.save() {
                eprintln!(
                    "note: cannot keep the embeddings in {} ({e}); the next run embeds them again",
                    teacher_dir.join(EmbeddingCache::FILE).display()
                );
            }
        }
        shared
            .lookup(sentences)
            .into_iter()
            .zip(sentences)
            .map(|(e, s)| e.ok_or_else(|| format!("no embedding for {s:?}")))
            .collect()
    };

    let bar = crate::progress::bar(1, "train");
    // Lines go above the bar, or to stderr when the bar is hidden (not a terminal, e.g. under nohup).
    let say = |bar: &indicatif::ProgressBar, line: String| {
        if bar.is_hidden() {
            eprintln!("{line}")
        } else {
            bar.println(line)
        }
    };
    let started = Instant::now();
    let mut on_event = |e: TrainEvent<'_>| {
        match e {
        TrainEvent::Started { train_episodes, val_episodes, steps_per_epoch, start_epoch, epochs } => {
            say(&bar, format!(
                "training on {train_episodes} episodes (val {val_episodes}), {steps_per_epoch} steps/epoch, epochs {start_epoch}..{epochs}"
            ));
            bar.set_length((steps_per_epoch * epochs.saturating_sub(start_epoch)) as u64);
            bar.set_position(0);
        }
        TrainEvent::Step { epoch, step, steps_per_epoch, losses, samples_per_s } => {
            bar.inc(1);
            bar.set_message(format!("ep {epoch} loss {:.3} flow {:.3} {samples_per_s:.0}/s", losses.total, losses.flow));
            // Without a terminal the bar is hidden: a plain line now and then shows that a long run
            // (tens of minutes per epoch on one core) is moving, and how fast.
            if bar.is_hidden() && (step + 1) % LOG_EVERY_STEPS == 0 {
                eprintln!(
                    "epoch {epoch} step {}/{steps_per_epoch}: loss {:.3} (flow {:.3}) | {samples_per_s:.1} samples/s | {:.0} s",
                    step + 1, losses.total, losses.flow, started.elapsed().as_secs_f64()
                );
            }
        }
        TrainEvent::Epoch(r) => say(&bar, format!(
            "epoch {:>2}: loss {:.4} (flow {:.4}, sem {:.4}, distill {:.4}) | val ADE argmax {:.3} px, expected {:.3} px, local {:.3} px | {:.1} samples/s | {:.0} s",
            r.epoch, r.train.total, r.train.flow, r.train.sem, r.train.distill, r.val_ade_argmax, r.val_ade_expected, r.val_ade_local,
            r.samples_per_s, r.elapsed_s
        )),
    }
    };
    let report = train::train(&a.data, &a.out, &cfg, &mut embed, &mut on_event)?;
    bar.finish_and_clear();
    let run_s = started.elapsed().as_secs_f64();
    if !a.json {
        println!(
            "done: {} epochs, best val ADE {} px at epoch {} ({:?} decoding), {:.0} s training in total ({:.0} s this run); checkpoint {}",
            report.epochs_done,
            report.best_val_ade.map_or("-".into(), |v| format!("{v:.3}")),
            report.best_epoch.map_or("-".into(), |v| v.to_string()),
            report.best_decode,
            report.elapsed_s,
            run_s,
            a.out.display()
        );
    }
    let mut f16_copy = None;
    if a.f16 {
        let stem = a
            .out
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "lilac".into());
        let dst = a.out.with_file_name(format!("{stem}-f16.safetensors"));
        lilac_core::model::checkpoint::convert(
            &a.out,
            &dst,
            lilac_core::model::checkpoint::DType::F16,
        )?;
        if !a.json {
            println!("f16 copy: {}", dst.display());
        }
        f16_copy = Some(dst);
    }
    if a.json {
        let mut v = serde_json::to_value(&report)?;
        if let Some(obj) = v.as_object_mut() {
            obj.insert("checkpoint".into(), a.out.display().to_string().into());
            obj.insert(
                "f16_checkpoint".into(),
                f16_copy.map(|p| p.display().to_string()).into(),
            );
            obj.insert("this_run_s".into(), run_s.into());
        }
        println!("{}", serde_json::to_string(&v)?);
    }
    Ok(())
}

/// Arguments of `lilac bench infer`.
#[derive(clap::Args)]
pub struct BenchInferArgs {
    /// Checkpoint to time (default: a freshly initialised model of `--config`, same cost).
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Model preset to time without a checkpoint: tiny, small, medium or base (the weights do not
    /// change the cost).
    #[arg(long, default_value = "small", conflicts_with = "checkpoint")]
    config: String,
    /// Timed queries.
    #[arg(long, default_value_t = 100)]
    iters: usize,
    /// Query points N.
    #[arg(long, default_value_t = 32)]
    points: usize,
    /// Query image side, pixels (resized to the model input).
    #[arg(long, default_value_t = 128)]
    size: u32,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// The model preset called `name`, or an error that lists the presets.
fn preset(name: &str) -> anyhow::Result<LilacConfig> {
    LilacConfig::by_name(name).with_context(|| {
        format!(
            "unknown --config {name:?} (expected one of {})",
            LilacConfig::PRESET_NAMES.join(", ")
        )
    })
}

/// `lilac bench infer`: p50/p95 of one full query (resize, arrow, encode, 7 autoregressive decode
/// steps; H = 8 with step 0 the query points).
pub fn bench_infer(a: BenchInferArgs) -> anyhow::Result<()> {
    let model = match &a.checkpoint {
        Some(p) => LilacModel::load(p)?,
        None => LilacModel::fresh(preset(&a.config)?)?,
    };
    let s = a.size.max(8);
    let pixels: Vec<u8> = (0..s * s)
        .flat_map(|i| [((i % s) * 255 / s) as u8, ((i / s) * 255 / s) as u8, 90])
        .collect();
    let rgb = RgbImage::from_raw(s, s, pixels).context("bench image")?;
    let cam = PinholeCamera::centred(s, s, s as f64);
    let c = s as f64 / 2.0;
    let points: Vec<[f64; 2]> = (0..a.points.max(1))
        .map(|i| [c + (i % 6) as f64 - 3.0, c + (i / 6) as f64 - 3.0])
        .collect();
    let horizon = model.config().decoder.horizon;
    let query = FlowQuery {
        rgb: &rgb,
        camera: &cam,
        instruction: "move the red block near the blue cup",
        arrow: Some(Arrow::new([c, c], [c + s as f64 / 4.0, c])),
        query_points: &points,
        horizon,
        arrow_trusted: false,
    };
    for _ in 0..5 {
        model.predict(&query)?;
    }
    let mut ms = Vec::with_capacity(a.iters);
    for _ in 0..a.iters.max(1) {
        let t0 = Instant::now();
        model.predict(&query)?;
        ms.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    stats::sort(&mut ms);
    let (mut prep, mut enc, mut total) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..a.iters.clamp(1, 30) {
        let p = model.profile(&query)?;
        prep.push(p.prepare_ms);
        enc.push(p.encode_ms);
        total.push(p.total_model_ms);
    }
    // Nearest-rank p50 (the upper middle sample of an even count).
    let median = |v: &mut Vec<f64>| stats::percentile_nearest_rank(v, 0.5);
    let cfg = model.config();
    let (p50_ms, p95_ms) = (
        stats::percentile_nearest_rank_sorted(&ms, 0.5),
        stats::percentile_nearest_rank_sorted(&ms, 0.95),
    );
    let mean_ms = stats::mean(&ms).unwrap_or(f64::NAN);
    if a.json {
        let out = serde_json::json!({
            "model": cfg.name,
            "d_model": cfg.image.d_model,
            "encoder_layers": cfg.adapter.layers,
            "decoder_layers": cfg.decoder.layers,
            "visual_tokens": cfg.image.num_tokens(),
            "text_tokens": cfg.text.max_tokens,
            "points": points.len(),
            "horizon": horizon,
            "iters": ms.len(),
            "input_px": s,
            "p50_ms": p50_ms,
            "p95_ms": p95_ms,
            "mean_ms": mean_ms,
            "median_prepare_ms": median(&mut prep),
            "median_encode_ms": median(&mut enc),
            "median_encode_decode_ms": median(&mut total),
            "rayon_num_threads": std::env::var("RAYON_NUM_THREADS").unwrap_or_default(),
        });
        println!("{}", serde_json::to_string(&out)?);
        return Ok(());
    }
    println!(
        "bench infer: model {} (d {}, {} enc + {} dec layers, {} visual + {} text tokens), N = {}, H = {horizon}, {} iters, input {s}x{s}",
        cfg.name,
        cfg.image.d_model,
        cfg.adapter.layers,
        cfg.decoder.layers,
        cfg.image.num_tokens(),
        cfg.text.max_tokens,
        points.len(),
        ms.len()
    );
    println!(
        "  encode + {}-step decode: p50 {:.2} ms, p95 {:.2} ms, mean {:.2} ms (goal <= 10 ms; paper's LILAC 376.6 ms)",
        horizon - 1,
        p50_ms,
        p95_ms,
        mean_ms
    );
    println!(
        "  breakdown (median): prepare {:.2} ms (resize, arrow, patchify, tokenize), encode {:.2} ms, encode + decode {:.2} ms",
        median(&mut prep),
        median(&mut enc),
        median(&mut total)
    );
    println!(
        "  kernel threads: RAYON_NUM_THREADS={} (lilac sets 1 for inference unless the variable is given)",
        std::env::var("RAYON_NUM_THREADS").unwrap_or_default()
    );
    Ok(())
}

fn parse_head(s: &str) -> Result<lilac_core::model::HeadMode, String> {
    match s {
        "classes" => Ok(lilac_core::model::HeadMode::Classes),
        "affine" => Ok(lilac_core::model::HeadMode::Affine),
        other => Err(format!(
            "unknown head {other:?} (expected classes or affine)"
        )),
    }
}

fn parse_profile(s: &str) -> Result<lilac_core::baselines::ArrowProfile, String> {
    lilac_core::baselines::ArrowProfile::parse(s)
        .ok_or_else(|| format!("unknown arrow profile {s:?} (expected linear or smoothstep)"))
}
