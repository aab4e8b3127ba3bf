//! An orbit camera for the 3D view.
//!
//! Scene data lives in the OpenCV camera frame of the input image (x right, y down, z forward),
//! so "up" is `-y`. The view frame used here follows the same convention (x right, y down,
//! z forward), and the projection is a reverse-Z infinite perspective (depth 1 at the near
//! plane, 0 at infinity; wgpu's 0..1 depth range).

use nalgebra::{Matrix4, Point3, Vector3};
use serde::{Deserialize, Serialize};

use lilac_core::geometry::PointCloud;

/// World "up" in the OpenCV frame.
const WORLD_UP: Vector3<f32> = Vector3::new(0.0, -1.0, 0.0);
/// Pitch stays this far away from straight up/down so the view basis stays defined.
const PITCH_LIMIT_RAD: f32 = std::f32::consts::FRAC_PI_2 - 0.01;

/// Orbits around `target` at `distance` along the direction given by `yaw`/`pitch`.
///
/// `yaw = pitch = 0` looks along `+z` (the image's viewing direction); positive `pitch`
/// looks down (towards `+y`), positive `yaw` turns towards `+x`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OrbitCamera {
    /// Orbit centre in the world (OpenCV camera) frame, metres.
    pub target: [f32; 3],
    /// Distance from eye to target, metres.
    pub distance: f32,
    /// Rotation about world up, radians.
    pub yaw: f32,
    /// Elevation, radians; positive looks down.
    pub pitch: f32,
    /// Vertical field of view, radians.
    pub fov_y: f32,
}

impl Default for OrbitCamera {
    fn default() -> Self {
        Self {
            target: [0.0, 0.0, 1.0],
            distance: 1.5,
            yaw: 0.0,
            pitch: 0.2,
            fov_y: 50f32.to_radians(),
        }
    }
}

impl OrbitCamera {
    /// Near clipping plane, metres.
    pub const NEAR_PLANE_M: f32 = 0.01;
    const MIN_DISTANCE_M: f32 = 0.02;
    const MAX_DISTANCE_M: f32 = 1000.0;

