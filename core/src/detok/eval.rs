//! Evaluation of the action de-tokenizer against an episode's ground-truth end-effector trajectory
//! (`ee_trajectory`), always through [`pipeline::trajectory_from_flow`](crate::pipeline::trajectory_from_flow)
//! (flow → 3D → trajectory → HSR plan, the steps the app runs):
//!
//! - [`evaluate_episode`]: one episode step by step: the end-effector pose in the camera and
//!   base_footprint frames, the rigid fit, the HSR joints, reachability and the errors
//!   (`lilac trajectory --episode`);
//! - [`evaluate_split`]: a split of a set with the flow from a [`TrackSource`] (the ground truth,
//!   optionally with noise, or a flow model's prediction): median errors of the motion alone (the
//!   true grasp carried by the estimated motion), of the coarse and of the refined trajectory,
//!   overall, per episode and per task, and the fraction of reachable waypoints
//!   (`lilac trajectory --data`).
//!
//! Also the pieces training shares: the error summary ([`summarize`]), the track noise that mimics
//! predicted flow ([`add_track_noise`]), an episode's task ([`episode_task`]) and the per-task
//! grouping ([`indices_by_task`]).

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::PathBuf;

use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;

use crate::eval::{episode_query, PromptMode};
use crate::flow::{FlowError, FlowPredictor, Tracks};
use crate::format::{Dataset, EePose, Episode, EpisodeError, LoadedEpisode, Split};
use crate::hsr::kinematics::WHOLE_BODY_JOINTS;
use crate::hsr::{isometry_from_pose, pose_from_isometry, HsrConfiguration, HsrFk};
use crate::pipeline::{trajectory_from_flow, up_in_camera, TrajectoryInput};
use crate::rng::Rng;
use crate::stats;

use super::coarse::{pose_error, relative_rotation_error, GraspKind};
use super::refine::RefineDecoder;
use super::DetokError;

/// Median errors of a set of predicted trajectories against the truth, over steps t ≥ 1.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ErrorSummary {
    pub trajectories: usize,
    pub poses: usize,
    pub median_translation_mm: f64,
    pub mean_translation_mm: f64,
    /// Rotation of the motion since step 0 (independent of the grasp's roll convention).
    pub median_rotation_deg: f64,
    /// Absolute rotation error, including the grasp's roll about the approach axis.
    pub median_absolute_rotation_deg: f64,
    /// Absolute rotation error modulo the parallel gripper's half-turn symmetry about its approach
    /// axis (a grasp and the same grasp rolled by 180° hold the object alike).
    pub median_symmetric_rotation_deg: f64,
    /// Angle between the predicted and true approach (+z) axes.
    pub median_approach_deg: f64,
    /// The translation error split at the camera: its part along the viewing ray through the true
    /// position (what 2D flow hardly fixes: only the object's apparent size tells it) and across it.
    pub median_along_ray_mm: f64,
    pub median_across_ray_mm: f64,
}

