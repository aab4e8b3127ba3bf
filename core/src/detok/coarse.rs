//! The coarse end-effector trajectory: a grasp pose on the object, carried by the fitted rigid motion.
//!
//! The grasp matches the synthetic benchmark's definition (`synth::tasks`): a top-down grasp at the
//! top centre of the object, the palm's +z (approach) pointing down. "Up" comes from the caller (the
//! episode's `world_from_camera`, or the robot's head kinematics). Pushes are grasped from behind at
//! mid height, drawers at the handle. The grasps are estimated on the object's surface
//! ([`ObjectSurface`]: all its depth pixels around the tracked points, or the tracked points alone):
//! the top's height as the robust top of the heights, its horizontal centre as the middle of the top
//! face's extent, the closing direction (+x) as the top's main horizontal axis.
//!
//! The motion is the free 6-DoF fit of [`super::rigid`]; for objects that slide on their support
//! ([`MotionKind::Planar`]: pushes, drawers, turns, again from the instruction's words) it is refitted
//! as a planar motion ([`super::planar`]), which fixes the depth a free fit of noisy flow gets wrong.

use nalgebra::{Isometry3, Matrix2, Point3, Translation3, Vector3};

use crate::camera::PinholeCamera;
use crate::format::EePose;
use crate::hsr::pose_from_isometry;
use crate::scene::{DepthMap, RgbImage};

use super::lift::{lift_step0, LiftConfig, LiftedPoints};
use super::planar::{refit_tracks_planar, PlanarFrame};
use super::rigid::{fit_tracks, RigidConfig, RigidFit};
use super::surface::ObjectSurface;
use super::DetokError;

/// Settings of the whole first stage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DetokConfig {
    pub lift: LiftConfig,
    pub rigid: RigidConfig,
    /// Points within this height of the top count as the object's top.
    pub top_band_m: f64,
    /// Estimate the grasp on every depth pixel of the object ([`ObjectSurface::dense`]) rather than
    /// on the tracked points alone.
    pub dense_surface: bool,
    /// Fit the motion of objects that slide on their support ([`MotionKind::Planar`]) as a planar
    /// motion ([`super::planar`]); off, every motion is fitted with six degrees of freedom.
    pub planar_motion: bool,
    /// Run the refinement decoder on planar motions too. Off, planar motions keep their coarse
    /// trajectory and the decoder refines free motions only (on the val split, oracle arrows,
    /// refining every motion gave a median error of 30.2 mm, refining free motions only 22.5 mm).
    pub refine_planar_motion: bool,
}

impl DetokConfig {
    /// The first stage without planar fits: every motion fitted with six degrees of freedom and
    /// refined (`lilac trajectory --free-motion`, the comparison rows).
    pub fn free_motion() -> Self {
        Self {
            planar_motion: false,
            refine_planar_motion: true,
            ..Self::default()
        }
    }
}

impl Default for DetokConfig {
    fn default() -> Self {
        Self {
            lift: LiftConfig::default(),
            rigid: RigidConfig::default(),
            top_band_m: 0.012,
            dense_surface: true,
            planar_motion: true,
            refine_planar_motion: false,
        }
    }
}

/// Where and how the hand holds the object (the synthetic benchmark's three grasps).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GraspKind {
    /// From above at the top centre, approach down (pick, place, move near, rotate).
    TopDown,
    /// From behind at mid height, approach along the push direction.
    PushBehind,
    /// At the handle of a drawer front, approach into the front (open and close).
    DrawerHandle,
}

impl GraspKind {
    /// Chooses the grasp from the instruction's words: drawers by their handle, pushes from behind,
    /// everything else from above.
    pub fn from_instruction(text: &str) -> Self {
        if has_word(text, &["drawer", "drawers"]) {
            GraspKind::DrawerHandle
        } else if has_word(text, &["push", "pushing", "slide", "nudge", "shove"]) {
            GraspKind::PushBehind
        } else {
            GraspKind::TopDown
        }
    }
}

/// Whether `text` has one of `words` (lowercase) as a whole word, case-insensitively.
fn has_word(text: &str, words: &[&str]) -> bool {
    text.to_lowercase()
        .split(|c: char| !c.is_alphanumeric())
        .any(|w| words.contains(&w))
}

