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
    /// `edit` timeline, each edit with the flow it gives (--flow-model, else the bundled model), and
    /// the recording's arrow, instruction, flow and trajectory are the session's last state.
    #[arg(long)]
    pub session: Option<PathBuf>,
    /// Keep every n-th valid depth pixel in the point cloud.
    #[arg(long, default_value_t = 1)]
    pub cloud_stride: usize,
}

pub fn run(a: ExportRrdArgs) -> anyhow::Result<()> {
    let ep = LoadedEpisode::load(&a.episode)
        .with_context(|| format!("loading episode {}", a.episode.display()))?;
    let model = match &a.flow_model {
        Some(p) => Some(
            lilac_core::model::LilacModel::load(p).with_context(|| format!("{}", p.display()))?,
        ),
        None => None,
    };
    let refiner = lilac_core::detok::refine::default_refiner()?;
    let RecordedState {
        instruction,
        arrow,
        edits,
        tracks,
        trajectory,
    } = recorded_state(&a, &ep, model, &refiner)?;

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

/// What a recording shows: the arrow, instruction, flow and trajectory, and the replayed edits.
struct RecordedState {
    instruction: String,
    arrow: Option<lilac_core::visual_prompt::Arrow>,
    edits: Vec<lilac_core::recording::EditStep>,
    tracks: lilac_core::flow::Tracks,
    trajectory: Option<lilac_core::pipeline::TrajectoryOutput>,
}

fn recorded_state(
    a: &ExportRrdArgs,
    ep: &LoadedEpisode,
    mut model: Option<lilac_core::model::LilacModel>,
    refiner: &lilac_core::detok::refine::RefineDecoder,
) -> anyhow::Result<RecordedState> {
    let e = &ep.episode;
    // With a session, the recording shows the session's state: its instruction, its arrow, and the
    // flow and trajectory of the last replayed edit (what the app showed), with every edit on the
    // `edit` timeline. Without one, the episode's arrow and its tracks (or the model's flow).
    let mut instruction = e.instruction.clone();
    let mut arrow = e.mllm_arrow();
    let mut edits = Vec::new();
    if let Some(path) = &a.session {
        let session = lilac_core::session::Session::load(path)
            .with_context(|| format!("reading the session {}", path.display()))?;
        let entry = session
            .episodes
            .iter()
            .find(|s| s.episode_id == e.id)
            .with_context(|| format!("{} has no entry for episode {}", path.display(), e.id))?;
        instruction = entry.edited_instruction.clone();
        arrow = entry.edited_arrow;
        let predictor: Box<dyn FlowPredictor> = match model.take() {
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
        edits = replay_edits(
            predictor.as_ref(),
            Some(refiner),
            &ReplayInput::for_episode(ep, &query_points, horizon, &entry.history),
        );
    }
    let (tracks, trajectory) = match edits.last() {
        Some(last) => {
            let tracks = last
                .tracks
                .clone()
                .map_err(anyhow::Error::msg)
                .context("the session's last edit gives no flow")?;
            let trajectory = last
                .trajectory
                .clone()
                .transpose()
                .map_err(anyhow::Error::msg)
                .context("the session's last edit gives no trajectory")?;
            (tracks, trajectory)
        }
        None => {
            let tracks = match &model {
                Some(model) => {
                    let prompt: PromptMode = a.prompt.parse().map_err(anyhow::Error::msg)?;
                    let query = episode_query(ep, prompt)
                        .context("the episode has no step-0 points to track")?;
                    model.predict(&query)?
                }
                None if e.tracks.is_empty() => anyhow::bail!(
                    "{}: the episode has no tracks; give --flow-model CKPT",
                    a.episode.display()
                ),
                None => e.tracks.clone(),
            };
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
                        refiner: Some(refiner),
                        detok: lilac_core::detok::DetokConfig::default(),
                    })
                    .with_context(|| format!("episode {}", a.episode.display()))?,
                ),
                None => None,
            };
            (tracks, trajectory)
        }
    };
    Ok(RecordedState {
        instruction,
        arrow,
        edits,
        tracks,
        trajectory,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use lilac_core::session::{EditKind, Session};
    use lilac_core::visual_prompt::Arrow;

    #[test]
    fn with_a_session_the_recording_shows_the_flow_of_its_last_edit() {
        let dir = PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../assets/default-set/episodes/synth-000000"
        ));
        let ep = LoadedEpisode::load(&dir).expect("the bundled episode loads");
        let mllm = ep.episode.mllm_arrow().expect("it has an MLLM arrow");
        let reversed = Arrow::new(mllm.end, mllm.start);
        let mut session = Session::new();
        session
            .episode_or_insert(
                "default-set",
                &ep.episode.id,
                Some(mllm),
                &ep.episode.instruction,
            )
            .edit_arrow(EditKind::Draw, Some(reversed));
        let tmp = std::env::temp_dir().join(format!("lilac-export-rrd-{}", std::process::id()));
        std::fs::create_dir_all(&tmp).expect("temp dir");
        let session_path = tmp.join("session.json");
        std::fs::write(&session_path, session.to_json_string()).expect("session written");
        let a = ExportRrdArgs {
            episode: dir,
            out: Some(tmp.join("out.rrd")),
            connect: None,
            flow_model: None,
            prompt: "mllm".into(),
            session: Some(session_path),
            cloud_stride: 1,
        };
        let refiner = lilac_core::detok::refine::default_refiner().expect("bundled refiner");
        let state = recorded_state(&a, &ep, None, &refiner).expect("a state");
        assert_eq!(state.arrow, Some(reversed));
        assert_eq!(state.edits.len(), 2, "the episode as loaded, then the edit");
        let last = state.edits.last().expect("an edit step");
        assert_eq!(Some(&state.tracks), last.tracks.as_ref().ok());
        assert_ne!(
            state.tracks, ep.episode.tracks,
            "not the episode's own tracks"
        );
        assert!(state.trajectory.is_some(), "the bundled episode has depth");
        // The flow moves the points the way the reversed arrow points.
        let h = state.tracks.len() - 1;
        let n = state.tracks[0].len() as f64;
        let moved = [0, 1].map(|k| {
            state.tracks[h]
                .iter()
                .zip(&state.tracks[0])
                .map(|(p, q)| p[k] - q[k])
                .sum::<f64>()
                / n
        });
        let along = moved[0] * (reversed.end[0] - reversed.start[0])
            + moved[1] * (reversed.end[1] - reversed.start[1]);
        assert!(along > 0.0, "moved {moved:?} against the arrow");
        let _ = std::fs::remove_dir_all(&tmp);
    }
}
