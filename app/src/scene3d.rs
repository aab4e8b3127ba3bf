//! Builds the 3D view's scene from the current episode and its predictions: the coloured point
//! cloud, the camera frustum and axes, the 3D tracks (the selected one highlighted), the
//! end-effector trajectory with gripper frames and the HSR drawn from primitives at the current
//! step.

use lilac_core::hsr::shapes::{placed_shapes, LinkShape, PlacedShape, Primitive};
use lilac_core::hsr::{isometry_from_pose, HsrFk};
use lilac_core::pipeline::TrajectoryOutput;
use nalgebra::{Isometry3, Matrix4};

use crate::app::state::{CurrentEpisode, FlowPanel, PersistedState};
use crate::flow_worker::FlowSlot;
use crate::render::{LineStrip, MeshInstance, MeshShape, ViewScene};
use crate::theme::{self, rgba, slot_color};

fn column_major(m: &Isometry3<f64>) -> [[f32; 4]; 4] {
    let h: Matrix4<f32> = m.to_homogeneous().cast();
    h.into()
}

fn f32x3(p: [f64; 3]) -> [f32; 3] {
    [p[0] as f32, p[1] as f32, p[2] as f32]
}

/// 3D tracks: one polyline per point through the steps it has a 3D position for.
pub fn track_lines(points_in_camera: &[Vec<Option<[f64; 3]>>], color: [u8; 4]) -> Vec<LineStrip> {
    let n = points_in_camera.first().map_or(0, |s| s.len());
    (0..n)
        .filter_map(|i| {
            let pts: Vec<[f32; 3]> = points_in_camera
                .iter()
                .filter_map(|step| step.get(i).copied().flatten())
                .map(f32x3)
                .collect();
            (pts.len() >= 2).then_some(LineStrip {
                points: pts,
                color,
                width_px: 1.5,
            })
        })
        .collect()
}

/// Track `n`'s 3D polyline, highlighted (the linked selection); `None` with fewer than 2 points.
pub fn selected_track_line(
    points_in_camera: &[Vec<Option<[f64; 3]>>],
    n: usize,
) -> Option<LineStrip> {
    let points: Vec<[f32; 3]> = points_in_camera
        .iter()
        .filter_map(|step| step.get(n).copied().flatten())
        .map(f32x3)
        .collect();
    (points.len() >= 2).then_some(LineStrip {
        points,
        color: rgba(theme::SELECTED_TRACK),
        width_px: 4.0,
    })
}

/// The end-effector path and a small gripper frame (axes) at every pose.
pub fn trajectory_lines(
    poses: &[lilac_core::format::EePose],
    color: [u8; 4],
    frames: bool,
) -> Vec<LineStrip> {
    let mut out = vec![LineStrip {
        points: poses.iter().map(|p| f32x3(p.position)).collect(),
        color,
        width_px: 3.0,
    }];
    if frames {
        for p in poses {
            out.extend(crate::view3d::axes_lines_at(
                column_major(&isometry_from_pose(p)),
                0.03,
                1.5,
            ));
        }
    }
    out
}

/// The HSR at whole-body configuration `q` (index `step` of the plan), in the image's camera frame.
pub fn robot_meshes(traj: &TrajectoryOutput, step: usize) -> Vec<MeshInstance> {
    robot_shapes(traj, step)
        .iter()
        .map(|p| {
            let [r, g, b] = p.shape.color;
            MeshInstance::scaled(
                mesh_shape(p.shape),
                column_major(&p.frame_from_shape),
                size_f32(p),
                [r, g, b, 255],
            )
        })
        .collect()
}

/// The ghost trail: the robot at the plan's other steps (every `every`-th, never the current one)
/// as thin outlines of its shapes' boxes, so it never hides the current pose.
pub fn robot_ghost_lines(
    traj: &TrajectoryOutput,
    current: usize,
    every: usize,
    color: [u8; 4],
) -> Vec<LineStrip> {
    let n = traj.plan.trajectory.points.len();
    let mut out = Vec::new();
    for step in (0..n).step_by(every.max(1)) {
        if step == current {
            continue;
        }
        for p in robot_shapes(traj, step) {
            out.extend(box_outline(&p.frame_from_shape, size_f32(&p), color));
        }
    }
    out
}

