//! Whole-body inverse kinematics for `hand_palm_link`, as Toyota's stack poses it.
//!
//! Eight degrees of freedom `q = [x, y, yaw, arm_lift, arm_flex, arm_roll, wrist_flex, wrist_roll]`; the
//! goal is `odom_from_hand_palm`. Among the configurations reaching the goal it picks the one minimising
//! `‖W (q_ref − q)‖²` (base weights 3.0 linear, 1.0 rotational, arm joints 1.0), with a penalty of
//! coefficient 1000 on joint-limit violations. Each iteration is one sequential-quadratic step:
//! `d = r + M⁻¹Jᵀ (J M⁻¹ Jᵀ + λI)⁻¹ (e − J r)` with `M = WᵀW` (+ penalty), `r = q_ref − q`, `e` the 6-D
//! pose error, so the pose constraint is met exactly and the null space moves toward `q_ref`.
//! If the start from `q_ref` fails, seeds over base yaw and arm_flex are tried (Toyota's analytic solver
//! searches the same two).

use nalgebra::{Isometry3, Matrix6, SMatrix, SVector, UnitQuaternion, Vector3, Vector6};

use super::kinematics::{hand_chain, whole_body_limits, WHOLE_BODY_JOINTS};

/// Solver settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkConfig {
    /// `W`: per-joint weights of `‖W (q_ref − q)‖²`.
    pub weights: [f64; 8],
    /// Coefficient of the squared joint-limit violation.
    pub limit_penalty: f64,
    pub max_iterations: usize,
    pub position_tolerance_m: f64,
    pub rotation_tolerance_rad: f64,
    /// Levenberg damping of `J M⁻¹ Jᵀ`.
    pub damping: f64,
    /// Largest change of one joint in one iteration (m or rad).
    pub max_step: f64,
    /// Slack allowed beyond a limit before a solution counts as violating it.
    pub limit_tolerance: f64,
    /// Try yaw / arm_flex seeds when the start from the reference fails.
    pub use_seeds: bool,
}

impl Default for IkConfig {
    fn default() -> Self {
        Self {
            weights: [3.0, 3.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
            limit_penalty: 1000.0,
            max_iterations: 60,
            position_tolerance_m: 1e-4,
            rotation_tolerance_rad: 1e-3,
            damping: 1e-9,
            max_step: 0.6,
            limit_tolerance: 1e-4,
            use_seeds: true,
        }
    }
}

/// The result of one solve (always returned; check [`IkSolution::reachable`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkSolution {
    /// `[x, y, yaw, arm_lift, arm_flex, arm_roll, wrist_flex, wrist_roll]`.
    pub q: [f64; 8],
    pub position_error_m: f64,
    pub rotation_error_rad: f64,
    /// Iterations over all tried starts.
    pub iterations: usize,
    /// The pose goal is met within tolerance.
    pub converged: bool,
    /// Joints at (within 1e-3 of) or beyond a limit.
    pub limit_hits: [bool; 8],
    /// Joints beyond a limit by more than the tolerance.
    pub limit_violations: [bool; 8],
    /// `‖W (q_ref − q)‖²`.
    pub cost: f64,
}

impl IkSolution {
    /// Goal met and every joint inside its limits.
    pub fn reachable(&self) -> bool {
        self.converged && !self.limit_violations.iter().any(|v| *v)
    }

    /// Names of the joints at a limit.
    pub fn limit_hit_names(&self) -> Vec<&'static str> {
        WHOLE_BODY_JOINTS
            .iter()
            .zip(self.limit_hits)
            .filter(|(_, h)| *h)
            .map(|(n, _)| *n)
            .collect()
    }
}

fn wrap_angle(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let mut r = (a + std::f64::consts::PI) % t;
    if r < 0.0 {
        r += t;
    }
    r - std::f64::consts::PI
}

/// 6-D error `[position; rotation vector]` from the current hand pose to the goal, in `odom`.
fn pose_error(goal: &Isometry3<f64>, current: &Isometry3<f64>) -> Vector6<f64> {
    let ep = goal.translation.vector - current.translation.vector;
    let er = (goal.rotation * current.rotation.inverse()).scaled_axis();
    Vector6::new(ep.x, ep.y, ep.z, er.x, er.y, er.z)
}

