//! Exports of a planned trajectory: the JSON (end-effector poses in the camera and `odom` frames,
//! the per-step joint trajectory, per-waypoint reachability and the executed plan with its issues),
//! the per-step CSV, and a `trajectory_msgs/JointTrajectory`-shaped JSON of the executed plan that a
//! ROS user can replay.
//!
//! The JointTrajectory holds the nine executed joints (`odom_x`, `odom_y`, `odom_t`, the five arm
//! joints, `hand_motor_joint`), sampled every `sample_period_s` plus at every waypoint of the plan,
//! each point with positions, velocities and accelerations of the smooth trajectory
//! ([`super::smooth`]) and `time_from_start` as `{sec, nanosec}`. Split by joint name for the HSR's
//! controllers: the base's `odom_*` joints, the arm's five, the gripper's `hand_motor_joint`.

use serde::{Deserialize, Serialize};

use super::smooth::SmoothTrajectory;
use crate::pipeline::TrajectoryOutput;

/// Default spacing of the exported JointTrajectory points, s (20 Hz).
pub const DEFAULT_SAMPLE_PERIOD_S: f64 = 0.05;
/// The spacing is never below this, s.
pub const MIN_SAMPLE_PERIOD_S: f64 = 1e-3;

/// `builtin_interfaces/Duration` (and `Time`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RosDuration {
    pub sec: i32,
    pub nanosec: u32,
}

impl RosDuration {
    /// Seconds (≥ 0) as whole seconds and nanoseconds, rounded to the nanosecond.
    pub fn from_secs(t_s: f64) -> Self {
        let total_ns = (t_s.max(0.0) * 1e9).round();
        let sec = (total_ns / 1e9).floor();
        let nanosec = (total_ns - sec * 1e9).clamp(0.0, 999_999_999.0);
        Self {
            sec: sec.min(i32::MAX as f64) as i32,
            nanosec: nanosec as u32,
        }
    }

    pub fn as_secs(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

/// `std_msgs/Header`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RosHeader {
    pub stamp: RosDuration,
    pub frame_id: String,
}

/// `trajectory_msgs/JointTrajectoryPoint`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RosJointTrajectoryPoint {
    pub positions: Vec<f64>,
    pub velocities: Vec<f64>,
    pub accelerations: Vec<f64>,
    pub effort: Vec<f64>,
    pub time_from_start: RosDuration,
}

/// `trajectory_msgs/JointTrajectory`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RosJointTrajectory {
    pub header: RosHeader,
    pub joint_names: Vec<String>,
    pub points: Vec<RosJointTrajectoryPoint>,
}

/// The sample times: every `sample_period_s` from 0 plus every knot, sorted, without duplicates.
fn sample_times(traj: &SmoothTrajectory, sample_period_s: f64) -> Vec<f64> {
    let duration = traj.duration_s();
    let dt = if sample_period_s.is_finite() {
        sample_period_s.max(MIN_SAMPLE_PERIOD_S)
    } else {
        DEFAULT_SAMPLE_PERIOD_S
    };
    let steps = (duration / dt).floor() as usize;
    let mut times: Vec<f64> = (0..=steps).map(|k| k as f64 * dt).collect();
    times.extend(traj.knot_times_s.iter().copied());
    times.sort_by(f64::total_cmp);
    times.dedup_by(|b, a| (*b - *a).abs() < 1e-6);
    // A grid time within 1 µs of a knot gives way to the knot itself.
    for knot in &traj.knot_times_s {
        if let Some(t) = times.iter_mut().find(|t| (**t - knot).abs() < 1e-6) {
            *t = *knot;
        }
    }
    times
}

