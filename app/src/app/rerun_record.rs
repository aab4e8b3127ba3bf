//! "Record to Rerun" and "Stream to Rerun" (native, feature `rerun`): the current episode, the flow
//! and plan the robot follows, the robot, and the session's edit history on an `edit` timeline,
//! written as an `.rrd` file or sent to a running Rerun viewer. What is logged is
//! [`lilac_core::recording`]'s, the same as `lilac export-rrd`.
//!
//! The work runs on its own thread: each edit's flow is predicted again (a session keeps the edits,
//! not their predictions) with the flow worker's predictor, then everything is logged and flushed.
//! [`StudioApp::poll_rerun`] collects the outcome, which the Rerun window shows inline.

use std::path::PathBuf;
use std::sync::mpsc::{Receiver, TryRecvError};
use std::sync::Arc;

use lilac_core::format::LoadedEpisode;
use lilac_core::pipeline::TrajectoryOutput;
use lilac_core::recording::{
    record, replay_edits, RecordSummary, RecordTarget, Recording, ReplayInput, DEFAULT_VIEWER_URL,
};
use lilac_core::session::Edit;
use lilac_core::visual_prompt::Arrow;

use super::StudioApp;
use crate::flow_worker::{BoxedPredictor, FlowSlot};

/// The Rerun window's state: the typed file and viewer address, the job in flight, its outcome.
pub struct RerunRecorder {
    /// The window is open (File → Record to Rerun… / Stream to Rerun…).
    pub open: bool,
    /// The `.rrd` file to write (typed; the window proposes `recordings/EPISODE.rrd`).
    pub path: String,
    /// The viewer's gRPC address.
    pub url: String,
    job: Option<(RecordTarget, Receiver<Result<RecordSummary, String>>)>,
    /// What the last job did, or why it failed (shown in the window).
    pub outcome: Option<Result<String, String>>,
    /// The last successful recording's summary (entities, steps).
    pub last_summary: Option<RecordSummary>,
}

impl Default for RerunRecorder {
    fn default() -> Self {
        Self {
            open: false,
            path: String::new(),
            url: DEFAULT_VIEWER_URL.to_string(),
            job: None,
            outcome: None,
            last_summary: None,
        }
    }
}

impl RerunRecorder {
    /// Where the job in flight goes, while one runs.
    pub fn busy(&self) -> Option<&RecordTarget> {
        self.job.as_ref().map(|(t, _)| t)
    }
}

/// Everything a recording job needs, copied from the app so the UI goes on meanwhile.
struct RecordJob {
    loaded: LoadedEpisode,
    instruction: String,
    arrow: Option<Arrow>,
    /// The query points for the episode's own target box (the replay's start).
    query_points: Vec<[f64; 2]>,
    horizon: usize,
    history: Vec<Edit>,
    /// The flow and plan on screen for the arrow in use, when ready (else the replay's last step).
    on_screen: Option<(lilac_core::flow::Tracks, Option<Arc<TrajectoryOutput>>)>,
    predictor: Option<Arc<std::sync::Mutex<BoxedPredictor>>>,
}

impl RecordJob {
    fn run(self, target: &RecordTarget) -> Result<RecordSummary, String> {
        let refiner = lilac_core::detok::refine::default_refiner().ok();
        let input = ReplayInput::for_episode(
            &self.loaded,
            &self.query_points,
            self.horizon,
            &self.history,
        );
        let edits = match &self.predictor {
            Some(shared) => {
                // A poisoned lock only means a flow job panicked; the predictor is still usable.
                let guard = shared.lock().unwrap_or_else(|p| p.into_inner());
                replay_edits(guard.as_ref(), refiner.as_ref(), &input)
            }
            None => {
                let (predictor, _) = super::default_predictor();
                replay_edits(predictor.as_ref(), refiner.as_ref(), &input)
            }
        };
        // The last replayed step is the state on screen; the worker's result is used when ready.
        let (tracks, trajectory) = match (&self.on_screen, edits.last()) {
            (Some((t, traj)), _) => (t.clone(), traj.as_deref().cloned()),
            (None, Some(last)) => match &last.tracks {
                Ok(t) => (
                    t.clone(),
                    last.trajectory
                        .as_ref()
                        .and_then(|r| r.as_ref().ok())
                        .cloned(),
                ),
                Err(e) => return Err(format!("no flow to record: {e}")),
            },
            (None, None) => return Err("no flow to record".into()),
        };
        record(
            target,
            &Recording {
                loaded: &self.loaded,
                instruction: &self.instruction,
                arrow: self.arrow,
                tracks: &tracks,
                trajectory: trajectory.as_ref(),
                // Only a history makes a timeline worth scrubbing.
                edits: if self.history.is_empty() {
                    &[]
                } else {
                    edits.as_slice()
                },
                cloud_stride: 1,
            },
        )
        .map_err(|e| e.to_string())
    }
}

