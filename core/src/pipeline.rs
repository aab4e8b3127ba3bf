//! The one-way pipeline after flow prediction: flow → 3D (lift + per-step rigid motion) →
//! end-effector trajectory → HSR whole-body plan. Shared by the app and the CLI.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::camera::PinholeCamera;
use crate::detok::coarse::{
    coarse_trajectory, pose_error, up_from_world_from_camera, CoarseTrajectory, DetokConfig,
    GraspKind, MotionKind, Observation,
};
use crate::detok::refine::{refine_input, RefineDecoder};
use crate::detok::DetokError;
use crate::format::EePose;
use crate::hsr::{plan_from_camera_trajectory, HsrConfiguration, HsrFk, HsrPlan, IkConfig};
use crate::scene::{DepthMap, RgbImage};

/// The HSR's default start for previews: head tilted down to look at a table, arm folded.
pub fn default_hsr_start() -> HsrConfiguration {
    HsrConfiguration {
        head_tilt: -0.6,
        ..HsrConfiguration::neutral()
    }
}

/// Up (base +z) in the head camera frame of `start`.
pub fn hsr_up_in_camera(start: &HsrConfiguration) -> Vector3<f64> {
    HsrFk::new(start)
        .base_footprint_from_camera()
        .rotation
        .inverse()
        * Vector3::z()
}

/// "Up" (world or base +z) in the camera frame: from the episode's `world_from_camera` when it
/// records one, else the HSR head camera's up at `start` ([`hsr_up_in_camera`]).
pub fn up_in_camera(
    world_from_camera: Option<&[[f64; 4]; 4]>,
    start: &HsrConfiguration,
) -> Vector3<f64> {
    match world_from_camera {
        Some(m) => up_from_world_from_camera(m),
        None => hsr_up_in_camera(start),
    }
}

/// What the pipeline needs besides the flow.
#[derive(Clone, Copy, Debug)]
pub struct TrajectoryInput<'a> {
    pub camera: &'a PinholeCamera,
    pub depth: Option<&'a DepthMap>,
    /// `tracks[t][n]`, pixels, step 0 first.
    pub tracks: &'a [Vec<[f64; 2]>],
    pub visibility: Option<&'a [Vec<bool>]>,
    pub instruction: &'a str,
    /// The episode's `world_from_camera`, if known (gives "up"); else the HSR head camera's up is used.
    pub world_from_camera: Option<&'a [[f64; 4]; 4]>,
    pub start: HsrConfiguration,
    /// The colour image: the refinement stage reads it, and it fills depth holes at the object's
    /// rim for the grasp estimate.
    pub rgb: Option<&'a RgbImage>,
    /// The refinement stage (it needs `rgb`); `None` keeps the coarse trajectory.
    pub refiner: Option<&'a RefineDecoder>,
    /// Settings of the first stage ([`DetokConfig::default`] unless measuring them).
    pub detok: DetokConfig,
}

/// Flow lifted to 3D, the end-effector trajectory and the robot's plan.
#[derive(Clone, Debug)]
pub struct TrajectoryOutput {
    pub coarse: CoarseTrajectory,
    /// `points_in_camera[t][n]`: step-0 points carried by each step's rigid motion (None without depth).
    pub points_in_camera: Vec<Vec<Option<[f64; 3]>>>,
    /// End-effector poses, camera frame (refined when a refiner was given and fits the horizon).
    pub ee_poses: Vec<EePose>,
    /// Whether `ee_poses` went through the refinement decoder (else they are `coarse.poses`).
    pub refined: bool,
    pub plan: HsrPlan,
    /// Maps the robot's `odom` frame into the camera frame of the image (for drawing the robot).
    pub camera_from_odom: Isometry3<f64>,
    pub start: HsrConfiguration,
    pub grasp: GraspKind,
    /// How the motion was fitted (planar motions are not refined by default).
    pub motion: MotionKind,
}

/// How long each stage of [`trajectory_from_flow_timed`] took, milliseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PipelineTimes {
    /// Lifting the tracks to 3D, the per-step rigid fits and the coarse end-effector poses.
    pub lift_ms: f64,
    /// The tracked points carried by the fits, and the refinement decoder when it runs.
    pub trajectory_ms: f64,
    /// The robot's plan: IK per waypoint, approach, gripper and time parameterisation.
    pub plan_ms: f64,
}

/// Runs flow → 3D → trajectory → robot.
pub fn trajectory_from_flow(input: &TrajectoryInput<'_>) -> Result<TrajectoryOutput, DetokError> {
    trajectory_from_flow_timed(input).map(|(out, _)| out)
}