/// The executed trajectory as a `trajectory_msgs/JointTrajectory`, sampled every
/// `sample_period_s` (at least [`MIN_SAMPLE_PERIOD_S`]) and at every waypoint; `frame_id` is `odom`
/// (the base joints are the base's pose in it).
pub fn ros_joint_trajectory(traj: &SmoothTrajectory, sample_period_s: f64) -> RosJointTrajectory {
    let points = if traj.knot_times_s.is_empty() {
        Vec::new()
    } else {
        sample_times(traj, sample_period_s)
            .into_iter()
            .map(|t| {
                let s = traj.sample(t);
                RosJointTrajectoryPoint {
                    positions: s.positions.to_vec(),
                    velocities: s.velocities.to_vec(),
                    accelerations: s.accelerations.to_vec(),
                    effort: Vec::new(),
                    time_from_start: RosDuration::from_secs(t),
                }
            })
            .collect()
    };
    RosJointTrajectory {
        header: RosHeader {
            stamp: RosDuration { sec: 0, nanosec: 0 },
            frame_id: "odom".to_string(),
        },
        joint_names: traj.joint_names.clone(),
        points,
    }
}

/// The ROS-shaped JointTrajectory of `traj`'s executed plan as pretty JSON.
pub fn ros_joint_trajectory_json(traj: &TrajectoryOutput, sample_period_s: f64) -> String {
    let ros = ros_joint_trajectory(&traj.plan.execution.trajectory, sample_period_s);
    serde_json::to_string_pretty(&ros).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
}

/// The trajectory as a JSON value: episode, grasp, the end-effector poses (camera and `odom`),
/// the HSR's start, the per-step joint trajectory, per-waypoint reachability, and `execution`
/// (the executed plan: waypoints with roles and times, the smooth trajectory's knots, the limits,
/// the issues) with `executable`.
pub fn trajectory_json(episode_id: &str, traj: &TrajectoryOutput) -> serde_json::Value {
    let ex = &traj.plan.execution;
    serde_json::json!({
        "episode": episode_id,
        "grasp": traj.grasp,
        "ee_trajectory_camera": traj.ee_poses,
        "ee_trajectory_odom": traj.plan.odom_from_hand,
        "hsr_start": traj.start,
        "joint_trajectory": traj.plan.trajectory,
        "waypoints": traj.plan.waypoints,
        "execution": {
            "executable": ex.executable(),
            "duration_s": ex.trajectory.duration_s(),
            "waypoints": ex.waypoints,
            "trajectory": ex.trajectory,
            "limits": ex.limits,
            "issues": ex.issues,
            "issue_messages": ex.issues.iter().map(|i| i.to_string()).collect::<Vec<_>>(),
        },
    })
}

/// [`trajectory_json`] as pretty text.
pub fn trajectory_json_string(episode_id: &str, traj: &TrajectoryOutput) -> String {
    serde_json::to_string_pretty(&trajectory_json(episode_id, traj))
        .unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
}

