//! The plan a robot could run: from the HSR's start configuration to a pre-grasp pose, the grasp,
//! the gripper closing, the manipulation steps and the release, as one smooth trajectory of the
//! eight whole-body joints plus `hand_motor_joint` ([`super::smooth`]).
//!
//! Waypoints, in order:
//! 1. `start`: the configuration the robot is in (its gripper as it is);
//! 2. `pre_grasp`: the grasp pose backed off [`PRE_GRASP_OFFSET_M`] along the approach axis (the
//!    palm's −z), gripper open ([`GRIPPER_OPEN_RAD`]): the gripper opens on the way there;
//! 3. `grasp`: the hand at step 0's pose, gripper still open (a straight push along the approach axis);
//! 4. `close_gripper`: the same arm pose, gripper closed ([`GRIPPER_CLOSED_RAD`]; the object stops
//!    the fingers earlier); the arm is at rest while the fingers close;
//! 5. `step` t = 1 … H−1: the hand at step t's pose, gripper closed;
//! 6. `release`: the last pose, gripper open again.
//!
//! Nothing is clamped: the joint positions are the IK's, and every waypoint whose goal the IK missed,
//! or whose joints sit at or beyond a limit, is listed in [`ExecutionPlan::issues`] with the reason.

use std::fmt;

use serde::{Deserialize, Serialize};

use super::ik::IkSolution;
use super::kinematics::HsrConfiguration;
use super::smooth::{
    executed_joint_names, time_parameterize_smooth, ExecutedConfiguration, JointLimits,
    SmoothTrajectory, EXECUTED_JOINT_COUNT, HAND_MOTOR,
};

/// How far before the grasp the approach stops, along the approach axis, m.
pub const PRE_GRASP_OFFSET_M: f64 = 0.10;
/// `hand_motor_joint` when open (fingertip gap ≈ 0.13 m; the limit is 1.24).
pub const GRIPPER_OPEN_RAD: f64 = 1.2;
/// `hand_motor_joint` commanded to close (fingertip gap ≈ 4 mm; an object stops the fingers sooner).
pub const GRIPPER_CLOSED_RAD: f64 = 0.0;
/// Shortest segment of the executed trajectory, s.
pub const MIN_SEGMENT_S: f64 = 0.1;
/// Within this of a limit a joint counts as at it (m or rad).
pub const AT_LIMIT_MARGIN: f64 = 1e-3;
/// Beyond a limit by more than this a joint counts as violating it (the IK's tolerance).
pub const BEYOND_LIMIT_TOLERANCE: f64 = 1e-4;

/// What a waypoint of the executed plan is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "role", rename_all = "snake_case")]
pub enum WaypointRole {
    Start,
    PreGrasp,
    /// The hand at step 0's pose, gripper open.
    Grasp,
    /// The hand at step 0's pose, gripper closed.
    CloseGripper,
    /// The hand at the pose of `step` (≥ 1), gripper closed.
    Step {
        step: usize,
    },
    /// The last step's pose, gripper open.
    Release,
}

impl WaypointRole {
    /// The end-effector step whose pose this waypoint holds (none for the start and the pre-grasp).
    pub fn step(&self) -> Option<usize> {
        match self {
            Self::Start | Self::PreGrasp => None,
            Self::Grasp | Self::CloseGripper => Some(0),
            Self::Step { step } => Some(*step),
            Self::Release => None,
        }
    }
}

impl fmt::Display for WaypointRole {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Start => write!(f, "start"),
            Self::PreGrasp => write!(f, "pre-grasp"),
            Self::Grasp => write!(f, "grasp (step 0)"),
            Self::CloseGripper => write!(f, "close gripper"),
            Self::Step { step } => write!(f, "step {step}"),
            Self::Release => write!(f, "release"),
        }
    }
}

/// One waypoint of the executed plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanWaypoint {
    #[serde(flatten)]
    pub role: WaypointRole,
    /// When the trajectory passes it, s from the start.
    pub time_s: f64,
    /// The executed joints ([`executed_joint_names`] order).
    pub positions: ExecutedConfiguration,
}