/// Summarises `(prediction, truth)` pairs of camera-frame pose sequences (midpoint medians).
pub fn summarize<'a>(
    pairs: impl IntoIterator<Item = (&'a [EePose], &'a [EePose])>,
) -> ErrorSummary {
    let (mut translation_mm, mut relative_deg, mut absolute_deg) =
        (Vec::new(), Vec::new(), Vec::new());
    let (mut symmetric_deg, mut approach_deg) = (Vec::new(), Vec::new());
    let (mut along_mm, mut across_mm) = (Vec::new(), Vec::new());
    let mut trajectories = 0;
    let half_turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
    for (pred, truth) in pairs {
        trajectories += 1;
        for t in 1..pred.len().min(truth.len()) {
            let (et, er) = pose_error(&pred[t], &truth[t]);
            translation_mm.push(et * 1000.0);
            let (p, g) = (
                Vector3::from(pred[t].position),
                Vector3::from(truth[t].position),
            );
            if let Some(ray) = g.try_normalize(1e-9) {
                let d = p - g;
                let along = d.dot(&ray);
                along_mm.push(along.abs() * 1000.0);
                across_mm.push((d - ray * along).norm() * 1000.0);
            }
            absolute_deg.push(er.to_degrees());
            let (rp, rt) = (
                isometry_from_pose(&pred[t]).rotation,
                isometry_from_pose(&truth[t]).rotation,
            );
            symmetric_deg.push(
                rp.angle_to(&rt)
                    .min(rp.angle_to(&(rt * half_turn)))
                    .to_degrees(),
            );
            approach_deg.push((rp * Vector3::z()).angle(&(rt * Vector3::z())).to_degrees());
            if let Some(e) = relative_rotation_error(pred, truth, t) {
                relative_deg.push(e.to_degrees());
            }
        }
    }
    let mean_translation_mm = stats::mean(&translation_mm).unwrap_or(f64::NAN);
    ErrorSummary {
        trajectories,
        poses: translation_mm.len(),
        median_translation_mm: stats::median(&mut translation_mm),
        mean_translation_mm,
        median_rotation_deg: stats::median(&mut relative_deg),
        median_absolute_rotation_deg: stats::median(&mut absolute_deg),
        median_symmetric_rotation_deg: stats::median(&mut symmetric_deg),
        median_approach_deg: stats::median(&mut approach_deg),
        median_along_ray_mm: stats::median(&mut along_mm),
        median_across_ray_mm: stats::median(&mut across_mm),
    }
}

/// `tracks` with independent Gaussian noise of `sigma_px` pixels on both coordinates of every point
/// of the steps t ≥ 1 (step 0, the query points, stays exact), to mimic predicted flow.
pub fn add_track_noise(tracks: &[Vec<[f64; 2]>], sigma_px: f64, rng: &mut Rng) -> Tracks {
    tracks
        .iter()
        .enumerate()
        .map(|(t, points)| {
            points
                .iter()
                .map(|p| {
                    if t == 0 {
                        *p
                    } else {
                        [
                            p[0] + sigma_px * rng.normal(),
                            p[1] + sigma_px * rng.normal(),
                        ]
                    }
                })
                .collect()
        })
        .collect()
}

/// The episode's `tags.task` (empty when it has none).
pub fn episode_task(e: &Episode) -> String {
    e.tags
        .as_ref()
        .and_then(|t| t.get("task"))
        .cloned()
        .unwrap_or_default()
}

/// Groups item indices by task: the distinct tasks in sorted (byte) order, each with the indices of
/// its items in their original order.
pub fn indices_by_task<'a>(tasks: impl IntoIterator<Item = &'a str>) -> Vec<(String, Vec<usize>)> {
    let mut groups: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
    for (k, task) in tasks.into_iter().enumerate() {
        groups.entry(task).or_default().push(k);
    }
    groups
        .into_iter()
        .map(|(task, idx)| (task.to_string(), idx))
        .collect()
}

/// Why a split could not be evaluated (or prepared for training) at all.
#[derive(Debug, thiserror::Error)]
pub enum SplitEvalError {
    #[error("{root}: split {split} is empty")]
    EmptySplit { root: PathBuf, split: &'static str },
    #[error("loading {id}")]
    Load {
        id: String,
        #[source]
        source: EpisodeError,
    },
    #[error("episode {id}: the refinement decoder was trained for H = {trained_horizon}, got {steps} steps")]
    RefinerHorizon {
        id: String,
        trained_horizon: usize,
        steps: usize,
    },
}

/// Why one episode of a split was skipped (the evaluation goes on).
#[derive(Debug, thiserror::Error)]
pub enum RejectReason {
    /// A flow model was asked but the episode has no tracks to take query points from.
    #[error("no tracks")]
    NoTracks,
    #[error("flow: {0}")]
    Flow(#[source] FlowError),
    /// No `ee_trajectory` to compare with (the message is the one stage 1 always gave).
    #[error("bad input: episode {id} has no ee_trajectory")]
    NoGroundTruth { id: String },
    #[error(transparent)]
    Detok(#[from] DetokError),
    /// The episode's files could not be loaded (the message names the file and the problem).
    #[error("cannot load: {0}")]
    Load(#[source] crate::format::EpisodeError),
}

/// A skipped episode and why.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct Rejection {
    pub id: String,
    pub reason: String,
}

impl Rejection {
    pub fn new(id: &str, reason: &RejectReason) -> Self {
        Self {
            id: id.to_string(),
            reason: reason.to_string(),
        }
    }
}

impl std::fmt::Display for Rejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.id, self.reason)
    }
}

