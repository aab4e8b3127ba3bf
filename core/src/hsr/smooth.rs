//! Smooth time parameterisation of the executed joint waypoints under each joint's velocity AND
//! acceleration limits.
//!
//! # Method
//! Every joint follows a piecewise cubic Hermite curve through the waypoints, all joints sharing the
//! knot times. The velocity at an interior knot is the Fritsch–Carlson (PCHIP) weighted harmonic
//! mean of the two neighbouring slopes, and zero where the joint turns round or holds still (either
//! slope zero, or the slopes of opposite sign); the first and the last knot are at rest.
//!
//! Why this and not a C² cubic spline or per-segment trapezoids:
//! - it passes through every waypoint exactly and carries speed through the waypoints where a joint
//!   keeps going the same way (the base no longer stops at every waypoint, as rest-to-rest
//!   trapezoids would make it);
//! - it is monotone between knots (no overshoot), so a joint never leaves the range of its two
//!   waypoints, hence never its position limits between them, and a joint that holds (the gripper
//!   between grasp and release, the arm while the gripper closes) stays exactly still: a C² spline
//!   rings through such holds and can overshoot the limits;
//! - on a segment the acceleration is linear and the velocity quadratic in time, so the largest
//!   |q̇| and |q̈| of a segment are exact closed forms (knots and the velocity's vertex), not samples;
//! - it scales exactly: multiplying every duration by `s` divides velocities by `s` and
//!   accelerations by `s²`, which makes the last step of the search below exact.
//!
//! The acceleration is continuous within a segment and may jump at a knot (C¹, like MoveIt's
//! iterative parabolic parameterisation); it stays within its limit on both sides.
//!
//! # Search for the durations
//! Each segment starts at the shortest time any profile could need for its largest joint move
//! (`max(|Δq|/v_max, 2·sqrt(|Δq|/a_max))`, at least `min_segment_s`). Then, up to
//! [`MAX_ITERATIONS`] times, each segment whose peak ratio `r = max_j max(|q̇|/v_max, sqrt(|q̈|/a_max))`
//! exceeds 1 is lengthened by `r` (a knot velocity depends on its two neighbouring segments only, so
//! this is local). A final global scaling by the largest remaining ratio makes the result within
//! every limit by construction.
//!
//! # Limits
//! Velocities from `docs/specs/hsr-b.md`. Accelerations: the spec gives only the base's linear one
//! (0.05 m/s²). The others are chosen conservatively: base yaw 0.3 rad/s² (the drive wheels sit
//! 0.133 m from the centre, so that is 0.04 m/s² at the wheels, inside the linear limit), and each
//! arm joint and the gripper `a_max = v_max / 1 s` (full speed reached in one second).

use serde::{Deserialize, Serialize};

use super::kinematics::{
    whole_body_limits, whole_body_velocity_limits, BASE_LINEAR_ACCELERATION_M_S2, JOINTS,
    WHOLE_BODY_JOINTS,
};

/// Number of executed joints: the eight whole-body joints plus `hand_motor_joint`.
pub const EXECUTED_JOINT_COUNT: usize = 9;

/// Index of `hand_motor_joint` in an executed configuration.
pub const HAND_MOTOR: usize = 8;

/// Positions of the executed joints: [`WHOLE_BODY_JOINTS`] then `hand_motor_joint`.
pub type ExecutedConfiguration = [f64; EXECUTED_JOINT_COUNT];

/// Names of the executed joints, in the order of [`ExecutedConfiguration`].
pub fn executed_joint_names() -> [&'static str; EXECUTED_JOINT_COUNT] {
    let mut n = ["hand_motor_joint"; EXECUTED_JOINT_COUNT];
    n[..8].copy_from_slice(&WHOLE_BODY_JOINTS);
    n
}

/// Base yaw acceleration limit (chosen, see the module doc), rad/s².
pub const BASE_ANGULAR_ACCELERATION_RAD_S2: f64 = 0.3;

