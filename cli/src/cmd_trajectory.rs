//! `lilac trajectory` and `lilac train-detok` (work in progress).
use clap::Args;

#[derive(Args)]
pub struct TrajectoryArgs {}

#[derive(Args)]
pub struct TrainDetokArgs {}

pub fn run(_a: TrajectoryArgs) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}

pub fn run_train_detok(_a: TrainDetokArgs) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}

/// Arguments of `lilac bench ik`.
#[derive(clap::Args)]
pub struct BenchIkArgs {}

/// `lilac bench ik` (work in progress).
pub fn bench_ik(_a: BenchIkArgs) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}
