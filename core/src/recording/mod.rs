//! Recordings of an episode for the Rerun viewer: what `lilac export-rrd` writes and what the app's
//! "Record to Rerun" and "Stream to Rerun" send. One implementation for both.
//!
//! A recording holds, in the camera frame (RDF: x right, y down, z forward):
//! - static: the pinhole camera with the colour and depth images, the coloured point cloud, the
//!   instruction, the MLLM arrow and the arrow in use, the 2D tracks, the end-effector path (and the
//!   ground truth's, when the episode has one);
//! - timeline `step` (the flow's steps): the 2D and 3D track points, the end-effector pose with its
//!   gripper axes, the robot's shapes and link origins at the step's waypoint, and the whole-body
//!   joint positions as scalars (`hsr/joints/NAME`);
//! - timeline `plan_time` (seconds of the executed plan: approach, grasp, gripper, steps, release,
//!   sampled at [`PLAN_SAMPLE_HZ`]): the robot and every executed joint including `hand_motor_joint`
//!   (`hsr/executed/NAME`);
//! - timeline `edit` (0 = the episode as loaded, `i` = after the session's `i`-th edit): the arrow,
//!   the instruction and what the edit did, the flow the edit gave, its end-effector path and the
//!   share of reachable waypoints — so the corrections can be scrubbed through.
//!
//! The edit history's flows are computed again here ([`replay_edits`]): a session keeps the edits,
//! never their predictions. Each edit is replayed with the same horizon and the query points of the
//! target box in use, as the app places them: the episode's own points for its own box, and after a
//! box edit as many points resampled inside the new box on valid depth
//! ([`crate::query_points::resample_in_box`]; when the box holds too few, the previous points stay
//! and the step says why). So the flows differ only by the arrow, the instruction and the box.
//!
//! The Rerun part ([`record`], [`log_recording`]) needs the `rerun` cargo feature and a native
//! target; [`replay_edits`] is always there.

#[cfg(all(feature = "rerun", not(target_arch = "wasm32")))]
mod rerun_log;

#[cfg(all(feature = "rerun", not(target_arch = "wasm32")))]
pub use rerun_log::{
    log_recording, record, RecordError, RecordSummary, RecordTarget, Recording, DEFAULT_VIEWER_URL,
    PLAN_SAMPLE_HZ,
};

use crate::camera::PinholeCamera;
use crate::detok::refine::RefineDecoder;
use crate::flow::{FlowPredictor, FlowQuery, Tracks};
use crate::format::LoadedEpisode;
use crate::pipeline::{default_hsr_start, trajectory_from_flow, TrajectoryInput, TrajectoryOutput};
use crate::scene::{DepthMap, RgbImage};
use crate::session::{Edit, EditKind};
use crate::visual_prompt::Arrow;

/// One point of the `edit` timeline: the state after an edit and the flow it gives.
#[derive(Clone, Debug)]
pub struct EditStep {
    /// 0 for the episode as loaded, `i` after the `i`-th edit of the history.
    pub index: usize,
    /// What the edit did (`None` for index 0).
    pub kind: Option<EditKind>,
    /// When the edit was made (RFC 3339 UTC; empty for index 0).
    pub timestamp: String,
    /// The arrow in use after the edit.
    pub arrow: Option<Arrow>,
    /// The instruction in use after the edit.
    pub instruction: String,
    /// The target box in use after the edit, `[x_min, y_min, x_max, y_max]` pixels (`None`: the
    /// episode has none).
    pub bbox: Option<[f64; 4]>,
    /// The query points the flow was predicted for.
    pub query_points: Vec<[f64; 2]>,
    /// Why a box edit left the query points where they were, when it did.
    pub query_warning: Option<String>,
    /// The flow predicted from them, or why it failed.
    pub tracks: Result<Tracks, String>,
    /// Flow → 3D → trajectory → robot; `None` without depth or without a flow.
    pub trajectory: Option<Result<TrajectoryOutput, String>>,
}

/// What [`replay_edits`] needs: the scene, the query, and the edits in the order they were made.
pub struct ReplayInput<'a> {
    pub rgb: &'a RgbImage,
    pub camera: &'a PinholeCamera,
    pub depth: Option<&'a DepthMap>,
    pub world_from_camera: Option<&'a [[f64; 4]; 4]>,
    /// The query points for the episode's own target box (the state before any box edit).
    pub query_points: &'a [[f64; 2]],
    /// The episode's own target box, `[x_min, y_min, x_max, y_max]` pixels.
    pub own_bbox: Option<[f64; 4]>,
    pub horizon: usize,
    /// The arrow and instruction before the first edit (the episode's).
    pub initial_arrow: Option<Arrow>,
    pub initial_instruction: &'a str,
    pub history: &'a [Edit],
}

