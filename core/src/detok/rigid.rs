//! Rigid motion of the tracked object from 2D tracks and step-0 3D points (Track2Act's first stage).
//!
//! For each step t the camera-frame motion `T_t` (`X_t = T_t X_0`) minimises
//! `Σ ‖π(K T_t X_0) − u_t‖²` over the visible points. Robustness and initialisation:
//! - candidates: `T_{t−1}`, identity, a small-motion linear solve around `T_{t−1}` (the projection
//!   constraints linearised in `(ω, v)`, iterated), and a normalised DLT when ≥ 6 points are usable;
//! - RANSAC (MSAC score) over minimal samples of 4 points, each solved with the small-motion linear step
//!   from the best candidate;
//! - Levenberg–Marquardt on SE(3) (left perturbation `exp(ξ) T`) over the inliers, inliers re-selected
//!   and refined once more.

use nalgebra::{
    DMatrix, Isometry3, Matrix3, Matrix6, Point3, Rotation3, SMatrix, SVector, Translation3,
    UnitQuaternion, Vector2, Vector3, Vector6,
};

use crate::camera::PinholeCamera;
use crate::rng::Rng;

use super::DetokError;

/// Iteration cap of every eigen/SVD decomposition in the fit (nalgebra's default is unbounded, and on
/// degenerate input a decomposition need not converge).
pub const MAX_SOLVER_ITERATIONS: usize = 500;

/// Settings of the per-step fit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidConfig {
    /// Maximum RANSAC samples per step (fewer when the inlier ratio allows).
    pub ransac_iterations: usize,
    /// Reprojection error below which a point is an inlier, pixels.
    pub inlier_threshold_px: f64,
    pub lm_iterations: usize,
    /// Fewer usable points than this is an error (≥ 3).
    pub min_points: usize,
    pub seed: u64,
}

impl Default for RigidConfig {
    fn default() -> Self {
        Self {
            ransac_iterations: 100,
            inlier_threshold_px: 3.0,
            lm_iterations: 25,
            min_points: 4,
            seed: 0x5EED,
        }
    }
}

/// The fit of one step.
#[derive(Clone, Debug, PartialEq)]
pub struct RigidFit {
    /// `X_t = motion · X_0`, camera frame.
    pub motion: Isometry3<f64>,
    /// Per point: used and an inlier (false for points without depth or not visible).
    pub inliers: Vec<bool>,
    pub inlier_count: usize,
    /// Points with depth and visible at this step.
    pub usable_count: usize,
    /// RMS reprojection error over the inliers, pixels.
    pub rms_px: f64,
}

/// One usable point of a step: its step-0 camera-frame position and its pixel.
pub(super) struct Corr {
    pub(super) x: Vector3<f64>,
    pub(super) u: Vector2<f64>,
    /// Normalised image coordinates `K⁻¹ u`.
    pub(super) m: Vector2<f64>,
}

pub(super) fn project(cam: &PinholeCamera, p: &Vector3<f64>) -> Option<Vector2<f64>> {
    (p.z > 1e-6).then(|| Vector2::new(cam.fx * p.x / p.z + cam.cx, cam.fy * p.y / p.z + cam.cy))
}

pub(super) fn reproj_err(cam: &PinholeCamera, t: &Isometry3<f64>, c: &Corr) -> f64 {
    let p = t * Point3::from(c.x);
    project(cam, &p.coords).map_or(f64::INFINITY, |q| (q - c.u).norm())
}

/// The usable points of one step (with depth at step 0, visible, pixels in range) and their
/// indices; an error for mismatched lengths or a non-finite lifted point.
pub(super) fn correspondences(
    camera: &PinholeCamera,
    points0: &[Option<[f64; 3]>],
    observed: &[[f64; 2]],
    visible: Option<&[bool]>,
    step: usize,
) -> Result<(Vec<usize>, Vec<Corr>), DetokError> {
    if points0.len() != observed.len() {
        return Err(DetokError::Shape(format!(
            "step {step} has {} tracked points but {} lifted points",
            observed.len(),
            points0.len()
        )));
    }
    let mut index = Vec::new();
    let mut corr = Vec::new();
    for (n, (p, u)) in points0.iter().zip(observed).enumerate() {
        let vis = visible.and_then(|v| v.get(n).copied()).unwrap_or(true);
        if let (Some(p), true) = (p, vis) {
            if !p.iter().all(|v| v.is_finite()) {
                return Err(DetokError::Shape(format!(
                    "step {step}: lifted point {n} is not finite ({p:?}): check the intrinsics and the depth"
                )));
            }
            if crate::limits::pixel_ok(u[0]) && crate::limits::pixel_ok(u[1]) {
                index.push(n);
                corr.push(Corr {
                    x: Vector3::new(p[0], p[1], p[2]),
                    u: Vector2::new(u[0], u[1]),
                    m: Vector2::new(
                        (u[0] - camera.cx) / camera.fx,
                        (u[1] - camera.cy) / camera.fy,
                    ),
                });
            }
        }
    }
    Ok((index, corr))
}