/// Why a waypoint is flagged.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum IssueReason {
    /// The IK did not reach the hand goal.
    Unreachable {
        position_error_m: f64,
        rotation_error_rad: f64,
    },
    /// A joint sits at a limit (allowed, but no margin left).
    AtJointLimit {
        joint: String,
        position: f64,
        lower: f64,
        upper: f64,
    },
    /// A joint is beyond a limit: the robot cannot go there.
    BeyondJointLimit {
        joint: String,
        position: f64,
        lower: f64,
        upper: f64,
    },
    /// The trajectory could not be timed (e.g. a non-finite joint position).
    NotTimed { message: String },
}

impl IssueReason {
    /// Whether the plan cannot run with this issue (all but [`IssueReason::AtJointLimit`]).
    pub fn blocks_execution(&self) -> bool {
        !matches!(self, Self::AtJointLimit { .. })
    }
}

impl fmt::Display for IssueReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Unreachable {
                position_error_m,
                rotation_error_rad,
            } => write!(
                f,
                "unreachable: the hand stays {:.1} mm and {:.1}° from the goal",
                position_error_m * 1000.0,
                rotation_error_rad.to_degrees()
            ),
            Self::AtJointLimit {
                joint,
                position,
                lower,
                upper,
            } => write!(
                f,
                "{joint} at its limit: {position:.3} in [{lower:.3}, {upper:.3}]"
            ),
            Self::BeyondJointLimit {
                joint,
                position,
                lower,
                upper,
            } => write!(
                f,
                "{joint} beyond its limit: {position:.3} outside [{lower:.3}, {upper:.3}]"
            ),
            Self::NotTimed { message } => write!(f, "not timed: {message}"),
        }
    }
}

/// A flagged waypoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanIssue {
    /// Index into [`ExecutionPlan::waypoints`].
    pub waypoint: usize,
    pub role: WaypointRole,
    pub reason: IssueReason,
}

impl fmt::Display for PlanIssue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "waypoint {} ({}): {}",
            self.waypoint, self.role, self.reason
        )
    }
}

/// The executed plan: waypoints, their smooth timing, the limits it honours and what is wrong.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExecutionPlan {
    pub waypoints: Vec<PlanWaypoint>,
    pub trajectory: SmoothTrajectory,
    pub limits: JointLimits,
    pub issues: Vec<PlanIssue>,
}

impl ExecutionPlan {
    /// No issue blocks execution.
    pub fn executable(&self) -> bool {
        !self.issues.iter().any(|i| i.reason.blocks_execution())
    }

    /// The issues of waypoint `index`.
    pub fn issues_at(&self, index: usize) -> impl Iterator<Item = &PlanIssue> {
        self.issues.iter().filter(move |i| i.waypoint == index)
    }

    /// Index of the waypoint that reaches end-effector step `step` (the grasp for step 0).
    pub fn waypoint_of_step(&self, step: usize) -> Option<usize> {
        self.waypoints.iter().position(|w| match w.role {
            WaypointRole::Grasp => step == 0,
            WaypointRole::Step { step: s } => s == step,
            _ => false,
        })
    }

    /// Issues of the waypoints that hold end-effector step `step`.
    pub fn issues_of_step(&self, step: usize) -> impl Iterator<Item = &PlanIssue> {
        self.issues
            .iter()
            .filter(move |i| i.role.step() == Some(step))
    }
}

/// A waypoint before timing: its role, the executed joints and, for hand goals, the IK's answer.
struct Knot<'a> {
    role: WaypointRole,
    q: ExecutedConfiguration,
    ik: Option<&'a IkSolution>,
}

fn with_hand(q: &[f64; 8], hand: f64) -> ExecutedConfiguration {
    let mut out = [hand; EXECUTED_JOINT_COUNT];
    out[..8].copy_from_slice(q);
    out
}

/// `a` moved by whole turns to within π of `reference`.
fn unwrap_near(a: f64, reference: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    a - ((a - reference) / tau).round() * tau
}

