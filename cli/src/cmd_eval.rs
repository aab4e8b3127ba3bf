//! `lilac eval`: the paper's Table I metrics (ADE, AUC, P@5/10/20) for a baseline or a checkpoint.

use std::path::{Path, PathBuf};

use clap::Args;
use lilac_core::baselines::{baseline_by_name, BASELINE_NAMES};
use lilac_core::eval::{self, EvalConfig, EvalReport, PromptMode};
use lilac_core::flow::FlowPredictor;
use lilac_core::metrics::FlowMetrics;
use lilac_core::visual_prompt::MAX_ARROW_JITTER_PX;
use lilac_core::{Dataset, Split};

#[derive(Args)]
pub struct EvalArgs {
    /// Robot Flow set (folder holding dataset.json).
    #[arg(long)]
    data: PathBuf,
    /// Split to evaluate: train, val or test.
    #[arg(long, default_value = "test")]
    split: Split,
    /// `baseline:zero`, `baseline:arrow`, `baseline:arrow-eased`, or the path of a model checkpoint.
    #[arg(long)]
    model: String,
    /// Arrow given to the model: mllm (the episode's), oracle (from the ground truth) or none.
    #[arg(long, default_value = "mllm")]
    prompt: PromptMode,
    /// Motion threshold δ in pixels: only points that moved more than δ since the previous step count.
    #[arg(long, default_value_t = 1.0)]
    delta: f64,
    /// Replace every image by flat grey before prediction (the image-reliance ablation; the arrow
    /// is still given).
    #[arg(long)]
    grey_images: bool,
    /// Swap two words in every instruction before prediction, e.g. `left,right` (the language-reliance
    /// ablation; a word that starts with one of them gets the other, so "leftwards" becomes
    /// "rightwards")
    #[arg(long, value_name = "A,B", value_parser = parse_word_pair)]
    swap_words: Option<[String; 2]>,
    /// Move the given arrow's start and end by Gaussian noise of this standard deviation in pixels,
    /// the same for an episode in every run (the imprecise-arrow ablation: a person's arrow is right
    /// but not pixel-exact; 0: the arrow as it is).
    #[arg(long, value_name = "PX", default_value_t = 0.0, value_parser = parse_arrow_jitter)]
    arrow_jitter: f64,
    /// Decoding of a checkpoint's classes, overriding the one stored in it (chosen by validation):
    /// argmax, expected or local_expected.
    #[arg(long, value_parser = parse_decode)]
    decode: Option<lilac_core::model::DecodeMode>,
    /// Pull the prediction for a trusted arrow (`--prompt oracle`) towards the rest-to-rest arrow
    /// with this weight in [0, 1] (`lilac_core::baselines::TrustedArrowBlend`; 0: off). A
    /// hyper-parameter: choose it on a val split.
    #[arg(long, default_value_t = 0.0)]
    trusted_arrow_weight: f64,
    /// Slice the per-tag rows by this episode tag (task, object), or by visual_prompt_error (the
    /// MLLM arrow's recorded error category).
    #[arg(long, default_value = "task")]
    by: String,
    /// With --prompt mllm: triage each MLLM arrow first (`lilac_core::triage`): drop it at or above
    /// suspicion DROP, trust it at or below TRUST, e.g. `0.95,0.05`; `chosen` gives the thresholds
    /// chosen on val for the bundled checkpoint. Hyper-parameters: choose them on a val split with
    /// --triage-sweep (`scripts/choose-triage.sh`).
    #[arg(long, value_name = "DROP,TRUST", value_parser = parse_triage)]
    triage: Option<lilac_core::triage::TriageConfig>,
    /// With --prompt mllm: move each MLLM arrow's start to the centroid of the query points (the
    /// object's points at step 0) before triage and prediction; the end is kept.
    #[arg(long)]
    snap_start: bool,
    /// Measure a grid of triage thresholds with the MLLM arrows in one pass and print one row per
    /// pair (ignores --prompt; refuses --triage and --grey-images).
    #[arg(long)]
    triage_sweep: bool,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
    /// Exit non-zero when any episode was rejected (each is always reported with its reason, and
    /// the others are scored).
    #[arg(long)]
    strict: bool,
}

