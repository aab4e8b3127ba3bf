//! The target object's visible surface from the depth map, for the grasp estimate.
//!
//! The tracked points are a sparse sample of the object (N = 32 in the benchmark); the top centre or
//! the front of the object estimated from them alone is off by about a centimetre. The depth map holds
//! every visible pixel of the object: [`ObjectSurface::dense`] grows the tracked points into all depth
//! pixels around them that lie on the same surface (within a distance of some tracked point that
//! adapts to the points' spacing) and above the supporting surface, whose height it reads from a ring
//! of pixels around the object. When that gives too little, the sparse tracked points are used.

use nalgebra::Vector3;

use crate::camera::PinholeCamera;
use crate::scene::{DepthMap, RgbImage};

use super::lift::LiftedPoints;

/// Object points within this height of the supporting surface count as the surface, metres.
const SUPPORT_CLEARANCE_M: f64 = 0.004;
/// The most pixels examined around an object (larger regions are subsampled).
const MAX_PIXELS: usize = 40_000;

/// Points of the target's visible surface in the camera frame.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectSurface {
    pub points_in_camera: Vec<Vector3<f64>>,
    /// For dense points, each point's pixel; empty for the sparse tracked points.
    pub pixels: Vec<[i64; 2]>,
    /// The camera of `pixels` (dense surfaces only).
    pub camera: Option<PinholeCamera>,
    /// The tracked points the surface was grown from (equal to `points_in_camera` when sparse).
    pub tracked_in_camera: Vec<Vector3<f64>>,
    /// Height (along up, camera frame) of the surface the object stands on, when it could be read.
    pub support_height_m: Option<f64>,
}

impl ObjectSurface {
    /// Whether the points came from the depth map, each with its pixel (else they are the tracked
    /// points alone).
    pub fn is_dense(&self) -> bool {
        self.camera.is_some() && self.pixels.len() == self.points_in_camera.len()
    }

    /// The camera rays (z = 1) through the four corners of point `k`'s pixel, so a surface can be
    /// measured by the area its pixels cover rather than by their centres (dense surfaces only).
    pub fn pixel_corner_rays(&self, k: usize) -> Option<[Vector3<f64>; 4]> {
        let (cam, [u, v]) = (self.camera.as_ref()?, *self.pixels.get(k)?);
        let ray = |du: f64, dv: f64| {
            Vector3::new(
                (u as f64 + du - cam.cx) / cam.fx,
                (v as f64 + dv - cam.cy) / cam.fy,
                1.0,
            )
        };
        Some([
            ray(-0.5, -0.5),
            ray(0.5, -0.5),
            ray(-0.5, 0.5),
            ray(0.5, 0.5),
        ])
    }

    /// The tracked points alone.
    pub fn from_lifted(lifted: &LiftedPoints) -> Self {
        let tracked: Vec<Vector3<f64>> = lifted
            .points_in_camera
            .iter()
            .flatten()
            .map(|p| Vector3::new(p[0], p[1], p[2]))
            .collect();
        Self {
            points_in_camera: tracked.clone(),
            tracked_in_camera: tracked,
            pixels: Vec::new(),
            camera: None,
            support_height_m: None,
        }
    }