/// [`trajectory_from_flow`], with the time each stage took (for benchmarks).
pub fn trajectory_from_flow_timed(
    input: &TrajectoryInput<'_>,
) -> Result<(TrajectoryOutput, PipelineTimes), DetokError> {
    let ms = |t: web_time::Instant| t.elapsed().as_secs_f64() * 1e3;
    let mut times = PipelineTimes::default();
    let t = web_time::Instant::now();
    let up = up_in_camera(input.world_from_camera, &input.start);
    let grasp = GraspKind::from_instruction(input.instruction);
    let motion = MotionKind::from_instruction(input.instruction);
    let coarse = coarse_trajectory(
        Observation {
            camera: input.camera,
            depth: input.depth,
            rgb: input.rgb,
        },
        input.tracks,
        input.visibility,
        &up,
        grasp,
        motion,
        &input.detok,
    )?;
    times.lift_ms = ms(t);
    let t = web_time::Instant::now();
    let points_in_camera = coarse
        .fits
        .iter()
        .map(|fit| {
            coarse
                .lifted
                .points_in_camera
                .iter()
                .map(|p| {
                    p.map(|x| {
                        let q = fit.motion * Point3::new(x[0], x[1], x[2]);
                        [q.x, q.y, q.z]
                    })
                })
                .collect()
        })
        .collect();
    let (ee_poses, refined) = match (input.refiner, input.rgb) {
        (Some(model), Some(rgb))
            if model.config().horizon == input.tracks.len()
                && (motion == MotionKind::Free || input.detok.refine_planar_motion) =>
        {
            let refine_in = refine_input(
                model.config(),
                &coarse,
                input.tracks,
                input.visibility,
                input.camera,
                input.instruction,
                rgb,
            );
            (model.refine(&refine_in, &coarse.poses)?, true)
        }
        _ => (coarse.poses.clone(), false),
    };
    times.trajectory_ms = ms(t);
    let t = web_time::Instant::now();
    let plan = plan_from_camera_trajectory(&ee_poses, &input.start, &IkConfig::default());
    times.plan_ms = ms(t);
    let camera_from_odom = HsrFk::new(&input.start).odom_from_camera().inverse();
    Ok((
        TrajectoryOutput {
            coarse,
            points_in_camera,
            ee_poses,
            refined,
            plan,
            camera_from_odom,
            start: input.start,
            grasp,
            motion,
        },
        times,
    ))
}

/// Mean end-effector error of a trajectory against the episode's ground-truth trajectory.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GroundTruthError {
    /// Mean distance between the positions, metres.
    pub mean_translation_m: f64,
    /// Mean rotation angle between the orientations, radians.
    pub mean_rotation_rad: f64,
    /// Steps compared (the shorter trajectory's length).
    pub steps: usize,
}

/// Mean pose error (see [`pose_error`]) of `predicted` against `ground_truth`, step by step over
/// the steps both have; both in the same frame (e.g. the camera frame of the episode's image).
/// `None` when there is no step to compare.
pub fn ground_truth_error(
    predicted: &[EePose],
    ground_truth: &[EePose],
) -> Option<GroundTruthError> {
    let errors: Vec<(f64, f64)> = predicted
        .iter()
        .zip(ground_truth)
        .map(|(a, b)| pose_error(a, b))
        .collect();
    if errors.is_empty() {
        return None;
    }
    let n = errors.len() as f64;
    Some(GroundTruthError {
        mean_translation_m: errors.iter().map(|e| e.0).sum::<f64>() / n,
        mean_rotation_rad: errors.iter().map(|e| e.1).sum::<f64>() / n,
        steps: errors.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(position: [f64; 3], yaw_rad: f64) -> EePose {
        let (s, c) = (yaw_rad / 2.0).sin_cos();
        EePose {
            position,
            rotation: [0.0, 0.0, s, c],
        }
    }

    #[test]
    fn ground_truth_error_averages_over_the_common_steps() {
        let truth = [pose([0.0, 0.0, 1.0], 0.0), pose([0.1, 0.0, 1.0], 0.0)];
        // Step 0: 2 cm off, no rotation; step 1: on position, rotated 90° about z; step 2: no truth.
        let predicted = [
            pose([0.02, 0.0, 1.0], 0.0),
            pose([0.1, 0.0, 1.0], std::f64::consts::FRAC_PI_2),
            pose([5.0, 5.0, 5.0], 1.0),
        ];
        let e = ground_truth_error(&predicted, &truth).expect("two common steps");
        assert_eq!(e.steps, 2);
        assert!((e.mean_translation_m - 0.01).abs() < 1e-12, "{e:?}");
        assert!(
            (e.mean_rotation_rad - std::f64::consts::FRAC_PI_4).abs() < 1e-12,
            "{e:?}"
        );
        let same = ground_truth_error(&truth, &truth).expect("two steps");
        assert!(same.mean_translation_m.abs() < 1e-12 && same.mean_rotation_rad.abs() < 1e-9);
        assert_eq!(ground_truth_error(&[], &truth), None);
    }
}
