//! `lilac train` (work in progress).
use clap::Args;

#[derive(Args)]
pub struct TrainArgs {}

pub fn run(_a: TrainArgs) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}

/// Arguments of `lilac bench infer`.
#[derive(clap::Args)]
pub struct BenchInferArgs {}

/// `lilac bench infer` (work in progress).
pub fn bench_infer(_a: BenchInferArgs) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}