/// Arm and gripper acceleration limits are `v_max / ARM_ACCELERATION_TIME_S` (chosen, see the module doc).
pub const ARM_ACCELERATION_TIME_S: f64 = 1.0;

/// Most local lengthening passes before the final global scaling.
pub const MAX_ITERATIONS: usize = 60;

/// Position, velocity and acceleration limits of the executed joints (m, m/s, m/s² for the base's
/// x and y and the arm lift; rad, rad/s, rad/s² else). The base is unlimited in position.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointLimits {
    pub lower: ExecutedConfiguration,
    pub upper: ExecutedConfiguration,
    pub velocity: ExecutedConfiguration,
    pub acceleration: ExecutedConfiguration,
}

impl JointLimits {
    /// The HSR-B's limits: positions as the IK uses them, velocities from the spec, accelerations
    /// from the spec (base x, y) or chosen (see the module doc).
    pub fn hsr() -> Self {
        let pos = whole_body_limits();
        let vel = whole_body_velocity_limits();
        let hand = &JOINTS[8];
        let mut lower = [0.0; EXECUTED_JOINT_COUNT];
        let mut upper = [0.0; EXECUTED_JOINT_COUNT];
        let mut velocity = [0.0; EXECUTED_JOINT_COUNT];
        let mut acceleration = [0.0; EXECUTED_JOINT_COUNT];
        for i in 0..8 {
            (lower[i], upper[i]) = pos[i];
            velocity[i] = vel[i];
            acceleration[i] = vel[i] / ARM_ACCELERATION_TIME_S;
        }
        acceleration[0] = BASE_LINEAR_ACCELERATION_M_S2;
        acceleration[1] = BASE_LINEAR_ACCELERATION_M_S2;
        acceleration[2] = BASE_ANGULAR_ACCELERATION_RAD_S2;
        lower[HAND_MOTOR] = hand.lower;
        upper[HAND_MOTOR] = hand.upper;
        velocity[HAND_MOTOR] = hand.velocity;
        acceleration[HAND_MOTOR] = hand.velocity / ARM_ACCELERATION_TIME_S;
        Self {
            lower,
            upper,
            velocity,
            acceleration,
        }
    }
}

/// Why a trajectory could not be timed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TimingError {
    #[error("waypoint {waypoint}: joint {joint} is not finite ({value})")]
    NonFinite {
        waypoint: usize,
        joint: &'static str,
        value: f64,
    },
    #[error("joint {joint}: velocity and acceleration limits must be positive and finite")]
    BadLimit { joint: &'static str },
}

/// Positions, velocities and accelerations of the executed joints at one instant.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    pub positions: ExecutedConfiguration,
    pub velocities: ExecutedConfiguration,
    pub accelerations: ExecutedConfiguration,
}

/// A timed, smooth trajectory of the executed joints: cubic Hermite segments between knots.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SmoothTrajectory {
    pub joint_names: Vec<String>,
    /// Time of each knot, s; the first is 0.
    pub knot_times_s: Vec<f64>,
    pub knot_positions: Vec<ExecutedConfiguration>,
    pub knot_velocities: Vec<ExecutedConfiguration>,
}

/// Polynomial coefficients `q(τ) = p + v τ + c τ² + d τ³` of one joint on one segment.
#[derive(Clone, Copy, Debug)]
struct Cubic {
    p: f64,
    v: f64,
    c: f64,
    d: f64,
}

impl Cubic {
    fn hermite(p0: f64, p1: f64, v0: f64, v1: f64, h: f64) -> Self {
        if h <= 0.0 {
            return Self {
                p: p0,
                v: 0.0,
                c: 0.0,
                d: 0.0,
            };
        }
        let slope = (p1 - p0) / h;
        Self {
            p: p0,
            v: v0,
            c: (3.0 * slope - 2.0 * v0 - v1) / h,
            d: (v0 + v1 - 2.0 * slope) / (h * h),
        }
    }