/// One step of an [`EpisodeTrajectory`]. Poses are of hand_palm_link (m, quaternion x y z w).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StepResult {
    pub step: usize,
    /// The output pose (refined when the refinement ran), camera frame.
    #[serde(rename = "camera")]
    pub ee_in_camera: EePose,
    /// The output pose in the base_footprint frame of the HSR's start configuration.
    #[serde(rename = "base")]
    pub ee_in_base: EePose,
    /// The coarse (stage 1) pose, camera frame.
    #[serde(rename = "coarse_camera")]
    pub coarse_ee_in_camera: EePose,
    pub rigid_inliers: usize,
    pub rigid_usable: usize,
    pub rigid_rms_px: f64,
    /// Time of the waypoint in the joint trajectory, s.
    pub time_s: f64,
    /// Whole-body joint positions ([`WHOLE_BODY_JOINTS`] order; m for odom x/y and arm lift, else rad).
    #[serde(rename = "joints")]
    pub joint_positions: [f64; 8],
    pub reachable: bool,
    pub limit_hits: Vec<String>,
    /// Errors against `ee_trajectory[t]` (none without it): translation, and rotation of the motion
    /// since step 0.
    pub error_translation_mm: Option<f64>,
    pub error_rotation_deg: Option<f64>,
    pub coarse_error_translation_mm: Option<f64>,
    pub coarse_error_rotation_deg: Option<f64>,
}

/// One episode's flow as a trajectory and a robot plan ([`evaluate_episode`]). The JSON holds the
/// serialised fields; the others are for the text report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EpisodeTrajectory {
    pub episode: String,
    /// Whether the poses went through the refinement decoder.
    pub refined: bool,
    pub grasp: GraspKind,
    /// How the motion was fitted ([`crate::detok::coarse::MotionKind`]).
    pub motion: crate::detok::coarse::MotionKind,
    pub hsr_start: HsrConfiguration,
    pub joint_names: [&'static str; 8],
    pub reachable_fraction: f64,
    pub duration_s: f64,
    pub steps: Vec<StepResult>,
    /// Steps H and points N of the flow.
    #[serde(skip)]
    pub horizon: usize,
    #[serde(skip)]
    pub points: usize,
    /// Step-0 points with a valid depth reading.
    #[serde(skip)]
    pub points_with_depth: usize,
    /// "Up" used for the grasp, camera frame.
    #[serde(skip)]
    pub up_in_camera: [f64; 3],
    /// Whether the episode has an `ee_trajectory` (the step errors are `None` otherwise).
    #[serde(skip)]
    pub has_ground_truth: bool,
    /// The executed plan (approach, gripper, steps, release; smoothly timed) and its issues.
    #[serde(skip)]
    pub execution: crate::hsr::ExecutionPlan,
}