/// The fit of `motion` to a step's correspondences (`index[i]` is `corr[i]`'s point among
/// `points` tracked points): its inliers within `threshold_px` and their RMS error.
pub(super) fn inlier_fit(
    camera: &PinholeCamera,
    motion: Isometry3<f64>,
    corr: &[Corr],
    index: &[usize],
    points: usize,
    threshold_px: f64,
) -> RigidFit {
    let mut inliers = vec![false; points];
    let mut count = 0;
    let mut sq = 0.0;
    for (c, &n) in corr.iter().zip(index) {
        let e = reproj_err(camera, &motion, c);
        if e < threshold_px {
            inliers[n] = true;
            count += 1;
            sq += e * e;
        }
    }
    RigidFit {
        motion,
        inliers,
        inlier_count: count,
        usable_count: corr.len(),
        rms_px: (sq / count as f64).sqrt(),
    }
}

/// Left-multiplies `exp(ξ)` (rotation vector ω, translation v) onto `t`.
fn retract(t: &Isometry3<f64>, xi: &Vector6<f64>) -> Isometry3<f64> {
    let w = Vector3::new(xi[0], xi[1], xi[2]);
    let v = Vector3::new(xi[3], xi[4], xi[5]);
    Isometry3::from_parts(Translation3::from(v), UnitQuaternion::from_scaled_axis(w)) * t
}

/// One small-motion linear step around `t` on the algebraic (normalised-plane) error.
fn small_motion_step(t: &Isometry3<f64>, corr: &[&Corr]) -> Option<Isometry3<f64>> {
    let mut a = Matrix6::<f64>::zeros();
    let mut b = Vector6::<f64>::zeros();
    for c in corr {
        let y = (t * Point3::from(c.x)).coords;
        if y.z <= 1e-6 {
            continue;
        }
        let s = 1.0 / y.z;
        let (mx, my) = (c.m.x, c.m.y);
        let rows = [
            (
                Vector6::new(-mx * y.y, y.z + mx * y.x, -y.y, 1.0, 0.0, -mx),
                -(y.x - mx * y.z),
            ),
            (
                Vector6::new(-y.z - my * y.y, my * y.x, y.x, 0.0, 1.0, -my),
                -(y.y - my * y.z),
            ),
        ];
        for (row, rhs) in rows {
            let row = row * s;
            a += row * row.transpose();
            b += row * (rhs * s);
        }
    }
    let a = a + Matrix6::identity() * 1e-12;
    let xi = a.cholesky()?.solve(&b);
    xi.iter().all(|v| v.is_finite()).then(|| retract(t, &xi))
}

fn small_motion(t: &Isometry3<f64>, corr: &[&Corr], iterations: usize) -> Option<Isometry3<f64>> {
    let mut cur = *t;
    for _ in 0..iterations {
        cur = small_motion_step(&cur, corr)?;
    }
    Some(cur)
}

