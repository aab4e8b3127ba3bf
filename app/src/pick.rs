//! Picking on the CPU, no GPU readback: what lies under the cursor in the 3D view (the cloud point,
//! a 3D track) and in the image view (a 2D track).
//!
//! The 3D view's points are projected with the same orbit camera and aspect ratio the renderer
//! uses ([`ScreenProjector`]); the pick is the point within a few pixels of the cursor that is
//! nearest the eye (the one drawn on top), so it holds for a cloud drawn at any point budget. Tracks
//! are picked by their polylines' distance to the cursor, in screen points.

use egui::{Pos2, Rect};
use lilac_core::geometry::PointCloud;
use nalgebra::{Matrix4, Vector4};

use crate::render::OrbitCamera;

/// Maps points of the 3D view's scene (camera frame, metres) to screen points of its rect.
#[derive(Clone, Copy, Debug)]
pub struct ScreenProjector {
    clip_from_world: Matrix4<f32>,
    rect: Rect,
}

impl ScreenProjector {
    /// The projection of `camera` into `rect` (the 3D view's rect, as the renderer draws it).
    pub fn new(camera: &OrbitCamera, rect: Rect) -> Self {
        Self {
            clip_from_world: camera.clip_from_world(rect.width().max(1.0) / rect.height().max(1.0)),
            rect,
        }
    }

    /// The screen point of `p` and its distance along the view direction (clip w, metres);
    /// `None` behind the near plane.
    pub fn to_screen(&self, p: [f32; 3]) -> Option<(Pos2, f32)> {
        let clip = self.clip_from_world * Vector4::new(p[0], p[1], p[2], 1.0);
        if clip.w <= OrbitCamera::NEAR_PLANE_M {
            return None;
        }
        let (x, y) = (clip.x / clip.w, clip.y / clip.w);
        Some((
            Pos2::new(
                self.rect.left() + (x + 1.0) * 0.5 * self.rect.width(),
                self.rect.top() + (1.0 - y) * 0.5 * self.rect.height(),
            ),
            clip.w,
        ))
    }
}

/// Index of the cloud point drawn under `cursor`: of the points within `radius` screen points,
/// the one nearest the eye. `None` when none is that close.
pub fn pick_cloud_point(
    projector: &ScreenProjector,
    cloud: &PointCloud,
    cursor: Pos2,
    radius: f32,
) -> Option<usize> {
    let r2 = radius * radius;
    let mut best: Option<(usize, f32)> = None;
    for (i, p) in cloud.positions_in_camera.iter().enumerate() {
        let Some((s, depth)) = projector.to_screen(*p) else {
            continue;
        };
        if s.distance_sq(cursor) <= r2 && best.is_none_or(|(_, d)| depth < d) {
            best = Some((i, depth));
        }
    }
    best.map(|(i, _)| i)
}

