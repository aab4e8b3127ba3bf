//! `lilac labels`: the error-analysis labelling workflow — agreement between two annotators, merging
//! session files, the paper's error table, and the suspicion ranking of MLLM arrows.

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};
use lilac_core::labels::{agreement, display_name, merge, summary, suspicion, PAPER_ORDER};
use lilac_core::session::Session;
use lilac_core::Dataset;

#[derive(Subcommand)]
pub enum LabelsCommand {
    /// Cohen's κ, per-category agreement, confusion matrix and disagreeing episodes of two sessions.
    Agree(AgreeArgs),
    /// Merge session files into one: disagreements become disputed entries, nothing is lost.
    Merge(MergeArgs),
    /// The paper's error table (counts and % per category), progress, per task, and the check against
    /// recorded categories.
    Summary(SummaryArgs),
    /// Every episode's arrow by how likely it is wrong, worst first, with reasons.
    Rank(RankArgs),
}

#[derive(Args)]
pub struct AgreeArgs {
    a: PathBuf,
    b: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct MergeArgs {
    /// Session files (two or more).
    #[arg(required = true, num_args = 2..)]
    sessions: Vec<PathBuf>,
    /// The merged session file to write (must not exist).
    #[arg(long)]
    out: PathBuf,
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct SummaryArgs {
    /// Session files, read as one.
    #[arg(required = true)]
    sessions: Vec<PathBuf>,
    /// The Robot Flow set: totals, task tags and the check against recorded categories.
    #[arg(long)]
    data: Option<PathBuf>,
    /// Also check the labels of this many seeded honeypot episodes (needs --data).
    #[arg(long)]
    honeypots: Option<usize>,
    /// Seed of the honeypot choice.
    #[arg(long, default_value_t = 0)]
    honeypot_seed: u64,
    #[arg(long, conflicts_with_all = ["csv", "markdown"])]
    json: bool,
    #[arg(long, conflicts_with = "markdown")]
    csv: bool,
    #[arg(long)]
    markdown: bool,
}

#[derive(Args)]
pub struct RankArgs {
    /// Robot Flow set (folder holding dataset.json).
    #[arg(long)]
    data: PathBuf,
    /// Flow model: a checkpoint path, or a baseline (baseline:arrow, baseline:zero: no flow signals).
    #[arg(long, default_value = "assets/models/lilac-small.safetensors")]
    model: String,
    /// Print only the worst N (all by default).
    #[arg(long)]
    limit: Option<usize>,
    /// Also score the ranking against the recorded categories (ROC AUC, share found in the worst part,
    /// ADE of the suggested corrections).
    #[arg(long)]
    bench: bool,
    /// The worst part of the ranking --bench inspects.
    #[arg(long, default_value_t = 0.3)]
    worst_fraction: f64,
    #[arg(long)]
    json: bool,
}

pub fn run(c: LabelsCommand) -> anyhow::Result<()> {
    match c {
        LabelsCommand::Agree(a) => run_agree(a),
        LabelsCommand::Merge(a) => run_merge(a),
        LabelsCommand::Summary(a) => run_summary(a),
        LabelsCommand::Rank(a) => run_rank(a),
    }
}

/// Loads a session, reporting the load time on stderr.
fn load(path: &Path) -> anyhow::Result<Session> {
    let t0 = std::time::Instant::now();
    let s = Session::load(path)?;
    eprintln!(
        "read {} entries from {} in {:.1} ms",
        s.episodes.len(),
        path.display(),
        t0.elapsed().as_secs_f64() * 1e3
    );
    Ok(s)
}

fn opt(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{v:.3}"))
}

fn run_agree(a: AgreeArgs) -> anyhow::Result<()> {
    let r = agreement::agreement(&load(&a.a)?, &load(&a.b)?);
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
        return Ok(());
    }
    println!(
        "{} episodes labelled in both ({} only in A, {} only in B): observed agreement {:.1} %, chance {:.1} %, Cohen's κ {}",
        r.items,
        r.only_a,
        r.only_b,
        100.0 * r.observed,
        100.0 * r.expected,
        opt(r.kappa)
    );
    println!(
        "\n{:<22} {:>6} {:>6} {:>6} {:>9} {:>7}",
        "category", "A", "B", "both", "specific", "κ"
    );
    for c in &r.per_category {
        println!(
            "{:<22} {:>6} {:>6} {:>6} {:>9} {:>7}",
            display_name(c.label),
            c.count_a,
            c.count_b,
            c.both,
            opt(c.specific_agreement),
            opt(c.kappa)
        );
    }
    println!("\nconfusion (rows A, columns B; order as above)");
    for (i, row) in r.confusion.iter().enumerate() {
        let cells: Vec<String> = row.iter().map(|c| format!("{c:>5}")).collect();
        println!("{:<22} {}", display_name(PAPER_ORDER[i]), cells.join(""));
    }
    if !r.disagreements.is_empty() {
        println!("\n{} disagreements:", r.disagreements.len());
        for d in &r.disagreements {
            println!(
                "  {}/{}: A {}, B {}",
                d.set_name,
                d.episode_id,
                d.label_a.as_str(),
                d.label_b.as_str()
            );
        }
    }
    Ok(())
}

fn run_merge(a: MergeArgs) -> anyhow::Result<()> {
    if a.out.exists() {
        anyhow::bail!(
            "{}: exists; merge writes a new file (choose another --out)",
            a.out.display()
        );
    }
    let mut files = Vec::new();
    for p in &a.sessions {
        files.push((p.display().to_string(), load(p)?));
    }
    let (merged, report) = merge::merge(&files);
    merged.save_atomic(&a.out)?;
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!(
            "merged {} files into {}: {} entries, {} labelled alike, {} disputed, {} differing entries kept as variants",
            report.files,
            a.out.display(),
            report.entries,
            report.agreed,
            report.disputed,
            report.variants
        );
    }
    Ok(())
}

