//! Planar motion: the rigid fit for an object that slides on its support (pushes, drawers, turns).
//!
//! From 2D tracks the free 6-DoF fit ([`super::rigid`]) pins the motion down across the image but
//! hardly along the viewing ray: only the object's apparent size tells how far it went, and a few
//! pixels of flow error swamp that. On predicted flow most of the end-effector error lies along the
//! ray (on the benchmark's val split with oracle arrows, a median of 25 mm along it against 5 mm
//! across it), and the fit also invents tilts the object never made.
//!
//! An object that is pushed, slid in a drawer or turned on the table keeps its height and stays
//! upright: its motion is a rotation about "up" and a translation perpendicular to it, three degrees
//! of freedom instead of six. With that constraint the image motion fixes the depth (moving the
//! object along the ray would change its height). [`refit_planar`] fits that motion per step:
//! `X_t = p + R_up(θ) (X_0 − p) + a e₁ + b e₂`, with `p` the step-0 centroid of the lifted points
//! and `e₁, e₂` a basis of the plane perpendicular to up. It starts from the free fit moved along its
//! viewing ray back to the start's height (and from the previous step's planar motion), and runs
//! Levenberg–Marquardt on the pixel reprojection error over the inliers (the free fit's threshold),
//! re-selecting them twice. Which instructions get it is [`super::coarse::MotionKind`]'s choice.

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::camera::PinholeCamera;

use super::rigid::{
    correspondences, damped_step, inlier_fit, project, reproj_err, Corr, RigidConfig, RigidFit,
};

/// The plane the object moves in: "up", a basis perpendicular to it and the pivot of the rotation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanarFrame {
    pub up: Vector3<f64>,
    pub e1: Vector3<f64>,
    pub e2: Vector3<f64>,
    /// The rotation's pivot (the step-0 centroid of the lifted points), camera frame.
    pub pivot: Vector3<f64>,
}

impl PlanarFrame {
    /// The frame for `up` (need not be unit) about `pivot`; `None` for a zero or non-finite up.
    pub fn new(up_in_camera: &Vector3<f64>, pivot: Vector3<f64>) -> Option<Self> {
        let up = up_in_camera.try_normalize(1e-9)?;
        if !up.iter().all(|v| v.is_finite()) || !pivot.iter().all(|v| v.is_finite()) {
            return None;
        }
        // Any vector not parallel to up spans the plane with it.
        let helper = if up.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let e1 = up.cross(&helper).normalize();
        let e2 = up.cross(&e1);
        Some(Self { up, e1, e2, pivot })
    }

    /// The motion of parameters `[θ (rad), a (m), b (m)]`.
    pub fn motion(&self, p: &[f64; 3]) -> Isometry3<f64> {
        let r = UnitQuaternion::from_scaled_axis(self.up * p[0]);
        let t = self.pivot + self.e1 * p[1] + self.e2 * p[2] - r * self.pivot;
        Isometry3::from_parts(Translation3::from(t), r)
    }

    /// The planar parameters closest to `motion`: its twist about up, and its displacement of the
    /// pivot moved along the viewing ray back to the pivot's height, in the plane.
    pub fn params_from(&self, motion: &Isometry3<f64>) -> [f64; 3] {
        let q = motion.rotation.quaternion();
        let along = q.imag().dot(&self.up);
        let theta = 2.0 * along.atan2(q.w);
        let theta = if theta > std::f64::consts::PI {
            theta - 2.0 * std::f64::consts::PI
        } else if theta < -std::f64::consts::PI {
            theta + 2.0 * std::f64::consts::PI
        } else {
            theta
        };
        let moved = (motion * Point3::from(self.pivot)).coords;
        let mut centre = moved;
        if let Some(ray) = moved.try_normalize(1e-9) {
            let rise = self.up.dot(&ray);
            if rise.abs() > 0.05 {
                let s = -self.up.dot(&(moved - self.pivot)) / rise;
                centre = moved + ray * s.clamp(-1.0, 1.0);
            }
        }
        let d = centre - self.pivot;
        [theta, d.dot(&self.e1), d.dot(&self.e2)]
    }
}