/// How the object may move, from the instruction's words (like [`GraspKind`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MotionKind {
    /// Any rigid motion (picking, placing, moving near).
    Free,
    /// It slides on its support: pushed, slid in a drawer or turned on the table (it keeps its
    /// height and stays upright; [`super::planar`]).
    Planar,
}

impl MotionKind {
    /// Drawers and pushes (the instructions [`GraspKind`] grasps at the handle or from behind) and
    /// turns slide; everything else moves freely.
    pub fn from_instruction(text: &str) -> Self {
        if GraspKind::from_instruction(text) != GraspKind::TopDown
            || has_word(text, &["rotate", "turn", "twist", "spin"])
        {
            MotionKind::Planar
        } else {
            MotionKind::Free
        }
    }
}

/// How far the drawer handle stands out of the drawer front (synthetic cabinets), m.
pub const DRAWER_HANDLE_OFFSET_M: f64 = 0.012;

/// Stage-1 output.
#[derive(Clone, Debug)]
pub struct CoarseTrajectory {
    /// `camera_from_grasp` at step 0.
    pub camera_from_grasp: Isometry3<f64>,
    /// Per step, the object's camera-frame motion `X_t = motion_t X_0` and fit statistics.
    pub fits: Vec<RigidFit>,
    /// Per step, `motion_t · camera_from_grasp` as camera-frame poses.
    pub poses: Vec<EePose>,
    pub lifted: LiftedPoints,
}

impl CoarseTrajectory {
    /// The same motion carrying another step-0 pose (e.g. a ground-truth grasp).
    pub fn carry(&self, camera_from_grasp: &Isometry3<f64>) -> Vec<EePose> {
        self.fits
            .iter()
            .map(|f| pose_from_isometry(&(f.motion * camera_from_grasp)))
            .collect()
    }
}

/// The normalised up direction and the surface points, shared by the grasp estimates.
fn unit_up_and_points<'a>(
    surface: &'a ObjectSurface,
    up_in_camera: &Vector3<f64>,
) -> Result<(Vector3<f64>, &'a [Vector3<f64>]), DetokError> {
    let up = up_in_camera
        .try_normalize(1e-9)
        .ok_or_else(|| DetokError::Shape("the up direction is zero".into()))?;
    if surface.points_in_camera.is_empty() {
        return Err(DetokError::NoValidDepth { points: 0 });
    }
    Ok((up, &surface.points_in_camera))
}

/// Height of the object's top along `up`: the median of the points within 6 mm of the 98th
/// percentile, robust to depth noise (a flat top reads as its plane, a dome as just below its apex).
fn top_height(pts: &[Vector3<f64>], up: &Vector3<f64>) -> f64 {
    let mut h: Vec<f64> = pts.iter().map(|p| p.dot(up)).collect();
    h.sort_by(f64::total_cmp);
    let hi = crate::stats::percentile_nearest_rank_sorted(&h, 0.98);
    let band: Vec<f64> = h.iter().copied().filter(|v| *v >= hi - 0.006).collect();
    band[band.len() / 2]
}