/// Normalised DLT for `[R | t]` from ≥ 6 correspondences.
fn dlt(corr: &[&Corr]) -> Option<Isometry3<f64>> {
    let n = corr.len();
    if n < 6 {
        return None;
    }
    let c: Vector3<f64> = corr.iter().map(|c| c.x).sum::<Vector3<f64>>() / n as f64;
    let s = corr.iter().map(|k| (k.x - c).norm()).sum::<f64>() / n as f64;
    if s < 1e-9 {
        return None;
    }
    let mut ata = DMatrix::<f64>::zeros(12, 12);
    for k in corr {
        let x = (k.x - c) / s;
        let xh = [x.x, x.y, x.z, 1.0];
        let mut r1 = [0.0; 12];
        let mut r2 = [0.0; 12];
        for j in 0..4 {
            r1[j] = xh[j];
            r1[8 + j] = -k.m.x * xh[j];
            r2[4 + j] = xh[j];
            r2[8 + j] = -k.m.y * xh[j];
        }
        for r in [r1, r2] {
            for i in 0..12 {
                for j in 0..12 {
                    ata[(i, j)] += r[i] * r[j];
                }
            }
        }
    }
    let eig = ata.try_symmetric_eigen(f64::EPSILON, MAX_SOLVER_ITERATIONS)?;
    let (imin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let p = eig.eigenvectors.column(imin);
    // P' acting on normalised points: [A' | b']; P = P' S, S = [[I/s, −c/s], [0, 1]].
    let a_n = Matrix3::new(p[0], p[1], p[2], p[4], p[5], p[6], p[8], p[9], p[10]);
    let b_n = Vector3::new(p[3], p[7], p[11]);
    let a = a_n / s;
    let b = b_n - a_n * c / s;
    let svd = a.try_svd(true, true, f64::EPSILON, MAX_SOLVER_ITERATIONS)?;
    let (u, vt) = (svd.u?, svd.v_t?);
    let scale = svd.singular_values.mean();
    if scale < 1e-12 {
        return None;
    }
    let mut r = u * vt;
    let mut sign = 1.0;
    if r.determinant() < 0.0 {
        r = -r;
        sign = -1.0;
    }
    let t = b * (sign / scale);
    let iso = Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r)),
    );
    // Points must end up in front of the camera.
    let front = corr
        .iter()
        .filter(|k| (iso * Point3::from(k.x)).z > 0.0)
        .count();
    (front * 2 > n).then_some(iso)
}

/// Levenberg–Marquardt on the pixel reprojection error.
fn levenberg_marquardt(
    cam: &PinholeCamera,
    t0: &Isometry3<f64>,
    corr: &[&Corr],
    iterations: usize,
) -> Isometry3<f64> {
    let cost = |t: &Isometry3<f64>| -> f64 {
        corr.iter()
            .map(|c| {
                let p = (t * Point3::from(c.x)).coords;
                project(cam, &p).map_or(1e6, |q| (q - c.u).norm_squared())
            })
            .sum()
    };
    let mut t = *t0;
    let mut cur = cost(&t);
    let mut lambda = 1e-3;
    for _ in 0..iterations {
        let mut h = Matrix6::<f64>::zeros();
        let mut g = Vector6::<f64>::zeros();
        for c in corr {
            let p = (t * Point3::from(c.x)).coords;
            if p.z <= 1e-6 {
                continue;
            }
            let iz = 1.0 / p.z;
            let r = Vector2::new(
                cam.fx * p.x * iz + cam.cx - c.u.x,
                cam.fy * p.y * iz + cam.cy - c.u.y,
            );
            // dπ/dP (2 × 3) times dP/dξ = [−[P]×, I] (3 × 6).
            let jp = nalgebra::Matrix2x3::new(
                cam.fx * iz,
                0.0,
                -cam.fx * p.x * iz * iz,
                0.0,
                cam.fy * iz,
                -cam.fy * p.y * iz * iz,
            );
            let skew = Matrix3::new(0.0, p.z, -p.y, -p.z, 0.0, p.x, p.y, -p.x, 0.0); // −[P]×
            let mut jx = nalgebra::Matrix3x6::<f64>::zeros();
            jx.fixed_view_mut::<3, 3>(0, 0).copy_from(&skew);
            jx.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&Matrix3::identity());
            let j = jp * jx;
            h += j.transpose() * j;
            g += j.transpose() * r;
        }
        match damped_step(&h, &g, &mut lambda, cur, |xi| {
            let cand = retract(&t, xi);
            (cost(&cand), cand)
        }) {
            Some((c, cand, done)) => {
                t = cand;
                cur = c;
                if done {
                    break;
                }
            }
            None => break,
        }
    }
    t
}

/// One Levenberg–Marquardt step of `N` parameters: solves `(H + λ diag H) δ = −g`, raising λ tenfold
/// until `try_step(δ)` gives a cost below `current` (at most six tries), lowering it after a success.
/// Returns the new cost, the candidate and whether the step converged; `None` when no try improved.
pub(crate) fn damped_step<const N: usize, T>(
    h: &SMatrix<f64, N, N>,
    g: &SVector<f64, N>,
    lambda: &mut f64,
    current: f64,
    mut try_step: impl FnMut(&SVector<f64, N>) -> (f64, T),
) -> Option<(f64, T, bool)> {
    for _ in 0..6 {
        let mut hd = *h;
        for i in 0..N {
            hd[(i, i)] += *lambda * (h[(i, i)] + 1e-9);
        }
        let Some(ch) = hd.cholesky() else {
            *lambda *= 10.0;
            continue;
        };
        let delta = -ch.solve(g);
        let (c, cand) = try_step(&delta);
        if c < current {
            let done = (current - c) < 1e-12 * current.max(1e-12) || delta.norm() < 1e-12;
            *lambda = (*lambda * 0.3).max(1e-9);
            return Some((c, cand, done));
        }
        *lambda *= 10.0;
    }
    None
}

