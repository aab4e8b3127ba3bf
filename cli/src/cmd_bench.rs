//! `lilac bench <what>`: benchmarks that print figures (or one JSON object with `--json`). Each
//! benchmark lives beside the command whose code it measures (`cmd_scene`, `cmd_synth`, `cmd_train`)
//! or in its own file (`cmd_bench_ik`, `cmd_bench_plan`); this file only dispatches.
use clap::{Args, Subcommand};

#[derive(Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    what: BenchWhat,
}

#[derive(Subcommand)]
enum BenchWhat {
    /// Unprojection of a depth frame into a point cloud (goal ≤ 5 ms at 640×480).
    Unproject(crate::cmd_scene::BenchUnprojectArgs),
    /// Synthetic episode generation speed (goal ≥ 100 episodes/s at 128 px).
    Synth(crate::cmd_synth::BenchSynthArgs),
    /// Flow-model inference latency, encode + 7 autoregressive decode steps (H = 8, step 0 is
    /// the query points), p50/p95 (goal ≤ 10 ms).
    Infer(crate::cmd_train::BenchInferArgs),
    /// Whole-body IK success rate and time per solve; rigid-fit accuracy.
    Ik(crate::cmd_bench_ik::BenchIkArgs),
    /// Time parameterisation of an 8-step plan with approach and gripper (goal ≤ 1 ms).
    Plan(crate::cmd_bench_plan::BenchPlanArgs),
}

pub fn run(a: BenchArgs) -> anyhow::Result<()> {
    match a.what {
        BenchWhat::Unproject(b) => crate::cmd_scene::bench_unproject(b),
        BenchWhat::Synth(b) => crate::cmd_synth::bench_synth(b),
        BenchWhat::Infer(b) => crate::cmd_train::bench_infer(b),
        BenchWhat::Ik(b) => crate::cmd_bench_ik::run(b),
        BenchWhat::Plan(b) => crate::cmd_bench_plan::run(b),
    }
}