/// The points of the object's top that fix its horizontal centre: the points within `band_m` of
/// `top_h`. On a dense surface, the points on the top face itself (within 3.5 mm) are replaced by
/// the corners of their pixels cast onto the plane at `top_h`: the extent of the area the pixels
/// cover is unbiased, while pixel centres fall short of an occluding edge by half a pixel on average
/// (about 5 mm on a table seen at 35° from 0.7 m with 6 mm pixels) and depth noise spreads them.
fn top_face(
    surface: &ObjectSurface,
    up: &Vector3<f64>,
    top_h: f64,
    band_m: f64,
) -> Vec<Vector3<f64>> {
    let pts = &surface.points_in_camera;
    let band = || -> Vec<Vector3<f64>> {
        pts.iter()
            .filter(|p| p.dot(up) >= top_h - band_m)
            .copied()
            .collect()
    };
    if !surface.is_dense() {
        return band();
    }
    let face_band = band_m.min(0.0035);
    // The top row of a side face lies within the band too; cast onto the top plane it would pull
    // the top's edge toward the camera. It is recognised by a neighbouring pixel well below it and
    // nearly straight under it (a vertical surface), which a top-face pixel next to the edge rarely has.
    let by_pixel: std::collections::HashMap<[i64; 2], &Vector3<f64>> =
        surface.pixels.iter().copied().zip(pts.iter()).collect();
    let on_side_face = |p: &Vector3<f64>, px: &[i64; 2]| {
        [[1, 0], [-1, 0], [0, 1], [0, -1]].iter().any(|d| {
            by_pixel
                .get(&[px[0] + d[0], px[1] + d[1]])
                .is_some_and(|q| {
                    let diff = p - *q;
                    let drop = diff.dot(up);
                    let sideways = (diff - up * drop).norm();
                    drop > face_band && sideways * 3.0 < drop
                })
        })
    };
    let mut out = Vec::new();
    for (k, (p, px)) in pts.iter().zip(&surface.pixels).enumerate() {
        if (p.dot(up) - top_h).abs() > face_band || on_side_face(p, px) {
            continue;
        }
        for r in surface.pixel_corner_rays(k).into_iter().flatten() {
            let rh = r.dot(up);
            if rh.abs() > 1e-9 && top_h / rh > 0.0 {
                out.push(r * (top_h / rh));
            }
        }
    }
    if out.len() < 3 {
        return band();
    }
    out
}

/// The top-down grasp on the object's surface, `camera_from_grasp`.
pub fn top_down_grasp(
    surface: &ObjectSurface,
    up_in_camera: &Vector3<f64>,
    top_band_m: f64,
) -> Result<Isometry3<f64>, DetokError> {
    let (up, pts) = unit_up_and_points(surface, up_in_camera)?;
    let top_h = top_height(pts, &up);
    let top = top_face(surface, &up, top_h, top_band_m);
    let mean: Vector3<f64> = top.iter().sum::<Vector3<f64>>() / top.len() as f64;
    // In-plane basis (e1 ≈ camera x projected, e2 = up × e1).
    let cam_x = Vector3::x();
    let e1 = (cam_x - up * up.dot(&cam_x))
        .try_normalize(1e-9)
        .unwrap_or_else(|| up.cross(&Vector3::z()).normalize());
    let e2 = up.cross(&e1);
    // Horizontal centre = middle of the top's extent along e1 and e2 (robust percentiles), which,
    // unlike the mean, is not pulled toward the camera by the denser near side or the front face.
    let mid = |axis: &Vector3<f64>| robust_mid(top.iter().map(|p| p.dot(axis)).collect());
    let centre = e1 * mid(&e1) + e2 * mid(&e2) + up * top_h;
    let mut cov = Matrix2::zeros();
    for p in &top {
        let d = *p - mean;
        let v = nalgebra::Vector2::new(d.dot(&e1), d.dot(&e2));
        cov += v * v.transpose();
    }
    // Capped: on degenerate input the decomposition gives up and the camera-x hint is used.
    let eig = cov.try_symmetric_eigen(f64::EPSILON, super::rigid::MAX_SOLVER_ITERATIONS);
    let mut x_hint = match eig {
        Some(eig) => {
            let major = if eig.eigenvalues[0] >= eig.eigenvalues[1] {
                eig.eigenvectors.column(0)
            } else {
                eig.eigenvectors.column(1)
            };
            let aniso = (eig.eigenvalues[0] - eig.eigenvalues[1]).abs()
                / (eig.eigenvalues[0] + eig.eigenvalues[1]).max(1e-12);
            if top.len() >= 3 && aniso > 0.2 {
                e1 * major[0] + e2 * major[1]
            } else {
                e1
            }
        }
        None => e1,
    };
    if x_hint.dot(&cam_x) < 0.0 {
        x_hint = -x_hint;
    }
    let rot = crate::hsr::ik::orientation_from_approach(&-up, &x_hint)
        .ok_or_else(|| DetokError::Shape("cannot build a grasp frame".into()))?;
    Ok(Isometry3::from_parts(Translation3::from(centre), rot))
}