fn residual(camera: &PinholeCamera, m: &Isometry3<f64>, c: &Corr) -> Option<[f64; 2]> {
    let q = project(camera, &(m * Point3::from(c.x)).coords)? - c.u;
    Some([q.x, q.y])
}

/// Truncated-quadratic (MSAC) score of a motion: lower is better.
fn score(camera: &PinholeCamera, m: &Isometry3<f64>, corr: &[Corr], thr: f64) -> f64 {
    corr.iter()
        .map(|c| reproj_err(camera, m, c).min(thr).powi(2))
        .sum()
}

/// Levenberg–Marquardt over the three planar parameters (forward-difference Jacobian).
fn levenberg_marquardt(
    camera: &PinholeCamera,
    frame: &PlanarFrame,
    p0: [f64; 3],
    pairs: &[&Corr],
    iterations: usize,
) -> [f64; 3] {
    // A pair that does not project (behind the camera) costs as much as a far outlier.
    let cost = |p: &[f64; 3]| -> f64 {
        let m = frame.motion(p);
        pairs
            .iter()
            .map(|c| residual(camera, &m, c).map_or(1e6, |r| r[0] * r[0] + r[1] * r[1]))
            .sum()
    };
    let mut p = p0;
    let mut cur = cost(&p);
    let mut lambda = 1e-3;
    const H: [f64; 3] = [1e-6, 1e-7, 1e-7];
    for _ in 0..iterations {
        let m = frame.motion(&p);
        let shifted: Vec<Isometry3<f64>> = (0..3)
            .map(|k| {
                let mut q = p;
                q[k] += H[k];
                frame.motion(&q)
            })
            .collect();
        let mut jtj = Matrix3::<f64>::zeros();
        let mut jtr = Vector3::<f64>::zeros();
        for c in pairs {
            let Some(r) = residual(camera, &m, c) else {
                continue;
            };
            let mut j = [[0.0; 3]; 2];
            let mut ok = true;
            for k in 0..3 {
                match residual(camera, &shifted[k], c) {
                    Some(rk) => {
                        j[0][k] = (rk[0] - r[0]) / H[k];
                        j[1][k] = (rk[1] - r[1]) / H[k];
                    }
                    None => ok = false,
                }
            }
            if !ok {
                continue;
            }
            for row in 0..2 {
                let jr = Vector3::new(j[row][0], j[row][1], j[row][2]);
                jtj += jr * jr.transpose();
                jtr += jr * r[row];
            }
        }
        match damped_step(&jtj, &jtr, &mut lambda, cur, |step| {
            let cand = [p[0] + step[0], p[1] + step[1], p[2] + step[2]];
            (cost(&cand), cand)
        }) {
            Some((c, cand, done)) => {
                p = cand;
                cur = c;
                if done {
                    break;
                }
            }
            None => break,
        }
    }
    p
}

