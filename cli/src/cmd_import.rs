//! `lilac import-rlds`: RLDS TFRecord shards (Fractal, BridgeData V2) → Robot Flow episodes
//! (first frame + instruction, no tracks, default intrinsics, no depth).

use std::path::PathBuf;

use clap::Args;
use lilac_core::rlds::import_shards;

#[derive(Args)]
pub struct ImportArgs {
    /// TFRecord shards to read (e.g. bridge_dataset-train.tfrecord-00000-of-00001).
    #[arg(long, num_args = 1.., required = true)]
    input: Vec<PathBuf>,
    /// Output folder (created; must be empty or hold a Robot Flow set, which is replaced).
    #[arg(long)]
    out: PathBuf,
    /// Value of the episodes' `source` field and id prefix: bridge, fractal, ...
    #[arg(long, default_value = "bridge")]
    source: String,
    /// Print one JSON object instead of the text line.
    #[arg(long)]
    json: bool,
}

pub fn run(a: ImportArgs) -> anyhow::Result<()> {
    if a.source.is_empty()
        || !a
            .source
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    {
        anyhow::bail!("--source must be a short name of letters, digits, '-' or '_' (it prefixes episode ids), got {:?}", a.source);
    }
    let bar = crate::progress::bar(a.input.len() as u64, "import");
    let summary = import_shards(&a.input, &a.out, &a.source, |done, _| {
        bar.set_position(done as u64)
    })?;
    bar.finish_and_clear();
    if a.json {
        let out = serde_json::json!({
            "episodes": summary.episodes,
            "shards": a.input.len(),
            "out": a.out.display().to_string(),
            "source": a.source,
            "splits": summary.splits,
            "image_sizes": summary.sizes,
            "without_instruction": summary.without_instruction,
        });
        println!("{}", serde_json::to_string(&out)?);
        return Ok(());
    }
    let splits: Vec<String> = summary
        .splits
        .iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect();
    println!(
        "imported {} episodes from {} shard(s) into {} [{}], image sizes {}, {} without instruction (no tracks, no depth, default intrinsics)",
        summary.episodes,
        a.input.len(),
        a.out.display(),
        splits.join(", "),
        summary.sizes.join(", "),
        summary.without_instruction
    );
    Ok(())
}