/// The value with the most others within `±half_width`, refined to the median of that window.
fn densest_level(values: &[f64], half_width: f64) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let (mut best, mut best_count, mut j0, mut j1) = (0usize, 0usize, 0usize, 0usize);
    for i in 0..v.len() {
        while v[j0] < v[i] - half_width {
            j0 += 1;
        }
        while j1 < v.len() && v[j1] <= v[i] + half_width {
            j1 += 1;
        }
        if j1 - j0 > best_count {
            (best, best_count) = (i, j1 - j0);
        }
    }
    let window: Vec<f64> = v
        .iter()
        .copied()
        .filter(|x| (x - v[best]).abs() <= half_width)
        .collect();
    window[window.len() / 2]
}

/// Robust middle (2nd/98th percentiles) of values.
fn robust_mid(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let k = ((v.len() as f64) * 0.02).floor() as usize;
    0.5 * (v[k] + v[v.len() - 1 - k])
}

/// Push-from-behind and drawer-handle grasps, `camera_from_grasp`. The horizontal motion direction
/// comes from the fitted motion of the last step (`motion`).
pub fn side_grasp(
    surface: &ObjectSurface,
    up_in_camera: &Vector3<f64>,
    motion: &Isometry3<f64>,
    kind: GraspKind,
    top_band_m: f64,
) -> Result<Isometry3<f64>, DetokError> {
    let (up, pts) = unit_up_and_points(surface, up_in_camera)?;
    let n = pts.len() as f64;
    let mean: Vector3<f64> = pts.iter().sum::<Vector3<f64>>() / n;
    let flat = |v: Vector3<f64>| v - up * up.dot(&v);
    // Horizontal motion direction of the points' centre; toward the camera if the object barely moves.
    let moved = (motion * Point3::from(mean)).coords - mean;
    let toward_camera = flat(-mean)
        .try_normalize(1e-9)
        .unwrap_or_else(|| up.cross(&Vector3::x()));
    let dir = flat(moved).try_normalize(1e-4).unwrap_or(toward_camera);
    let heights: Vec<f64> = pts.iter().map(|p| p.dot(&up)).collect();
    let top_h = top_height(pts, &up);
    let bottom_h = surface
        .support_height_m
        .unwrap_or_else(|| heights.iter().copied().fold(f64::INFINITY, f64::min));
    let side = up.cross(&dir);
    let (position, approach) = match kind {
        GraspKind::DrawerHandle => {
            // The front faces the camera: outward is ± the motion axis, on the camera's side.
            let outward = if dir.dot(&toward_camera) >= 0.0 {
                dir
            } else {
                -dir
            };
            // The front plane: the densest level along outward (the handle stands out of it, an
            // open drawer's sides and inside spread behind it), not the maximum.
            let along: Vec<f64> = pts.iter().map(|p| p.dot(&outward)).collect();
            let front = densest_level(&along, 0.004);
            // Only the front of this drawer: the front of a closed drawer above or below is
            // coplanar, so the face is also kept within the tracked points' heights (plus 6 mm,
            // less than the gap between drawers).
            let heights = surface.tracked_in_camera.iter().map(|p| p.dot(&up));
            let h_lo = heights.clone().fold(f64::INFINITY, f64::min) - 0.006;
            let h_hi = heights.fold(f64::NEG_INFINITY, f64::max) + 0.006;
            let face: Vec<&Vector3<f64>> = pts
                .iter()
                .filter(|p| (p.dot(&outward) - front).abs() <= 0.003)
                .filter(|p| (h_lo..=h_hi).contains(&p.dot(&up)))
                .collect();
            if face.is_empty() {
                return Err(DetokError::Shape("no points on the drawer's front".into()));
            }
            let s_mid = robust_mid(face.iter().map(|p| p.dot(&side)).collect());
            let h_mid = robust_mid(face.iter().map(|p| p.dot(&up)).collect());
            let c = side * s_mid + up * h_mid + outward * (front + DRAWER_HANDLE_OFFSET_M);
            (c, -outward)
        }
        _ => {
            // Centre of the top, then behind the object by its footprint radius, at mid height.
            let top = top_face(surface, &up, top_h, top_band_m);
            let c_side = robust_mid(top.iter().map(|p| p.dot(&side)).collect());
            let c_dir = robust_mid(top.iter().map(|p| p.dot(&dir)).collect());
            let centre = side * c_side + dir * c_dir;
            let mut radii: Vec<f64> = pts.iter().map(|p| flat(*p - centre).norm()).collect();
            let footprint = crate::stats::percentile_nearest_rank(&mut radii, 0.98);
            let c = centre + up * (0.5 * (top_h + bottom_h)) - dir * footprint;
            (c, dir)
        }
    };
    let rot = crate::hsr::ik::orientation_from_approach(&approach, &up)
        .ok_or_else(|| DetokError::Shape("cannot build a grasp frame".into()))?;
    Ok(Isometry3::from_parts(Translation3::from(position), rot))
}

