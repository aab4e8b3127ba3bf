//! Lifting 2D track points into the camera frame with a depth map.
//!
//! Depth at a sub-pixel position is the median of the valid readings in a small window around the
//! nearest pixel; the window grows (up to `max_radius_px`) until a reading is found, so isolated holes
//! are bridged while large holes give `None`. Readings far behind the window's nearest surface (depth
//! edges, where the window straddles object and background) are dropped before the median.

use crate::camera::PinholeCamera;
use crate::scene::DepthMap;

use super::DetokError;

/// How depth is read at track points.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LiftConfig {
    /// Radius of the first window (1 → 3 × 3).
    pub radius_px: i64,
    /// Largest radius tried before giving up on a point.
    pub max_radius_px: i64,
    /// Readings deeper than the window's nearest by more than this fraction are treated as background.
    pub edge_fraction: f64,
}

impl Default for LiftConfig {
    fn default() -> Self {
        Self {
            radius_px: 1,
            max_radius_px: 3,
            edge_fraction: 0.05,
        }
    }
}

/// Robust depth (metres) at a sub-pixel position; `None` when no valid reading lies within reach.
pub fn depth_at(depth: &DepthMap, pixel: [f64; 2], cfg: &LiftConfig) -> Option<f64> {
    // Windows never reach further than this; bounding the radii and the centre keeps every
    // `centre ± r` below i64 overflow for any finite input (1e19 included).
    const MAX_WINDOW_RADIUS_PX: i64 = 64;
    let max_r = cfg.max_radius_px.clamp(0, MAX_WINDOW_RADIUS_PX);
    let reach = (max_r + 1) as f64;
    let inside = |v: f64, side: usize| v.is_finite() && v >= -reach && v <= side as f64 + reach;
    if !(inside(pixel[0], depth.width as usize) && inside(pixel[1], depth.height as usize)) {
        return None;
    }
    let cx = pixel[0].round() as i64;
    let cy = pixel[1].round() as i64;
    let mut values: Vec<f32> = Vec::with_capacity(49);
    let mut r = cfg.radius_px.clamp(0, MAX_WINDOW_RADIUS_PX);
    while r <= max_r {
        values.clear();
        for y in cy - r..=cy + r {
            for x in cx - r..=cx + r {
                if let Some(d) = depth.get(x, y) {
                    values.push(d);
                }
            }
        }
        if !values.is_empty() {
            break;
        }
        r += 1;
    }
    if values.is_empty() {
        return None;
    }
    values.sort_by(|a, b| a.total_cmp(b));
    let nearest = values[0] as f64;
    let keep = values
        .iter()
        .take_while(|v| (**v as f64) <= nearest * (1.0 + cfg.edge_fraction))
        .count();
    let kept = &values[..keep.max(1)];
    let m = kept.len();
    let med = if m % 2 == 1 {
        kept[m / 2] as f64
    } else {
        0.5 * (kept[m / 2 - 1] as f64 + kept[m / 2] as f64)
    };
    Some(med)
}

/// Lifts each point (`None` where there is no depth) into the camera frame.
pub fn lift_points(
    depth: &DepthMap,
    camera: &PinholeCamera,
    points: &[[f64; 2]],
    cfg: &LiftConfig,
) -> Vec<Option<[f64; 3]>> {
    points
        .iter()
        .map(|p| depth_at(depth, *p, cfg).map(|d| camera.unproject(*p, d)))
        .collect()
}

/// The step-0 points lifted into the camera frame.
#[derive(Clone, Debug, PartialEq)]
pub struct LiftedPoints {
    /// `points_in_camera[n]`, `None` where point n has no depth (or is not visible at step 0).
    pub points_in_camera: Vec<Option<[f64; 3]>>,
}

impl LiftedPoints {
    /// Number of points with a 3D position.
    pub fn valid_count(&self) -> usize {
        self.points_in_camera.iter().filter(|p| p.is_some()).count()
    }

    /// Mean of the valid points.
    pub fn centroid(&self) -> Option<[f64; 3]> {
        let n = self.valid_count();
        if n == 0 {
            return None;
        }
        let mut s = [0.0; 3];
        for p in self.points_in_camera.iter().flatten() {
            for k in 0..3 {
                s[k] += p[k];
            }
        }
        Some([s[0] / n as f64, s[1] / n as f64, s[2] / n as f64])
    }
}

