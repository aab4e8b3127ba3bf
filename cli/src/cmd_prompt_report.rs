//! `lilac prompt-report`: the paper's error categories of a split's recorded arrows, by the rule of
//! `lilac_core::mllm::categorize` against the oracle arrows, beside the recorded labels.

use std::path::PathBuf;

use clap::Args;
use lilac_core::mllm::categorize::category_report;
use lilac_core::{Dataset, Split};

#[derive(Args)]
pub struct PromptReportArgs {
    /// Robot Flow set (folder holding dataset.json).
    #[arg(long)]
    data: PathBuf,
    /// Split to report on.
    #[arg(long, default_value = "test")]
    split: Split,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
}

pub fn run(a: PromptReportArgs) -> anyhow::Result<()> {
    let dataset = Dataset::open(&a.data)?;
    let r = category_report(&dataset, a.split)?;
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
        return Ok(());
    }
    let n = (r.episodes - r.skipped_without_tracks).max(1) as f64;
    println!(
        "{} split {}: {} episodes ({} without tracks skipped)",
        a.data.display(),
        a.split.as_str(),
        r.episodes,
        r.skipped_without_tracks
    );
    println!("{:<24} {:>7} {:>7}", "category (by rule)", "count", "%");
    for (k, v) in &r.by_rule {
        println!("{k:<24} {v:>7} {:>7.1}", 100.0 * *v as f64 / n);
    }
    let rec: Vec<String> = r.recorded.iter().map(|(k, v)| format!("{k} {v}")).collect();
    println!("recorded labels: {}", rec.join(", "));
    let src: Vec<String> = r.sources.iter().map(|(k, v)| format!("{k} {v}")).collect();
    println!("sources: {}", src.join(", "));
    Ok(())
}
