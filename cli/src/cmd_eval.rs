//! `lilac eval` (work in progress).
use clap::Args;

#[derive(Args)]
pub struct EvalArgs {}

pub fn run(_a: EvalArgs) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}