/// Refits one step's free fit `free` as a planar motion. `points0`, `observed` and `visible` are
/// those the free fit was given; `previous` is the previous step's planar motion (a second start).
/// Returns `None` where the planar motion explains fewer than 3 points within the inlier threshold
/// (the caller keeps the free fit then).
#[allow(clippy::too_many_arguments)]
pub fn refit_planar(
    camera: &PinholeCamera,
    frame: &PlanarFrame,
    points0: &[Option<[f64; 3]>],
    observed: &[[f64; 2]],
    visible: Option<&[bool]>,
    free: &RigidFit,
    previous: &Isometry3<f64>,
    cfg: &RigidConfig,
) -> Option<RigidFit> {
    // The free fit already refused mismatched or non-finite input; keep it then as well.
    let (index, pairs) = correspondences(camera, points0, observed, visible, 0).ok()?;
    if pairs.len() < 3 {
        return None;
    }
    let thr = cfg.inlier_threshold_px;
    let mut best = [frame.params_from(&free.motion), frame.params_from(previous)]
        .into_iter()
        .map(|p| (score(camera, &frame.motion(&p), &pairs, thr), p))
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, p)| p)?;
    for _ in 0..3 {
        let m = frame.motion(&best);
        let inliers: Vec<&Corr> = pairs
            .iter()
            .filter(|c| reproj_err(camera, &m, c) < thr)
            .collect();
        // From a poor start few points are within the threshold: fit all of them once first.
        let used: Vec<&Corr> = if inliers.len() >= 3 {
            inliers
        } else {
            pairs.iter().collect()
        };
        best = levenberg_marquardt(camera, frame, best, &used, cfg.lm_iterations);
    }
    let fit = inlier_fit(
        camera,
        frame.motion(&best),
        &pairs,
        &index,
        points0.len(),
        thr,
    );
    (fit.inlier_count >= 3).then_some(fit)
}