    /// The depth pixels of the object around the tracked points `pixels` (step 0, image pixels; their
    /// lifted 3D positions in `lifted`, same order). `up` is the unit up direction in the camera frame.
    ///
    /// With the colour image `rgb`, depth holes next to the object (sensors drop pixels at depth
    /// edges, so the object's far rim is often missing) are filled from the neighbouring object pixel
    /// when their colour is closer to the object's than to the background's.
    pub fn dense(
        depth: &DepthMap,
        rgb: Option<&RgbImage>,
        camera: &PinholeCamera,
        pixels: &[[f64; 2]],
        lifted: &LiftedPoints,
        up: &Vector3<f64>,
    ) -> Self {
        let sparse = Self::from_lifted(lifted);
        let seeds: Vec<([f64; 2], Vector3<f64>)> = pixels
            .iter()
            .zip(&lifted.points_in_camera)
            .filter_map(|(px, p)| p.map(|p| (*px, Vector3::new(p[0], p[1], p[2]))))
            .filter(|(px, _)| px[0].is_finite() && px[1].is_finite())
            .collect();
        if seeds.len() < 3 {
            return sparse;
        }
        // Reach: a little more than the spacing of the tracked points, so the grown region covers the
        // object between them but does not jump to a neighbour.
        let mut spacing: Vec<f64> = seeds
            .iter()
            .enumerate()
            .map(|(i, (_, a))| {
                seeds
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j != i)
                    .map(|(_, (_, b))| (a - b).norm())
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        spacing.sort_by(f64::total_cmp);
        let reach = (1.5 * spacing[(spacing.len() - 1) * 9 / 10]).clamp(0.008, 0.04);

        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for (px, _) in &seeds {
            x0 = x0.min(px[0]);
            y0 = y0.min(px[1]);
            x1 = x1.max(px[0]);
            y1 = y1.max(px[1]);
        }
        let (x0, y0, x1, y1) = (x0 - 1.5, y0 - 1.5, x1 + 1.5, y1 + 1.5);
        let ring = ((x1 - x0).max(y1 - y0) * 0.5).max(3.0);
        let clamp_x = |v: f64| v.round().clamp(0.0, depth.width as f64 - 1.0) as i64;
        let clamp_y = |v: f64| v.round().clamp(0.0, depth.height as f64 - 1.0) as i64;
        let (ox0, ox1) = (clamp_x(x0 - ring), clamp_x(x1 + ring));
        let (oy0, oy1) = (clamp_y(y0 - ring), clamp_y(y1 + ring));
        let area = ((ox1 - ox0 + 1) * (oy1 - oy0 + 1)).max(1) as usize;
        let stride = ((area as f64 / MAX_PIXELS as f64).sqrt().ceil() as i64).max(1);

        // Per examined pixel: its class and, for object pixels, the depth.
        let (gw, gh) = (
            ((ox1 - ox0) / stride + 1) as usize,
            ((oy1 - oy0) / stride + 1) as usize,
        );
        let mut class = vec![Class::Hole; gw * gh];
        let mut object_depth = vec![0f32; gw * gh];
        let mut object: Vec<(Vector3<f64>, [i64; 2])> = Vec::new();
        let mut support = Vec::new();
        for gy in 0..gh {
            for gx in 0..gw {
                let (x, y) = (ox0 + gx as i64 * stride, oy0 + gy as i64 * stride);
                let Some(d) = depth.get(x, y) else { continue };
                let (u, v) = (x as f64, y as f64);
                let p = camera.unproject([u, v], d as f64);
                let p = Vector3::new(p[0], p[1], p[2]);
                let near = seeds
                    .iter()
                    .map(|(_, s)| (p - s).norm())
                    .fold(f64::INFINITY, f64::min);
                let inside = u >= x0 && u <= x1 && v >= y0 && v <= y1;
                let k = gy * gw + gx;
                if inside && near <= reach {
                    object.push((p, [x, y]));
                    class[k] = Class::Object;
                    object_depth[k] = d;
                } else {
                    class[k] = Class::Background;
                    if !inside && near > reach {
                        support.push(p.dot(up));
                    }
                }
            }
        }
        if let (Some(rgb), 1) = (rgb, stride) {
            object.extend(fill_holes(
                rgb,
                camera,
                &class,
                &object_depth,
                (gw, gh),
                (ox0, oy0),
            ));
        }
        let lowest_seed = seeds
            .iter()
            .map(|(_, s)| s.dot(up))
            .fold(f64::INFINITY, f64::min);
        let support_height_m = (support.len() >= 8)
            .then(|| {
                support.sort_by(f64::total_cmp);
                support[support.len() / 2]
            })
            // The ring read something else (a wall, the cabinet around a drawer): no support.
            .filter(|h| *h <= lowest_seed + 0.01 && *h >= lowest_seed - 0.3);
        if let Some(h) = support_height_m {
            object.retain(|(p, _)| p.dot(up) > h + SUPPORT_CLEARANCE_M);
        }
        if object.len() < seeds.len() {
            return Self {
                support_height_m,
                ..sparse
            };
        }
        let (points_in_camera, pixels) = object.into_iter().unzip();
        Self {
            points_in_camera,
            pixels,
            camera: Some(*camera),
            tracked_in_camera: sparse.tracked_in_camera,
            support_height_m,
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Class {
    Hole,
    Object,
    Background,
}

/// Object points for the depth holes that touch object pixels and look like them: a hole takes the
/// depth of its object neighbours when its colour is nearer to theirs than to its background
/// neighbours' (or, without background neighbours, within a fixed colour distance).
fn fill_holes(
    rgb: &RgbImage,
    camera: &PinholeCamera,
    class: &[Class],
    object_depth: &[f32],
    (gw, gh): (usize, usize),
    (ox, oy): (i64, i64),
) -> Vec<(Vector3<f64>, [i64; 2])> {
    let colour = |gx: usize, gy: usize| -> Option<[f64; 3]> {
        let (x, y) = (ox + gx as i64, oy + gy as i64);
        if x < 0 || y < 0 || x >= rgb.width() as i64 || y >= rgb.height() as i64 {
            return None;
        }
        let p = rgb.get_pixel(x as u32, y as u32).0;
        Some([p[0] as f64, p[1] as f64, p[2] as f64])
    };
    let dist = |a: [f64; 3], b: [f64; 3]| {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    let mut out = Vec::new();
    for gy in 0..gh {
        for gx in 0..gw {
            if class[gy * gw + gx] != Class::Hole {
                continue;
            }
            let Some(c) = colour(gx, gy) else { continue };
            let (mut obj, mut bg) = (Vec::new(), Vec::new());
            for (dx, dy) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
                let (nx, ny) = (gx as i64 + dx, gy as i64 + dy);
                if nx < 0 || ny < 0 || nx >= gw as i64 || ny >= gh as i64 {
                    continue;
                }
                let (nx, ny) = (nx as usize, ny as usize);
                let k = ny * gw + nx;
                match (class[k], colour(nx, ny)) {
                    (Class::Object, Some(nc)) => obj.push((dist(c, nc), object_depth[k])),
                    (Class::Background, Some(nc)) => bg.push(dist(c, nc)),
                    _ => {}
                }
            }
            let Some(&(d_obj, depth_m)) = obj.iter().min_by(|a, b| a.0.total_cmp(&b.0)) else {
                continue;
            };
            let d_bg = bg.iter().copied().fold(f64::INFINITY, f64::min);
            let looks_like_object = if d_bg.is_finite() {
                d_obj < d_bg
            } else {
                d_obj < 40.0
            };
            if looks_like_object {
                let (x, y) = (ox + gx as i64, oy + gy as i64);
                let p = camera.unproject([x as f64, y as f64], depth_m as f64);
                out.push((Vector3::new(p[0], p[1], p[2]), [x, y]));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 4 cm cube standing on a plane 0.6 m away, seen straight down (camera along +z, up = −z).
    #[test]
    fn dense_surface_covers_the_object_and_reads_the_support() {
        let cam = PinholeCamera::centred(64, 64, 80.0);
        let table_m = 0.6;
        let top_m = 0.56;
        let mut depth = DepthMap {
            width: 64,
            height: 64,
            depth_m: vec![table_m as f32; 64 * 64],
        };
        // The cube covers pixels where |x|, |y| ≤ 0.02 at depth 0.56.
        let mut object_pixels = Vec::new();
        for v in 0..64 {
            for u in 0..64 {
                let (x, y) = ((u as f64 - cam.cx) / cam.fx, (v as f64 - cam.cy) / cam.fy);
                if (x * top_m).abs() <= 0.02 && (y * top_m).abs() <= 0.02 {
                    depth.depth_m[v * 64 + u] = top_m as f32;
                    object_pixels.push([u as f64, v as f64]);
                }
            }
        }
        // Tracked points on a checkerboard of the object's pixels (they span its extent).
        let seeds: Vec<[f64; 2]> = object_pixels
            .iter()
            .filter(|p| (p[0] + p[1]) as i64 % 2 == 0)
            .copied()
            .collect();
        let lifted = LiftedPoints {
            points_in_camera: seeds
                .iter()
                .map(|p| Some(cam.unproject(*p, top_m)))
                .collect(),
        };
        let up = Vector3::new(0.0, 0.0, -1.0);
        let s = ObjectSurface::dense(&depth, None, &cam, &seeds, &lifted, &up);
        assert!(s.is_dense());
        assert_eq!(s.points_in_camera.len(), object_pixels.len());
        let support = s.support_height_m.unwrap();
        assert!((support + table_m).abs() < 1e-6, "{support}");
        // Holes at the object's rim are filled when the colour image says they are object.
        let mut holed = depth.clone();
        let mut rgb = RgbImage::from_pixel(64, 64, image::Rgb([120, 120, 120]));
        for p in &object_pixels {
            rgb.put_pixel(p[0] as u32, p[1] as u32, image::Rgb([200, 30, 30]));
        }
        let top_row = object_pixels.iter().map(|p| p[1]).fold(f64::MAX, f64::min);
        let rim: Vec<&[f64; 2]> = object_pixels.iter().filter(|p| p[1] == top_row).collect();
        for p in &rim {
            holed.depth_m[p[1] as usize * 64 + p[0] as usize] = 0.0;
        }
        // The background just beyond the rim is missing too (a shadowed edge).
        for p in &rim {
            holed.depth_m[(p[1] as usize - 1) * 64 + p[0] as usize] = 0.0;
        }
        let seeds_left: Vec<[f64; 2]> = seeds.iter().filter(|p| p[1] != top_row).copied().collect();
        let lifted_left = LiftedPoints {
            points_in_camera: seeds_left
                .iter()
                .map(|p| Some(cam.unproject(*p, top_m)))
                .collect(),
        };
        let without = ObjectSurface::dense(&holed, None, &cam, &seeds_left, &lifted_left, &up);
        let with = ObjectSurface::dense(&holed, Some(&rgb), &cam, &seeds_left, &lifted_left, &up);
        // One pixel row of rim restored, none of the shadowed background.
        assert_eq!(
            with.points_in_camera.len(),
            without.points_in_camera.len() + rim.len()
        );
        // Too few tracked points: the sparse fallback.
        let two = LiftedPoints {
            points_in_camera: lifted.points_in_camera[..2].to_vec(),
        };
        let s = ObjectSurface::dense(&depth, None, &cam, &seeds[..2], &two, &up);
        assert!(!s.is_dense() && s.points_in_camera.len() == 2);
    }
}
