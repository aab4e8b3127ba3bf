//! Where the object is when nothing says so: a target box proposed from depth alone.
//!
//! A loose RGB-D frame (a TUM, SUN or NYU frame, a photo dropped on the booth) has no tracks, no
//! target box and no arrow, so the offline proposer has no query points to run the flow model on.
//! Tabletop scenes have a simple structure that depth shows without any learned model: a support
//! surface (table, floor) that is the largest plane in view, and objects standing on it. This
//! module finds them:
//!
//! 1. **Points.** Every `stride`-th pixel with a valid reading is lifted into the camera frame,
//!    `p = depth · K⁻¹ [u, v, 1]ᵀ` (about 10,000 points whatever the image size).
//! 2. **Support plane.** RANSAC over triples of points (fixed seed, [`RANSAC_ITERATIONS`]): the
//!    plane with the most points within [`PLANE_TOLERANCE_M`] (plus 1 % of their depth, for the
//!    sensor's noise growing with range), refined by least squares over its inliers. Its normal is
//!    turned towards the camera, so "height above the plane" is positive on the camera's side.
//! 3. **Object pixels.** Points between [`MIN_HEIGHT_M`] and [`MAX_HEIGHT_M`] above the plane.
//! 4. **Objects.** 4-connected components of object pixels on the strided grid whose neighbours
//!    are also close in depth (a jump over [`MAX_DEPTH_STEP_M`] separates objects); components
//!    covering less than [`MIN_AREA_FRACTION`] or more than [`MAX_AREA_FRACTION`] of the image,
//!    or touching three image borders, are dropped.
//! 5. **The proposal** is the remaining component nearest the image centre (a photographer
//!    centres what matters), its pixel bounds padded by one stride.
//!
//! It does not read the instruction: with several objects on the table it may box the wrong one,
//! which is exactly what the person correcting the arrow then fixes (drag the box or the arrow).

use crate::camera::PinholeCamera;
use crate::rng::Rng;
use crate::scene::DepthMap;

/// RANSAC draws of three points.
pub const RANSAC_ITERATIONS: usize = 300;
/// A point within this distance of the plane (plus 1 % of its depth) supports it, metres.
pub const PLANE_TOLERANCE_M: f64 = 0.008;
/// Object points stand at least this high above the support plane, metres.
pub const MIN_HEIGHT_M: f64 = 0.015;
/// ... and at most this high (taller is a wall, a person, a shelf), metres.
pub const MAX_HEIGHT_M: f64 = 0.45;
/// Neighbouring grid points further apart in depth belong to different objects, metres.
pub const MAX_DEPTH_STEP_M: f64 = 0.04;
/// Smallest object kept, as a fraction of the image's pixels.
pub const MIN_AREA_FRACTION: f64 = 0.002;
/// Largest object kept, as a fraction of the image's pixels.
pub const MAX_AREA_FRACTION: f64 = 0.30;
/// Points lifted, about.
const TARGET_POINTS: f64 = 10_000.0;

/// A plane `n · p = d` with unit normal `n` in the camera frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    pub normal: [f64; 3],
    pub offset_m: f64,
}

impl Plane {
    /// Signed distance of a camera-frame point, metres (positive on the camera's side).
    pub fn height_m(&self, p: [f64; 3]) -> f64 {
        dot(self.normal, p) - self.offset_m
    }
}

/// An object found on the support plane.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectProposal {
    /// Pixel box `[x0, y0, x1, y1]`.
    pub bbox: [f64; 4],
    /// Grid points in the component (each stands for `stride²` pixels).
    pub grid_points: usize,
    pub support: Plane,
}

/// Why no object was proposed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ProposalError {
    #[error("the depth image is {depth_w}×{depth_h} but the camera is {cam_w}×{cam_h}")]
    SizeMismatch {
        depth_w: u32,
        depth_h: u32,
        cam_w: u32,
        cam_h: u32,
    },
    #[error("too few valid depth readings ({valid}) to find the support surface")]
    TooFewReadings { valid: usize },
    #[error("no support surface found in the depth image")]
    NoPlane,
    #[error("nothing stands on the support surface (no object {MIN_HEIGHT_M}–{MAX_HEIGHT_M} m above it)")]
    NoObject,
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn tolerance_m(p: [f64; 3]) -> f64 {
    PLANE_TOLERANCE_M + 0.01 * p[2]
}

