//! `lilac synth` (work in progress).
use clap::Args;

#[derive(Args)]
pub struct SynthArgs {}

pub fn run(_a: SynthArgs) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}

/// Arguments of `lilac bench synth`.
#[derive(clap::Args)]
pub struct BenchSynthArgs {}

/// `lilac bench synth` (work in progress).
pub fn bench_synth(_a: BenchSynthArgs) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}
