//! Geometry: depth unprojection into coloured point clouds (camera frame, OpenCV convention).

use crate::camera::PinholeCamera;
use crate::scene::{DepthMap, RgbImage};

/// A coloured point cloud; `positions_in_camera` in metres.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointCloud {
    pub positions_in_camera: Vec<[f32; 3]>,
    pub colors: Vec<[u8; 3]>,
    /// For a cloud unprojected from a depth image: the pixel each point came from (a renderer
    /// can draw such a cloud as a surface mesh over the image grid). `None` for other clouds.
    pub pixels: Option<PixelGrid>,
}

/// The image grid behind a [`PointCloud`] unprojected from a depth image.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PixelGrid {
    pub width: u32,
    pub height: u32,
    /// Per point (same order as the cloud), its pixel's index `y * width + x`.
    pub pixel_of_point: Vec<u32>,
}

impl PixelGrid {
    /// Per pixel (`y * width + x`), the index of its point, or `None` where the pixel has none
    /// (invalid depth). Indices out of the grid are ignored.
    pub fn point_of_pixel(&self) -> Vec<Option<u32>> {
        let mut out = vec![None; self.width as usize * self.height as usize];
        for (point, &pixel) in self.pixel_of_point.iter().enumerate() {
            if let Some(slot) = out.get_mut(pixel as usize) {
                *slot = Some(point as u32);
            }
        }
        out
    }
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

/// Unprojects every valid depth pixel into the camera frame, coloured from `rgb`, and records
/// each point's pixel ([`PointCloud::pixels`]). Invalid depth (0, NaN, negative) is skipped.
pub fn unproject(depth: &DepthMap, rgb: &RgbImage, camera: &PinholeCamera) -> PointCloud {
    let w = depth.width as usize;
    let h = depth.height as usize;
    let mut cloud = PointCloud {
        positions_in_camera: Vec::with_capacity(w * h),
        colors: Vec::with_capacity(w * h),
        pixels: None,
    };
    let mut pixel_of_point = Vec::with_capacity(w * h);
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
            pixel_of_point.push((y * w + x) as u32);
        }
    }
    cloud.pixels = Some(PixelGrid {
        width: depth.width,
        height: depth.height,
        pixel_of_point,
    });
    cloud
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unprojection_records_each_points_pixel_and_skips_invalid_depth() {
        // 3 × 2 pixels; (1, 0) has no depth.
        let depth = DepthMap {
            width: 3,
            height: 2,
            depth_m: vec![1.0, 0.0, 1.2, 1.5, f32::NAN, 2.0],
        };
        let rgb = RgbImage::from_fn(3, 2, |x, y| image::Rgb([x as u8 * 10, y as u8 * 10, 7]));
        let cloud = unproject(&depth, &rgb, &PinholeCamera::centred(3, 2, 2.0));
        let grid = cloud.pixels.as_ref().expect("a depth cloud has its pixels");
        assert_eq!((grid.width, grid.height), (3, 2));
        assert_eq!(grid.pixel_of_point, vec![0, 2, 3, 5]);
        assert_eq!(cloud.colors[1], [20, 0, 7]);
        assert_eq!(cloud.positions_in_camera[3][2], 2.0);
        assert_eq!(
            grid.point_of_pixel(),
            vec![Some(0), None, Some(1), Some(2), None, Some(3)]
        );
    }
}