    fn eval(&self, tau: f64) -> (f64, f64, f64) {
        let (p, v, c, d) = (self.p, self.v, self.c, self.d);
        (
            p + tau * (v + tau * (c + tau * d)),
            v + tau * (2.0 * c + 3.0 * d * tau),
            2.0 * c + 6.0 * d * tau,
        )
    }

    /// Largest `|q̇|` and `|q̈|` on `[0, h]` (exact: q̈ is linear, q̇ quadratic).
    fn peaks(&self, h: f64) -> (f64, f64) {
        let v_end = self.v + h * (2.0 * self.c + 3.0 * self.d * h);
        let mut v_peak = self.v.abs().max(v_end.abs());
        if self.d != 0.0 {
            let tau = -self.c / (3.0 * self.d);
            if tau > 0.0 && tau < h {
                v_peak = v_peak.max((self.v - self.c * self.c / (3.0 * self.d)).abs());
            }
        }
        let a_peak = (2.0 * self.c)
            .abs()
            .max((2.0 * self.c + 6.0 * self.d * h).abs());
        (v_peak, a_peak)
    }
}

/// PCHIP knot velocities for the durations `h` (first and last knot at rest).
fn knot_velocities(q: &[ExecutedConfiguration], h: &[f64]) -> Vec<ExecutedConfiguration> {
    let n = q.len();
    let mut v = vec![[0.0; EXECUTED_JOINT_COUNT]; n];
    for k in 1..n.saturating_sub(1) {
        let (h0, h1) = (h[k - 1], h[k]);
        if h0 <= 0.0 || h1 <= 0.0 {
            continue;
        }
        for j in 0..EXECUTED_JOINT_COUNT {
            let d0 = (q[k][j] - q[k - 1][j]) / h0;
            let d1 = (q[k + 1][j] - q[k][j]) / h1;
            if d0 * d1 <= 0.0 {
                continue;
            }
            let w1 = 2.0 * h1 + h0;
            let w2 = h1 + 2.0 * h0;
            v[k][j] = (w1 + w2) / (w1 / d0 + w2 / d1);
        }
    }
    v
}

/// For each segment, the largest `max(|q̇|/v_max, sqrt(|q̈|/a_max))` over the joints.
fn segment_ratios(
    q: &[ExecutedConfiguration],
    v: &[ExecutedConfiguration],
    h: &[f64],
    limits: &JointLimits,
) -> Vec<f64> {
    h.iter()
        .enumerate()
        .map(|(k, &hk)| {
            (0..EXECUTED_JOINT_COUNT)
                .map(|j| {
                    let cubic = Cubic::hermite(q[k][j], q[k + 1][j], v[k][j], v[k + 1][j], hk);
                    let (vp, ap) = cubic.peaks(hk);
                    (vp / limits.velocity[j]).max((ap / limits.acceleration[j]).sqrt())
                })
                .fold(0.0, f64::max)
        })
        .collect()
}