/// Runs `tracks` (the episode's own when `None`; their visibility only applies then) through the
/// pipeline from the HSR configuration `start`, refining with `refiner` when given and of the
/// flow's horizon, and compares each step with the episode's `ee_trajectory` when it has one.
pub fn evaluate_episode(
    loaded: &LoadedEpisode,
    tracks: Option<&[Vec<[f64; 2]>]>,
    start: HsrConfiguration,
    refiner: Option<&RefineDecoder>,
) -> Result<EpisodeTrajectory, DetokError> {
    let e = &loaded.episode;
    let visibility = match tracks {
        None => e.visibility.as_deref(),
        Some(_) => None,
    };
    let tracks = tracks.unwrap_or(&e.tracks);
    let up = up_in_camera(e.world_from_camera.as_ref(), &start);
    let out = trajectory_from_flow(&TrajectoryInput {
        camera: &e.camera,
        depth: loaded.scene.depth.as_ref(),
        tracks,
        visibility,
        instruction: &e.instruction,
        world_from_camera: e.world_from_camera.as_ref(),
        start,
        rgb: Some(&loaded.scene.rgb),
        refiner,
        detok: crate::detok::DetokConfig::default(),
    })?;
    let base_from_camera = HsrFk::new(&start).base_footprint_from_camera();
    let truth = e.ee_trajectory.as_deref();
    // (translation mm, rotation of the motion since step 0 in deg) of `pred[t]`.
    let errors = |pred: &[EePose], t: usize| -> (Option<f64>, Option<f64>) {
        match truth.and_then(|g| g.get(t)) {
            Some(g) => {
                let (et, _) = pose_error(&pred[t], g);
                let er = relative_rotation_error(pred, truth.unwrap_or(&[]), t).unwrap_or(f64::NAN);
                (Some(et * 1000.0), Some(er.to_degrees()))
            }
            None => (None, None),
        }
    };
    let plan = &out.plan;
    let steps = out
        .ee_poses
        .iter()
        .enumerate()
        .map(|(t, pose)| {
            let (et, er) = errors(&out.ee_poses, t);
            let (cet, cer) = errors(&out.coarse.poses, t);
            let fit = &out.coarse.fits[t];
            let waypoint = &plan.trajectory.points[t];
            StepResult {
                step: t,
                ee_in_camera: *pose,
                ee_in_base: pose_from_isometry(&(base_from_camera * isometry_from_pose(pose))),
                coarse_ee_in_camera: out.coarse.poses[t],
                rigid_inliers: fit.inlier_count,
                rigid_usable: fit.usable_count,
                rigid_rms_px: fit.rms_px,
                time_s: waypoint.time_s,
                joint_positions: waypoint.positions,
                reachable: plan.waypoints[t].reachable,
                limit_hits: plan.waypoints[t].limit_hits.clone(),
                error_translation_mm: et,
                error_rotation_deg: er,
                coarse_error_translation_mm: cet,
                coarse_error_rotation_deg: cer,
            }
        })
        .collect();
    Ok(EpisodeTrajectory {
        episode: e.id.clone(),
        refined: out.refined,
        grasp: out.grasp,
        motion: out.motion,
        hsr_start: start,
        joint_names: WHOLE_BODY_JOINTS,
        reachable_fraction: plan.reachable_fraction(),
        duration_s: plan.trajectory.duration_s(),
        steps,
        horizon: tracks.len(),
        points: tracks.first().map_or(0, |s| s.len()),
        points_with_depth: out.coarse.lifted.valid_count(),
        up_in_camera: [up.x, up.y, up.z],
        has_ground_truth: truth.is_some(),
        execution: out.plan.execution.clone(),
    })
}

/// Which tracks the de-tokenizer reads for each episode of a split.
#[derive(Clone, Copy)]
pub enum TrackSource<'a> {
    /// The ground truth, with Gaussian noise of this many pixels on steps ≥ 1 (0 = none).
    GroundTruth { noise_px: f64 },
    /// The flow a model predicts with the given arrow.
    Model(&'a dyn FlowPredictor, PromptMode),
    /// The flow a model predicts with the episode's MLLM arrow after triage ([`crate::triage`]);
    /// with `snap_start`, the arrow's start is first moved to the query points
    /// ([`crate::triage::snap_start`]).
    Triaged {
        model: &'a dyn FlowPredictor,
        triage: crate::triage::TriageConfig,
        snap_start: bool,
    },
}

/// What [`evaluate_split`] evaluates and how.
#[derive(Clone, Copy)]
pub struct SplitEvalConfig<'a> {
    pub split: Split,
    /// At most this many episodes (the split's first).
    pub limit: Option<usize>,
    pub tracks: TrackSource<'a>,
    /// Seed of the track noise of [`TrackSource::GroundTruth`].
    pub noise_seed: u64,
    /// The HSR's configuration when the image was taken: the plan starts there and, for episodes
    /// without `world_from_camera`, its head camera gives "up".
    pub start: HsrConfiguration,
    /// The refinement stage; `None` evaluates the coarse trajectory alone.
    pub refiner: Option<&'a RefineDecoder>,
    /// Settings of the first stage (and which motions are refined).
    pub detok: crate::detok::DetokConfig,
}