/// The step-0 images the de-tokenizer reads.
#[derive(Clone, Copy, Debug)]
pub struct Observation<'a> {
    pub camera: &'a PinholeCamera,
    /// Needed: the flow is lifted to 3D with it.
    pub depth: Option<&'a DepthMap>,
    /// Optional: fills depth holes at the object's rim for the grasp estimate.
    pub rgb: Option<&'a RgbImage>,
}

impl<'a> Observation<'a> {
    /// Camera and depth only.
    pub fn depth_only(camera: &'a PinholeCamera, depth: Option<&'a DepthMap>) -> Self {
        Self {
            camera,
            depth,
            rgb: None,
        }
    }
}

/// Stage 1: lift, fit the motion per step, carry the grasp. `tracks[t][n]` in pixels, step 0 first.
pub fn coarse_trajectory(
    obs: Observation<'_>,
    tracks: &[Vec<[f64; 2]>],
    visibility: Option<&[Vec<bool>]>,
    up_in_camera: &Vector3<f64>,
    grasp: GraspKind,
    motion: MotionKind,
    cfg: &DetokConfig,
) -> Result<CoarseTrajectory, DetokError> {
    let (camera, depth) = (obs.camera, obs.depth);
    // Before any solver: intrinsics in the physical range and tracks within any image's reach.
    camera
        .validate()
        .map_err(|e| DetokError::Shape(format!("camera: {e}")))?;
    crate::format::check_tracks(tracks).map_err(|e| DetokError::Shape(e.to_string()))?;
    let first = tracks.first().ok_or(DetokError::NoPoints)?;
    let vis0 = visibility.and_then(|v| v.first()).map(|v| v.as_slice());
    let lifted = lift_step0(depth, camera, first, vis0, &cfg.lift)?;
    let fits = fit_tracks(
        camera,
        &lifted.points_in_camera,
        tracks,
        visibility,
        &cfg.rigid,
    )?;
    let planar_frame = match (motion, cfg.planar_motion, lifted.centroid()) {
        (MotionKind::Planar, true, Some(c)) => PlanarFrame::new(up_in_camera, Vector3::from(c)),
        _ => None,
    };
    let fits = match planar_frame {
        Some(frame) => refit_tracks_planar(
            camera,
            &frame,
            &lifted.points_in_camera,
            tracks,
            visibility,
            fits,
            &cfg.rigid,
        ),
        None => fits,
    };
    let surface = match (depth, up_in_camera.try_normalize(1e-9)) {
        (Some(depth), Some(up)) if cfg.dense_surface => {
            ObjectSurface::dense(depth, obs.rgb, camera, first, &lifted, &up)
        }
        _ => ObjectSurface::from_lifted(&lifted),
    };
    let camera_from_grasp = match grasp {
        GraspKind::TopDown => top_down_grasp(&surface, up_in_camera, cfg.top_band_m)?,
        GraspKind::PushBehind | GraspKind::DrawerHandle => {
            let motion = fits.last().map_or_else(Isometry3::identity, |f| f.motion);
            side_grasp(&surface, up_in_camera, &motion, grasp, cfg.top_band_m)?
        }
    };
    let poses = fits
        .iter()
        .map(|f| pose_from_isometry(&(f.motion * camera_from_grasp)))
        .collect();
    Ok(CoarseTrajectory {
        camera_from_grasp,
        fits,
        poses,
        lifted,
    })
}