    /// A camera that shows `cloud` roughly as the image does, from slightly above and behind
    /// the image camera. Falls back to [`Default`] for an empty cloud.
    pub fn framing_point_cloud(cloud: &PointCloud) -> Self {
        let Some(centroid) = cloud.centroid() else {
            return Self::default();
        };
        let target = [centroid[0] as f32, centroid[1] as f32, centroid[2] as f32];
        // Radius of the cloud around its centroid (robust: 90th percentile of a subsample).
        let stride = (cloud.len() / 4096).max(1);
        let mut dists: Vec<f32> = cloud
            .positions_in_camera
            .iter()
            .step_by(stride)
            .map(|p| {
                let d = [p[0] - target[0], p[1] - target[1], p[2] - target[2]];
                (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
            })
            .filter(|d| d.is_finite())
            .collect();
        dists.sort_by(f32::total_cmp);
        let radius_m = dists
            .get(dists.len() * 9 / 10)
            .copied()
            .unwrap_or(0.5)
            .max(0.05);
        let mut camera = Self {
            target,
            ..Self::default()
        };
        // Keep the eye at least slightly behind the image camera (z < 0) so the view matches the image.
        let fit_distance = radius_m / (0.5 * camera.fov_y).tan() * 1.1;
        camera.distance = fit_distance
            .max(target[2] + 0.3)
            .clamp(Self::MIN_DISTANCE_M, Self::MAX_DISTANCE_M);
        camera.pitch = 0.15;
        camera
    }

    /// Unit viewing direction (eye towards target) in the world frame.
    pub fn forward(&self) -> Vector3<f32> {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        Vector3::new(cp * sy, sp, cp * cy)
    }

    /// Eye position in the world frame.
    pub fn eye(&self) -> Vector3<f32> {
        Vector3::from(self.target) - self.distance * self.forward()
    }

    /// Right, down and forward unit vectors of the view frame, in world coordinates.
    pub fn basis(&self) -> [Vector3<f32>; 3] {
        let forward = self.forward();
        let right = forward.cross(&WORLD_UP).normalize();
        let down = forward.cross(&right);
        [right, down, forward]
    }

    /// Rigid transform from the world frame into the view frame (x right, y down, z forward).
    pub fn view_from_world(&self) -> Matrix4<f32> {
        let [right, down, forward] = self.basis();
        let eye = self.eye();
        #[rustfmt::skip]
        let m = Matrix4::new(
            right.x, right.y, right.z, -right.dot(&eye),
            down.x, down.y, down.z, -down.dot(&eye),
            forward.x, forward.y, forward.z, -forward.dot(&eye),
            0.0, 0.0, 0.0, 1.0,
        );
        m
    }

    /// Reverse-Z infinite perspective from the view frame (z forward, y down) to wgpu clip space
    /// (y up, depth in 0..1 with 1 at the near plane). `aspect` is width / height.
    pub fn clip_from_view(&self, aspect: f32) -> Matrix4<f32> {
        let focal = 1.0 / (0.5 * self.fov_y).tan();
        let aspect = if aspect.is_finite() && aspect > 0.0 {
            aspect
        } else {
            1.0
        };
        #[rustfmt::skip]
        let m = Matrix4::new(
            focal / aspect, 0.0, 0.0, 0.0,
            0.0, -focal, 0.0, 0.0,
            0.0, 0.0, 0.0, Self::NEAR_PLANE_M,
            0.0, 0.0, 1.0, 0.0,
        );
        m
    }

    /// `clip_from_view * view_from_world`.
    pub fn clip_from_world(&self, aspect: f32) -> Matrix4<f32> {
        self.clip_from_view(aspect) * self.view_from_world()
    }

    /// Focal length in pixels for a viewport `height_px` tall.
    pub fn focal_length_px(&self, height_px: f32) -> f32 {
        0.5 * height_px / (0.5 * self.fov_y).tan()
    }

    /// Orbits by a pointer drag of `delta_px` (pixels of a viewport `height_px` tall).
    pub fn orbit(&mut self, delta_px: [f32; 2], height_px: f32) {
        let rad_per_px = std::f32::consts::PI / height_px.max(1.0);
        self.yaw -= delta_px[0] * rad_per_px;
        self.pitch =
            (self.pitch - delta_px[1] * rad_per_px).clamp(-PITCH_LIMIT_RAD, PITCH_LIMIT_RAD);
    }

    /// Moves the target so that the scene follows a pointer drag of `delta_px`.
    pub fn pan(&mut self, delta_px: [f32; 2], height_px: f32) {
        let [right, down, _] = self.basis();
        let m_per_px = 2.0 * self.distance * (0.5 * self.fov_y).tan() / height_px.max(1.0);
        let shift = -(right * delta_px[0] + down * delta_px[1]) * m_per_px;
        for (t, s) in self.target.iter_mut().zip(shift.iter()) {
            *t += s;
        }
    }

    /// Zooms by `factor` (> 1 moves closer).
    pub fn zoom(&mut self, factor: f32) {
        if factor.is_finite() && factor > 0.0 {
            self.distance =
                (self.distance / factor).clamp(Self::MIN_DISTANCE_M, Self::MAX_DISTANCE_M);
        }
    }

    /// Projects a world point to normalised device coordinates (x right, y up); `None` behind the eye.
    pub fn project_to_ndc(&self, point_world: [f32; 3], aspect: f32) -> Option<[f32; 3]> {
        let clip = self.clip_from_world(aspect) * Point3::from(point_world).to_homogeneous();
        (clip.w > Self::NEAR_PLANE_M).then(|| [clip.x / clip.w, clip.y / clip.w, clip.z / clip.w])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_view_looks_like_the_image() {
        let camera = OrbitCamera {
            pitch: 0.0,
            ..OrbitCamera::default()
        };
        // A point right of and below the target appears right and below (ndc y down is negative).
        let ndc = camera.project_to_ndc([0.1, 0.1, 1.0], 1.0).unwrap();
        assert!(ndc[0] > 0.0 && ndc[1] < 0.0, "{ndc:?}");
        // Reverse-Z: nearer points have larger depth, all in 0..1.
        let near = camera.project_to_ndc([0.0, 0.0, 0.5], 1.0).unwrap();
        let far = camera.project_to_ndc([0.0, 0.0, 5.0], 1.0).unwrap();
        assert!(
            near[2] > far[2] && far[2] > 0.0 && near[2] <= 1.0,
            "{near:?} {far:?}"
        );
        // Behind the eye.
        assert!(camera.project_to_ndc([0.0, 0.0, -1.0], 1.0).is_none());
    }

    #[test]
    fn view_from_world_is_rigid_and_puts_target_ahead() {
        let camera = OrbitCamera {
            yaw: 0.7,
            pitch: -0.4,
            distance: 2.0,
            ..OrbitCamera::default()
        };
        let m = camera.view_from_world();
        let r = m.fixed_view::<3, 3>(0, 0);
        assert!((r * r.transpose() - nalgebra::Matrix3::identity()).norm() < 1e-5);
        assert!((r.determinant() - 1.0).abs() < 1e-5);
        let target_view = m * Point3::from(camera.target).to_homogeneous();
        assert!(target_view.x.abs() < 1e-5 && target_view.y.abs() < 1e-5);
        assert!((target_view.z - 2.0).abs() < 1e-5);
    }

    #[test]
    fn framing_puts_eye_behind_image_camera() {
        let cloud = PointCloud {
            positions_in_camera: vec![[-0.5, -0.4, 1.5], [0.5, 0.4, 2.5], [0.0, 0.0, 2.0]],
            colors: vec![[255, 0, 0]; 3],
            pixels: None,
        };
        let camera = OrbitCamera::framing_point_cloud(&cloud);
        assert!(camera.eye().z < 0.0, "eye {:?}", camera.eye());
        assert!(
            camera.eye().y < 0.0,
            "eye should be slightly above (y up is negative): {:?}",
            camera.eye()
        );
        for p in &cloud.positions_in_camera {
            let ndc = camera.project_to_ndc(*p, 4.0 / 3.0).unwrap();
            assert!(ndc[0].abs() < 1.0 && ndc[1].abs() < 1.0, "{p:?} -> {ndc:?}");
        }
    }

    #[test]
    fn orbit_pan_zoom_change_the_view() {
        let mut camera = OrbitCamera::default();
        camera.orbit([100.0, 0.0], 500.0);
        assert!(camera.yaw < 0.0);
        camera.orbit([0.0, 1e6], 500.0);
        assert!(camera.pitch >= -PITCH_LIMIT_RAD);
        let before = camera.target;
        camera.pan([10.0, 0.0], 500.0);
        assert_ne!(before, camera.target);
        let d = camera.distance;
        camera.zoom(2.0);
        assert!((camera.distance - d / 2.0).abs() < 1e-6);
        let json = serde_json::to_string(&camera).unwrap();
        let back: OrbitCamera = serde_json::from_str(&json).unwrap();
        assert_eq!(back, camera);
    }
}
