//! `lilac bench ik`: whole-body IK success rate and time per solve on random reachable goals, and
//! the rigid fit's accuracy on synthetic correspondences. The problems are seeded (`--seed`), so every
//! figure but the timings repeats exactly.

use std::time::Instant;

use lilac_core::detok::rigid::{fit_step, RigidConfig};
use lilac_core::hsr::ik::{self, IkConfig};
use lilac_core::hsr::kinematics::whole_body_limits;
use lilac_core::nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use lilac_core::rng::Rng;
use lilac_core::stats;

/// Arguments of `lilac bench ik`.
#[derive(clap::Args)]
pub struct BenchIkArgs {
    /// Number of random reachable goals.
    #[arg(long, default_value_t = 1000)]
    poses: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Number of synthetic rigid-fit problems.
    #[arg(long, default_value_t = 300)]
    rigid_trials: usize,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// A random whole-body configuration: base within ±1 m and any heading, arm joints within limits.
fn random_whole_body(rng: &mut Rng) -> [f64; 8] {
    let lim = whole_body_limits();
    let mut q = [0.0; 8];
    q[0] = rng.range(-1.0, 1.0);
    q[1] = rng.range(-1.0, 1.0);
    q[2] = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
    for i in 3..8 {
        q[i] = rng.range(lim[i].0, lim[i].1);
    }
    q
}

/// The IK half of the benchmark.
#[derive(serde::Serialize)]
struct IkFigures {
    goals: usize,
    solved: usize,
    success_percent: f64,
    mean_ms: f64,
    p95_ms: f64,
    max_ms: f64,
    iterations_per_solve: f64,
    /// Worst hand_palm error of the solved goals.
    worst_translation_mm: f64,
    worst_rotation_deg: f64,
}

/// The rigid-fit half of the benchmark (errors at the object's centre; nearest-rank percentiles).
#[derive(serde::Serialize)]
struct RigidFigures {
    problems: usize,
    failures: usize,
    p50_centre_error_mm: f64,
    p95_centre_error_mm: f64,
    p50_rotation_error_deg: f64,
    p95_rotation_error_deg: f64,
    mean_ms_per_fit: f64,
    first_failure: Option<String>,
}

fn bench_solver(a: &BenchIkArgs, rng: &mut Rng) -> IkFigures {
    let cfg = IkConfig::default();
    let mut times_ms = Vec::with_capacity(a.poses);
    let mut ok = 0usize;
    let mut iters = 0usize;
    let (mut max_pe, mut max_re) = (0.0f64, 0.0f64);
    for _ in 0..a.poses {
        let target = random_whole_body(rng);
        let goal = ik::forward(&target);
        // A different start: another random configuration, its base within 0.5 m of the target's.
        let mut reference = random_whole_body(rng);
        reference[0] = target[0] + rng.range(-0.5, 0.5);
        reference[1] = target[1] + rng.range(-0.5, 0.5);
        let t0 = Instant::now();
        let s = ik::solve(&goal, &reference, &cfg);
        times_ms.push(t0.elapsed().as_secs_f64() * 1000.0);
        iters += s.iterations;
        if s.reachable() {
            ok += 1;
            let back = ik::forward(&s.q);
            max_pe = max_pe.max((back.translation.vector - goal.translation.vector).norm());
            max_re = max_re.max(back.rotation.angle_to(&goal.rotation));
        }
    }
    let mean_ms = stats::mean_or_zero(&times_ms);
    stats::sort(&mut times_ms);
    IkFigures {
        goals: a.poses,
        solved: ok,
        success_percent: 100.0 * ok as f64 / a.poses.max(1) as f64,
        mean_ms,
        p95_ms: stats::percentile_nearest_rank_sorted(&times_ms, 0.95),
        max_ms: stats::percentile_nearest_rank_sorted(&times_ms, 1.0),
        iterations_per_solve: iters as f64 / a.poses.max(1) as f64,
        worst_translation_mm: max_pe * 1000.0,
        worst_rotation_deg: max_re.to_degrees(),
    }
}

/// Rigid fit on synthetic correspondences: 48 points of a 12 cm object at 0.5–0.9 m, motion up to
/// ±5 cm / ±15°, 0.5 px noise, 30 % outliers.
fn bench_rigid_fit(a: &BenchIkArgs, rng: &mut Rng) -> RigidFigures {
    let cam = lilac_core::PinholeCamera::centred(256, 256, 221.7);
    let rcfg = RigidConfig::default();
    let (mut et, mut er, mut tm) = (Vec::new(), Vec::new(), Vec::new());
    let mut fails = 0;
    let mut first_failure = None;
    for _ in 0..a.rigid_trials {
        let z = rng.range(0.5, 0.9);
        let centre = Vector3::new(rng.range(-0.1, 0.1), rng.range(-0.1, 0.1), z);
        let x0: Vec<Vector3<f64>> = (0..48)
            .map(|_| {
                centre
                    + Vector3::new(
                        rng.range(-0.06, 0.06),
                        rng.range(-0.06, 0.06),
                        rng.range(-0.04, 0.04),
                    )
            })
            .collect();
        let axis = Vector3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
        let rot = UnitQuaternion::from_scaled_axis(axis * rng.range(-15f64, 15.0).to_radians());
        let shift = Vector3::new(
            rng.range(-0.05, 0.05),
            rng.range(-0.05, 0.05),
            rng.range(-0.05, 0.05),
        );
        // Rotate about the object's centre, then shift.
        let truth = Isometry3::from_parts(Translation3::from(centre + shift), rot)
            * Isometry3::from_parts(Translation3::from(-centre), UnitQuaternion::identity());
        let obs: Vec<[f64; 2]> = x0
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let q = truth * Point3::from(*p);
                match cam.project([q.x, q.y, q.z]) {
                    Some(u) if i % 10 >= 3 => {
                        [u[0] + 0.5 * rng.normal(), u[1] + 0.5 * rng.normal()]
                    }
                    _ => [rng.range(0.0, 255.0), rng.range(0.0, 255.0)],
                }
            })
            .collect();
        let pts: Vec<Option<[f64; 3]>> = x0.iter().map(|p| Some([p.x, p.y, p.z])).collect();
        let t0 = Instant::now();
        match fit_step(
            &cam,
            &pts,
            &obs,
            None,
            &Isometry3::identity(),
            &rcfg,
            1,
            rng,
        ) {
            Ok(f) => {
                tm.push(t0.elapsed().as_secs_f64() * 1000.0);
                // Error at the object's centre (what a grasp there would feel) and in rotation.
                let c_est = f.motion * Point3::from(centre);
                let c_true = truth * Point3::from(centre);
                et.push((c_est - c_true).norm() * 1000.0);
                er.push(f.motion.rotation.angle_to(&truth.rotation).to_degrees());
            }
            Err(e) => {
                fails += 1;
                first_failure.get_or_insert(e.to_string());
            }
        }
    }
    stats::sort(&mut et);
    stats::sort(&mut er);
    RigidFigures {
        problems: a.rigid_trials,
        failures: fails,
        p50_centre_error_mm: stats::percentile_nearest_rank_sorted(&et, 0.5),
        p95_centre_error_mm: stats::percentile_nearest_rank_sorted(&et, 0.95),
        p50_rotation_error_deg: stats::percentile_nearest_rank_sorted(&er, 0.5),
        p95_rotation_error_deg: stats::percentile_nearest_rank_sorted(&er, 0.95),
        mean_ms_per_fit: stats::mean_or_zero(&tm),
        first_failure,
    }
}