/// Up (world +z) in the camera frame from a row-major `world_from_camera`.
pub fn up_from_world_from_camera(m: &[[f64; 4]; 4]) -> Vector3<f64> {
    // camera_from_world rotation = Rᵀ; up_cam = Rᵀ z = third row of R.
    Vector3::new(m[2][0], m[2][1], m[2][2])
}

/// Up in the camera frame for an episode that records `world_from_camera` (world z up).
pub fn episode_up(ep: &crate::format::Episode) -> Option<Vector3<f64>> {
    ep.world_from_camera.as_ref().map(up_from_world_from_camera)
}

/// Translation (m) and rotation (rad) error between two poses.
pub fn pose_error(a: &EePose, b: &EePose) -> (f64, f64) {
    let ta = crate::hsr::isometry_from_pose(a);
    let tb = crate::hsr::isometry_from_pose(b);
    (
        (ta.translation.vector - tb.translation.vector).norm(),
        ta.rotation.angle_to(&tb.rotation),
    )
}

/// Rotation error (rad) of the motion relative to step 0: `angle(R_a,t R_a,0ᵀ, R_b,t R_b,0ᵀ)`;
/// independent of the grasp's roll about the approach axis (a convention for symmetric objects).
pub fn relative_rotation_error(a: &[EePose], b: &[EePose], t: usize) -> Option<f64> {
    let r = |p: &EePose| crate::hsr::isometry_from_pose(p).rotation;
    let (a0, at, b0, bt) = (r(a.first()?), r(a.get(t)?), r(b.first()?), r(b.get(t)?));
    Some((at * a0.inverse()).angle_to(&(bt * b0.inverse())))
}

