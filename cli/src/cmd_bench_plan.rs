//! `lilac bench plan`: time parameterisation of the executed plan (approach, grasp, gripper, steps,
//! release) of random 8-step hand trajectories, and the whole planning (IK included) for context.
//! The problems are seeded (`--seed`), so every figure but the timings repeats exactly.

use std::time::Instant;

use lilac_core::format::EePose;
use lilac_core::hsr::execution::MIN_SEGMENT_S;
use lilac_core::hsr::kinematics::whole_body_limits;
use lilac_core::hsr::smooth::{time_parameterize_smooth, ExecutedConfiguration, JointLimits};
use lilac_core::hsr::{ik, plan_from_camera_trajectory, pose_from_isometry};
use lilac_core::hsr::{HsrConfiguration, HsrFk, IkConfig};
use lilac_core::rng::Rng;
use lilac_core::stats;

/// Arguments of `lilac bench plan`.
#[derive(clap::Args)]
pub struct BenchPlanArgs {
    /// Number of random plans.
    #[arg(long, default_value_t = 200)]
    plans: usize,
    /// Hand poses (steps) per plan.
    #[arg(long, default_value_t = 8)]
    steps: usize,
    /// Timings of the time parameterisation per plan (the median is kept).
    #[arg(long, default_value_t = 20)]
    repeats: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(serde::Serialize)]
struct PlanFigures {
    plans: usize,
    steps: usize,
    waypoints_per_plan: f64,
    timing_p50_ms: f64,
    timing_p95_ms: f64,
    timing_max_ms: f64,
    /// The whole plan: pre-grasp and step IK, issues and timing.
    plan_mean_ms: f64,
    executable_percent: f64,
    mean_duration_s: f64,
    /// Largest |q̇|/v_max and |q̈|/a_max of any joint in any plan (≤ 1 means within limits).
    worst_velocity_ratio: f64,
    worst_acceleration_ratio: f64,
}

/// Camera-frame hand poses of a random walk of in-limit arm configurations with a moving base.
fn random_hand_trajectory(rng: &mut Rng, start: &HsrConfiguration, steps: usize) -> Vec<EePose> {
    let lim = whole_body_limits();
    let cam = HsrFk::new(start).odom_from_camera();
    let mut q = [
        rng.range(0.2, 0.4),
        rng.range(-0.1, 0.1),
        rng.range(-0.3, 0.3),
        rng.range(0.1, 0.5),
        rng.range(-2.0, -1.0),
        rng.range(-0.5, 0.5),
        rng.range(-1.0, 0.0),
        rng.range(-1.0, 1.0),
    ];
    (0..steps)
        .map(|_| {
            let pose = pose_from_isometry(&(cam.inverse() * ik::forward(&q)));
            q[0] += rng.range(0.0, 0.05);
            q[1] += rng.range(-0.02, 0.02);
            q[2] += rng.range(-0.05, 0.05);
            for (i, step) in [(3, 0.03), (4, 0.1), (5, 0.1), (6, 0.1), (7, 0.2)] {
                q[i] = (q[i] + rng.range(-step, step)).clamp(lim[i].0 + 0.05, lim[i].1 - 0.05);
            }
            pose
        })
        .collect()
}

pub fn run(a: BenchPlanArgs) -> anyhow::Result<()> {
    let mut rng = Rng::new(a.seed);
    let start = HsrConfiguration {
        head_tilt: -0.6,
        ..Default::default()
    };
    let limits = JointLimits::hsr();
    let ik_cfg = IkConfig::default();
    let (mut timing_ms, mut plan_ms) = (Vec::new(), Vec::new());
    let (mut executable, mut waypoints, mut duration_s) = (0usize, 0usize, 0.0);
    let (mut worst_v, mut worst_a) = (0.0f64, 0.0f64);
    for _ in 0..a.plans {
        let poses = random_hand_trajectory(&mut rng, &start, a.steps);
        let t0 = Instant::now();
        let plan = plan_from_camera_trajectory(&poses, &start, &ik_cfg);
        plan_ms.push(t0.elapsed().as_secs_f64() * 1000.0);
        let ex = &plan.execution;
        executable += usize::from(ex.executable());
        waypoints += ex.waypoints.len();
        duration_s += ex.trajectory.duration_s();
        let (v, acc) = ex.trajectory.peaks();
        for j in 0..v.len() {
            worst_v = worst_v.max(v[j] / limits.velocity[j]);
            worst_a = worst_a.max(acc[j] / limits.acceleration[j]);
        }
        let knots: Vec<ExecutedConfiguration> = ex.waypoints.iter().map(|w| w.positions).collect();
        let mut runs = Vec::with_capacity(a.repeats.max(1));
        for _ in 0..a.repeats.max(1) {
            let t0 = Instant::now();
            let timed = time_parameterize_smooth(&knots, &limits, MIN_SEGMENT_S)?;
            runs.push(t0.elapsed().as_secs_f64() * 1000.0);
            std::hint::black_box(timed);
        }
        stats::sort(&mut runs);
        timing_ms.push(stats::percentile_nearest_rank_sorted(&runs, 0.5));
    }
    stats::sort(&mut timing_ms);
    let n = a.plans.max(1) as f64;
    let f = PlanFigures {
        plans: a.plans,
        steps: a.steps,
        waypoints_per_plan: waypoints as f64 / n,
        timing_p50_ms: stats::percentile_nearest_rank_sorted(&timing_ms, 0.5),
        timing_p95_ms: stats::percentile_nearest_rank_sorted(&timing_ms, 0.95),
        timing_max_ms: stats::percentile_nearest_rank_sorted(&timing_ms, 1.0),
        plan_mean_ms: stats::mean_or_zero(&plan_ms),
        executable_percent: 100.0 * executable as f64 / n,
        mean_duration_s: duration_s / n,
        worst_velocity_ratio: worst_v,
        worst_acceleration_ratio: worst_a,
    };
    if a.json {
        let out = serde_json::json!({ "seed": a.seed, "plan": f });
        println!("{}", serde_json::to_string(&out)?);
        return Ok(());
    }
    println!(
        "bench plan: {} random {}-step hand trajectories -> executed plans of {:.1} waypoints (start, pre-grasp, grasp, close gripper, steps, release)",
        f.plans, f.steps, f.waypoints_per_plan
    );
    println!(
        "  time parameterisation p50 {:.4} ms, p95 {:.4} ms, max {:.4} ms (goal <= 1 ms); whole plan with IK {:.3} ms mean",
        f.timing_p50_ms, f.timing_p95_ms, f.timing_max_ms, f.plan_mean_ms
    );
    println!(
        "  executable {:.1} %, mean duration {:.2} s; worst |v|/v_max {:.4}, |a|/a_max {:.4} (<= 1: within limits)",
        f.executable_percent, f.mean_duration_s, f.worst_velocity_ratio, f.worst_acceleration_ratio
    );
    Ok(())
}
