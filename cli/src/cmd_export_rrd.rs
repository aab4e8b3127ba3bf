//! `lilac export-rrd`: an episode as a Rerun recording, written to an `.rrd` file or streamed to a
//! running viewer (feature `rerun`, on by default). What is logged is `lilac_core::recording`'s,
//! the same as the app's "Record to Rerun".

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use lilac_core::eval::{episode_query, PromptMode};
use lilac_core::flow::FlowPredictor;
use lilac_core::format::LoadedEpisode;
use lilac_core::pipeline::{default_hsr_start, trajectory_from_flow, TrajectoryInput};
use lilac_core::recording::{
    record, replay_edits, RecordTarget, Recording, ReplayInput, DEFAULT_VIEWER_URL,
};

#[derive(Args)]
pub struct ExportRrdArgs {
    /// Episode directory (Robot Flow format).
    #[arg(long)]
    pub episode: PathBuf,
    /// Output recording (.rrd). One of --out and --connect.
    #[arg(long, required_unless_present = "connect", conflicts_with = "connect")]
    pub out: Option<PathBuf>,
    /// Stream to a running Rerun viewer instead of a file (its gRPC URL; default: the viewer's own
    /// default address).
    #[arg(long, num_args = 0..=1, default_missing_value = DEFAULT_VIEWER_URL)]
    pub connect: Option<String>,
    /// Use this flow model's prediction instead of the episode's tracks (and for --session's edits).
    #[arg(long)]
    pub flow_model: Option<PathBuf>,
    /// Arrow given to the flow model: mllm, oracle or none.
    #[arg(long, default_value = "mllm")]
    pub prompt: String,
    /// A session file (the app's `sessions/session.json`): the episode's edit history goes on the
    /// `edit` timeline, each edit with the flow it gives (--flow-model, else the bundled model).
    #[arg(long)]
    pub session: Option<PathBuf>,
    /// Keep every n-th valid depth pixel in the point cloud.
    #[arg(long, default_value_t = 1)]
    pub cloud_stride: usize,
}

pub fn run(a: ExportRrdArgs) -> anyhow::Result<()> {
    let ep = LoadedEpisode::load(&a.episode)
        .with_context(|| format!("loading episode {}", a.episode.display()))?;
    let e = &ep.episode;
    let model = match &a.flow_model {
        Some(p) => Some(
            lilac_core::model::LilacModel::load(p).with_context(|| format!("{}", p.display()))?,
        ),
        None => None,
    };
    let tracks = match &model {
        Some(model) => {
            let prompt: PromptMode = a.prompt.parse().map_err(anyhow::Error::msg)?;
            let query =
                episode_query(&ep, prompt).context("the episode has no step-0 points to track")?;
            model.predict(&query)?
        }
        None if e.tracks.is_empty() => anyhow::bail!(
            "{}: the episode has no tracks; give --flow-model CKPT",
            a.episode.display()
        ),
        None => e.tracks.clone(),
    };
    let refiner = lilac_core::detok::refine::default_refiner()?;
    let trajectory = match &ep.scene.depth {
        Some(depth) => Some(
            trajectory_from_flow(&TrajectoryInput {
                camera: &e.camera,
                depth: Some(depth),
                tracks: &tracks,
                // Visibility belongs to the episode's own tracks.
                visibility: if model.is_none() {
                    e.visibility.as_deref()
                } else {
                    None
                },
                instruction: &e.instruction,
                world_from_camera: e.world_from_camera.as_ref(),
                start: default_hsr_start(),
                rgb: Some(&ep.scene.rgb),
                refiner: Some(&refiner),
            })
            .with_context(|| format!("episode {}", a.episode.display()))?,
        ),
        None => None,
    };

    let mut instruction = e.instruction.clone();
    let mut arrow = e.mllm_arrow();
    let edits = match &a.session {
        None => Vec::new(),
        Some(path) => {
            let session = lilac_core::session::Session::load(path)
                .with_context(|| format!("reading the session {}", path.display()))?;
            let entry = session
                .episodes
                .iter()
                .find(|s| s.episode_id == e.id)
                .with_context(|| format!("{} has no entry for episode {}", path.display(), e.id))?;
            instruction = entry.edited_instruction.clone();
            arrow = entry.edited_arrow;
            let predictor: Box<dyn FlowPredictor> = match model {
                Some(m) => Box::new(m),
                None => Box::new(lilac_core::model::LilacModel::from_bytes(
                    crate::cmd_prompt::BUNDLED_MODEL,
                )?),
            };
            let query_points = match e.tracks.first() {
                Some(first) => first.clone(),
                None => lilac_core::flow::default_query_points(e, 32),
            };
            let horizon = match e.horizon() {
                0 => lilac_core::DEFAULT_HORIZON,
                h => h,
            };
            replay_edits(
                predictor.as_ref(),
                Some(&refiner),
                &ReplayInput::for_episode(&ep, &query_points, horizon, &entry.history),
            )
        }
    };

    let target = match (&a.out, &a.connect) {
        (Some(out), _) => RecordTarget::File(out.clone()),
        (None, Some(url)) => RecordTarget::Viewer { url: url.clone() },
        (None, None) => anyhow::bail!("give --out FILE.rrd or --connect [URL]"),
    };
    let summary = record(
        &target,
        &Recording {
            loaded: &ep,
            instruction: &instruction,
            arrow,
            tracks: &tracks,
            trajectory: trajectory.as_ref(),
            edits: &edits,
            cloud_stride: a.cloud_stride,
        },
    )?;
    let plan = match summary.reachable_fraction {
        Some(f) => format!(
            "{} trajectory ({:.0} % reachable), {} plan samples",
            if summary.refined { "refined" } else { "coarse" },
            100.0 * f,
            summary.plan_samples
        ),
        None => "no depth, no trajectory".into(),
    };
    let opened = match &target {
        RecordTarget::File(p) => format!("; open it with `rerun {}`", p.display()),
        RecordTarget::Viewer { .. } => String::new(),
    };
    println!(
        "wrote {target}: {} steps, {} points, {plan}, {} edit steps, {} entities{opened}",
        summary.steps,
        summary.points,
        summary.edit_steps,
        summary.entities.len(),
    );
    Ok(())
}