/// Times `waypoints` (the executed joints) so that every joint stays within its velocity and
/// acceleration limits, starting and ending at rest (see the module doc for the method). Each
/// segment lasts at least `min_segment_s`.
pub fn time_parameterize_smooth(
    waypoints: &[ExecutedConfiguration],
    limits: &JointLimits,
    min_segment_s: f64,
) -> Result<SmoothTrajectory, TimingError> {
    let names = executed_joint_names();
    for ((name, v), a) in names.iter().zip(limits.velocity).zip(limits.acceleration) {
        if !(v.is_finite() && v > 0.0 && a.is_finite() && a > 0.0) {
            return Err(TimingError::BadLimit { joint: name });
        }
    }
    for (k, q) in waypoints.iter().enumerate() {
        if let Some(j) = q.iter().position(|x| !x.is_finite()) {
            return Err(TimingError::NonFinite {
                waypoint: k,
                joint: names[j],
                value: q[j],
            });
        }
    }
    let min_segment_s = min_segment_s.max(0.0);
    let mut h: Vec<f64> = waypoints
        .windows(2)
        .map(|w| {
            (0..EXECUTED_JOINT_COUNT)
                .map(|j| {
                    let d = (w[1][j] - w[0][j]).abs();
                    (d / limits.velocity[j]).max(2.0 * (d / limits.acceleration[j]).sqrt())
                })
                .fold(min_segment_s, f64::max)
        })
        .collect();
    // Segments with no motion at all (and no minimum) keep a tiny duration so times increase.
    for hk in &mut h {
        if *hk <= 0.0 {
            *hk = 1e-3;
        }
    }
    for _ in 0..MAX_ITERATIONS {
        let v = knot_velocities(waypoints, &h);
        let ratios = segment_ratios(waypoints, &v, &h, limits);
        if ratios.iter().all(|r| *r <= 1.0) {
            break;
        }
        for (hk, r) in h.iter_mut().zip(&ratios) {
            if *r > 1.0 {
                *hk *= r * (1.0 + 1e-6);
            }
        }
    }
    // Exact final scaling: durations × s divide velocities by s and accelerations by s².
    let v = knot_velocities(waypoints, &h);
    let worst = segment_ratios(waypoints, &v, &h, limits)
        .into_iter()
        .fold(0.0, f64::max);
    if worst > 1.0 {
        for hk in &mut h {
            *hk *= worst * (1.0 + 1e-9);
        }
    }
    let knot_velocities = knot_velocities(waypoints, &h);
    let mut knot_times_s = Vec::with_capacity(waypoints.len());
    let mut t = 0.0;
    for k in 0..waypoints.len() {
        if k > 0 {
            t += h[k - 1];
        }
        knot_times_s.push(t);
    }
    Ok(SmoothTrajectory {
        joint_names: names.iter().map(|s| s.to_string()).collect(),
        knot_times_s,
        knot_positions: waypoints.to_vec(),
        knot_velocities,
    })
}

impl SmoothTrajectory {
    /// Total duration, s.
    pub fn duration_s(&self) -> f64 {
        self.knot_times_s.last().copied().unwrap_or(0.0)
    }

    /// The state at `time_s` (clamped to the trajectory's span; at rest outside it). At a knot the
    /// acceleration is that of the segment starting there (of the last segment at the end).
    pub fn sample(&self, time_s: f64) -> JointState {
        let n = self.knot_times_s.len();
        let zero = [0.0; EXECUTED_JOINT_COUNT];
        if n == 0 {
            return JointState {
                positions: zero,
                velocities: zero,
                accelerations: zero,
            };
        }
        if n == 1 || time_s < 0.0 {
            return JointState {
                positions: self.knot_positions[0],
                velocities: zero,
                accelerations: zero,
            };
        }
        if time_s > self.duration_s() {
            return JointState {
                positions: self.knot_positions[n - 1],
                velocities: zero,
                accelerations: zero,
            };
        }
        // Segment k: knot_times_s[k] <= t < knot_times_s[k + 1] (the last segment includes its end).
        let k = self
            .knot_times_s
            .partition_point(|&tk| tk <= time_s)
            .saturating_sub(1)
            .min(n - 2);
        let h = self.knot_times_s[k + 1] - self.knot_times_s[k];
        let tau = (time_s - self.knot_times_s[k]).clamp(0.0, h.max(0.0));
        let mut s = JointState {
            positions: zero,
            velocities: zero,
            accelerations: zero,
        };
        for j in 0..EXECUTED_JOINT_COUNT {
            let c = Cubic::hermite(
                self.knot_positions[k][j],
                self.knot_positions[k + 1][j],
                self.knot_velocities[k][j],
                self.knot_velocities[k + 1][j],
                h,
            );
            let (p, v, a) = c.eval(tau);
            s.positions[j] = p;
            s.velocities[j] = v;
            s.accelerations[j] = a;
        }
        s
    }