/// Loads a trained flow model from a checkpoint; `decode` overrides the decoding stored in it.
fn load_checkpoint_predictor(
    path: &Path,
    decode: Option<lilac_core::model::DecodeMode>,
) -> anyhow::Result<Box<dyn FlowPredictor>> {
    if !path.exists() {
        anyhow::bail!(
            "{}: no such checkpoint (use {BASELINE_NAMES} or a checkpoint file)",
            path.display()
        );
    }
    let mut model = lilac_core::model::LilacModel::load(path)?;
    if let Some(mode) = decode {
        model.set_decode(mode);
    }
    Ok(Box::new(model))
}

/// A baseline by name or a checkpoint by path (shared by `eval` and `labels rank`).
pub(crate) fn predictor(model: &str) -> anyhow::Result<Box<dyn FlowPredictor>> {
    predictor_with_decode(model, None)
}

fn predictor_with_decode(
    model: &str,
    decode: Option<lilac_core::model::DecodeMode>,
) -> anyhow::Result<Box<dyn FlowPredictor>> {
    if decode.is_some() && model.starts_with("baseline:") {
        anyhow::bail!("--decode applies to checkpoints, not to {model}")
    }
    if let Some(baseline) = baseline_by_name(model) {
        return Ok(baseline);
    }
    if model.starts_with("baseline:") {
        anyhow::bail!("unknown baseline {model:?} (expected {BASELINE_NAMES})")
    }
    load_checkpoint_predictor(Path::new(model), decode)
}

fn parse_decode(s: &str) -> Result<lilac_core::model::DecodeMode, String> {
    lilac_core::model::DecodeMode::parse(s).ok_or_else(|| {
        format!("unknown decoding {s:?} (expected argmax, expected or local_expected)")
    })
}

pub(crate) fn parse_triage(s: &str) -> Result<lilac_core::triage::TriageConfig, String> {
    lilac_core::triage::TriageConfig::parse(s).ok_or_else(|| {
        format!("expected DROP,TRUST (two numbers, e.g. 0.95,0.05) or chosen, got {s:?}")
    })
}

/// An arrow jitter in px (`--arrow-jitter`, `lilac train --trusted-arrow-jitter`): a finite number
/// in [0, MAX_ARROW_JITTER_PX].
pub(crate) fn parse_arrow_jitter(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(px) if px.is_finite() && (0.0..=MAX_ARROW_JITTER_PX).contains(&px) => Ok(px),
        _ => Err(format!(
            "expected a jitter in [0, {MAX_ARROW_JITTER_PX}] px, got {s:?}"
        )),
    }
}

fn parse_word_pair(s: &str) -> Result<[String; 2], String> {
    let word = |w: &str| {
        let w = w.trim();
        (!w.is_empty() && w.chars().all(char::is_alphabetic)).then(|| w.to_string())
    };
    match s.split_once(',') {
        Some((a, b)) => match (word(a), word(b)) {
            (Some(a), Some(b)) if !a.eq_ignore_ascii_case(&b) => Ok([a, b]),
            _ => Err(format!(
                "expected two different words of letters, e.g. left,right, got {s:?}"
            )),
        },
        None => Err(format!("expected A,B (e.g. left,right), got {s:?}")),
    }
}

fn pct(v: f64) -> String {
    if v.is_finite() {
        format!("{:.1}", 100.0 * v)
    } else {
        "-".into()
    }
}

fn num(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "-".into()
    }
}