/// Distance from `p` to the segment `a`–`b`.
fn segment_distance(p: Pos2, a: Pos2, b: Pos2) -> f32 {
    let ab = b - a;
    let len2 = ab.length_sq();
    let t = if len2 > 0.0 {
        ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    p.distance(a + ab * t)
}

/// Distance from `p` to a polyline (a single point counts too); `None` for an empty one.
fn polyline_distance(p: Pos2, points: &[Pos2]) -> Option<f32> {
    match points {
        [] => None,
        [a] => Some(p.distance(*a)),
        _ => points
            .windows(2)
            .map(|w| segment_distance(p, w[0], w[1]))
            .min_by(f32::total_cmp),
    }
}

/// The track whose polyline passes nearest `cursor`, within `radius`, and its distance;
/// `tracks[n]` are the screen points of track `n` (any number, empty for a track not drawn).
pub fn nearest_polyline(tracks: &[Vec<Pos2>], cursor: Pos2, radius: f32) -> Option<(usize, f32)> {
    tracks
        .iter()
        .enumerate()
        .filter_map(|(n, pts)| Some((n, polyline_distance(cursor, pts)?)))
        .filter(|(_, d)| *d <= radius)
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// [`nearest_polyline`]'s track.
pub fn pick_polyline(tracks: &[Vec<Pos2>], cursor: Pos2, radius: f32) -> Option<usize> {
    nearest_polyline(tracks, cursor, radius).map(|(n, _)| n)
}

/// Screen polylines of 3D tracks (`points_in_camera[t][n]`, `None` where a step has no 3D point),
/// one per track `n`, for [`pick_polyline`].
pub fn track_polylines_3d(
    projector: &ScreenProjector,
    points_in_camera: &[Vec<Option<[f64; 3]>>],
) -> Vec<Vec<Pos2>> {
    let n = points_in_camera.first().map_or(0, |s| s.len());
    (0..n)
        .map(|i| {
            points_in_camera
                .iter()
                .filter_map(|step| step.get(i).copied().flatten())
                .filter_map(|p| projector.to_screen([p[0] as f32, p[1] as f32, p[2] as f32]))
                .map(|(s, _)| s)
                .collect()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view() -> (OrbitCamera, Rect) {
        let camera = OrbitCamera {
            target: [0.0, 0.0, 1.0],
            distance: 1.0,
            yaw: 0.0,
            pitch: 0.0,
            ..OrbitCamera::default()
        };
        (
            camera,
            Rect::from_min_size(Pos2::new(10.0, 20.0), egui::vec2(400.0, 300.0)),
        )
    }

    #[test]
    fn the_point_under_the_cursor_is_the_one_nearest_the_eye() {
        let (camera, rect) = view();
        let proj = ScreenProjector::new(&camera, rect);
        // The orbit target projects to the centre of the rect.
        let (c, _) = proj.to_screen([0.0, 0.0, 1.0]).expect("in front");
        assert!(c.distance(rect.center()) < 0.5, "{c:?}");
        let cloud = PointCloud {
            // Two points on the same ray (the far one first), one off to the side.
            positions_in_camera: vec![[0.0, 0.0, 2.0], [0.0, 0.0, 1.5], [0.3, 0.0, 1.0]],
            colors: vec![[0; 3]; 3],
            pixels: None,
        };
        assert_eq!(pick_cloud_point(&proj, &cloud, c, 4.0), Some(1));
        let (side, _) = proj.to_screen([0.3, 0.0, 1.0]).expect("in front");
        assert!(side.x > c.x, "x right on screen");
        assert_eq!(
            pick_cloud_point(&proj, &cloud, side + egui::vec2(2.0, 1.0), 4.0),
            Some(2)
        );
        assert_eq!(
            pick_cloud_point(&proj, &cloud, Pos2::new(12.0, 22.0), 4.0),
            None
        );
    }

    #[test]
    fn tracks_are_picked_by_their_polyline() {
        let tracks = vec![
            vec![Pos2::new(0.0, 0.0), Pos2::new(100.0, 0.0)],
            vec![Pos2::new(0.0, 10.0), Pos2::new(100.0, 10.0)],
            vec![],
        ];
        assert_eq!(pick_polyline(&tracks, Pos2::new(50.0, 3.0), 5.0), Some(0));
        assert_eq!(pick_polyline(&tracks, Pos2::new(50.0, 7.0), 5.0), Some(1));
        assert_eq!(pick_polyline(&tracks, Pos2::new(50.0, 30.0), 5.0), None);
        let (camera, rect) = view();
        let proj = ScreenProjector::new(&camera, rect);
        let lines = track_polylines_3d(
            &proj,
            &[
                vec![Some([0.0, 0.0, 1.0]), None],
                vec![Some([0.1, 0.0, 1.0]), None],
            ],
        );
        assert_eq!(lines[0].len(), 2);
        assert!(lines[1].is_empty());
        assert_eq!(pick_polyline(&lines, rect.center(), 3.0), Some(0));
    }
}
