//! Geometry: depth unprojection into coloured point clouds (camera frame, OpenCV convention).

use crate::camera::PinholeCamera;
use crate::scene::{DepthMap, RgbImage};

/// A coloured point cloud; `positions_in_camera` in metres.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointCloud {
    pub positions_in_camera: Vec<[f32; 3]>,
    pub colors: Vec<[u8; 3]>,
}

impl PointCloud {
    pub fn len(&self) -> usize {
        self.positions_in_camera.len()
    }

    pub fn is_empty(&self) -> bool {
        self.positions_in_camera.is_empty()
    }

    /// Mean position (metres); `None` for an empty cloud.
    pub fn centroid(&self) -> Option<[f64; 3]> {
        if self.is_empty() {
            return None;
        }
        let mut s = [0.0f64; 3];
        for p in &self.positions_in_camera {
            for k in 0..3 {
                s[k] += p[k] as f64;
            }
        }
        let n = self.len() as f64;
        Some([s[0] / n, s[1] / n, s[2] / n])
    }
}

/// Unprojects every valid depth pixel into the camera frame, coloured from `rgb`.
/// Invalid depth (0, NaN, negative) is skipped.
pub fn unproject(depth: &DepthMap, rgb: &RgbImage, camera: &PinholeCamera) -> PointCloud {
    let w = depth.width as usize;
    let h = depth.height as usize;
    let mut cloud = PointCloud {
        positions_in_camera: Vec::with_capacity(w * h),
        colors: Vec::with_capacity(w * h),
    };
    let inv_fx = 1.0 / camera.fx as f32;
    let inv_fy = 1.0 / camera.fy as f32;
    let (cx, cy) = (camera.cx as f32, camera.cy as f32);
    let rgb_raw = rgb.as_raw();
    let same_size = rgb.width() as usize == w && rgb.height() as usize == h;
    for y in 0..h {
        let ry = (y as f32 - cy) * inv_fy;
        let row = &depth.depth_m[y * w..(y + 1) * w];
        for (x, &z) in row.iter().enumerate() {
            if !(z > 0.0 && z.is_finite()) {
                continue;
            }
            cloud
                .positions_in_camera
                .push([(x as f32 - cx) * inv_fx * z, ry * z, z]);
            let c = if same_size {
                let i = (y * w + x) * 3;
                [rgb_raw[i], rgb_raw[i + 1], rgb_raw[i + 2]]
            } else {
                [200, 200, 200]
            };
            cloud.colors.push(c);
        }
    }
    cloud
}
