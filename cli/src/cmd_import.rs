//! `lilac import` (work in progress).
use clap::Args;

#[derive(Args)]
pub struct ImportArgs {}

pub fn run(_a: ImportArgs) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}