/// `lilac bench ik`: whole-body IK success and time per solve; rigid-fit accuracy.
pub fn run(a: BenchIkArgs) -> anyhow::Result<()> {
    let mut rng = Rng::new(a.seed);
    let ik_figures = bench_solver(&a, &mut rng);
    let rigid = bench_rigid_fit(&a, &mut rng);
    if a.json {
        let out = serde_json::json!({ "seed": a.seed, "ik": ik_figures, "rigid_fit": rigid });
        println!("{}", serde_json::to_string(&out)?);
        return Ok(());
    }
    let f = &ik_figures;
    println!("bench ik: {} random reachable hand_palm goals (FK of random in-limit configurations), solved from a different start", f.goals);
    println!(
        "  success {:.1} % ({}/{})  time per solve mean {:.3} ms, p95 {:.3} ms, max {:.3} ms  (goals >= 99 %, <= 0.5 ms); {:.1} iterations per solve",
        f.success_percent, f.solved, f.goals, f.mean_ms, f.p95_ms, f.max_ms, f.iterations_per_solve
    );
    println!(
        "  worst error of the solved: {:.3} mm, {:.4}°",
        f.worst_translation_mm, f.worst_rotation_deg
    );
    println!(
        "bench rigid fit: {} problems (48 points, 0.5 px noise, 30 % outliers): median error at the object centre {:.2} mm (p95 {:.2}), rotation {:.3}° (p95 {:.3}), {:.3} ms per fit, {} failures",
        rigid.problems,
        rigid.p50_centre_error_mm,
        rigid.p95_centre_error_mm,
        rigid.p50_rotation_error_deg,
        rigid.p95_rotation_error_deg,
        rigid.mean_ms_per_fit,
        rigid.failures
    );
    if let Some(e) = &rigid.first_failure {
        println!("  first failure: {e}");
    }
    Ok(())
}
