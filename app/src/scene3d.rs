//! Builds the 3D view's scene description from the current episode: the coloured point cloud,
//! the camera frustum and axes, and (when present) 3D tracks and trajectories.

use crate::app::{CurrentEpisode, PersistedState};
use crate::render::{LineStrip, ViewScene};

/// The 3D scene for the current episode at `step`.
pub fn build_view_scene(cur: &CurrentEpisode, _step: usize, state: &PersistedState) -> ViewScene {
    let mut scene = ViewScene::default();
    if state.show_point_cloud && !cur.cloud.is_empty() {
        scene.point_cloud = Some((cur.cloud_id, cur.cloud.clone()));
    }
    scene.lines.extend(crate::view3d::frustum_lines(&cur.loaded.scene.camera, 0.3));
    scene.lines.extend(crate::view3d::axes_lines(0.1));
    let _ = LineStrip::default;
    scene
}
