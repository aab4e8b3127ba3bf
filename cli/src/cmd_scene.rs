//! `lilac scene ...` (owner: scenes helper).
use clap::Subcommand;

#[derive(Subcommand)]
pub enum SceneCommand {
    /// Print image size, depth statistics and the point cloud's centroid.
    Info,
}

pub fn run(_c: SceneCommand) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}

/// Arguments of `lilac bench unproject`.
#[derive(clap::Args)]
pub struct BenchUnprojectArgs {}

/// `lilac bench unproject` (work in progress).
pub fn bench_unproject(_a: BenchUnprojectArgs) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}