/// Geometric Jacobian (6 × 8, linear rows first) of the hand pose in `odom`.
fn jacobian(q: &[f64; 8]) -> (SMatrix<f64, 6, 8>, Isometry3<f64>) {
    let chain = hand_chain(q);
    let p = chain.odom_from_hand.translation.vector;
    let mut j = SMatrix::<f64, 6, 8>::zeros();
    j[(0, 0)] = 1.0;
    j[(1, 1)] = 1.0;
    let z = Vector3::z();
    let base_o = chain.base.translation.vector;
    let lin = z.cross(&(p - base_o));
    j.fixed_view_mut::<3, 1>(0, 2).copy_from(&lin);
    j.fixed_view_mut::<3, 1>(3, 2).copy_from(&z);
    for k in 0..5 {
        let frame = &chain.joint_frames[k];
        let a = frame.rotation * chain.joint_axes[k];
        if k == 0 {
            // arm_lift is prismatic.
            j.fixed_view_mut::<3, 1>(0, 3).copy_from(&a);
        } else {
            let o = frame.translation.vector;
            j.fixed_view_mut::<3, 1>(0, 3 + k)
                .copy_from(&a.cross(&(p - o)));
            j.fixed_view_mut::<3, 1>(3, 3 + k).copy_from(&a);
        }
    }
    (j, chain.odom_from_hand)
}

fn limit_flags(q: &[f64; 8], tol: f64) -> ([bool; 8], [bool; 8]) {
    let lim = whole_body_limits();
    let mut hits = [false; 8];
    let mut viol = [false; 8];
    for i in 0..8 {
        let (lo, hi) = lim[i];
        hits[i] = q[i] <= lo + 1e-3 || q[i] >= hi - 1e-3;
        viol[i] = q[i] < lo - tol || q[i] > hi + tol;
    }
    (hits, viol)
}

fn cost(q: &[f64; 8], reference: &[f64; 8], w: &[f64; 8]) -> f64 {
    (0..8)
        .map(|i| {
            let d = if i == 2 {
                wrap_angle(reference[i] - q[i])
            } else {
                reference[i] - q[i]
            };
            (w[i] * d).powi(2)
        })
        .sum()
}

/// One local solve from `start`, pulling toward `reference`.
fn solve_from(
    goal: &Isometry3<f64>,
    reference: &[f64; 8],
    start: &[f64; 8],
    cfg: &IkConfig,
) -> IkSolution {
    solve_pulled(goal, reference, start, cfg, true)
}

/// A seeded solve: first reach the goal with minimal steps from `start` (no pull toward the
/// reference, which may lie in another branch), then let the pull optimise from there.
fn solve_seeded(
    goal: &Isometry3<f64>,
    reference: &[f64; 8],
    start: &[f64; 8],
    cfg: &IkConfig,
) -> IkSolution {
    let free = solve_pulled(goal, reference, start, cfg, false);
    if !free.reachable() {
        return free;
    }
    let mut pulled = solve_pulled(goal, reference, &free.q, cfg, true);
    pulled.iterations += free.iterations;
    if pulled.reachable() && pulled.cost <= free.cost {
        pulled
    } else {
        IkSolution {
            iterations: pulled.iterations,
            ..free
        }
    }
}

fn solve_pulled(
    goal: &Isometry3<f64>,
    reference: &[f64; 8],
    start: &[f64; 8],
    cfg: &IkConfig,
    pull: bool,
) -> IkSolution {
    let soft = solve_phase(goal, reference, start, cfg, cfg.limit_penalty, pull);
    if !soft.converged || !soft.limit_violations.iter().any(|v| *v) {
        return soft;
    }
    // The soft penalty leaves small violations where the pull toward q_ref fights a limit: clamp and
    // polish with the violated joints held at their limits (a hard active set).
    let lim = whole_body_limits();
    let mut clamped = soft.q;
    for i in 0..8 {
        clamped[i] = clamped[i].clamp(lim[i].0, lim[i].1);
    }
    let mut hard = solve_phase(goal, reference, &clamped, cfg, HARD_PENALTY, pull);
    hard.iterations += soft.iterations;
    hard.cost = cost(&hard.q, reference, &cfg.weights);
    hard
}

/// Penalty that effectively fixes a joint at its limit.
const HARD_PENALTY: f64 = 1e9;

