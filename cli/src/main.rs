//! `lilac`: the LILAC Studio command line.
//!
//! Each subcommand lives in its own module with its own clap `Args`, and only parses arguments and
//! prints (text, or one JSON object with `--json`); the work is in `lilac_core`.

mod cmd_bench;
mod cmd_bench_ik;
mod cmd_bench_plan;
mod cmd_eval;
#[cfg(feature = "rerun")]
mod cmd_export_rrd;
mod cmd_import;
mod cmd_labels;
mod cmd_mllm_serve;
mod cmd_prompt;
mod cmd_prompt_report;
mod cmd_scene;
mod cmd_synth;
mod cmd_train;
mod cmd_train_detok;
mod cmd_trajectory;
mod progress;

use clap::{Parser, Subcommand};

/// LILAC Studio command line: scenes, the synthetic Robot Flow benchmark, the flow model and the robot.
#[derive(Parser)]
#[command(name = "lilac", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Inspect RGB-D scenes.
    #[command(subcommand)]
    Scene(cmd_scene::SceneCommand),
    /// Generate a synthetic Robot Flow set with exact ground truth.
    Synth(cmd_synth::SynthArgs),
    /// Evaluate a baseline or a checkpoint on a split (the paper's Table I metrics).
    Eval(cmd_eval::EvalArgs),
    /// Import RLDS TFRecord shards (Fractal, BridgeData V2) as Robot Flow episodes without tracks.
    ImportRlds(cmd_import::ImportArgs),
    /// Train the LILAC flow model.
    Train(cmd_train::TrainArgs),
    /// Train the action de-tokenizer's refinement decoder.
    TrainDetok(cmd_train_detok::TrainDetokArgs),
    /// Turn an episode's flow into an end-effector trajectory and an HSR joint trajectory.
    Trajectory(cmd_trajectory::TrajectoryArgs),
    /// Error-analysis labels: agreement, merging, the paper's table, suspicion ranking.
    #[command(subcommand)]
    Labels(cmd_labels::LabelsCommand),
    /// Fill episodes' visual prompts from an MLLM endpoint (lilac.toml) or the offline proposer.
    Prompt(cmd_prompt::PromptArgs),
    /// The paper's error categories of a split's arrows against the oracle arrows.
    PromptReport(cmd_prompt_report::PromptReportArgs),
    /// Serve chat-completions answers from a set's ground truth, with injectable faults.
    MllmServe(cmd_mllm_serve::MllmServeArgs),
    /// Run the benchmarks and print figures.
    Bench(cmd_bench::BenchArgs),
    /// Write an episode, its flow, plan and edit history as a Rerun recording (.rrd file or a
    /// running viewer; feature `rerun`, on by default).
    #[cfg(feature = "rerun")]
    ExportRrd(cmd_export_rrd::ExportRrdArgs),
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    // Batch-1 inference is fastest on one thread; training keeps candle's default (all cores).
    if !matches!(cli.command, Command::Train(_) | Command::TrainDetok(_)) {
        lilac_core::compute::single_thread_kernels_by_default();
    }
    match cli.command {
        Command::Scene(c) => cmd_scene::run(c),
        Command::Synth(a) => cmd_synth::run(a),
        Command::Eval(a) => cmd_eval::run(a),
        Command::ImportRlds(a) => cmd_import::run(a),
        Command::Train(a) => cmd_train::run(a),
        Command::TrainDetok(a) => cmd_train_detok::run(a),
        Command::Trajectory(a) => cmd_trajectory::run(a),
        Command::Prompt(a) => cmd_prompt::run(a),
        Command::PromptReport(a) => cmd_prompt_report::run(a),
        Command::MllmServe(a) => cmd_mllm_serve::run(a),
        Command::Bench(a) => cmd_bench::run(a),
        Command::Labels(c) => cmd_labels::run(c),
        #[cfg(feature = "rerun")]
        Command::ExportRrd(a) => cmd_export_rrd::run(a),
    }
}