#[allow(clippy::too_many_arguments)]
/// Fits one step. `points0[n]` are step-0 camera-frame points (`None` without depth), `observed[n]` the
/// step's pixels, `visible[n]` its visibility; `init` is usually the previous step's motion.
pub fn fit_step(
    camera: &PinholeCamera,
    points0: &[Option<[f64; 3]>],
    observed: &[[f64; 2]],
    visible: Option<&[bool]>,
    init: &Isometry3<f64>,
    cfg: &RigidConfig,
    step: usize,
    rng: &mut Rng,
) -> Result<RigidFit, DetokError> {
    let (index, corr) = correspondences(camera, points0, observed, visible, step)?;
    let needed = cfg.min_points.max(3);
    if corr.len() < needed {
        return Err(DetokError::TooFewPoints {
            step,
            usable: corr.len(),
            needed,
        });
    }
    let all: Vec<&Corr> = corr.iter().collect();
    let thr = cfg.inlier_threshold_px;
    let score = |t: &Isometry3<f64>| -> (usize, f64) {
        let mut inl = 0;
        let mut s = 0.0;
        for c in &all {
            let e = reproj_err(camera, t, c);
            if e < thr {
                inl += 1;
                s += e * e;
            } else {
                s += thr * thr;
            }
        }
        (inl, s)
    };

    // Initial candidates.
    let mut cands = vec![*init, Isometry3::identity()];
    if let Some(t) = small_motion(init, &all, 4) {
        cands.push(t);
    }
    if let Some(t) = dlt(&all) {
        cands.push(t);
    }
    let mut best = *init;
    let mut best_score = (0usize, f64::INFINITY);
    for c in &cands {
        let s = score(c);
        if s.1 < best_score.1 {
            best = *c;
            best_score = s;
        }
    }
    let start = best;

    // RANSAC over minimal samples.
    let k = 4.min(all.len());
    let n = all.len();
    let mut max_iter = cfg.ransac_iterations;
    let mut it = 0;
    while it < max_iter && best_score.0 < n {
        it += 1;
        // Alternate local hypotheses (4 points, small-motion steps from the best start) with global
        // ones (a 6-point DLT, independent of any start) so large motions are found too.
        let global = it % 2 == 0 && n >= 6;
        let size = if global { 6 } else { k };
        let mut sample: Vec<usize> = Vec::with_capacity(size);
        while sample.len() < size {
            let j = rng.below(n);
            if !sample.contains(&j) {
                sample.push(j);
            }
        }
        let sub: Vec<&Corr> = sample.iter().map(|&j| all[j]).collect();
        let hyp = if global {
            dlt(&sub).and_then(|t| small_motion(&t, &sub, 2))
        } else {
            small_motion(&start, &sub, 4)
        };
        let Some(h) = hyp else { continue };
        let s = score(&h);
        if s.1 < best_score.1 {
            best = h;
            best_score = s;
            let w = s.0 as f64 / n as f64;
            let denom = (1.0 - w.powi(k as i32)).max(1e-12).ln();
            if denom < 0.0 {
                let need = ((1.0 - 0.999f64).ln() / denom).ceil() as usize;
                max_iter = max_iter.min(need.max(8));
            }
        }
    }

    // Refine on inliers, re-select, refine again.
    let mut motion = best;
    for _ in 0..2 {
        let inl: Vec<&Corr> = all
            .iter()
            .copied()
            .filter(|c| reproj_err(camera, &motion, c) < thr)
            .collect();
        if inl.len() < 3 {
            break;
        }
        motion = levenberg_marquardt(camera, &motion, &inl, cfg.lm_iterations);
    }
    let fit = inlier_fit(camera, motion, &corr, &index, points0.len(), thr);
    if fit.inlier_count < 3 {
        return Err(DetokError::NoConsensus {
            step,
            usable: all.len(),
        });
    }
    Ok(fit)
}