/// [`refit_planar`] for every step after the first of a free fit (`fits[t]` of `tracks[t]`); a step
/// the planar motion cannot explain keeps its free fit.
pub fn refit_tracks_planar(
    camera: &PinholeCamera,
    frame: &PlanarFrame,
    points0: &[Option<[f64; 3]>],
    tracks: &[Vec<[f64; 2]>],
    visibility: Option<&[Vec<bool>]>,
    fits: Vec<RigidFit>,
    cfg: &RigidConfig,
) -> Vec<RigidFit> {
    let mut previous = Isometry3::identity();
    fits.into_iter()
        .enumerate()
        .map(|(t, free)| {
            if t == 0 {
                return free;
            }
            let vis = visibility.and_then(|v| v.get(t)).map(|v| v.as_slice());
            let Some(step) = tracks.get(t) else {
                return free;
            };
            match refit_planar(camera, frame, points0, step, vis, &free, &previous, cfg) {
                Some(fit) => {
                    previous = fit.motion;
                    fit
                }
                None => free,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detok::coarse::tests::synthetic_box;
    use crate::detok::coarse::{project_point, MotionKind};
    use crate::detok::rigid::fit_tracks;

    /// The box's camera, points, up and a planar frame about the points' centroid.
    fn setup() -> (PinholeCamera, Vec<Option<[f64; 3]>>, PlanarFrame) {
        let (cam, _, pts, up, _) = synthetic_box();
        let n = pts.len() as f64;
        let c = pts.iter().fold(Vector3::zeros(), |a, p| a + p) / n;
        let points0 = pts.iter().map(|p| Some([p.x, p.y, p.z])).collect();
        (cam, points0, PlanarFrame::new(&up, c).unwrap())
    }

    fn observe(
        cam: &PinholeCamera,
        points0: &[Option<[f64; 3]>],
        m: &Isometry3<f64>,
    ) -> Vec<[f64; 2]> {
        points0
            .iter()
            .flatten()
            .map(|p| project_point(cam, &(m * Point3::from(*p))).unwrap())
            .collect()
    }

    #[test]
    fn the_frame_round_trips_its_parameters() {
        let (_, _, frame) = setup();
        assert!(frame.up.dot(&frame.e1).abs() < 1e-12 && frame.up.dot(&frame.e2).abs() < 1e-12);
        let p = [0.4, 0.03, -0.02];
        let m = frame.motion(&p);
        // The pivot keeps its height; the rotation is about up.
        let moved = (m * Point3::from(frame.pivot)).coords;
        assert!(frame.up.dot(&(moved - frame.pivot)).abs() < 1e-12);
        let q = frame.params_from(&m);
        for k in 0..3 {
            assert!((q[k] - p[k]).abs() < 1e-9, "{q:?} against {p:?}");
        }
    }

    #[test]
    fn a_free_fit_wrong_along_the_ray_is_pulled_back_to_the_planar_truth() {
        let (cam, points0, frame) = setup();
        let truth = frame.motion(&[0.3, 0.04, 0.02]);
        let observed = observe(&cam, &points0, &truth);
        // The same pixels from a motion 5 cm further along the pivot's viewing ray (and tilted):
        // what a free fit of noisy flow tends to return.
        let ray = (truth * Point3::from(frame.pivot)).coords.normalize();
        let wrong = Isometry3::from_parts(
            Translation3::from(ray * 0.05),
            UnitQuaternion::from_scaled_axis(frame.e1 * 0.1),
        ) * truth;
        let free = RigidFit {
            motion: wrong,
            inliers: vec![true; points0.len()],
            inlier_count: points0.len(),
            usable_count: points0.len(),
            rms_px: 0.0,
        };
        let cfg = RigidConfig::default();
        let fit = refit_planar(
            &cam,
            &frame,
            &points0,
            &observed,
            None,
            &free,
            &Isometry3::identity(),
            &cfg,
        )
        .unwrap();
        let dt = (fit.motion.translation.vector - truth.translation.vector).norm();
        let dr = fit.motion.rotation.angle_to(&truth.rotation);
        assert!(dt < 1e-4 && dr < 1e-4, "off by {dt} m and {dr} rad");
        assert_eq!(fit.inlier_count, points0.len());
        assert!(fit.rms_px < 0.01, "rms {}", fit.rms_px);
    }

    #[test]
    fn noisy_tracks_of_a_slide_give_a_better_depth_than_the_free_fit() {
        let (cam, points0, frame) = setup();
        let mut rng = crate::rng::Rng::new(11);
        let truths: Vec<Isometry3<f64>> = (0..5)
            .map(|t| frame.motion(&[0.0, 0.015 * t as f64, -0.01 * t as f64]))
            .collect();
        let tracks: Vec<Vec<[f64; 2]>> = truths
            .iter()
            .enumerate()
            .map(|(t, m)| {
                observe(&cam, &points0, m)
                    .into_iter()
                    .map(|u| {
                        let s = if t == 0 { 0.0 } else { 1.5 };
                        [u[0] + s * rng.normal(), u[1] + s * rng.normal()]
                    })
                    .collect()
            })
            .collect();
        let cfg = RigidConfig::default();
        let free = fit_tracks(&cam, &points0, &tracks, None, &cfg).unwrap();
        let planar = refit_tracks_planar(&cam, &frame, &points0, &tracks, None, free.clone(), &cfg);
        let err = |fits: &[RigidFit]| -> f64 {
            fits.iter()
                .zip(&truths)
                .map(|(f, m)| {
                    ((f.motion * Point3::from(frame.pivot)) - (m * Point3::from(frame.pivot)))
                        .norm()
                })
                .sum::<f64>()
        };
        let (e_free, e_planar) = (err(&free), err(&planar));
        assert!(
            e_planar < 0.5 * e_free,
            "planar {e_planar} m against free {e_free} m"
        );
        assert_eq!(planar[0].motion, Isometry3::identity());
    }

    #[test]
    fn sliding_tasks_are_planar_and_the_others_free() {
        for text in [
            "push the red block to the left",
            "Slide the mug right.",
            "Could you open the top drawer?",
            "push the bottom drawer shut",
            "turn the bowl anticlockwise",
            "spin can clockwise",
        ] {
            assert_eq!(
                MotionKind::from_instruction(text),
                MotionKind::Planar,
                "{text}"
            );
        }
        for text in [
            "pick up the red block",
            "put the can into the bowl",
            "place the cube beside the mug",
            "stack the box on the tin",
        ] {
            assert_eq!(
                MotionKind::from_instruction(text),
                MotionKind::Free,
                "{text}"
            );
        }
    }
}