fn solve_phase(
    goal: &Isometry3<f64>,
    reference: &[f64; 8],
    start: &[f64; 8],
    cfg: &IkConfig,
    penalty: f64,
    pull: bool,
) -> IkSolution {
    let lim = whole_body_limits();
    let mut q = *start;
    let mut iterations = 0;
    let mut converged = false;
    let mut err = Vector6::zeros();
    for it in 0..cfg.max_iterations {
        iterations = it + 1;
        let (j, hand) = jacobian(&q);
        err = pose_error(goal, &hand);
        if it == cfg.max_iterations / 2 && err.fixed_rows::<3>(0).norm() > 0.05 {
            break; // hopeless from here: leave it to another start
        }
        let pose_ok = err.fixed_rows::<3>(0).norm() < cfg.position_tolerance_m
            && err.fixed_rows::<3>(3).norm() < cfg.rotation_tolerance_rad;

        // r = q_ref − q (yaw wrapped), M = W², with penalty rows for joints at or beyond a limit.
        let mut r = SVector::<f64, 8>::zeros();
        let mut m = SVector::<f64, 8>::zeros();
        for i in 0..8 {
            r[i] = if !pull {
                0.0
            } else if i == 2 {
                wrap_angle(reference[i] - q[i])
            } else {
                reference[i] - q[i]
            };
            m[i] = cfg.weights[i] * cfg.weights[i];
        }
        let mut d = SVector::<f64, 8>::zeros();
        let mut active = [false; 8];
        for _pass in 0..3 {
            let mut mm = m;
            let mut rr = r;
            for i in 0..8 {
                if active[i] {
                    let (lo, hi) = lim[i];
                    let target = if q[i] + d[i] < lo || q[i] < lo {
                        lo - q[i]
                    } else {
                        hi - q[i]
                    };
                    mm[i] = m[i] + penalty;
                    rr[i] = (m[i] * r[i] + penalty * target) / mm[i];
                }
            }
            let minv = mm.map(|v| 1.0 / v);
            // J M⁻¹ (6 × 8)
            let mut jm = j;
            for c in 0..8 {
                let s = minv[c];
                for row in 0..6 {
                    jm[(row, c)] *= s;
                }
            }
            let a: Matrix6<f64> = jm * j.transpose() + Matrix6::identity() * cfg.damping;
            let rhs = err - j * rr;
            let Some(y) = a.cholesky().map(|c| c.solve(&rhs)) else {
                break;
            };
            d = rr + jm.transpose() * y;
            let mut changed = false;
            for i in 0..8 {
                let (lo, hi) = lim[i];
                let next = q[i] + d[i];
                if !active[i] && (next < lo || next > hi) {
                    active[i] = true;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        let step = d.amax();
        if step > cfg.max_step {
            d *= cfg.max_step / step;
        }
        if pose_ok && step < 1e-5 {
            converged = true;
            break;
        }
        for i in 0..8 {
            q[i] += d[i];
        }
        q[2] = wrap_angle(q[2]);
        if it + 1 == cfg.max_iterations {
            let hand = hand_chain(&q).odom_from_hand;
            err = pose_error(goal, &hand);
            converged = err.fixed_rows::<3>(0).norm() < cfg.position_tolerance_m
                && err.fixed_rows::<3>(3).norm() < cfg.rotation_tolerance_rad;
        }
    }
    if !converged {
        let hand = hand_chain(&q).odom_from_hand;
        err = pose_error(goal, &hand);
        converged = err.fixed_rows::<3>(0).norm() < cfg.position_tolerance_m
            && err.fixed_rows::<3>(3).norm() < cfg.rotation_tolerance_rad;
    }
    let (limit_hits, limit_violations) = limit_flags(&q, cfg.limit_tolerance);
    IkSolution {
        q,
        position_error_m: err.fixed_rows::<3>(0).norm(),
        rotation_error_rad: err.fixed_rows::<3>(3).norm(),
        iterations,
        converged,
        limit_hits,
        limit_violations,
        cost: cost(&q, reference, &cfg.weights),
    }
}

/// Random restarts tried after the structured seeds.
const RANDOM_SEEDS: usize = 12;

/// Solves for `goal` = `odom_from_hand_palm`, starting from and pulling toward `reference`.
pub fn solve(goal: &Isometry3<f64>, reference: &[f64; 8], cfg: &IkConfig) -> IkSolution {
    let first = solve_from(goal, reference, reference, cfg);
    if first.reachable() || !cfg.use_seeds {
        return first;
    }
    let mut best = first;
    let mut total = first.iterations;
    // Seeds: base yaw offsets (facing the goal or turned) × arm_flex presets, from the reference.
    let to_goal = goal.translation.vector - Vector3::new(reference[0], reference[1], 0.0);
    let facing = to_goal.y.atan2(to_goal.x);
    let yaws = [
        reference[2],
        facing,
        facing + std::f64::consts::FRAC_PI_2,
        facing - std::f64::consts::FRAC_PI_2,
        facing + std::f64::consts::PI,
    ];
    let flexes = [-0.3, -1.2, -2.2];
    let mut starts: Vec<[f64; 8]> = Vec::with_capacity(yaws.len() * flexes.len() + RANDOM_SEEDS);
    for &yaw in &yaws {
        for &flex in &flexes {
            let mut start = *reference;
            start[2] = wrap_angle(yaw);
            start[3] = 0.35;
            start[4] = flex;
            start[5] = 0.0;
            start[6] = -0.5;
            starts.push(start);
        }
    }
    // Then a few deterministic random arm configurations.
    let lim = whole_body_limits();
    let mut rng = crate::rng::Rng::new(0x1C5EED);
    for _ in 0..RANDOM_SEEDS {
        let mut start = *reference;
        start[2] = wrap_angle(facing + rng.range(-std::f64::consts::PI, std::f64::consts::PI));
        for i in 3..8 {
            start[i] = rng.range(lim[i].0, lim[i].1);
        }
        starts.push(start);
    }
    for start in &starts {
        let s = solve_seeded(goal, reference, start, cfg);
        total += s.iterations;
        let better = match (s.reachable(), best.reachable()) {
            (true, false) => true,
            (true, true) => s.cost < best.cost,
            (false, false) => {
                s.position_error_m + 0.1 * s.rotation_error_rad
                    < best.position_error_m + 0.1 * best.rotation_error_rad
            }
            (false, true) => false,
        };
        if better {
            best = s;
        }
        if best.reachable() {
            break;
        }
    }
    best.iterations = total;
    best
}

/// `odom_from_hand_palm` of a whole-body configuration.
pub fn forward(q: &[f64; 8]) -> Isometry3<f64> {
    hand_chain(q).odom_from_hand
}

/// A hand orientation whose approach axis (+z of `hand_palm_link`) points along `approach` and whose
/// +x lies as close as possible to `hint_x` (both in the same frame).
pub fn orientation_from_approach(
    approach: &Vector3<f64>,
    hint_x: &Vector3<f64>,
) -> Option<UnitQuaternion<f64>> {
    let z = approach.try_normalize(1e-9)?;
    let x = (hint_x - z * z.dot(hint_x)).try_normalize(1e-9)?;
    let y = z.cross(&x);
    let m = nalgebra::Matrix3::from_columns(&[x, y, z]);
    Some(UnitQuaternion::from_rotation_matrix(
        &nalgebra::Rotation3::from_matrix_unchecked(m),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn random_config(rng: &mut Rng) -> [f64; 8] {
        let lim = whole_body_limits();
        let mut q = [0.0; 8];
        q[0] = rng.range(-1.0, 1.0);
        q[1] = rng.range(-1.0, 1.0);
        q[2] = rng.range(-3.1, 3.1);
        for i in 3..8 {
            q[i] = rng.range(lim[i].0, lim[i].1);
        }
        q
    }

    #[test]
    fn round_trip_from_a_different_start() {
        let mut rng = Rng::new(3);
        let cfg = IkConfig::default();
        let mut ok = 0;
        for _ in 0..200 {
            let target = random_config(&mut rng);
            let goal = forward(&target);
            let mut reference = random_config(&mut rng);
            reference[0] = target[0] + rng.range(-0.3, 0.3);
            reference[1] = target[1] + rng.range(-0.3, 0.3);
            let s = solve(&goal, &reference, &cfg);
            if s.reachable() {
                let back = forward(&s.q);
                assert!((back.translation.vector - goal.translation.vector).norm() < 2e-4);
                assert!(back.rotation.angle_to(&goal.rotation) < 2e-3);
                ok += 1;
            }
        }
        assert!(ok >= 196, "only {ok}/200 solved");
    }

    #[test]
    fn prefers_the_arm_over_the_base_near_the_reference() {
        // A goal 5 cm above the zero-pose hand: lifting the arm is free of base cost.
        let reference = [0.0; 8];
        let mut goal = forward(&reference);
        goal.translation.vector.z += 0.05;
        let s = solve(&goal, &reference, &IkConfig::default());
        assert!(s.reachable());
        assert!((s.q[3] - 0.05).abs() < 1e-3, "{:?}", s.q);
        assert!(s.q[0].abs() < 1e-3 && s.q[1].abs() < 1e-3);
    }

    #[test]
    fn unreachable_goal_is_flagged() {
        let reference = [0.0; 8];
        let mut goal = forward(&reference);
        goal.translation.vector.z = 3.0; // far above the lift's reach
        let s = solve(&goal, &reference, &IkConfig::default());
        assert!(!s.reachable());
        // Either the pose is missed or a joint had to leave its limits.
        assert!(
            s.position_error_m > 0.5 || s.limit_violations.iter().any(|v| *v),
            "{s:?}"
        );
    }
}