/// One evaluated episode of a split.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EpisodeSummary {
    pub id: String,
    pub task: String,
    pub coarse: ErrorSummary,
    /// `None` without a refiner.
    pub refined: Option<ErrorSummary>,
    /// Fraction of the plan's waypoints the IK reached.
    pub reachable_fraction: f64,
}

/// The summaries of one task's episodes.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TaskSummary {
    pub task: String,
    pub episodes: usize,
    /// The ground-truth step-0 grasp carried by the estimated motion (the motion estimate alone).
    pub motion_only: ErrorSummary,
    pub coarse: ErrorSummary,
    pub refined: Option<ErrorSummary>,
}

/// The de-tokenizer on a split ([`evaluate_split`]); errors over steps t ≥ 1.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SplitTrajectoryReport {
    pub split: Split,
    pub hsr_start: HsrConfiguration,
    /// Evaluated episodes, in split order.
    pub episodes: Vec<EpisodeSummary>,
    pub rejected: Vec<Rejection>,
    /// The ground-truth step-0 grasp carried by the estimated motion (the motion estimate alone).
    pub motion_only: ErrorSummary,
    pub coarse: ErrorSummary,
    /// `None` without a refiner (or without evaluated episodes).
    pub refined: Option<ErrorSummary>,
    /// Sorted by task.
    pub per_task: Vec<TaskSummary>,
    /// Waypoints of all plans, and how many of them the IK reached.
    pub waypoints: usize,
    pub reachable_waypoints: usize,
    /// `100 reachable_waypoints / waypoints` (0 without waypoints).
    pub reachable_waypoint_percent: f64,
}

/// One evaluated episode's trajectories, camera frame.
struct Evaluated {
    task: String,
    coarse: Vec<EePose>,
    refined: Option<Vec<EePose>>,
    carried_truth: Vec<EePose>,
    truth: Vec<EePose>,
}