fn row(name: &str, width: usize, m: &FlowMetrics) -> String {
    format!(
        "{:<width$} {:>8} {:>9} {:>8} {:>7} {:>8} {:>9} {:>9}",
        name,
        m.episodes,
        m.points,
        num(m.ade_px, 2),
        num(m.auc, 3),
        pct(m.p_at_5),
        pct(m.p_at_10),
        pct(m.p_at_20)
    )
}

fn decisions_text(
    d: &std::collections::BTreeMap<lilac_core::triage::TriageDecision, usize>,
) -> String {
    lilac_core::triage::TriageDecision::ALL
        .iter()
        .map(|k| format!("{} {}", k.as_str(), d.get(k).copied().unwrap_or(0)))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The sweep as one row per threshold pair, lowest ADE marked.
fn format_sweep(s: &eval::TriageSweep, data: &Path) -> String {
    let mut out = format!(
        "triage sweep of {} on {} split {} ({} episodes, MLLM arrows), δ = {} px\n",
        s.model,
        data.display(),
        s.split.as_str(),
        s.episodes,
        s.delta_px
    );
    let best = s
        .rows
        .iter()
        .map(|r| r.overall.ade_px)
        .filter(|v| v.is_finite())
        .fold(f64::INFINITY, f64::min);
    out.push_str(&format!(
        "{:>6} {:>6} {:>8}  decisions\n",
        "drop≥", "trust≤", "ADE↓"
    ));
    for r in &s.rows {
        out.push_str(&format!(
            "{:>6} {:>6} {:>8}  {}{}\n",
            r.triage.drop_above,
            r.triage.trust_below,
            num(r.overall.ade_px, 3),
            decisions_text(&r.decisions),
            if r.overall.ade_px == best {
                "  ← lowest"
            } else {
                ""
            }
        ));
    }
    out
}

/// The report as a table in the layout of the paper's Table I, with per-task rows.
pub fn format_table(r: &EvalReport, data: &Path) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "model {} on {} split {} ({} episodes, {} evaluated points), prompt {}{}{}, δ = {} px, pixel errors at {} px\n",
        r.model,
        data.display(),
        r.split.as_str(),
        r.episodes,
        r.points,
        r.prompt.as_str(),
        if r.snap_start { ", starts snapped to the points" } else { "" },
        match (&r.triage, r.grey_images) {
            (Some(t), grey) => format!(
                ", triaged (drop ≥ {}, trust ≤ {}: {}){}",
                t.drop_above,
                t.trust_below,
                decisions_text(&r.triage_decisions),
                if grey { ", grey images" } else { "" }
            ),
            (None, true) => ", grey images".to_string(),
            (None, false) => String::new(),
        },
        r.delta_px,
        r.resolutions.join(", ")
    ));
    if r.arrow_jitter_px > 0.0 {
        s.push_str(&format!(
            "(every arrow's start and end moved by Gaussian noise, σ = {} px)\n",
            r.arrow_jitter_px
        ));
    }
    if let Some([a, b]) = &r.swapped_words {
        s.push_str(&format!(
            "(\"{a}\" and \"{b}\" swapped in every instruction)\n"
        ));
    }
    if r.skipped_without_tracks > 0 {
        s.push_str(&format!(
            "({} episodes without tracks skipped)\n",
            r.skipped_without_tracks
        ));
    }
    let width = r
        .per_tag
        .keys()
        .map(|k| k.chars().count())
        .chain([14, r.tag.chars().count()])
        .max()
        .unwrap_or(14);
    s.push_str(&format!(
        "{:<width$} {:>8} {:>9} {:>8} {:>7} {:>8} {:>9} {:>9}\n",
        r.tag, "episodes", "points", "ADE↓", "AUC↑", "P@5↑[%]", "P@10↑[%]", "P@20↑[%]"
    ));
    s.push_str(&row("all", width, &r.overall));
    s.push('\n');
    for (tag, m) in &r.per_tag {
        s.push_str(&row(tag, width, m));
        s.push('\n');
    }
    s
}