/// The least-squares plane through points (the normal is the covariance's smallest eigenvector).
fn fit_plane(points: &[[f64; 3]]) -> Option<Plane> {
    if points.len() < 3 {
        return None;
    }
    let n = points.len() as f64;
    let c = points.iter().fold([0.0; 3], |a, p| {
        [a[0] + p[0] / n, a[1] + p[1] / n, a[2] + p[2] / n]
    });
    let mut cov = nalgebra::Matrix3::<f64>::zeros();
    for p in points {
        let d = nalgebra::Vector3::new(p[0] - c[0], p[1] - c[1], p[2] - c[2]);
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let (i, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let v = eig.eigenvectors.column(i);
    let normal = [v[0], v[1], v[2]];
    let len = dot(normal, normal).sqrt();
    if !(len.is_finite() && len > 1e-12) {
        return None;
    }
    let normal = [normal[0] / len, normal[1] / len, normal[2] / len];
    Some(Plane {
        normal,
        offset_m: dot(normal, c),
    })
}

/// The support plane of `points` (RANSAC, then least squares over the inliers), normal towards
/// the camera at the origin.
pub fn support_plane(points: &[[f64; 3]], seed: u64) -> Option<Plane> {
    if points.len() < 3 {
        return None;
    }
    let mut rng = Rng::new(seed);
    let mut best: Option<(usize, Plane)> = None;
    for _ in 0..RANSAC_ITERATIONS {
        let (a, b, c) = (
            points[rng.below(points.len())],
            points[rng.below(points.len())],
            points[rng.below(points.len())],
        );
        let nrm = cross(sub(b, a), sub(c, a));
        let len = dot(nrm, nrm).sqrt();
        if len.is_nan() || len <= 1e-9 {
            continue;
        }
        let normal = [nrm[0] / len, nrm[1] / len, nrm[2] / len];
        let plane = Plane {
            normal,
            offset_m: dot(normal, a),
        };
        let count = points
            .iter()
            .filter(|&&p| plane.height_m(p).abs() <= tolerance_m(p))
            .count();
        if best.as_ref().is_none_or(|(n, _)| count > *n) {
            best = Some((count, plane));
        }
    }
    let (_, rough) = best?;
    let inliers: Vec<[f64; 3]> = points
        .iter()
        .copied()
        .filter(|&p| rough.height_m(p).abs() <= tolerance_m(p))
        .collect();
    let mut plane = fit_plane(&inliers).unwrap_or(rough);
    // The camera (the origin) is on the positive side.
    if -plane.offset_m < 0.0 {
        plane = Plane {
            normal: [-plane.normal[0], -plane.normal[1], -plane.normal[2]],
            offset_m: -plane.offset_m,
        };
    }
    Some(plane)
}

/// The object nearest the image centre standing on the support plane (see the module docs).
pub fn propose_object(
    depth: &DepthMap,
    camera: &PinholeCamera,
) -> Result<ObjectProposal, ProposalError> {
    if depth.width != camera.width || depth.height != camera.height {
        return Err(ProposalError::SizeMismatch {
            depth_w: depth.width,
            depth_h: depth.height,
            cam_w: camera.width,
            cam_h: camera.height,
        });
    }
    let (w, h) = (depth.width as usize, depth.height as usize);
    let stride = (((w * h) as f64 / TARGET_POINTS).sqrt().floor() as usize).max(1);
    let (gw, gh) = (w.div_ceil(stride), h.div_ceil(stride));
    // The lifted point of each grid cell, where there is a reading.
    let mut grid: Vec<Option<[f64; 3]>> = vec![None; gw * gh];
    for gy in 0..gh {
        for gx in 0..gw {
            let (x, y) = (gx * stride, gy * stride);
            if let Some(d) = depth.get(x as i64, y as i64) {
                grid[gy * gw + gx] = Some(camera.unproject([x as f64, y as f64], d as f64));
            }
        }
    }
    let points: Vec<[f64; 3]> = grid.iter().flatten().copied().collect();
    if points.len() < 50 {
        return Err(ProposalError::TooFewReadings {
            valid: points.len(),
        });
    }
    let plane = support_plane(&points, 0x0b1ec7).ok_or(ProposalError::NoPlane)?;
    let is_object: Vec<bool> = grid
        .iter()
        .map(|p| {
            p.is_some_and(|p| {
                let z = plane.height_m(p);
                z >= MIN_HEIGHT_M.max(tolerance_m(p)) && z <= MAX_HEIGHT_M
            })
        })
        .collect();
    // Connected components (4-neighbours, close in depth).
    let mut label = vec![usize::MAX; gw * gh];
    let mut best: Option<(f64, ObjectProposal)> = None;
    let (cx, cy) = (w as f64 / 2.0, h as f64 / 2.0);
    let diag = ((w * w + h * h) as f64).sqrt();
    let cell_px = (stride * stride) as f64;
    let mut stack = Vec::new();
    for start in 0..gw * gh {
        if !is_object[start] || label[start] != usize::MAX {
            continue;
        }
        label[start] = start;
        stack.push(start);
        let (mut n, mut sx, mut sy) = (0usize, 0.0, 0.0);
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        while let Some(i) = stack.pop() {
            let (gx, gy) = (i % gw, i / gw);
            n += 1;
            sx += gx as f64;
            sy += gy as f64;
            x0 = x0.min(gx);
            y0 = y0.min(gy);
            x1 = x1.max(gx);
            y1 = y1.max(gy);
            let zi = grid[i].map_or(0.0, |p| p[2]);
            let mut visit = |j: usize| {
                if is_object[j]
                    && label[j] == usize::MAX
                    && grid[j].is_some_and(|p| (p[2] - zi).abs() <= MAX_DEPTH_STEP_M)
                {
                    label[j] = start;
                    stack.push(j);
                }
            };
            if gx > 0 {
                visit(i - 1);
            }
            if gx + 1 < gw {
                visit(i + 1);
            }
            if gy > 0 {
                visit(i - gw);
            }
            if gy + 1 < gh {
                visit(i + gw);
            }
        }
        let area = n as f64 * cell_px / (w * h) as f64;
        let borders = [x0 == 0, y0 == 0, x1 + 1 == gw, y1 + 1 == gh]
            .iter()
            .filter(|b| **b)
            .count();
        if !(MIN_AREA_FRACTION..=MAX_AREA_FRACTION).contains(&area) || borders >= 3 {
            continue;
        }
        let (mx, my) = (
            (sx / n as f64 + 0.5) * stride as f64,
            (sy / n as f64 + 0.5) * stride as f64,
        );
        let dist = ((mx - cx).powi(2) + (my - cy).powi(2)).sqrt() / diag;
        let s = stride as f64;
        let proposal = ObjectProposal {
            bbox: [
                (x0 as f64 * s - s).max(0.0),
                (y0 as f64 * s - s).max(0.0),
                ((x1 + 1) as f64 * s + s).min(w as f64),
                ((y1 + 1) as f64 * s + s).min(h as f64),
            ],
            grid_points: n,
            support: plane,
        };
        if best.as_ref().is_none_or(|(d, _)| dist < *d) {
            best = Some((dist, proposal));
        }
    }
    best.map(|(_, p)| p).ok_or(ProposalError::NoObject)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A camera 0.8 m above a table, looking down at 40° below the horizon; depth of the table
    /// plane, and of an upright box (`height_m` tall) over the pixel rectangle `rect`.
    fn scene(rect: Option<[usize; 4]>, height_m: f64) -> (DepthMap, PinholeCamera) {
        let camera = PinholeCamera {
            width: 160,
            height: 120,
            fx: 140.0,
            fy: 140.0,
            cx: 80.0,
            cy: 60.0,
        };
        let tilt = 40f64.to_radians();
        // Table normal in the camera frame (y down, z forward): up = (0, -cos, -sin).
        let up = [0.0, -tilt.cos(), -tilt.sin()];
        let cam_height = 0.8;
        let mut depth_m = vec![0.0f32; 160 * 120];
        for y in 0..120 {
            for x in 0..160 {
                let ray = [(x as f64 - 80.0) / 140.0, (y as f64 - 60.0) / 140.0, 1.0];
                let inside = rect.is_some_and(|r| x >= r[0] && x < r[2] && y >= r[1] && y < r[3]);
                // Plane at height `hgt` above the table: up·p = hgt - cam_height.
                let hgt = if inside { height_m } else { 0.0 };
                let denom = dot(up, ray);
                if denom < -1e-6 {
                    let t = (hgt - cam_height) / denom;
                    depth_m[y * 160 + x] = t as f32;
                }
            }
        }
        (
            DepthMap {
                width: 160,
                height: 120,
                depth_m,
            },
            camera,
        )
    }

    #[test]
    fn the_box_on_the_table_is_found() {
        let rect = [60, 50, 90, 75];
        let (depth, camera) = scene(Some(rect), 0.08);
        let p = propose_object(&depth, &camera).expect("an object");
        let b = p.bbox;
        for (got, want) in b.iter().zip(rect) {
            assert!((got - want as f64).abs() <= 4.0, "{b:?} vs {rect:?}");
        }
        // The support normal points up, towards the camera.
        assert!(p.support.normal[1] < 0.0, "{:?}", p.support);
    }

    #[test]
    fn a_bare_table_and_empty_depth_propose_nothing() {
        let (depth, camera) = scene(None, 0.0);
        assert_eq!(
            propose_object(&depth, &camera),
            Err(ProposalError::NoObject)
        );
        let empty = DepthMap {
            width: 160,
            height: 120,
            depth_m: vec![0.0; 160 * 120],
        };
        assert!(matches!(
            propose_object(&empty, &camera),
            Err(ProposalError::TooFewReadings { valid: 0 })
        ));
        let small = DepthMap {
            width: 10,
            height: 10,
            depth_m: vec![1.0; 100],
        };
        assert!(matches!(
            propose_object(&small, &camera),
            Err(ProposalError::SizeMismatch { .. })
        ));
    }

    #[test]
    fn of_two_objects_the_one_nearer_the_centre_is_proposed() {
        let (mut depth, camera) = scene(Some([70, 50, 92, 70]), 0.06);
        let (other, _) = scene(Some([5, 90, 30, 110]), 0.06);
        for y in 90..110 {
            for x in 5..30 {
                depth.depth_m[y * 160 + x] = other.depth_m[y * 160 + x];
            }
        }
        let p = propose_object(&depth, &camera).expect("an object");
        assert!(p.bbox[0] > 60.0 && p.bbox[2] < 100.0, "{:?}", p.bbox);
    }
}