/// Runs every episode of a split (up to `cfg.limit`) through the pipeline with the tracks
/// `cfg.tracks` gives, skipping (and listing) the episodes without ground truth or that the
/// de-tokenizer rejects. `progress(done, total)` after each episode.
pub fn evaluate_split(
    ds: &Dataset,
    cfg: &SplitEvalConfig<'_>,
    mut progress: Option<&mut dyn FnMut(usize, usize)>,
) -> Result<SplitTrajectoryReport, SplitEvalError> {
    let ids: Vec<&String> = ds
        .ids(cfg.split)
        .iter()
        .take(cfg.limit.unwrap_or(usize::MAX))
        .collect();
    if ids.is_empty() {
        return Err(SplitEvalError::EmptySplit {
            root: ds.root.clone(),
            split: cfg.split.as_str(),
        });
    }
    let mut rng = Rng::new(cfg.noise_seed);
    let mut evaluated: Vec<Evaluated> = Vec::with_capacity(ids.len());
    let mut episodes = Vec::with_capacity(ids.len());
    let mut rejected = Vec::new();
    let (mut waypoints, mut reachable_waypoints) = (0usize, 0usize);
    for (k, id) in ids.iter().enumerate() {
        if let Some(p) = progress.as_mut() {
            p(k, ids.len());
        }
        let loaded = match ds.load_episode(id) {
            Ok(l) => l,
            Err(source) => {
                // A bad episode is reported with its reason; the split goes on.
                rejected.push(Rejection::new(id, &RejectReason::Load(source)));
                continue;
            }
        };
        let e = &loaded.episode;
        let mut reject = |reason: RejectReason| rejected.push(Rejection::new(id, &reason));
        let tracks: Cow<'_, [Vec<[f64; 2]>]> = match cfg.tracks {
            TrackSource::Model(model, prompt) => {
                let Some(query) = episode_query(&loaded, prompt) else {
                    reject(RejectReason::NoTracks);
                    continue;
                };
                match model.predict(&query) {
                    Ok(t) => Cow::Owned(t),
                    Err(err) => {
                        reject(RejectReason::Flow(err));
                        continue;
                    }
                }
            }
            TrackSource::Triaged {
                model,
                triage,
                snap_start,
            } => {
                let Some(mut query) = episode_query(&loaded, PromptMode::Mllm) else {
                    reject(RejectReason::NoTracks);
                    continue;
                };
                if snap_start {
                    crate::triage::snap_query_start(&mut query);
                }
                let ctx = crate::eval::triage_context(&loaded);
                match crate::triage::triaged_flow(model, &query, &ctx, &triage) {
                    Ok(t) => Cow::Owned(t.flow),
                    Err(err) => {
                        reject(RejectReason::Flow(err));
                        continue;
                    }
                }
            }
            TrackSource::GroundTruth { noise_px } if noise_px > 0.0 => {
                Cow::Owned(add_track_noise(&e.tracks, noise_px, &mut rng))
            }
            TrackSource::GroundTruth { .. } => Cow::Borrowed(&e.tracks),
        };
        let Some(truth) = e.ee_trajectory.as_deref() else {
            reject(RejectReason::NoGroundTruth { id: e.id.clone() });
            continue;
        };
        // The episode's visibility applies to any tracks of its points (they share step 0).
        let out = match trajectory_from_flow(&TrajectoryInput {
            camera: &e.camera,
            depth: loaded.scene.depth.as_ref(),
            tracks: &tracks,
            visibility: e.visibility.as_deref(),
            instruction: &e.instruction,
            world_from_camera: e.world_from_camera.as_ref(),
            start: cfg.start,
            rgb: Some(&loaded.scene.rgb),
            refiner: cfg.refiner,
            detok: cfg.detok,
        }) {
            Ok(out) => out,
            Err(err) => {
                reject(RejectReason::Detok(err));
                continue;
            }
        };
        if let Some(m) = cfg.refiner.filter(|m| m.config().horizon != tracks.len()) {
            return Err(SplitEvalError::RefinerHorizon {
                id: e.id.clone(),
                trained_horizon: m.config().horizon,
                steps: tracks.len(),
            });
        }
        waypoints += out.plan.waypoints.len();
        reachable_waypoints += out.plan.waypoints.iter().filter(|w| w.reachable).count();
        let carried_truth = match truth.first() {
            Some(g0) => out.coarse.carry(&isometry_from_pose(g0)),
            None => Vec::new(),
        };
        // With a refiner, the pipeline's output (planar motions are not refined, see
        // `DetokConfig::refine_planar_motion`).
        let refined = cfg.refiner.is_some().then_some(out.ee_poses);
        let task = episode_task(e);
        episodes.push(EpisodeSummary {
            id: e.id.clone(),
            task: task.clone(),
            coarse: summarize([(out.coarse.poses.as_slice(), truth)]),
            refined: refined.as_deref().map(|r| summarize([(r, truth)])),
            reachable_fraction: out.plan.reachable_fraction(),
        });
        evaluated.push(Evaluated {
            task,
            coarse: out.coarse.poses,
            refined,
            carried_truth,
            truth: truth.to_vec(),
        });
    }
    if let Some(p) = progress.as_mut() {
        p(ids.len(), ids.len());
    }
    let summaries = |items: &[&Evaluated]| {
        let motion_only = summarize(
            items
                .iter()
                .map(|s| (s.carried_truth.as_slice(), s.truth.as_slice())),
        );
        let coarse = summarize(
            items
                .iter()
                .map(|s| (s.coarse.as_slice(), s.truth.as_slice())),
        );
        let refined = (cfg.refiner.is_some() && !items.is_empty()).then(|| {
            summarize(
                items
                    .iter()
                    .filter_map(|s| Some((s.refined.as_deref()?, s.truth.as_slice()))),
            )
        });
        (motion_only, coarse, refined)
    };
    let all: Vec<&Evaluated> = evaluated.iter().collect();
    let (motion_only, coarse, refined) = summaries(&all);
    let per_task = indices_by_task(evaluated.iter().map(|s| s.task.as_str()))
        .into_iter()
        .map(|(task, idx)| {
            let items: Vec<&Evaluated> = idx.iter().map(|&k| &evaluated[k]).collect();
            let (motion_only, coarse, refined) = summaries(&items);
            TaskSummary {
                task,
                episodes: idx.len(),
                motion_only,
                coarse,
                refined,
            }
        })
        .collect();
    Ok(SplitTrajectoryReport {
        split: cfg.split,
        hsr_start: cfg.start,
        episodes,
        rejected,
        motion_only,
        coarse,
        refined,
        per_task,
        waypoints,
        reachable_waypoints,
        reachable_waypoint_percent: 100.0 * reachable_waypoints as f64 / waypoints.max(1) as f64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(x: f64, yaw_deg: f64) -> EePose {
        let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_deg.to_radians());
        EePose {
            position: [x, 0.0, 1.0],
            rotation: [q.i, q.j, q.k, q.w],
        }
    }

    #[test]
    fn summaries_skip_step_0_and_take_midpoint_medians() {
        let truth = [pose(0.0, 0.0), pose(0.0, 0.0), pose(0.0, 0.0)];
        // Step 0 is off by 1 m but not counted; steps 1 and 2 by 2 mm and 4 mm.
        let pred = [pose(1.0, 0.0), pose(0.002, 0.0), pose(0.004, 0.0)];
        let s = summarize([(&pred[..], &truth[..])]);
        assert_eq!((s.trajectories, s.poses), (1, 2));
        assert!((s.median_translation_mm - 3.0).abs() < 1e-9);
        assert!((s.mean_translation_mm - 3.0).abs() < 1e-9);
        assert!(s.median_absolute_rotation_deg.abs() < 1e-9);
        // The truth lies on the optical axis: errors in x are across the viewing ray.
        assert!(s.median_along_ray_mm.abs() < 1e-9);
        assert!((s.median_across_ray_mm - 3.0).abs() < 1e-9);
        let mut deeper = pose(0.0, 0.0);
        deeper.position[2] = 1.005;
        let s = summarize([(&[pose(0.0, 0.0), deeper][..], &truth[..2])]);
        assert!((s.median_along_ray_mm - 5.0).abs() < 1e-9 && s.median_across_ray_mm < 1e-9);
        let empty = summarize(std::iter::empty());
        assert_eq!((empty.trajectories, empty.poses), (0, 0));
        assert!(empty.median_translation_mm.is_nan() && empty.mean_translation_mm.is_nan());
    }

    #[test]
    fn symmetric_rotation_ignores_the_gripper_half_turn() {
        let truth = [pose(0.0, 0.0), pose(0.0, 0.0)];
        let pred = [pose(0.0, 180.0), pose(0.0, 180.0)];
        let s = summarize([(&pred[..], &truth[..])]);
        assert!((s.median_absolute_rotation_deg - 180.0).abs() < 1e-6);
        assert!(s.median_symmetric_rotation_deg.abs() < 1e-6);
        // The motion since step 0 is the same.
        assert!(s.median_rotation_deg.abs() < 1e-6);
    }

    #[test]
    fn noise_leaves_step_0_and_is_seeded() {
        let tracks = vec![vec![[10.0, 20.0]; 4]; 3];
        let a = add_track_noise(&tracks, 2.0, &mut Rng::new(5));
        let b = add_track_noise(&tracks, 2.0, &mut Rng::new(5));
        assert_eq!(a, b);
        assert_eq!(a[0], tracks[0]);
        assert!(a[1].iter().chain(&a[2]).all(|p| p != &[10.0, 20.0]));
        assert_eq!(add_track_noise(&tracks, 0.0, &mut Rng::new(5)), tracks);
    }

    #[test]
    fn tasks_group_in_sorted_order_keeping_item_order() {
        let groups = indices_by_task(["pick", "move_near", "pick", "", "move_near"]);
        assert_eq!(
            groups,
            vec![
                (String::new(), vec![3]),
                ("move_near".to_string(), vec![1, 4]),
                ("pick".to_string(), vec![0, 2]),
            ]
        );
    }
}