pub fn run(a: EvalArgs) -> anyhow::Result<()> {
    if !(a.delta.is_finite() && a.delta >= 0.0) {
        anyhow::bail!(
            "--delta must be a non-negative number of pixels, got {}",
            a.delta
        );
    }
    if !(0.0..=1.0).contains(&a.trusted_arrow_weight) {
        anyhow::bail!(
            "--trusted-arrow-weight must be in [0, 1], got {}",
            a.trusted_arrow_weight
        );
    }
    let mut model = predictor_with_decode(&a.model, a.decode)?;
    if a.trusted_arrow_weight > 0.0 {
        model = Box::new(lilac_core::baselines::TrustedArrowBlend {
            inner: model,
            arrow_weight: a.trusted_arrow_weight,
        });
    }
    let dataset = Dataset::open(&a.data)?;
    let cfg = EvalConfig {
        split: a.split,
        prompt: a.prompt,
        delta_px: a.delta,
        grey_images: a.grey_images,
        tag: a.by.clone(),
        triage: a.triage,
        snap_start: a.snap_start,
        swap_words: a.swap_words.clone(),
        arrow_jitter_px: a.arrow_jitter,
    };
    if a.triage.is_some() && a.prompt != PromptMode::Mllm {
        anyhow::bail!("--triage applies to the MLLM's arrows (--prompt mllm)");
    }
    if a.triage_sweep
        && (a.grey_images || a.triage.is_some() || a.swap_words.is_some() || a.arrow_jitter > 0.0)
    {
        anyhow::bail!("--triage-sweep measures its own grid on the episodes as they are: leave out --grey-images, --swap-words, --arrow-jitter and --triage");
    }
    if a.snap_start && a.prompt != PromptMode::Mllm && !a.triage_sweep {
        anyhow::bail!("--snap-start applies to the MLLM's arrows (--prompt mllm)");
    }
    let total = dataset.ids(a.split).len() as u64;
    let bar = crate::progress::bar(total, "eval");
    let mut on_progress = |done: usize, _total: usize| bar.set_position(done as u64);
    if a.triage_sweep {
        let grid = lilac_core::triage::TriageConfig::sweep_grid();
        let sweep = eval::evaluate_triage_sweep(
            &dataset,
            model.as_ref(),
            &cfg,
            &grid,
            Some(&mut on_progress),
        )?;
        bar.finish_and_clear();
        if a.json {
            println!("{}", serde_json::to_string(&sweep)?);
        } else {
            print!("{}", format_sweep(&sweep, &a.data));
            print_rejected(&sweep.rejected);
        }
        return strict_check(a.strict, &sweep.rejected, sweep.episodes);
    }
    let report = eval::evaluate(&dataset, model.as_ref(), &cfg, Some(&mut on_progress))?;
    bar.finish_and_clear();
    if a.json {
        let mut v = serde_json::to_value(&report)?;
        if let Some(obj) = v.as_object_mut() {
            obj.remove("sums");
            obj.insert(
                "data".into(),
                serde_json::Value::String(a.data.display().to_string()),
            );
        }
        println!("{}", serde_json::to_string(&v)?);
    } else {
        print!("{}", format_table(&report, &a.data));
        print_rejected(&report.rejected);
    }
    strict_check(a.strict, &report.rejected, report.episodes)
}

fn print_rejected(rejected: &[lilac_core::detok::eval::Rejection]) {
    for r in rejected {
        println!("  rejected {r}");
    }
}

/// With `--strict`, an error when any episode was rejected.
fn strict_check(
    strict: bool,
    rejected: &[lilac_core::detok::eval::Rejection],
    scored: usize,
) -> anyhow::Result<()> {
    if strict && !rejected.is_empty() {
        anyhow::bail!(
            "--strict: {} episodes rejected ({} scored)",
            rejected.len(),
            scored
        );
    }
    Ok(())
}