/// One row per step: time (along the executed plan), camera-frame pose, the eight whole-body
/// joints, reachability, joints at a limit.
pub fn trajectory_csv(traj: &TrajectoryOutput) -> String {
    let mut out = String::from(
        "step,time_s,x_m,y_m,z_m,qx,qy,qz,qw,odom_x,odom_y,odom_t,arm_lift,arm_flex,arm_roll,wrist_flex,wrist_roll,reachable,limit_hits\n",
    );
    for (t, pose) in traj.ee_poses.iter().enumerate() {
        let wp = traj.plan.trajectory.points.get(t);
        let report = traj.plan.waypoints.get(t);
        let time = wp.map_or(f64::NAN, |w| w.time_s);
        let q = wp.map_or([f64::NAN; 8], |w| w.positions);
        let p = pose.position;
        let r = pose.rotation;
        let joints: Vec<String> = q.iter().map(|v| format!("{v:.6}")).collect();
        out.push_str(&format!(
            "{t},{time:.4},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{},{},{}\n",
            p[0],
            p[1],
            p[2],
            r[0],
            r[1],
            r[2],
            r[3],
            joints.join(","),
            report.is_some_and(|w| w.reachable),
            report.map_or(String::new(), |w| w.limit_hits.join(" ")),
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::format::EePose;
    use crate::hsr::execution::{WaypointRole, GRIPPER_CLOSED_RAD, GRIPPER_OPEN_RAD};
    use crate::hsr::smooth::HAND_MOTOR;
    use crate::hsr::{ik, plan_from_camera_trajectory, pose_from_isometry, HsrConfiguration};
    use crate::hsr::{HsrFk, IkConfig};

    /// Eight camera-frame hand poses from FK of nearby arm configurations that also move the base.
    fn eight_poses(start: &HsrConfiguration) -> Vec<EePose> {
        let cam = HsrFk::new(start).odom_from_camera();
        (0..8)
            .map(|k| {
                let k = k as f64;
                let q = [
                    0.25 + 0.04 * k,
                    0.02 * k,
                    0.05 * k,
                    0.2 + 0.01 * k,
                    -1.5 - 0.05 * k,
                    0.0,
                    -0.3,
                    0.2 + 0.1 * k,
                ];
                pose_from_isometry(&(cam.inverse() * ik::forward(&q)))
            })
            .collect()
    }

    #[test]
    fn duration_round_trips_to_the_nanosecond() {
        let d = RosDuration::from_secs(12.345_678_9);
        assert_eq!(
            d,
            RosDuration {
                sec: 12,
                nanosec: 345_678_900
            }
        );
        assert_eq!(RosDuration::from_secs(1.999_999_999_9).sec, 2);
        assert!((RosDuration::from_secs(3.25).as_secs() - 3.25).abs() < 1e-12);
    }

    /// The exported JointTrajectory, sampled densely and differentiated numerically, stays within
    /// every joint's velocity and acceleration limits, passes through the waypoints, starts at the
    /// start configuration and at rest, ends at rest, and opens the gripper before the grasp and
    /// closes it there.
    #[test]
    fn exported_joint_trajectory_is_within_limits_and_does_what_the_plan_says() {
        let start = HsrConfiguration {
            head_tilt: -0.6,
            ..Default::default()
        };
        let plan = plan_from_camera_trajectory(&eight_poses(&start), &start, &IkConfig::default());
        let ex = &plan.execution;
        assert!(ex.executable(), "{:?}", ex.issues);
        assert_eq!(
            ex.waypoints.len(),
            8 + 4,
            "start, pre-grasp, 8 steps, close, release"
        );
        let dt = 0.002;
        let ros = ros_joint_trajectory(&ex.trajectory, dt);
        let names: Vec<&str> = ros.joint_names.iter().map(|s| s.as_str()).collect();
        assert_eq!(names[8], "hand_motor_joint");
        assert_eq!(names[0], "odom_x");
        let t: Vec<f64> = ros
            .points
            .iter()
            .map(|p| p.time_from_start.as_secs())
            .collect();
        assert!(t.windows(2).all(|w| w[1] > w[0]));
        assert!(ros.points.len() as f64 > ex.trajectory.duration_s() / dt);
        let lim = &ex.limits;
        // Numerical derivatives of the positions (central differences on the possibly uneven grid).
        let (mut worst_v, mut worst_a) = ([0.0f64; 9], [0.0f64; 9]);
        for k in 1..ros.points.len() - 1 {
            let (t0, t1, t2) = (t[k - 1], t[k], t[k + 1]);
            if t1 - t0 < 1e-4 || t2 - t1 < 1e-4 {
                continue;
            }
            for j in 0..9 {
                let (q0, q1, q2) = (
                    ros.points[k - 1].positions[j],
                    ros.points[k].positions[j],
                    ros.points[k + 1].positions[j],
                );
                let v01 = (q1 - q0) / (t1 - t0);
                let v12 = (q2 - q1) / (t2 - t1);
                let a = (v12 - v01) / (0.5 * (t2 - t0));
                worst_v[j] = worst_v[j].max(v01.abs()).max(v12.abs());
                worst_a[j] = worst_a[j].max(a.abs());
                // The exported velocities agree with the positions' derivative.
                let v_exported = ros.points[k].velocities[j];
                assert!(
                    (v_exported - (q2 - q0) / (t2 - t0)).abs() < 1e-3 * lim.velocity[j].max(1.0),
                    "joint {j} at {t1}: exported {v_exported}, numerical {}",
                    (q2 - q0) / (t2 - t0)
                );
            }
        }
        for j in 0..9 {
            assert!(
                worst_v[j] <= lim.velocity[j] * 1.001,
                "{}: |q̇| {} > {}",
                names[j],
                worst_v[j],
                lim.velocity[j]
            );
            assert!(
                worst_a[j] <= lim.acceleration[j] * 1.01 + 1e-6,
                "{}: |q̈| {} > {}",
                names[j],
                worst_a[j],
                lim.acceleration[j]
            );
        }
        // Something moves near its limit: the timing is not just slow.
        assert!(
            (0..9)
                .any(|j| worst_v[j] > 0.9 * lim.velocity[j]
                    || worst_a[j] > 0.9 * lim.acceleration[j]),
            "{worst_v:?} {worst_a:?}"
        );
        // Through every waypoint, at its time.
        for w in &ex.waypoints {
            let p = ros
                .points
                .iter()
                .find(|p| (p.time_from_start.as_secs() - w.time_s).abs() < 2e-9)
                .unwrap_or_else(|| panic!("no point at waypoint {:?} ({} s)", w.role, w.time_s));
            for j in 0..9 {
                assert!(
                    (p.positions[j] - w.positions[j]).abs() < 1e-6,
                    "{:?}",
                    w.role
                );
            }
        }
        // The approach starts at the start configuration, at rest; the end is at rest.
        let first = &ros.points[0];
        let start_q = start.whole_body();
        for (p, q) in first.positions.iter().zip(start_q) {
            assert!((p - q).abs() < 1e-12);
        }
        assert_eq!(first.positions[HAND_MOTOR], start.hand_motor);
        assert!(first.velocities.iter().all(|v| *v == 0.0));
        let last = ros.points.last().expect("points");
        assert!(last.velocities.iter().all(|v| v.abs() < 1e-9));
        assert_eq!(ex.waypoints[1].role, WaypointRole::PreGrasp);
        // The gripper: open on the way to the pre-grasp, held open to the grasp, closed at it.
        let time_of = |role: WaypointRole| {
            ex.waypoints
                .iter()
                .find(|w| w.role == role)
                .map(|w| w.time_s)
                .expect("role present")
        };
        let (t_pre, t_grasp, t_close, t_last_step) = (
            time_of(WaypointRole::PreGrasp),
            time_of(WaypointRole::Grasp),
            time_of(WaypointRole::CloseGripper),
            time_of(WaypointRole::Step { step: 7 }),
        );
        let hand_at = |time: f64| ex.trajectory.sample(time).positions[HAND_MOTOR];
        assert!((hand_at(t_pre) - GRIPPER_OPEN_RAD).abs() < 1e-9);
        for p in ros.points.iter() {
            let time = p.time_from_start.as_secs();
            let hand = p.positions[HAND_MOTOR];
            if time >= t_pre && time <= t_grasp {
                assert!((hand - GRIPPER_OPEN_RAD).abs() < 1e-9, "{time}: {hand}");
            }
            // Closed from the grasp through the last step; it opens on the way to the release.
            if time >= t_close && time <= t_last_step {
                assert!((hand - GRIPPER_CLOSED_RAD).abs() < 1e-9, "{time}: {hand}");
            }
        }
        assert!((hand_at(ex.trajectory.duration_s()) - GRIPPER_OPEN_RAD).abs() < 1e-9);
        // The pre-grasp hand is 10 cm behind the grasp along the approach axis (palm +z).
        let grasp_k = ex.waypoint_of_step(0).expect("grasp");
        let mut q_pre = [0.0; 8];
        let mut q_grasp = [0.0; 8];
        q_pre.copy_from_slice(&ex.waypoints[1].positions[..8]);
        q_grasp.copy_from_slice(&ex.waypoints[grasp_k].positions[..8]);
        let (h_pre, h_grasp) = (ik::forward(&q_pre), ik::forward(&q_grasp));
        let back = h_grasp
            .inverse_transform_vector(&(h_pre.translation.vector - h_grasp.translation.vector));
        assert!(
            (back.z + 0.10).abs() < 1e-3 && back.xy().norm() < 1e-3,
            "{back:?}"
        );
        // The per-step trajectory is read off the plan.
        assert_eq!(plan.trajectory.points[0].time_s, t_grasp);
    }
}