/// The 12 edges of a box of `size` centred at `camera_from_box`, as 4 strips.
fn box_outline(camera_from_box: &Isometry3<f64>, size: [f32; 3], color: [u8; 4]) -> Vec<LineStrip> {
    let h = [
        size[0] as f64 / 2.0,
        size[1] as f64 / 2.0,
        size[2] as f64 / 2.0,
    ];
    let corner = |sx: f64, sy: f64, sz: f64| {
        let p = camera_from_box * nalgebra::Point3::new(sx * h[0], sy * h[1], sz * h[2]);
        [p.x as f32, p.y as f32, p.z as f32]
    };
    let strip = |points: Vec<[f32; 3]>| LineStrip {
        points,
        color,
        width_px: 1.0,
    };
    vec![
        // Bottom and top rings.
        strip(vec![
            corner(-1.0, -1.0, -1.0),
            corner(1.0, -1.0, -1.0),
            corner(1.0, 1.0, -1.0),
            corner(-1.0, 1.0, -1.0),
            corner(-1.0, -1.0, -1.0),
        ]),
        strip(vec![
            corner(-1.0, -1.0, 1.0),
            corner(1.0, -1.0, 1.0),
            corner(1.0, 1.0, 1.0),
            corner(-1.0, 1.0, 1.0),
            corner(-1.0, -1.0, 1.0),
        ]),
        // Two zig-zags give the four vertical edges.
        strip(vec![corner(-1.0, -1.0, -1.0), corner(-1.0, -1.0, 1.0)]),
        strip(vec![corner(1.0, -1.0, -1.0), corner(1.0, -1.0, 1.0)]),
        strip(vec![corner(1.0, 1.0, -1.0), corner(1.0, 1.0, 1.0)]),
        strip(vec![corner(-1.0, 1.0, -1.0), corner(-1.0, 1.0, 1.0)]),
    ]
}

/// Each shape of the HSR at plan step `step`, in the image's camera frame.
fn robot_shapes(traj: &TrajectoryOutput, step: usize) -> Vec<PlacedShape> {
    let Some(wp) = traj
        .plan
        .trajectory
        .points
        .get(step.min(traj.plan.trajectory.points.len().saturating_sub(1)))
    else {
        return Vec::new();
    };
    let config = traj.start.with_whole_body(&wp.positions);
    placed_shapes(&HsrFk::new(&config), &traj.camera_from_odom)
}

/// The app's mesh for a shape's primitive.
fn mesh_shape(shape: &LinkShape) -> MeshShape {
    match shape.primitive {
        Primitive::Box { .. } => MeshShape::Box,
        Primitive::Cylinder { .. } => MeshShape::Cylinder,
    }
}

/// A shape's size (m) as the renderer takes it.
fn size_f32(p: &PlacedShape) -> [f32; 3] {
    p.size_m.map(|s| s as f32)
}

/// The 3D scene for the current episode at `step`.
pub fn build_view_scene(
    cur: &CurrentEpisode,
    step: usize,
    state: &PersistedState,
    flow: &FlowPanel,
) -> ViewScene {
    let mut scene = ViewScene::default();
    if state.show_point_cloud && !cur.cloud.is_empty() {
        scene.point_cloud = Some((cur.cloud_id, cur.cloud.clone()));
    }
    scene.lines.extend(crate::view3d::frustum_lines(
        &cur.loaded.scene.camera,
        crate::view3d::FRUSTUM_DEPTH_M,
    ));
    scene.lines.extend(crate::view3d::axes_lines(0.1));
    if state.show_ground_truth {
        if let Some(gt) = &cur.loaded.episode.ee_trajectory {
            scene
                .lines
                .extend(trajectory_lines(gt, rgba(theme::GROUND_TRUTH), false));
        }
    }
    for slot in FlowSlot::ALL {
        if !flow.show.get(&slot).copied().unwrap_or(false) {
            continue;
        }
        let Some(Some(Ok(traj))) = flow
            .results
            .get(&slot)
            .map(|r| r.trajectory.as_ref().map(|t| t.as_ref()))
        else {
            continue;
        };
        let color = rgba(slot_color(slot));
        scene
            .lines
            .extend(track_lines(&traj.points_in_camera, color));
        if let Some(n) = cur.selected_track {
            scene
                .lines
                .extend(selected_track_line(&traj.points_in_camera, n));
        }
        let robot_slot = slot == flow.robot_slot;
        scene
            .lines
            .extend(trajectory_lines(&traj.ee_poses, color, robot_slot));
        if robot_slot && state.show_robot {
            scene.meshes.extend(robot_meshes(traj, step));
            if state.ghost_every > 0 {
                let [r, g, b, _] = color;
                scene.lines.extend(robot_ghost_lines(
                    traj,
                    step,
                    state.ghost_every,
                    [r / 2 + 60, g / 2 + 60, b / 2 + 60, 255],
                ));
            }
        }
    }
    scene
}