fn run_summary(a: SummaryArgs) -> anyhow::Result<()> {
    let sessions = a
        .sessions
        .iter()
        .map(|p| load(p))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let infos = match &a.data {
        Some(d) => Some(summary::episode_infos(&Dataset::open(d)?)?),
        None => None,
    };
    let honeypots = match (a.honeypots, &infos) {
        (Some(n), Some(infos)) => Some(summary::pick_honeypots(infos, n, a.honeypot_seed)),
        (Some(_), None) => anyhow::bail!("--honeypots needs --data"),
        _ => None,
    };
    let s = summary::summarize(&sessions, infos.as_deref(), honeypots.as_deref());
    if a.json {
        println!("{}", serde_json::to_string(&s)?);
    } else if a.csv {
        print!("{}", summary::to_csv(&s));
    } else {
        print!("{}", summary::to_markdown(&s));
    }
    Ok(())
}

fn run_rank(a: RankArgs) -> anyhow::Result<()> {
    if !(a.worst_fraction > 0.0 && a.worst_fraction <= 1.0) {
        anyhow::bail!(
            "--worst-fraction must be in (0, 1], got {}",
            a.worst_fraction
        );
    }
    let model = crate::cmd_eval::predictor(&a.model)?;
    let dataset = Dataset::open(&a.data)?;
    let bar = crate::progress::bar(dataset.all_ids().len() as u64, "rank");
    let mut on_progress = |done: usize, _total: usize| bar.set_position(done as u64);
    let ranked = suspicion::rank_dataset(&dataset, model.as_ref(), Some(&mut on_progress))?;
    bar.finish_and_clear();
    let bench = a
        .bench
        .then(|| suspicion::bench_ranking(&ranked, a.worst_fraction));
    let shown = &ranked[..a.limit.unwrap_or(ranked.len()).min(ranked.len())];
    if a.json {
        let v = serde_json::json!({
            "data": a.data.display().to_string(),
            "model": a.model,
            "episodes": shown,
            "bench": bench,
        });
        println!("{}", serde_json::to_string(&v)?);
        return Ok(());
    }
    println!("{:<6} {:<14} {:>6}  reasons", "rank", "episode", "score");
    for (i, r) in shown.iter().enumerate() {
        let reasons: Vec<String> = r
            .suspicion
            .reasons
            .iter()
            .take(3)
            .map(|x| format!("{} ({:.2})", x.detail, x.suspicion))
            .collect();
        println!(
            "{:<6} {:<14} {:>6.3}  {}",
            i + 1,
            r.episode_id,
            r.suspicion.score,
            reasons.join("; ")
        );
    }
    if let Some(b) = bench {
        print_bench(&b);
    }
    Ok(())
}

fn print_bench(b: &suspicion::RankingBench) {
    println!(
        "\n{} episodes with a recorded category, {} wrong arrows: ROC AUC {}, worst {:.0} % hold {:.1} % of the wrong arrows",
        b.episodes,
        b.wrong,
        opt(b.auc),
        100.0 * b.worst_fraction,
        100.0 * b.wrong_found_in_worst
    );
    println!(
        "{:<22} {:>6} {:>10} {:>7}",
        "category", "wrong", "in worst", "found"
    );
    for c in &b.per_category {
        let share = if c.total == 0 {
            "-".to_string()
        } else {
            format!("{:.1} %", 100.0 * c.in_worst as f64 / c.total as f64)
        };
        println!(
            "{:<22} {:>6} {:>10} {:>7}",
            display_name(c.label),
            c.total,
            c.in_worst,
            share
        );
    }
    let line = |what: &str, n: u64, imp: u64, mean: Option<f64>| {
        println!(
            "suggested correction, {what}: lowers the ADE in {imp} of {n} episodes ({:.1} %), mean ΔADE {} px",
            if n == 0 { 0.0 } else { 100.0 * imp as f64 / n as f64 },
            mean.map_or("-".into(), |m| format!("{m:+.2}"))
        );
    };
    line(
        "all arrows",
        b.suggestion_episodes,
        b.suggestion_improves,
        b.suggestion_mean_delta_ade_px,
    );
    line(
        "wrong arrows",
        b.suggestion_wrong_episodes,
        b.suggestion_wrong_improves,
        b.suggestion_wrong_mean_delta_ade_px,
    );
    line(
        "correct arrows",
        b.suggestion_ok_episodes,
        b.suggestion_ok_improves,
        b.suggestion_ok_mean_delta_ade_px,
    );
}
