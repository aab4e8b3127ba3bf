//! `lilac synth`: writes a synthetic Robot Flow set; `lilac bench synth`: generation speed.
//!
//! Two worker threads generate and encode episodes (episode `i` depends only on the seed and `i`),
//! the main thread writes them, so the output is byte-identical whatever the scheduling.

use std::path::PathBuf;
use std::sync::mpsc;

use anyhow::Context;
use clap::Args;
use lilac_core::synth::generate::{self, SynthConfig};

#[derive(Args)]
pub struct SynthArgs {
    /// Output folder (created; must be empty or hold a Robot Flow set, which is replaced).
    #[arg(long)]
    out: PathBuf,
    /// Number of episodes.
    #[arg(long, default_value_t = 1000)]
    episodes: u64,
    /// Seed; equal seeds give byte-identical sets.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Image width and height, pixels.
    #[arg(long, default_value_t = 128)]
    size: u32,
    /// Steps H per episode.
    #[arg(long, default_value_t = 8)]
    horizon: usize,
    /// Tracked points N per episode.
    #[arg(long, default_value_t = 32)]
    points: usize,
    /// Write error-free arrows (label "ok") instead of the simulated MLLM's.
    #[arg(long)]
    oracle_prompts: bool,
    /// Write exact depth without simulated sensor noise and holes.
    #[arg(long)]
    clean_depth: bool,
    /// Fraction of episodes in the val split.
    #[arg(long, default_value_t = 0.1)]
    val_frac: f64,
    /// Fraction of episodes in the test split.
    #[arg(long, default_value_t = 0.1)]
    test_frac: f64,
    /// Worker threads (1 or 2).
    #[arg(long, default_value_t = 2)]
    threads: u64,
    /// Print one JSON object instead of the closing text line.
    #[arg(long)]
    json: bool,
}

fn config(a: &SynthArgs) -> SynthConfig {
    SynthConfig {
        size_px: a.size,
        horizon: a.horizon,
        points: a.points,
        oracle_prompts: a.oracle_prompts,
        depth_noise: !a.clean_depth,
    }
}

pub fn run(a: SynthArgs) -> anyhow::Result<()> {
    let cfg = config(&a);
    let splits = generate::make_splits(a.episodes, a.seed, a.val_frac, a.test_frac)?;
    // Fail on bad settings before touching the output folder.
    generate::generate_episode(a.seed, 0, &cfg)?;
    generate::prepare_output_dir(&a.out)?;
    let threads = a.threads.clamp(1, 2);
    let bar = crate::progress::bar(a.episodes, "synth");
    let (tx, rx) = mpsc::sync_channel(64);
    std::thread::scope(|s| -> anyhow::Result<()> {
        for k in 0..threads {
            let tx = tx.clone();
            let (seed, n) = (a.seed, a.episodes);
            s.spawn(move || {
                let mut i = k;
                while i < n {
                    let r = generate::generate_episode(seed, i, &cfg)
                        .and_then(|ep| generate::encode_episode(&ep));
                    if tx.send(r).is_err() {
                        return;
                    }
                    i += threads;
                }
            });
        }
        drop(tx);
        for r in rx {
            let enc = r?;
            generate::write_episode(&a.out, &enc)?;
            bar.inc(1);
        }
        Ok(())
    })?;
    bar.finish();
    generate::write_index(&a.out, a.horizon, splits.clone())?;
    let prompts = if a.oracle_prompts {
        "oracle"
    } else {
        "simulated-MLLM"
    };
    if a.json {
        let counts: std::collections::BTreeMap<&String, usize> =
            splits.iter().map(|(k, v)| (k, v.len())).collect();
        let out = serde_json::json!({
            "episodes": a.episodes,
            "seed": a.seed,
            "size_px": a.size,
            "horizon": a.horizon,
            "points": a.points,
            "prompts": prompts,
            "depth_noise": cfg.depth_noise,
            "out": a.out.display().to_string(),
            "splits": counts,
        });
        println!("{}", serde_json::to_string(&out)?);
        return Ok(());
    }
    let counts: Vec<String> = splits
        .iter()
        .map(|(k, v)| format!("{k} {}", v.len()))
        .collect();
    println!(
        "wrote {} episodes ({}x{} px, H = {}, N = {}, {} prompts) to {} [{}]",
        a.episodes,
        a.size,
        a.size,
        a.horizon,
        a.points,
        prompts,
        a.out.display(),
        counts.join(", ")
    );
    Ok(())
}

/// Arguments of `lilac bench synth`.
#[derive(clap::Args)]
pub struct BenchSynthArgs {
    /// Episodes to generate.
    #[arg(long, default_value_t = 200)]
    episodes: u64,
    /// Image size, pixels.
    #[arg(long, default_value_t = 128)]
    size: u32,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// `lilac bench synth`: generation plus PNG/JSON encoding in memory on one thread (no disk writes).
pub fn bench_synth(a: BenchSynthArgs) -> anyhow::Result<()> {
    let cfg = SynthConfig {
        size_px: a.size,
        ..SynthConfig::default()
    };
    let (mut gen_s, mut enc_s, mut bytes) = (0.0, 0.0, 0usize);
    let start = std::time::Instant::now();
    for i in 0..a.episodes {
        let t0 = std::time::Instant::now();
        let ep =
            generate::generate_episode(a.seed, i, &cfg).with_context(|| format!("episode {i}"))?;
        let t1 = std::time::Instant::now();
        let enc = generate::encode_episode(&ep)?;
        enc_s += t1.elapsed().as_secs_f64();
        gen_s += (t1 - t0).as_secs_f64();
        bytes += enc.episode_json.len() + enc.rgb_png.len() + enc.depth_png.len();
    }
    let total = start.elapsed().as_secs_f64();
    let n = a.episodes as f64;
    if a.json {
        let out = serde_json::json!({
            "episodes": a.episodes,
            "size_px": a.size,
            "horizon": cfg.horizon,
            "points": cfg.points,
            "seed": a.seed,
            "episodes_per_s": n / total,
            "generate_ms_per_episode": 1e3 * gen_s / n,
            "encode_ms_per_episode": 1e3 * enc_s / n,
            "kib_per_episode": bytes as f64 / n / 1024.0,
            "goal_met": (a.size == 128).then_some(n / total >= 100.0),
        });
        println!("{}", serde_json::to_string(&out)?);
        return Ok(());
    }
    println!(
        "bench synth: {} episodes at {}x{} px, H = {}, N = {}, one thread",
        a.episodes, a.size, a.size, cfg.horizon, cfg.points
    );
    println!(
        "  {:.1} episodes/s (generate {:.2} ms + encode {:.2} ms per episode; {:.1} KiB per episode)",
        n / total,
        1e3 * gen_s / n,
        1e3 * enc_s / n,
        bytes as f64 / n / 1024.0
    );
    if a.size == 128 {
        println!(
            "  goal >= 100 episodes/s at 128 px: {}",
            if n / total >= 100.0 { "met" } else { "NOT met" }
        );
    }
    Ok(())
}
