//! Toyota HSR-B: forward kinematics of every link, whole-body IK for the hand, time parameterisation
//! and drawing primitives (`docs/specs/hsr-b.md`).
//!
//! [`plan_from_camera_trajectory`] turns the hand poses into the plan a robot could run
//! ([`execution`]): approach from the start to a pre-grasp pose, the grasp, the gripper, the steps
//! and the release, smoothly timed under each joint's velocity and acceleration limits
//! ([`smooth`]); [`export`] writes it as JSON, CSV and a `trajectory_msgs/JointTrajectory`.

pub mod execution;
pub mod export;
pub mod ik;
pub mod kinematics;
pub mod shapes;
pub mod smooth;
pub mod timing;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

pub use execution::{ExecutionPlan, IssueReason, PlanIssue, WaypointRole};
pub use ik::{IkConfig, IkSolution};
pub use kinematics::{HsrConfiguration, HsrFk};
pub use smooth::{JointLimits, SmoothTrajectory};
pub use timing::{JointTrajectory, TimedWaypoint};

use crate::format::EePose;

/// An [`EePose`] as an isometry (`frame_from_hand`).
pub fn isometry_from_pose(p: &EePose) -> Isometry3<f64> {
    let [x, y, z, w] = p.rotation;
    Isometry3::from_parts(
        Translation3::new(p.position[0], p.position[1], p.position[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
    )
}

/// An isometry as an [`EePose`] (quaternion `[x, y, z, w]`).
pub fn pose_from_isometry(t: &Isometry3<f64>) -> EePose {
    let q = t.rotation.quaternion();
    EePose {
        position: [t.translation.x, t.translation.y, t.translation.z],
        rotation: [q.i, q.j, q.k, q.w],
    }
}

/// Per-waypoint outcome of following a hand trajectory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WaypointReport {
    pub reachable: bool,
    pub position_error_m: f64,
    pub rotation_error_rad: f64,
    /// Joints at a limit.
    pub limit_hits: Vec<String>,
}

/// The robot's answer to a camera-frame hand trajectory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HsrPlan {
    /// The hand poses in `odom` (= `base_footprint` at the start).
    pub odom_from_hand: Vec<EePose>,
    /// One waypoint per hand pose (step), timed as the executed trajectory passes it (s from the
    /// start of the execution), with its velocities there.
    pub trajectory: JointTrajectory,
    pub waypoints: Vec<WaypointReport>,
    /// What the robot runs: approach, grasp, gripper, steps and release, smoothly timed.
    pub execution: ExecutionPlan,
}

impl HsrPlan {
    /// Fraction of reachable waypoints.
    pub fn reachable_fraction(&self) -> f64 {
        if self.waypoints.is_empty() {
            return 0.0;
        }
        self.waypoints.iter().filter(|w| w.reachable).count() as f64 / self.waypoints.len() as f64
    }
}

/// Maps camera-frame hand poses into `odom` through the head camera of `start` and solves whole-body IK
/// for each step, each solve pulled toward the previous solution, and for the pre-grasp pose (step 0's
/// backed off along the approach axis) pulled toward step 0's; then builds and times the executed
/// plan ([`execution`]).
pub fn plan_from_camera_trajectory(
    camera_poses: &[EePose],
    start: &HsrConfiguration,
    ik: &IkConfig,
) -> HsrPlan {
    let odom_from_camera = HsrFk::new(start).odom_from_camera();
    let mut reference = start.whole_body();
    let goals: Vec<Isometry3<f64>> = camera_poses
        .iter()
        .map(|p| odom_from_camera * isometry_from_pose(p))
        .collect();
    let mut solutions = Vec::with_capacity(goals.len());
    let mut waypoints = Vec::with_capacity(goals.len());
    for goal in &goals {
        let s = ik::solve(goal, &reference, ik);
        if s.reachable() {
            reference = s.q;
        }
        waypoints.push(WaypointReport {
            reachable: s.reachable(),
            position_error_m: s.position_error_m,
            rotation_error_rad: s.rotation_error_rad,
            limit_hits: s.limit_hit_names().iter().map(|s| s.to_string()).collect(),
        });
        solutions.push(s);
    }
    // The pre-grasp, pulled toward the grasp's solution (else the start): the last 10 cm of the
    // approach is then a short move of the same arm configuration.
    let pre_grasp = goals.first().map(|grasp| {
        let goal = grasp * Translation3::new(0.0, 0.0, -execution::PRE_GRASP_OFFSET_M);
        let pull = solutions
            .first()
            .filter(|s| s.reachable())
            .map_or(start.whole_body(), |s| s.q);
        ik::solve(&goal, &pull, ik)
    });
    let execution =
        execution::build_execution(start, pre_grasp.as_ref(), &solutions, &JointLimits::hsr());
    let trajectory = step_trajectory(&execution, &solutions);
    HsrPlan {
        odom_from_hand: goals.iter().map(pose_from_isometry).collect(),
        trajectory,
        waypoints,
        execution,
    }
}

/// One timed waypoint per step, read off the executed plan (the untimed IK answers, rest-to-rest
/// timed, if the plan could not be timed).
fn step_trajectory(plan: &ExecutionPlan, solutions: &[ik::IkSolution]) -> JointTrajectory {
    let timed: Option<Vec<TimedWaypoint>> = (0..solutions.len())
        .map(|t| {
            let k = plan.waypoint_of_step(t)?;
            let positions = plan.trajectory.knot_positions.get(k)?;
            let velocities = plan.trajectory.knot_velocities.get(k)?;
            let mut p = [0.0; 8];
            let mut v = [0.0; 8];
            p.copy_from_slice(&positions[..8]);
            v.copy_from_slice(&velocities[..8]);
            Some(TimedWaypoint {
                time_s: *plan.trajectory.knot_times_s.get(k)?,
                positions: p,
                velocities: v,
            })
        })
        .collect();
    match timed {
        Some(points) => JointTrajectory {
            joint_names: kinematics::WHOLE_BODY_JOINTS
                .iter()
                .map(|s| s.to_string())
                .collect(),
            points,
        },
        None => {
            let q: Vec<[f64; 8]> = solutions.iter().map(|s| s.q).collect();
            timing::time_parameterize(&q, execution::MIN_SEGMENT_S)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camera_frame_poses_map_through_the_head_and_are_reached() {
        let start = HsrConfiguration {
            head_tilt: -0.6,
            ..Default::default()
        };
        let cam = HsrFk::new(&start).odom_from_camera();
        // Hand poses from FK of nearby arm configurations, expressed in the head camera frame.
        let poses: Vec<EePose> = (0..5)
            .map(|k| {
                let q = [
                    0.05 * k as f64,
                    0.0,
                    0.0,
                    0.2,
                    -1.5 - 0.1 * k as f64,
                    0.0,
                    -0.3,
                    0.2,
                ];
                pose_from_isometry(&(cam.inverse() * ik::forward(&q)))
            })
            .collect();
        let plan = plan_from_camera_trajectory(&poses, &start, &IkConfig::default());
        assert_eq!(plan.reachable_fraction(), 1.0);
        assert_eq!(plan.trajectory.points.len(), 5);
        for (w, p) in plan.trajectory.points.iter().zip(&plan.odom_from_hand) {
            let reached = ik::forward(&w.positions);
            let goal = isometry_from_pose(p);
            assert!((reached.translation.vector - goal.translation.vector).norm() < 2e-4);
        }
        assert!(plan
            .trajectory
            .points
            .windows(2)
            .all(|w| w[1].time_s > w[0].time_s));
    }
}