/// Lifts the step-0 track points (visible ones only) with `depth`; errors when nothing can be lifted.
pub fn lift_step0(
    depth: Option<&DepthMap>,
    camera: &PinholeCamera,
    points: &[[f64; 2]],
    visible: Option<&[bool]>,
    cfg: &LiftConfig,
) -> Result<LiftedPoints, DetokError> {
    let depth = depth.ok_or(DetokError::NoDepth)?;
    if points.is_empty() {
        return Err(DetokError::NoPoints);
    }
    if depth.width != camera.width || depth.height != camera.height {
        return Err(DetokError::DepthSize {
            depth_w: depth.width,
            depth_h: depth.height,
            cam_w: camera.width,
            cam_h: camera.height,
        });
    }
    let mut lifted = lift_points(depth, camera, points, cfg);
    if let Some(vis) = visible {
        for (p, v) in lifted.iter_mut().zip(vis) {
            if !*v {
                *p = None;
            }
        }
    }
    let out = LiftedPoints {
        points_in_camera: lifted,
    };
    if out.valid_count() == 0 {
        return Err(DetokError::NoValidDepth {
            points: points.len(),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane(w: u32, h: u32, d: f32) -> DepthMap {
        DepthMap {
            width: w,
            height: h,
            depth_m: vec![d; (w * h) as usize],
        }
    }

    #[test]
    fn bridges_small_holes_and_gives_none_for_big_ones() {
        let mut d = plane(20, 20, 0.8);
        // A single-pixel hole at (5, 5) and NaN next to it.
        d.depth_m[5 * 20 + 5] = 0.0;
        d.depth_m[5 * 20 + 6] = f32::NAN;
        let cfg = LiftConfig::default();
        assert!((depth_at(&d, [5.2, 4.9], &cfg).unwrap() - 0.8).abs() < 1e-6);
        // A 13 × 13 hole: the centre is farther than max_radius from any reading.
        for y in 3..16 {
            for x in 3..16 {
                d.depth_m[y * 20 + x] = 0.0;
            }
        }
        assert_eq!(depth_at(&d, [9.0, 9.0], &cfg), None);
        // Near the hole's border a reading is found.
        assert!(depth_at(&d, [4.0, 9.0], &cfg).is_some());
        // Outside the image: none.
        assert_eq!(depth_at(&d, [-10.0, 5.0], &cfg), None);
        assert_eq!(depth_at(&d, [f64::NAN, 5.0], &cfg), None);
    }

    #[test]
    fn huge_finite_pixels_and_radii_do_not_overflow() {
        let d = plane(20, 20, 0.8);
        let cfg = LiftConfig::default();
        for p in [
            [1e19, 5.0],
            [5.0, -1e19],
            [f64::MAX, f64::MAX],
            [9.2e18, 9.2e18],
        ] {
            assert_eq!(depth_at(&d, p, &cfg), None, "{p:?}");
        }
        let wide = LiftConfig {
            radius_px: i64::MAX - 1,
            max_radius_px: i64::MAX,
            edge_fraction: 0.05,
        };
        assert!(depth_at(&d, [5.0, 5.0], &wide).is_some());
    }

    #[test]
    fn median_ignores_background_at_depth_edges_and_noise() {
        let mut d = plane(10, 10, 2.0);
        for y in 0..10 {
            for x in 0..5 {
                d.depth_m[y * 10 + x] = 0.5 + 0.001 * ((x + y) % 3) as f32;
            }
        }
        // At the edge the window holds both surfaces; the object's depth wins.
        let z = depth_at(&d, [4.4, 5.0], &LiftConfig::default()).unwrap();
        assert!((z - 0.501).abs() < 0.0015, "{z}");
    }

    #[test]
    fn lifting_unprojects_and_reports_bad_input() {
        let cam = PinholeCamera::centred(20, 20, 100.0);
        let d = plane(20, 20, 1.0);
        let pts = [[9.5, 9.5], [19.5, 9.5]];
        let l = lift_step0(Some(&d), &cam, &pts, None, &LiftConfig::default()).unwrap();
        let p0 = l.points_in_camera[0].unwrap();
        assert!(p0[0].abs() < 1e-12 && (p0[2] - 1.0).abs() < 1e-12);
        let p1 = l.points_in_camera[1].unwrap();
        assert!((p1[0] - 0.1).abs() < 1e-12);

        assert!(matches!(
            lift_step0(None, &cam, &pts, None, &LiftConfig::default()),
            Err(DetokError::NoDepth)
        ));
        let empty = plane(20, 20, 0.0);
        let e = lift_step0(Some(&empty), &cam, &pts, None, &LiftConfig::default()).unwrap_err();
        assert!(matches!(e, DetokError::NoValidDepth { points: 2 }));
        assert!(e.to_string().contains("valid depth reading"), "{e}");
        let hidden = lift_step0(
            Some(&d),
            &cam,
            &pts,
            Some(&[false, true]),
            &LiftConfig::default(),
        )
        .unwrap();
        assert_eq!(hidden.valid_count(), 1);
    }
}
