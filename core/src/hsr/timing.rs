//! Rest-to-rest time parameterisation of whole-body joint waypoints under the HSR's velocity
//! limits: the per-step [`JointTrajectory`] type, and the fallback timing when the executed plan
//! cannot be timed. The plan itself is timed by [`super::smooth`] (velocity and acceleration limits,
//! speed carried through waypoints).
//!
//! Each segment between two waypoints lasts as long as its slowest joint needs: `|Δq| / v_max` for the
//! arm and the base yaw; for the base's x and y a rest-to-rest trapezoidal profile with 0.05 m/s² and
//! 0.2 m/s (conservative: the base never carries speed across a waypoint).

use serde::{Deserialize, Serialize};

use super::kinematics::{
    whole_body_velocity_limits, BASE_LINEAR_ACCELERATION_M_S2, WHOLE_BODY_JOINTS,
};

/// One time-stamped waypoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TimedWaypoint {
    pub time_s: f64,
    /// `[x, y, yaw, arm_lift, arm_flex, arm_roll, wrist_flex, wrist_roll]`.
    pub positions: [f64; 8],
    /// Finite-difference velocities (zero at the ends).
    pub velocities: [f64; 8],
}

/// A time-parameterised whole-body joint trajectory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointTrajectory {
    pub joint_names: Vec<String>,
    pub points: Vec<TimedWaypoint>,
}

impl JointTrajectory {
    /// Total duration, seconds.
    pub fn duration_s(&self) -> f64 {
        self.points.last().map_or(0.0, |p| p.time_s)
    }
}

/// Rest-to-rest time for a distance under a velocity and an acceleration limit.
pub fn trapezoid_time_s(distance: f64, v_max: f64, a_max: f64) -> f64 {
    let d = distance.abs();
    if d == 0.0 {
        return 0.0;
    }
    if d >= v_max * v_max / a_max {
        d / v_max + v_max / a_max
    } else {
        2.0 * (d / a_max).sqrt()
    }
}

/// Shortest duration of the segment `a → b` under the limits, at least `min_segment_s`.
pub fn segment_duration_s(a: &[f64; 8], b: &[f64; 8], min_segment_s: f64) -> f64 {
    let v = whole_body_velocity_limits();
    let mut t = min_segment_s;
    for i in 0..8 {
        let d = (b[i] - a[i]).abs();
        let ti = if i < 2 {
            trapezoid_time_s(d, v[i], BASE_LINEAR_ACCELERATION_M_S2)
        } else {
            d / v[i]
        };
        t = t.max(ti);
    }
    t
}

/// Times the waypoints (the first at t = 0).
pub fn time_parameterize(waypoints: &[[f64; 8]], min_segment_s: f64) -> JointTrajectory {
    let mut times = Vec::with_capacity(waypoints.len());
    let mut t = 0.0;
    for (k, q) in waypoints.iter().enumerate() {
        if k > 0 {
            t += segment_duration_s(&waypoints[k - 1], q, min_segment_s);
        }
        times.push(t);
    }
    let n = waypoints.len();
    let points = (0..n)
        .map(|k| {
            let mut vel = [0.0; 8];
            if k > 0 && k + 1 < n {
                let dt = times[k + 1] - times[k - 1];
                if dt > 0.0 {
                    for (i, v) in vel.iter_mut().enumerate() {
                        *v = (waypoints[k + 1][i] - waypoints[k - 1][i]) / dt;
                    }
                }
            }
            TimedWaypoint {
                time_s: times[k],
                positions: waypoints[k],
                velocities: vel,
            }
        })
        .collect();
    JointTrajectory {
        joint_names: WHOLE_BODY_JOINTS.iter().map(|s| s.to_string()).collect(),
        points,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slowest_joint_sets_the_segment_time() {
        let a = [0.0; 8];
        let mut b = [0.0; 8];
        b[4] = -1.2; // arm_flex at 1.2 rad/s: 1 s
        b[3] = 0.1; // arm_lift at 0.2 m/s: 0.5 s
        let tr = time_parameterize(&[a, b], 0.05);
        assert!((tr.duration_s() - 1.0).abs() < 1e-12);
        // Base x: 1 m rest to rest = 1/0.2 + 0.2/0.05 = 9 s; 0.01 m = 2·sqrt(0.2) s.
        assert!((trapezoid_time_s(1.0, 0.2, 0.05) - 9.0).abs() < 1e-12);
        assert!((trapezoid_time_s(0.01, 0.2, 0.05) - 2.0 * 0.2f64.sqrt()).abs() < 1e-12);
        let mut c = b;
        c[0] = 0.01;
        let tr = time_parameterize(&[a, b, c], 0.05);
        assert_eq!(tr.points.len(), 3);
        assert!(tr.points[2].time_s > tr.points[1].time_s + 0.8);
        // The velocity at the middle waypoint is the central difference.
        assert!((tr.points[1].velocities[0] - 0.01 / tr.points[2].time_s).abs() < 1e-12);
    }
}