    /// Largest `|q̇|` and `|q̈|` of each joint over the whole trajectory (exact, per segment).
    pub fn peaks(&self) -> (ExecutedConfiguration, ExecutedConfiguration) {
        let mut v_peak = [0.0; EXECUTED_JOINT_COUNT];
        let mut a_peak = [0.0; EXECUTED_JOINT_COUNT];
        for k in 0..self.knot_times_s.len().saturating_sub(1) {
            let h = self.knot_times_s[k + 1] - self.knot_times_s[k];
            for j in 0..EXECUTED_JOINT_COUNT {
                let c = Cubic::hermite(
                    self.knot_positions[k][j],
                    self.knot_positions[k + 1][j],
                    self.knot_velocities[k][j],
                    self.knot_velocities[k + 1][j],
                    h,
                );
                let (vp, ap) = c.peaks(h);
                v_peak[j] = f64::max(v_peak[j], vp);
                a_peak[j] = f64::max(a_peak[j], ap);
            }
        }
        (v_peak, a_peak)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn waypoints() -> Vec<ExecutedConfiguration> {
        vec![
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [0.1, 0.05, 0.2, 0.1, -0.8, 0.0, -0.5, 0.0, 1.2],
            [0.2, 0.1, 0.3, 0.15, -1.0, 0.1, -0.6, 0.2, 1.2],
            [0.2, 0.1, 0.3, 0.15, -1.0, 0.1, -0.6, 0.2, 0.0],
            [0.35, 0.1, 0.2, 0.2, -1.1, 0.2, -0.6, 0.4, 0.0],
        ]
    }

    #[test]
    fn limits_hold_exactly_and_the_base_keeps_moving_through_a_waypoint() {
        let limits = JointLimits::hsr();
        let tr = time_parameterize_smooth(&waypoints(), &limits, 0.1).expect("timed");
        let (v, a) = tr.peaks();
        for j in 0..EXECUTED_JOINT_COUNT {
            assert!(
                v[j] <= limits.velocity[j] * (1.0 + 1e-9),
                "joint {j}: {v:?}"
            );
            assert!(
                a[j] <= limits.acceleration[j] * (1.0 + 1e-9),
                "joint {j}: {a:?}"
            );
        }
        // Base x moves forward on both sides of knot 1: it passes it with speed.
        assert!(tr.knot_velocities[1][0] > 0.0);
        // The gripper holds while the arm closes it: the arm is at rest at knots 2 and 3.
        assert!(tr.knot_velocities[2][..8].iter().all(|v| *v == 0.0));
        assert!(tr.knot_velocities[3][..8].iter().all(|v| *v == 0.0));
        // Some joint is at its limit somewhere (the search does not leave time on the table).
        assert!(
            (0..EXECUTED_JOINT_COUNT)
                .any(|j| v[j] > 0.99 * limits.velocity[j] || a[j] > 0.99 * limits.acceleration[j]),
            "{v:?} {a:?}"
        );
        // Positions pass through the knots; the ends are at rest.
        for (t, q) in tr.knot_times_s.iter().zip(&tr.knot_positions) {
            let s = tr.sample(*t);
            for (p, q) in s.positions.iter().zip(q) {
                assert!((p - q).abs() < 1e-9);
            }
        }
        assert!(tr.sample(0.0).velocities.iter().all(|v| *v == 0.0));
        assert!(tr
            .sample(tr.duration_s())
            .velocities
            .iter()
            .all(|v| v.abs() < 1e-12));
    }

    #[test]
    fn non_finite_waypoints_are_errors_not_clamped() {
        let mut w = waypoints();
        w[2][4] = f64::NAN;
        let e = time_parameterize_smooth(&w, &JointLimits::hsr(), 0.1).unwrap_err();
        assert!(matches!(
            e,
            TimingError::NonFinite {
                waypoint: 2,
                joint: "arm_flex_joint",
                ..
            }
        ));
    }
}
