//! `lilac prompt`: fill every episode's `visual_prompt` from an MLLM endpoint or the offline
//! proposer (the loop is `lilac_core::mllm::runner`).

use std::path::PathBuf;

use clap::Args;
use lilac_core::mllm::cache::AnswerCache;
use lilac_core::mllm::client::MllmClient;
use lilac_core::mllm::config::{MllmConfig, OFFLINE_ENDPOINT};
use lilac_core::mllm::runner::{prompt_set, AnswerSource, PromptOptions, PromptSummary};
use lilac_core::{Dataset, Split};

/// The bundled flow model the offline proposer runs.
pub(crate) const BUNDLED_MODEL: &[u8] =
    include_bytes!("../../assets/models/lilac-small.safetensors");

#[derive(Args)]
pub struct PromptArgs {
    /// Robot Flow set (folder holding dataset.json).
    #[arg(long)]
    data: PathBuf,
    /// A named endpoint of the config, or `offline` (the offline proposer on the bundled model).
    #[arg(long)]
    endpoint: String,
    /// The endpoints' config file.
    #[arg(long, default_value = "lilac.toml")]
    config: PathBuf,
    /// Requests in flight at once (default: the endpoint's `concurrency`).
    #[arg(long)]
    concurrency: Option<usize>,
    /// Only this split (default: every split).
    #[arg(long)]
    split: Option<Split>,
    /// Ask every episode, also those that have an arrow (which is only replaced with --overwrite).
    #[arg(long)]
    all: bool,
    /// Replace existing arrows; the old ones are kept under `visual_prompt_previous`.
    #[arg(long)]
    overwrite: bool,
    /// The answer cache folder (default: the config's `cache_dir`, else `.lilac-cache/mllm`).
    #[arg(long)]
    cache_dir: Option<PathBuf>,
    /// The offline proposer's flow model checkpoint (default: the bundled one).
    #[arg(long)]
    offline_model: Option<PathBuf>,
    /// Print one JSON object instead of the summary text.
    #[arg(long)]
    json: bool,
}

fn print_summary(s: &PromptSummary, source: &str, secs: f64) {
    println!(
        "prompted {} episodes with {source} in {secs:.2} s ({:.1} episodes/s)",
        s.episodes,
        s.episodes as f64 / secs.max(1e-9)
    );
    println!(
        "  answered {}, cached {}, skipped {} (already prompted), written {}, with an arrow {}",
        s.answered, s.cached, s.skipped, s.written, s.with_arrow
    );
    if s.kept_existing > 0 || s.replaced > 0 {
        println!(
            "  existing arrows kept {}, replaced {} (old ones under visual_prompt_previous)",
            s.kept_existing, s.replaced
        );
    }
    if s.corrupt_cache_entries > 0 {
        println!(
            "  corrupt cache entries asked again: {}",
            s.corrupt_cache_entries
        );
    }
    let labels: Vec<String> = s.labels.iter().map(|(k, v)| format!("{k} {v}")).collect();
    println!(
        "  automatic labels (to confirm): {}",
        if labels.is_empty() {
            "none".into()
        } else {
            labels.join(", ")
        }
    );
    if s.failed.is_empty() {
        println!("  failed: none");
    } else {
        let f: Vec<String> = s.failed.iter().map(|(k, v)| format!("{k} {v}")).collect();
        println!(
            "  failed {} (unchanged; rerun to retry): {}",
            s.failed_total(),
            f.join(", ")
        );
        for e in &s.failure_examples {
            println!("    {e}");
        }
    }
}

pub fn run(a: PromptArgs) -> anyhow::Result<()> {
    let dataset = Dataset::open(&a.data)?;
    let ids = a.split.map(|s| dataset.ids(s).to_vec());
    let total = ids
        .as_ref()
        .map_or_else(|| dataset.all_ids().len(), Vec::len) as u64;
    let bar = crate::progress::bar(total, "prompt");
    let on_progress = |done: usize, _total: usize| bar.set_position(done as u64);
    let t0 = std::time::Instant::now();
    let (summary, source) = if a.endpoint == OFFLINE_ENDPOINT {
        let model = match &a.offline_model {
            Some(p) => lilac_core::model::LilacModel::load(p)?,
            None => lilac_core::model::LilacModel::from_bytes(BUNDLED_MODEL)?,
        };
        let source = AnswerSource::Offline {
            predictor: &model,
            horizon: dataset.index.horizon.max(2),
        };
        let opts = PromptOptions {
            concurrency: a.concurrency.unwrap_or(1),
            all: a.all,
            overwrite: a.overwrite,
        };
        let s = prompt_set(&dataset, ids.as_deref(), &source, &opts, &on_progress);
        (s, source.source_label())
    } else {
        let config = MllmConfig::load(&a.config)?;
        let endpoint = config.endpoint(&a.endpoint)?.clone();
        let key = endpoint.api_key_from_env(&a.endpoint)?;
        let cache_dir = a.cache_dir.clone().unwrap_or_else(|| {
            PathBuf::from(
                config
                    .cache_dir
                    .clone()
                    .unwrap_or_else(|| MllmConfig::DEFAULT_CACHE_DIR.into()),
            )
        });
        let opts = PromptOptions {
            concurrency: a.concurrency.unwrap_or(endpoint.concurrency),
            all: a.all,
            overwrite: a.overwrite,
        };
        let client = MllmClient::new(endpoint, key);
        let cache = AnswerCache::new(cache_dir);
        let source = AnswerSource::Remote {
            client: &client,
            cache: &cache,
        };
        let s = prompt_set(&dataset, ids.as_deref(), &source, &opts, &on_progress);
        (s, source.source_label())
    };
    let secs = t0.elapsed().as_secs_f64();
    bar.finish_and_clear();
    if a.json {
        let mut v = serde_json::to_value(&summary)?;
        if let Some(o) = v.as_object_mut() {
            o.insert("source".into(), source.into());
            o.insert("seconds".into(), secs.into());
            o.insert(
                "data".into(),
                serde_json::Value::String(a.data.display().to_string()),
            );
        }
        println!("{}", serde_json::to_string(&v)?);
    } else {
        print_summary(&summary, &source, secs);
    }
    Ok(())
}