/// Position-limit issues of one waypoint.
fn limit_issues(
    index: usize,
    role: WaypointRole,
    q: &ExecutedConfiguration,
    limits: &JointLimits,
    joints: std::ops::Range<usize>,
    report_at_limit: bool,
) -> Vec<PlanIssue> {
    let names = executed_joint_names();
    let mut out = Vec::new();
    for j in joints {
        let (lo, hi, x) = (limits.lower[j], limits.upper[j], q[j]);
        let beyond = x < lo - BEYOND_LIMIT_TOLERANCE || x > hi + BEYOND_LIMIT_TOLERANCE;
        let at = x <= lo + AT_LIMIT_MARGIN || x >= hi - AT_LIMIT_MARGIN;
        let (joint, position, lower, upper) = (names[j].to_string(), x, lo, hi);
        let reason = if beyond {
            IssueReason::BeyondJointLimit {
                joint,
                position,
                lower,
                upper,
            }
        } else if at && report_at_limit {
            IssueReason::AtJointLimit {
                joint,
                position,
                lower,
                upper,
            }
        } else {
            continue;
        };
        out.push(PlanIssue {
            waypoint: index,
            role,
            reason,
        });
    }
    out
}

/// Builds and times the executed plan from the start configuration, the IK answer for the pre-grasp
/// pose and those for the steps' hand poses (step 0 first). Without steps the plan is the start alone.
pub fn build_execution(
    start: &HsrConfiguration,
    pre_grasp: Option<&IkSolution>,
    steps: &[IkSolution],
    limits: &JointLimits,
) -> ExecutionPlan {
    let mut knots: Vec<Knot<'_>> = vec![Knot {
        role: WaypointRole::Start,
        q: with_hand(&start.whole_body(), start.hand_motor),
        ik: None,
    }];
    if let (Some(pre), Some(first)) = (pre_grasp, steps.first()) {
        knots.push(Knot {
            role: WaypointRole::PreGrasp,
            q: with_hand(&pre.q, GRIPPER_OPEN_RAD),
            ik: Some(pre),
        });
        knots.push(Knot {
            role: WaypointRole::Grasp,
            q: with_hand(&first.q, GRIPPER_OPEN_RAD),
            ik: Some(first),
        });
    } else if let Some(first) = steps.first() {
        knots.push(Knot {
            role: WaypointRole::Grasp,
            q: with_hand(&first.q, GRIPPER_OPEN_RAD),
            ik: Some(first),
        });
    }
    if let Some(first) = steps.first() {
        knots.push(Knot {
            role: WaypointRole::CloseGripper,
            q: with_hand(&first.q, GRIPPER_CLOSED_RAD),
            ik: None,
        });
        for (t, s) in steps.iter().enumerate().skip(1) {
            knots.push(Knot {
                role: WaypointRole::Step { step: t },
                q: with_hand(&s.q, GRIPPER_CLOSED_RAD),
                ik: Some(s),
            });
        }
        let last = steps.last().unwrap_or(first);
        knots.push(Knot {
            role: WaypointRole::Release,
            q: with_hand(&last.q, GRIPPER_OPEN_RAD),
            ik: None,
        });
    }
    // The base's heading takes the short way between waypoints (same pose, no spurious turn).
    for k in 1..knots.len() {
        let previous = knots[k - 1].q[2];
        knots[k].q[2] = unwrap_near(knots[k].q[2], previous);
    }
    let mut issues = Vec::new();
    for (k, knot) in knots.iter().enumerate() {
        if let Some(s) = knot.ik.filter(|s| !s.converged) {
            issues.push(PlanIssue {
                waypoint: k,
                role: knot.role,
                reason: IssueReason::Unreachable {
                    position_error_m: s.position_error_m,
                    rotation_error_rad: s.rotation_error_rad,
                },
            });
        }
        // The start is where the robot is: only a joint beyond its limit is news there. Waypoints
        // that repeat a step's arm pose (close gripper, release) only add their gripper.
        let (joints, report_at_limit) = match (knot.role, knot.ik) {
            (WaypointRole::Start, _) => (0..EXECUTED_JOINT_COUNT, false),
            (_, Some(_)) => (0..EXECUTED_JOINT_COUNT, true),
            (_, None) => (HAND_MOTOR..EXECUTED_JOINT_COUNT, true),
        };
        issues.extend(limit_issues(
            k,
            knot.role,
            &knot.q,
            limits,
            joints,
            report_at_limit,
        ));
    }
    let q: Vec<ExecutedConfiguration> = knots.iter().map(|k| k.q).collect();
    let trajectory = match time_parameterize_smooth(&q, limits, MIN_SEGMENT_S) {
        Ok(t) => t,
        Err(e) => {
            issues.push(PlanIssue {
                waypoint: match &e {
                    super::smooth::TimingError::NonFinite { waypoint, .. } => *waypoint,
                    super::smooth::TimingError::BadLimit { .. } => 0,
                },
                role: WaypointRole::Start,
                reason: IssueReason::NotTimed {
                    message: e.to_string(),
                },
            });
            // Untimed: the start alone, at rest.
            SmoothTrajectory {
                joint_names: executed_joint_names()
                    .iter()
                    .map(|s| s.to_string())
                    .collect(),
                knot_times_s: vec![0.0],
                knot_positions: vec![q[0]],
                knot_velocities: vec![[0.0; EXECUTED_JOINT_COUNT]],
            }
        }
    };
    let waypoints = knots
        .iter()
        .enumerate()
        .map(|(k, knot)| PlanWaypoint {
            role: knot.role,
            time_s: trajectory.knot_times_s.get(k).copied().unwrap_or(f64::NAN),
            positions: knot.q,
        })
        .collect();
    ExecutionPlan {
        waypoints,
        trajectory,
        limits: *limits,
        issues,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solution(q: [f64; 8], converged: bool) -> IkSolution {
        IkSolution {
            q,
            position_error_m: if converged { 0.0 } else { 0.3 },
            rotation_error_rad: 0.0,
            iterations: 1,
            converged,
            limit_hits: [false; 8],
            limit_violations: [false; 8],
            cost: 0.0,
        }
    }

    #[test]
    fn roles_gripper_and_issues_in_order() {
        let start = HsrConfiguration::default();
        let pre = solution([0.0, 0.0, 0.0, 0.1, -0.5, 0.0, -0.5, 0.0], true);
        let steps = [
            solution([0.0, 0.0, 0.0, 0.05, -0.6, 0.0, -0.5, 0.0], true),
            // arm_flex beyond its upper limit 0, and the goal missed.
            solution([0.1, 0.0, 0.0, 0.05, 0.3, 0.0, -0.5, 0.0], false),
            solution([0.2, 0.0, 6.2, 0.69, -0.6, 0.0, -0.5, 0.0], true),
        ];
        let plan = build_execution(&start, Some(&pre), &steps, &JointLimits::hsr());
        let roles: Vec<WaypointRole> = plan.waypoints.iter().map(|w| w.role).collect();
        assert_eq!(
            roles,
            [
                WaypointRole::Start,
                WaypointRole::PreGrasp,
                WaypointRole::Grasp,
                WaypointRole::CloseGripper,
                WaypointRole::Step { step: 1 },
                WaypointRole::Step { step: 2 },
                WaypointRole::Release,
            ]
        );
        let hand: Vec<f64> = plan
            .waypoints
            .iter()
            .map(|w| w.positions[HAND_MOTOR])
            .collect();
        assert_eq!(hand, [0.0, 1.2, 1.2, 0.0, 0.0, 0.0, 1.2]);
        // Yaw 6.2 rad is taken as 6.2 − 2π, next to the previous 0.
        assert!((plan.waypoints[5].positions[2] - (6.2 - std::f64::consts::TAU)).abs() < 1e-12);
        // Step 1: unreachable and arm_flex beyond its limit; step 2: arm_lift at its limit.
        let at4: Vec<&IssueReason> = plan.issues_at(4).map(|i| &i.reason).collect();
        assert!(matches!(at4[0], IssueReason::Unreachable { .. }), "{at4:?}");
        assert!(
            matches!(at4[1], IssueReason::BeyondJointLimit { joint, .. } if joint == "arm_flex_joint"),
            "{at4:?}"
        );
        let at5: Vec<&IssueReason> = plan.issues_at(5).map(|i| &i.reason).collect();
        assert!(
            matches!(at5.as_slice(), [IssueReason::AtJointLimit { joint, .. }] if joint == "arm_lift_joint"),
            "{at5:?}"
        );
        assert!(!plan.executable());
        assert_eq!(plan.waypoint_of_step(0), Some(2));
        assert_eq!(plan.waypoint_of_step(2), Some(5));
        assert_eq!(plan.issues_of_step(1).count(), 2);
        // The start (arm_lift and arm_flex at 0, both at a limit) is where the robot is: not flagged.
        assert_eq!(plan.issues_at(0).count(), 0);
        assert!(
            plan.issues[0].to_string().contains("unreachable"),
            "{}",
            plan.issues[0]
        );
        assert!(plan.waypoints.windows(2).all(|w| w[1].time_s > w[0].time_s));
    }
}