impl<'a> ReplayInput<'a> {
    /// The input for a loaded episode: its image, camera, depth and pose, its arrow and
    /// instruction as the state before the first edit.
    pub fn for_episode(
        loaded: &'a LoadedEpisode,
        query_points: &'a [[f64; 2]],
        horizon: usize,
        history: &'a [Edit],
    ) -> Self {
        Self {
            rgb: &loaded.scene.rgb,
            camera: &loaded.scene.camera,
            depth: loaded.scene.depth.as_ref(),
            world_from_camera: loaded.episode.world_from_camera.as_ref(),
            query_points,
            own_bbox: loaded.episode.target_bbox,
            horizon,
            initial_arrow: history
                .first()
                .map_or(loaded.episode.mllm_arrow(), |e| e.before),
            initial_instruction: &loaded.episode.instruction,
            history,
        }
    }
}

/// The state before the first edit and after each edit of `input.history`, each with the flow
/// `predictor` gives for it and the trajectory planned from that flow (when there is depth).
/// Returns `history.len() + 1` steps; a failed prediction or plan is kept as its error.
pub fn replay_edits(
    predictor: &dyn FlowPredictor,
    refiner: Option<&RefineDecoder>,
    input: &ReplayInput<'_>,
) -> Vec<EditStep> {
    let mut arrow = input.initial_arrow;
    let mut instruction = input.initial_instruction.to_string();
    let mut bbox = input.own_bbox;
    let mut points = input.query_points.to_vec();
    let mut warning = None;
    let mut out = Vec::with_capacity(input.history.len() + 1);
    let mut push = |index: usize,
                    kind,
                    timestamp: &str,
                    arrow,
                    instruction: &str,
                    bbox: Option<[f64; 4]>,
                    points: &[[f64; 2]],
                    query_warning: Option<String>| {
        let query = FlowQuery {
            rgb: input.rgb,
            camera: input.camera,
            instruction,
            arrow,
            query_points: points,
            horizon: input.horizon,
            // As in the app: an arrow a person changed is trusted, the MLLM's is not.
            arrow_trusted: index > 0 && arrow.is_some() && arrow != input.initial_arrow,
        };
        let tracks = predictor.predict(&query).map_err(|e| e.to_string());
        let trajectory = match (&tracks, input.depth) {
            (Ok(t), Some(depth)) => Some(
                trajectory_from_flow(&TrajectoryInput {
                    camera: input.camera,
                    depth: Some(depth),
                    tracks: t,
                    visibility: None,
                    instruction,
                    world_from_camera: input.world_from_camera,
                    start: default_hsr_start(),
                    rgb: Some(input.rgb),
                    refiner,
                    detok: crate::detok::DetokConfig::default(),
                })
                .map_err(|e| e.to_string()),
            ),
            _ => None,
        };
        out.push(EditStep {
            index,
            kind,
            timestamp: timestamp.to_string(),
            arrow,
            instruction: instruction.to_string(),
            bbox,
            query_points: points.to_vec(),
            query_warning,
            tracks,
            trajectory,
        });
    };
    push(0, None, "", arrow, &instruction, bbox, &points, None);
    for (i, edit) in input.history.iter().enumerate() {
        arrow = edit.after;
        if let Some(text) = &edit.instruction_after {
            instruction = text.clone();
        }
        if let (true, Some(after)) = (edit.kind.is_box_edit(), edit.bbox_after) {
            bbox = Some(after);
            warning = None;
            if Some(after) == input.own_bbox {
                points = input.query_points.to_vec();
            } else {
                let n = if points.is_empty() { 32 } else { points.len() };
                let size = [input.rgb.width(), input.rgb.height()];
                match crate::query_points::resample_in_box(after, n, size, input.depth) {
                    Ok(p) => points = p,
                    Err(e) => warning = Some(format!("query points not moved: {e}")),
                }
            }
        }
        push(
            i + 1,
            Some(edit.kind),
            &edit.timestamp,
            arrow,
            &instruction,
            bbox,
            &points,
            warning.take(),
        );
    }
    out
}