/// Projects a camera-frame point to pixels (helper for tests and synthetic checks).
pub fn project_point(camera: &PinholeCamera, p: &Point3<f64>) -> Option<[f64; 2]> {
    camera.project([p.x, p.y, p.z])
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    /// A 6 × 4 × 5 cm box on a table 0.6 m in front of a camera looking down 40°: the camera, the
    /// depth, the tracked box points (camera frame), up and the true top-down grasp.
    pub(crate) fn synthetic_box() -> (
        PinholeCamera,
        DepthMap,
        Vec<Vector3<f64>>,
        Vector3<f64>,
        Isometry3<f64>,
    ) {
        let cam = PinholeCamera::centred(256, 256, 300.0);
        let tilt = 40f64.to_radians();
        // camera_from_world: world z up; camera looks along world +y, pitched down.
        let world_from_camera = Isometry3::from_parts(
            Translation3::new(0.0, -0.45, 0.40),
            UnitQuaternion::from_euler_angles(-std::f64::consts::FRAC_PI_2 - tilt, 0.0, 0.0),
        );
        let camera_from_world = world_from_camera.inverse();
        let (hx, hy, h) = (0.03, 0.02, 0.05);
        // Ray-cast the box and the table (z = 0) per pixel; track every 3rd box pixel.
        let o = world_from_camera.translation.vector;
        let mut depth = DepthMap {
            width: 256,
            height: 256,
            depth_m: vec![0.0; 256 * 256],
        };
        let mut pts = Vec::new();
        for v in 0..256 {
            for u in 0..256 {
                let dc = Vector3::new(
                    (u as f64 - cam.cx) / cam.fx,
                    (v as f64 - cam.cy) / cam.fy,
                    1.0,
                );
                let d = world_from_camera.rotation * dc;
                let (lo, hi) = ([-hx, -hy, 0.0], [hx, hy, h]);
                let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
                for k in 0..3 {
                    let (a, b) = ((lo[k] - o[k]) / d[k], (hi[k] - o[k]) / d[k]);
                    t0 = t0.max(a.min(b));
                    t1 = t1.min(a.max(b));
                }
                let table = -o.z / d.z;
                let (t, on_box) = if t0 <= t1 { (t0, true) } else { (table, false) };
                depth.depth_m[v * 256 + u] = t as f32;
                if on_box && u % 2 == 0 && v % 2 == 0 {
                    pts.push(dc * t);
                }
            }
        }
        let up = camera_from_world.rotation * Vector3::z();
        let grasp_world = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, h),
            crate::hsr::ik::orientation_from_approach(&-Vector3::z(), &Vector3::x()).unwrap(),
        );
        (cam, depth, pts, up, camera_from_world * grasp_world)
    }

    #[test]
    fn a_planar_instruction_keeps_the_height_of_noisy_tracks_of_a_slide() {
        let (cam, depth, pts, up, _) = synthetic_box();
        let across = up.cross(&Vector3::z()).normalize();
        let mut rng = crate::rng::Rng::new(5);
        let tracks: crate::flow::Tracks = (0..5)
            .map(|t| {
                let m = Isometry3::from_parts(
                    Translation3::from(across * (0.01 * t as f64)),
                    Default::default(),
                );
                let s = if t == 0 { 0.0 } else { 1.5 };
                pts.iter()
                    .map(|p| {
                        let u = project_point(&cam, &(m * Point3::from(*p))).unwrap();
                        [u[0] + s * rng.normal(), u[1] + s * rng.normal()]
                    })
                    .collect()
            })
            .collect();
        let fit = |motion| {
            coarse_trajectory(
                Observation::depth_only(&cam, Some(&depth)),
                &tracks,
                None,
                &up,
                GraspKind::PushBehind,
                motion,
                &DetokConfig::default(),
            )
            .unwrap()
        };
        let worst_lift_m = |c: &CoarseTrajectory| {
            let p0 = crate::hsr::isometry_from_pose(&c.poses[0])
                .translation
                .vector;
            c.poses
                .iter()
                .map(|p| {
                    let p = crate::hsr::isometry_from_pose(p).translation.vector;
                    up.dot(&(p - p0)).abs()
                })
                .fold(0.0, f64::max)
        };
        let (planar, free) = (fit(MotionKind::Planar), fit(MotionKind::Free));
        assert!(
            worst_lift_m(&planar) < 1e-6,
            "planar lift {}",
            worst_lift_m(&planar)
        );
        assert!(
            worst_lift_m(&free) > 1e-4,
            "the free fit of noisy tracks drifts in height"
        );
        // The planar motion is a rotation about up: the grasp's approach axis keeps its angle to up.
        let a0 = c_approach(&planar.poses[0]).dot(&up);
        for p in &planar.poses {
            assert!((c_approach(p).dot(&up) - a0).abs() < 1e-9);
        }
    }

    fn c_approach(p: &EePose) -> Vector3<f64> {
        crate::hsr::isometry_from_pose(p).rotation * Vector3::z()
    }

    #[test]
    fn grasp_is_top_centre_top_down_and_carried_by_the_motion() {
        let (cam, depth, pts, up, truth_grasp) = synthetic_box();
        let motion = Isometry3::from_parts(
            Translation3::new(0.03, 0.0, -0.02),
            UnitQuaternion::from_scaled_axis(up * 0.3),
        );
        let tracks: crate::flow::Tracks = (0..4)
            .map(|t| {
                let m = Isometry3::identity().lerp_slerp(&motion, t as f64 / 3.0);
                pts.iter()
                    .map(|p| project_point(&cam, &(m * Point3::from(*p))).unwrap())
                    .collect()
            })
            .collect();
        let c = coarse_trajectory(
            Observation::depth_only(&cam, Some(&depth)),
            &tracks,
            None,
            &up,
            GraspKind::TopDown,
            MotionKind::Free,
            &DetokConfig::default(),
        )
        .unwrap();
        let dp = (c.camera_from_grasp.translation.vector - truth_grasp.translation.vector).norm();
        assert!(dp < 0.004, "grasp point off by {dp} m");
        let approach = c.camera_from_grasp.rotation * Vector3::z();
        assert!(approach.dot(&-up) > 0.999, "approach {approach}");
        // Closing direction along the box's long (x) side, up to the gripper's symmetry.
        let x_est = c.camera_from_grasp.rotation * Vector3::x();
        let x_true = truth_grasp.rotation * Vector3::x();
        assert!(x_est.dot(&x_true).abs() > 0.98);
        let last = crate::hsr::isometry_from_pose(c.poses.last().unwrap());
        let expect = motion * c.camera_from_grasp;
        assert!((last.translation.vector - expect.translation.vector).norm() < 2e-3);
        assert!(last.rotation.angle_to(&expect.rotation) < 0.01);
        let carried = c.carry(&truth_grasp);
        let (et, er) = pose_error(
            carried.last().unwrap(),
            &crate::hsr::pose_from_isometry(&(motion * truth_grasp)),
        );
        assert!(et < 2e-3 && er < 0.01, "{et} {er}");
    }

    #[test]
    fn bad_input_gives_clear_errors() {
        let (cam, depth, pts, up, _) = synthetic_box();
        let tracks: crate::flow::Tracks = vec![
            pts.iter()
                .map(|p| project_point(&cam, &Point3::from(*p)).unwrap())
                .collect();
            3
        ];
        let e = coarse_trajectory(
            Observation::depth_only(&cam, None),
            &tracks,
            None,
            &up,
            GraspKind::TopDown,
            MotionKind::Free,
            &DetokConfig::default(),
        )
        .unwrap_err();
        assert!(e.to_string().contains("no depth"), "{e}");
        let empty = DepthMap {
            width: 256,
            height: 256,
            depth_m: vec![0.0; 256 * 256],
        };
        let e = coarse_trajectory(
            Observation::depth_only(&cam, Some(&empty)),
            &tracks,
            None,
            &up,
            GraspKind::TopDown,
            MotionKind::Free,
            &DetokConfig::default(),
        )
        .unwrap_err();
        assert!(matches!(e, DetokError::NoValidDepth { .. }), "{e}");
        let two: crate::flow::Tracks = tracks.iter().map(|s| s[..2].to_vec()).collect();
        let e = coarse_trajectory(
            Observation::depth_only(&cam, Some(&depth)),
            &two,
            None,
            &up,
            GraspKind::TopDown,
            MotionKind::Free,
            &DetokConfig::default(),
        )
        .unwrap_err();
        assert!(
            matches!(e, DetokError::TooFewPoints { usable: 2, .. }),
            "{e}"
        );
        let e = coarse_trajectory(
            Observation::depth_only(&cam, Some(&depth)),
            &[],
            None,
            &up,
            GraspKind::TopDown,
            MotionKind::Free,
            &DetokConfig::default(),
        )
        .unwrap_err();
        assert!(matches!(e, DetokError::NoPoints));
    }
}