impl StudioApp {
    /// Opens the Rerun window, proposing `recordings/EPISODE.rrd` when no file was typed yet.
    pub fn open_rerun_window(&mut self) {
        self.rerun.open = true;
        if self.rerun.path.is_empty() {
            let id = self
                .current
                .as_ref()
                .map_or("recording".to_string(), |c| c.loaded.episode.id.clone());
            self.rerun.path = PathBuf::from("recordings")
                .join(format!("{id}.rrd"))
                .display()
                .to_string();
        }
    }

    /// Starts recording the current episode to `target` on a thread; `repaint` wakes the UI when
    /// it is done. Refused (with the reason in the window) while a recording runs or without an
    /// episode.
    pub fn start_rerun(&mut self, target: RecordTarget, repaint: impl Fn() + Send + 'static) {
        if self.rerun.job.is_some() {
            self.rerun.outcome = Some(Err("a recording is still running".into()));
            return;
        }
        if let RecordTarget::File(p) = &target {
            if p.as_os_str().is_empty() {
                self.rerun.outcome = Some(Err("type the .rrd file to write".into()));
                return;
            }
        }
        let Some(cur) = &self.current else {
            self.rerun.outcome = Some(Err("no episode is open".into()));
            return;
        };
        let history = self
            .catalog
            .as_ref()
            .and_then(|c| {
                self.sessions
                    .session()
                    .episode(&c.key(), &cur.loaded.episode.id)
            })
            .map(|e| e.history.clone())
            .unwrap_or_default();
        let on_screen = self
            .flow
            .results
            .get(&FlowSlot::Edited)
            .filter(|r| r.episode_id == cur.loaded.episode.id && r.arrow == cur.editor.edited)
            .and_then(|r| {
                let tracks = r.tracks.as_ref().ok()?.clone();
                let traj = r.trajectory.as_ref().and_then(|t| t.as_ref().ok()).cloned();
                Some((tracks, traj))
            });
        let job = RecordJob {
            loaded: cur.loaded.clone(),
            instruction: cur.instruction.clone(),
            arrow: cur.editor.edited,
            // The replay starts from the episode's own box; box edits move the points from there.
            query_points: if cur.editor.bbox == cur.loaded.episode.target_bbox {
                cur.query_points.clone()
            } else {
                lilac_core::flow::default_query_points(&cur.loaded.episode, 32)
            },
            horizon: self.horizon(),
            history,
            on_screen,
            predictor: self.flow.worker.as_ref().map(|w| w.shared_predictor()),
        };
        let (tx, rx) = std::sync::mpsc::channel();
        let thread_target = target.clone();
        let spawned = std::thread::Builder::new()
            .name("rerun-record".into())
            .spawn(move || {
                let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    job.run(&thread_target)
                }))
                .unwrap_or_else(|_| Err("the recording failed on this input".into()));
                let _ = tx.send(result);
                repaint();
            });
        match spawned {
            Ok(_) => {
                self.rerun.outcome = None;
                self.rerun.job = Some((target, rx));
            }
            Err(e) => {
                self.rerun.outcome = Some(Err(format!("cannot start the recording thread: {e}")))
            }
        }
    }

    /// Collects the recording's outcome when it is done.
    pub fn poll_rerun(&mut self) {
        let Some((target, rx)) = &self.rerun.job else {
            return;
        };
        let outcome = match rx.try_recv() {
            Ok(Ok(s)) => {
                let line = summary_line(target, &s);
                self.rerun.last_summary = Some(s);
                Ok(line)
            }
            Ok(Err(e)) => Err(e),
            Err(TryRecvError::Empty) => return,
            Err(TryRecvError::Disconnected) => Err("the recording thread stopped".into()),
        };
        self.rerun.outcome = Some(outcome);
        self.rerun.job = None;
    }
}

/// One line on what a recording held.
fn summary_line(target: &RecordTarget, s: &RecordSummary) -> String {
    format!(
        "{}: {} steps, {} points, {} edit steps, {} plan samples, {} entities",
        match target {
            RecordTarget::File(p) => format!("wrote {}", p.display()),
            RecordTarget::Viewer { url } => format!("sent to {url}"),
        },
        s.steps,
        s.points,
        s.edit_steps,
        s.plan_samples,
        s.entities.len()
    )
}