/// A short name of an edit kind for the recording (`move_end`, `ask_mllm`, …; `loaded` for none).
pub fn edit_kind_name(kind: Option<EditKind>) -> String {
    match kind {
        None => "loaded".into(),
        // The serde name: the one the session file uses.
        Some(k) => serde_json::to_value(k)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_else(|| format!("{k:?}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baselines::ArrowBaseline;

    fn edit(kind: EditKind, before: Option<Arrow>, after: Option<Arrow>) -> Edit {
        Edit::arrow_change(kind, before, after, "2026-01-01T00:00:00Z")
    }

    #[test]
    fn replay_gives_one_step_per_edit_and_follows_the_arrow_and_the_instruction() {
        let rgb = RgbImage::new(64, 48);
        let camera = PinholeCamera::centred(64, 48, 60.0);
        let a = Arrow {
            start: [10.0, 10.0],
            end: [30.0, 20.0],
        };
        let b = Arrow {
            start: [10.0, 10.0],
            end: [10.0, 40.0],
        };
        let mut text_edit = edit(EditKind::Instruction, Some(b), Some(b));
        text_edit.instruction_before = Some("pick".into());
        text_edit.instruction_after = Some("push the cup".into());
        let history = [
            edit(EditKind::MoveEnd, Some(a), Some(b)),
            text_edit,
            edit(EditKind::Delete, Some(b), None),
        ];
        let query_points = [[10.0, 10.0], [12.0, 11.0]];
        let steps = replay_edits(
            &ArrowBaseline,
            None,
            &ReplayInput {
                rgb: &rgb,
                camera: &camera,
                depth: None,
                world_from_camera: None,
                query_points: &query_points,
                own_bbox: None,
                horizon: 8,
                initial_arrow: Some(a),
                initial_instruction: "pick",
                history: &history,
            },
        );
        assert_eq!(steps.len(), 4);
        assert_eq!(
            steps.iter().map(|s| s.arrow).collect::<Vec<_>>(),
            [Some(a), Some(b), Some(b), None]
        );
        assert_eq!(steps[1].instruction, "pick");
        assert_eq!(steps[2].instruction, "push the cup");
        assert_eq!(steps[3].instruction, "push the cup");
        assert_eq!(edit_kind_name(steps[0].kind), "loaded");
        assert_eq!(edit_kind_name(steps[1].kind), "move_end");
        // The arrow baseline moves the points along the arrow: the two arrows give different flows.
        let last = |s: &EditStep| s.tracks.as_ref().map(|t| t[t.len() - 1][0]).ok();
        let (after_a, after_b) = (last(&steps[0]), last(&steps[1]));
        assert!(after_a.is_some() && after_b.is_some());
        assert_ne!(after_a, after_b);
        // No depth: no trajectory.
        assert!(steps.iter().all(|s| s.trajectory.is_none()));
    }

    #[test]
    fn a_box_edit_moves_the_query_points_into_the_box_and_back() {
        let rgb = RgbImage::new(64, 48);
        let camera = PinholeCamera::centred(64, 48, 60.0);
        let a = Arrow {
            start: [10.0, 10.0],
            end: [30.0, 20.0],
        };
        let own = [8.0, 8.0, 14.0, 14.0];
        let moved = [40.0, 30.0, 50.0, 40.0];
        let box_edit = |kind, before: Option<[f64; 4]>, after: [f64; 4]| {
            let mut e = edit(kind, Some(a), Some(a));
            e.bbox_before = before;
            e.bbox_after = Some(after);
            e
        };
        let history = [
            box_edit(EditKind::MoveBox, None, moved),
            // Too small for 4 points: 1 pixel centre inside.
            box_edit(EditKind::ResizeBox, Some(moved), [45.5, 35.5, 46.5, 36.5]),
            box_edit(EditKind::MoveBox, Some([45.5, 35.5, 46.5, 36.5]), own),
        ];
        let query_points = [[10.0, 10.0], [12.0, 11.0], [9.0, 13.0], [13.0, 9.0]];
        let steps = replay_edits(
            &ArrowBaseline,
            None,
            &ReplayInput {
                rgb: &rgb,
                camera: &camera,
                depth: None,
                world_from_camera: None,
                query_points: &query_points,
                own_bbox: Some(own),
                horizon: 8,
                initial_arrow: Some(a),
                initial_instruction: "pick",
                history: &history,
            },
        );
        assert_eq!(steps.len(), 4);
        assert_eq!(steps[0].query_points, query_points);
        assert_eq!(steps[0].bbox, Some(own));
        // After the move: as many points, all inside the moved box.
        assert_eq!(steps[1].bbox, Some(moved));
        assert_eq!(steps[1].query_points.len(), query_points.len());
        assert!(steps[1]
            .query_points
            .iter()
            .all(|p| p[0] >= moved[0] && p[0] <= moved[2] && p[1] >= moved[1] && p[1] <= moved[3]));
        assert!(steps[1].query_warning.is_none());
        // The flow starts at the points it was given.
        let first = |s: &EditStep| s.tracks.as_ref().map(|t| t[0].clone()).unwrap();
        assert_eq!(first(&steps[1]), steps[1].query_points);
        // A box too small keeps the previous points and says why.
        assert_eq!(steps[2].query_points, steps[1].query_points);
        assert!(steps[2]
            .query_warning
            .as_deref()
            .is_some_and(|w| w.contains("query points not moved")));
        // Back to the episode's own box: its own points again.
        assert_eq!(steps[3].query_points, query_points);
        assert!(steps[3].query_warning.is_none());
    }
}