#[cfg(test)]
mod grasp_kind_tests {
    use super::*;

    #[test]
    fn grasp_kind_follows_the_instruction() {
        assert_eq!(
            GraspKind::from_instruction("Could you open the top drawer?"),
            GraspKind::DrawerHandle
        );
        assert_eq!(
            GraspKind::from_instruction("slide the red block left"),
            GraspKind::PushBehind
        );
        assert_eq!(
            GraspKind::from_instruction("put the can into the bowl"),
            GraspKind::TopDown
        );
    }

    #[test]
    fn push_grasp_sits_behind_the_object_facing_the_push() {
        // A vertical cylinder of points (r 3 cm, h 8 cm) at 0.6 m, camera looking along +z, up = −y.
        let up = Vector3::new(0.0, -1.0, 0.0);
        let mut pts = Vec::new();
        for k in 0..24 {
            let a = k as f64 / 24.0 * std::f64::consts::TAU;
            for j in 0..5 {
                pts.push(Some([
                    0.03 * a.cos(),
                    -0.02 * j as f64,
                    0.6 + 0.03 * a.sin(),
                ]));
            }
            pts.push(Some([0.015 * a.cos(), -0.08, 0.6 + 0.015 * a.sin()]));
        }
        let lifted = LiftedPoints {
            points_in_camera: pts,
        };
        let motion = Isometry3::translation(0.1, 0.0, 0.0); // pushed to +x
        let g = side_grasp(
            &ObjectSurface::from_lifted(&lifted),
            &up,
            &motion,
            GraspKind::PushBehind,
            0.012,
        )
        .unwrap();
        let p = g.translation.vector;
        assert!(
            (p.x + 0.03).abs() < 0.004 && (p.z - 0.6).abs() < 0.004,
            "{p}"
        );
        assert!((p.y + 0.04).abs() < 0.004, "mid height {p}");
        assert!((g.rotation * Vector3::z()).x > 0.999);
    }
}
