//! The 3D view widget: orbit/pan/zoom input and the egui-wgpu paint callback, plus helpers
//! that build line strips for common scene furniture (camera frustum, coordinate axes).

use lilac_core::camera::PinholeCamera;

use crate::render::{LineStrip, OrbitCamera, ViewCallback, ViewScene};

/// Depth of the drawn image-camera frustum, metres.
pub const FRUSTUM_DEPTH_M: f32 = 0.3;
// The frustum and axis colours are defined with the others in `crate::theme`.
pub use crate::theme::{AXIS_COLORS, FRUSTUM_COLOR};

/// Shows the 3D view filling the available space.
///
/// Input: primary drag orbits; secondary or middle drag, or shift + primary drag, pans;
/// scroll (or pinch) zooms; double-click re-frames the point cloud.
pub fn view3d_ui(ui: &mut egui::Ui, camera: &mut OrbitCamera, scene: ViewScene) -> egui::Response {
    let size = ui.available_size().max(egui::vec2(64.0, 64.0));
    let (rect, response) = ui.allocate_exact_size(size, egui::Sense::click_and_drag());
    handle_camera_input(ui, &response, camera, &scene);
    let callback = ViewCallback {
        view_id: response.id.value(),
        rect,
        camera: *camera,
        scene,
    };
    ui.painter()
        .add(egui_wgpu::Callback::new_paint_callback(rect, callback));
    response
}

/// Applies orbit, pan and zoom gestures on `response` to `camera`.
pub fn handle_camera_input(
    ui: &egui::Ui,
    response: &egui::Response,
    camera: &mut OrbitCamera,
    scene: &ViewScene,
) {
    let height = response.rect.height().max(1.0);
    let delta = response.drag_delta();
    let shift = ui.input(|i| i.modifiers.shift);
    if response.dragged_by(egui::PointerButton::Secondary)
        || response.dragged_by(egui::PointerButton::Middle)
        || (shift && response.dragged_by(egui::PointerButton::Primary))
    {
        camera.pan([delta.x, delta.y], height);
    } else if response.dragged_by(egui::PointerButton::Primary) {
        camera.orbit([delta.x, delta.y], height);
    }
    if response.contains_pointer() {
        let (scroll_y, pinch) = ui.input(|i| (i.smooth_scroll_delta.y, i.zoom_delta()));
        let factor = (scroll_y * 0.002).exp() * pinch;
        if (factor - 1.0).abs() > 1e-6 {
            camera.zoom(factor);
        }
    }
    if response.double_clicked() {
        *camera = match &scene.point_cloud {
            Some((_, cloud)) => OrbitCamera::framing_point_cloud(cloud),
            None => OrbitCamera::default(),
        };
    }
}

/// The image camera's frustum at the origin of the scene (the camera frame), `depth_m` deep:
/// the far rectangle and the four rays from the optical centre to its corners.
pub fn frustum_lines(camera: &PinholeCamera, depth_m: f32) -> Vec<LineStrip> {
    let (w, h) = (camera.width as f64, camera.height as f64);
    let corners: Vec<[f32; 3]> = [
        [-0.5, -0.5],
        [w - 0.5, -0.5],
        [w - 0.5, h - 0.5],
        [-0.5, h - 0.5],
    ]
    .iter()
    .map(|&px| {
        let p = camera.unproject(px, depth_m as f64);
        [p[0] as f32, p[1] as f32, p[2] as f32]
    })
    .collect();
    let width_px = 1.5;
    let mut strips = vec![LineStrip {
        points: vec![corners[0], corners[1], corners[2], corners[3], corners[0]],
        color: FRUSTUM_COLOR,
        width_px,
    }];
    strips.extend(corners.iter().map(|&c| LineStrip {
        points: vec![[0.0; 3], c],
        color: FRUSTUM_COLOR,
        width_px,
    }));
    strips
}

/// Coordinate axes of the scene frame (x red, y green, z blue), `length_m` long.
pub fn axes_lines(length_m: f32) -> Vec<LineStrip> {
    const IDENTITY: [[f32; 4]; 4] = [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ];
    axes_lines_at(IDENTITY, length_m, 2.5)
}

/// Axes of a frame posed by the column-major `world_from_frame` (e.g. a gripper pose).
pub fn axes_lines_at(
    world_from_frame: [[f32; 4]; 4],
    length_m: f32,
    width_px: f32,
) -> Vec<LineStrip> {
    let origin = [
        world_from_frame[3][0],
        world_from_frame[3][1],
        world_from_frame[3][2],
    ];
    (0..3)
        .map(|axis| {
            let column = world_from_frame[axis];
            let tip = [
                origin[0] + length_m * column[0],
                origin[1] + length_m * column[1],
                origin[2] + length_m * column[2],
            ];
            LineStrip {
                points: vec![origin, tip],
                color: AXIS_COLORS[axis],
                width_px,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frustum_corners_reproject_to_image_corners() {
        let camera = PinholeCamera::centred(640, 480, 500.0);
        let strips = frustum_lines(&camera, FRUSTUM_DEPTH_M);
        assert_eq!(strips.len(), 5);
        assert_eq!(strips[0].points.len(), 5);
        let top_left = strips[0].points[0];
        assert!((top_left[2] - 0.3).abs() < 1e-6);
        let px = camera
            .project([top_left[0] as f64, top_left[1] as f64, top_left[2] as f64])
            .unwrap();
        assert!(
            (px[0] + 0.5).abs() < 1e-3 && (px[1] + 0.5).abs() < 1e-3,
            "{px:?}"
        );
        assert!(strips[1..].iter().all(|s| s.points[0] == [0.0; 3]));
    }

    #[test]
    fn axes_follow_the_frame() {
        // A frame translated to (1, 2, 3) and rotated 90° about z: its x axis points along world y.
        let pose = [
            [0.0, 1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [1.0, 2.0, 3.0, 1.0],
        ];
        let axes = axes_lines_at(pose, 0.5, 2.0);
        assert_eq!(axes[0].points, vec![[1.0, 2.0, 3.0], [1.0, 2.5, 3.0]]);
        assert_eq!(axes[1].points[1], [0.5, 2.0, 3.0]);
        assert_eq!(axes[2].color, AXIS_COLORS[2]);
        assert_eq!(axes_lines(0.1).len(), 3);
    }
}