/// Fits every step of `tracks` (`tracks[t][n]`); step 0 is the identity by definition.
pub fn fit_tracks(
    camera: &PinholeCamera,
    points0: &[Option<[f64; 3]>],
    tracks: &[Vec<[f64; 2]>],
    visibility: Option<&[Vec<bool>]>,
    cfg: &RigidConfig,
) -> Result<Vec<RigidFit>, DetokError> {
    if tracks.is_empty() {
        return Err(DetokError::NoPoints);
    }
    let mut rng = Rng::new(cfg.seed);
    let mut out = Vec::with_capacity(tracks.len());
    let mut prev = Isometry3::identity();
    for (t, step) in tracks.iter().enumerate() {
        let vis = visibility.and_then(|v| v.get(t)).map(|v| v.as_slice());
        if t == 0 {
            // Identity, but still validated so bad input fails early and clearly.
            let f = fit_step(camera, points0, step, vis, &prev, cfg, t, &mut rng)?;
            out.push(RigidFit {
                motion: Isometry3::identity(),
                ..f
            });
            continue;
        }
        let f = fit_step(camera, points0, step, vis, &prev, cfg, t, &mut rng)?;
        prev = f.motion;
        out.push(f);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene(rng: &mut Rng, n: usize) -> Vec<[f64; 3]> {
        (0..n)
            .map(|_| {
                [
                    rng.range(-0.06, 0.06),
                    rng.range(-0.05, 0.05),
                    0.7 + rng.range(-0.04, 0.04),
                ]
            })
            .collect()
    }

    fn known_motion() -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(0.05, -0.03, 0.04),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.1, -0.25, 0.15)),
        )
    }

    fn observe(
        cam: &PinholeCamera,
        x0: &[[f64; 3]],
        truth: &Isometry3<f64>,
        noise_px: f64,
        rng: &mut Rng,
    ) -> Vec<[f64; 2]> {
        x0.iter()
            .enumerate()
            .map(|(i, p)| {
                let q = truth * Point3::new(p[0], p[1], p[2]);
                let u = cam.project([q.x, q.y, q.z]).unwrap();
                if i % 10 < 3 {
                    [rng.range(0.0, 255.0), rng.range(0.0, 255.0)]
                } else {
                    [
                        u[0] + noise_px * rng.normal(),
                        u[1] + noise_px * rng.normal(),
                    ]
                }
            })
            .collect()
    }

    #[test]
    fn recovers_a_known_transform_under_noise_and_30_percent_outliers() {
        let cam = PinholeCamera::centred(256, 256, 221.7);
        let mut rng = Rng::new(11);
        let x0 = scene(&mut rng, 80);
        let pts: Vec<Option<[f64; 3]>> = x0.iter().map(|p| Some(*p)).collect();
        let truth = known_motion();
        // Exact correspondences plus 30 % outliers: exact recovery.
        let obs = observe(&cam, &x0, &truth, 0.0, &mut rng);
        let fit = fit_step(
            &cam,
            &pts,
            &obs,
            None,
            &Isometry3::identity(),
            &RigidConfig::default(),
            1,
            &mut rng,
        )
        .unwrap();
        assert!((fit.motion.translation.vector - truth.translation.vector).norm() < 1e-6);
        assert!(fit.motion.rotation.angle_to(&truth.rotation) < 1e-6);
        assert_eq!(fit.inlier_count, 56);
        // 0.5 px noise: error at the level the noise allows (depth is the weak direction).
        let obs = observe(&cam, &x0, &truth, 0.5, &mut rng);
        let fit = fit_step(
            &cam,
            &pts,
            &obs,
            None,
            &Isometry3::identity(),
            &RigidConfig::default(),
            1,
            &mut rng,
        )
        .unwrap();
        let dt = (fit.motion.translation.vector - truth.translation.vector).norm();
        let dr = fit.motion.rotation.angle_to(&truth.rotation).to_degrees();
        let cost = |t: &Isometry3<f64>| -> f64 {
            x0.iter()
                .zip(&obs)
                .enumerate()
                .filter(|(i, _)| i % 10 >= 3)
                .map(|(_, (p, u))| {
                    let q = t * Point3::new(p[0], p[1], p[2]);
                    let v = cam.project([q.x, q.y, q.z]).unwrap();
                    (v[0] - u[0]).powi(2) + (v[1] - u[1]).powi(2)
                })
                .sum()
        };
        // The fit is the least-squares optimum (no worse than the truth on the inliers) and close to it.
        assert!(
            cost(&fit.motion) <= cost(&truth),
            "{} > {}",
            cost(&fit.motion),
            cost(&truth)
        );
        assert!(dt < 0.02, "translation error {dt} m");
        assert!(dr < 2.0, "rotation error {dr} deg");
        assert!(
            (54..=58).contains(&fit.inlier_count),
            "{}",
            fit.inlier_count
        );
        assert!(fit.rms_px < 0.8, "{}", fit.rms_px);
    }

    #[test]
    fn tracks_over_steps_follow_the_motion() {
        let cam = PinholeCamera::centred(128, 128, 110.0);
        let mut rng = Rng::new(5);
        let x0 = scene(&mut rng, 30);
        let pts: Vec<Option<[f64; 3]>> = x0.iter().map(|p| Some(*p)).collect();
        let truth = known_motion();
        let steps: Vec<Isometry3<f64>> = (0..8)
            .map(|t| Isometry3::identity().lerp_slerp(&truth, t as f64 / 7.0))
            .collect();
        let tracks: crate::flow::Tracks = steps
            .iter()
            .map(|m| {
                x0.iter()
                    .map(|p| {
                        let q = m * Point3::new(p[0], p[1], p[2]);
                        cam.project([q.x, q.y, q.z]).unwrap()
                    })
                    .collect()
            })
            .collect();
        let fits = fit_tracks(&cam, &pts, &tracks, None, &RigidConfig::default()).unwrap();
        for (f, m) in fits.iter().zip(&steps) {
            assert!((f.motion.translation.vector - m.translation.vector).norm() < 1e-6);
            assert!(f.motion.rotation.angle_to(&m.rotation) < 1e-6);
        }
    }

    #[test]
    fn too_few_points_is_a_clear_error() {
        let cam = PinholeCamera::centred(64, 64, 50.0);
        let pts = vec![Some([0.0, 0.0, 1.0]), None, Some([0.1, 0.0, 1.0]), None];
        let obs = vec![[31.5, 31.5]; 4];
        let mut rng = Rng::new(1);
        let e = fit_step(
            &cam,
            &pts,
            &obs,
            None,
            &Isometry3::identity(),
            &RigidConfig::default(),
            3,
            &mut rng,
        )
        .unwrap_err();
        assert!(matches!(
            e,
            DetokError::TooFewPoints {
                step: 3,
                usable: 2,
                needed: 4
            }
        ));
        assert!(e.to_string().contains("step 3"), "{e}");
        let vis = [true, true, false, true];
        let all = vec![Some([0.0, 0.0, 1.0]); 4];
        let e = fit_step(
            &cam,
            &all,
            &obs,
            Some(&vis),
            &Isometry3::identity(),
            &RigidConfig::default(),
            2,
            &mut rng,
        )
        .unwrap_err();
        assert!(matches!(e, DetokError::TooFewPoints { usable: 3, .. }));
    }

    #[test]
    fn non_finite_lifted_points_are_rejected_before_the_solver() {
        let cam = PinholeCamera::centred(64, 64, 50.0);
        let mut pts = vec![Some([0.0, 0.0, 1.0]); 8];
        pts[5] = Some([f64::INFINITY, 0.0, 1.0]);
        let obs = vec![[31.5, 31.5]; 8];
        let e = fit_step(
            &cam,
            &pts,
            &obs,
            None,
            &Isometry3::identity(),
            &RigidConfig::default(),
            1,
            &mut Rng::new(1),
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("lifted point 5 is not finite"),
            "{e}"
        );
    }

    #[test]
    fn degenerate_input_returns_within_the_iteration_cap() {
        // All points equal and huge-but-finite pixels: the fit must end, with an error or with a
        // finite motion (never a NaN pose handed on to the grasp).
        let cam = PinholeCamera::centred(64, 64, 50.0);
        let pts = vec![Some([1e150, -1e150, 1e-150]); 12];
        let obs = vec![[1e6, -1e6]; 12];
        let result = fit_step(
            &cam,
            &pts,
            &obs,
            None,
            &Isometry3::identity(),
            &RigidConfig::default(),
            1,
            &mut Rng::new(2),
        );
        if let Ok(fit) = result {
            let m = fit.motion.to_homogeneous();
            assert!(m.iter().all(|v| v.is_finite()), "non-finite motion {m}");
        }
    }
}
