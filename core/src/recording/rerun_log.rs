//! The Rerun side of [`super`]: a [`Recording`] logged into a `RecordingStream` that writes an
//! `.rrd` file or streams to a running viewer over gRPC ([`RecordTarget`]).

use std::path::PathBuf;
use std::time::Duration;

use nalgebra::{Isometry3, UnitQuaternion, Vector3};

use super::{edit_kind_name, EditStep};
use crate::flow::Tracks;
use crate::format::LoadedEpisode;
use crate::hsr::kinematics::WHOLE_BODY_JOINTS;
use crate::hsr::shapes::{placed_shapes, Primitive};
use crate::hsr::smooth::{executed_joint_names, HAND_MOTOR};
use crate::hsr::{isometry_from_pose, HsrConfiguration, HsrFk};
use crate::pipeline::TrajectoryOutput;
use crate::visual_prompt::Arrow;

/// Where a running Rerun viewer listens by default (`rerun` with no arguments).
pub const DEFAULT_VIEWER_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

/// Samples per second of the executed plan on the `plan_time` timeline.
pub const PLAN_SAMPLE_HZ: f64 = 10.0;

/// The application id of every recording (what the viewer groups recordings by).
const APPLICATION_ID: &str = "lilac-studio";

/// How long a stream waits for a viewer to take the data before it reports failure.
const STREAM_FLUSH_TIMEOUT: Duration = Duration::from_secs(10);

const ARROW_RED: [u8; 3] = [230, 60, 40];
const ARROW_IN_USE_MAGENTA: [u8; 3] = [230, 70, 200];
const TRACK_YELLOW: [u8; 3] = [250, 200, 40];
const EE_PATH_BLUE: [u8; 3] = [80, 200, 255];
const GROUND_TRUTH_GREEN: [u8; 3] = [120, 220, 120];
const EDIT_PATH_ORANGE: [u8; 3] = [255, 150, 40];
const TARGET_BOX_CYAN: [u8; 3] = [60, 220, 230];
const AXIS_COLOURS: [[u8; 3]; 3] = [[230, 50, 50], [50, 200, 50], [60, 90, 240]];

fn rgb(c: [u8; 3]) -> rerun::Color {
    rerun::Color::from_rgb(c[0], c[1], c[2])
}

/// Where a recording goes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RecordTarget {
    /// An `.rrd` file (created or replaced).
    File(PathBuf),
    /// A running viewer's gRPC proxy, e.g. [`DEFAULT_VIEWER_URL`].
    Viewer { url: String },
}

impl std::fmt::Display for RecordTarget {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::File(p) => write!(f, "{}", p.display()),
            Self::Viewer { url } => write!(f, "the viewer at {url}"),
        }
    }
}

/// What goes into a recording.
pub struct Recording<'a> {
    pub loaded: &'a LoadedEpisode,
    /// The instruction in use (after edits).
    pub instruction: &'a str,
    /// The arrow in use (after edits); the episode's own MLLM arrow is logged beside it.
    pub arrow: Option<Arrow>,
    /// The flow of the arrow in use.
    pub tracks: &'a Tracks,
    /// Its trajectory and robot plan (`None` without depth).
    pub trajectory: Option<&'a TrajectoryOutput>,
    /// The `edit` timeline ([`super::replay_edits`]); empty for none.
    pub edits: &'a [EditStep],
    /// Keep every n-th valid depth pixel in the point cloud (1 = all).
    pub cloud_stride: usize,
}

/// What a recording held.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordSummary {
    pub steps: usize,
    pub points: usize,
    /// Points of the `edit` timeline (edits + 1, or 0 without a history).
    pub edit_steps: usize,
    /// Samples of the executed plan on the `plan_time` timeline.
    pub plan_samples: usize,
    pub refined: bool,
    pub reachable_fraction: Option<f64>,
    /// Every entity path logged, sorted.
    pub entities: Vec<String>,
}

/// Why a recording failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("cannot create {target}: {source}")]
    Create {
        target: String,
        #[source]
        source: rerun::RecordingStreamError,
    },
    #[error("logging {entity}: {source}")]
    Log {
        entity: String,
        #[source]
        source: rerun::RecordingStreamError,
    },
    #[error(
        "no Rerun viewer took the data at {url} ({message}); start one with `rerun` (same \
         version as this build's SDK) and try again"
    )]
    NoViewer { url: String, message: String },
    #[error("writing {target}: {message}")]
    Flush { target: String, message: String },
}

/// Logs `recording` to `target` and waits until it is written (a file) or taken by the viewer.
pub fn record(
    target: &RecordTarget,
    recording: &Recording<'_>,
) -> Result<RecordSummary, RecordError> {
    let builder = rerun::RecordingStreamBuilder::new(APPLICATION_ID);
    let stream = match target {
        RecordTarget::File(path) => builder.save(path),
        RecordTarget::Viewer { url } => {
            // The SDK's gRPC sink blocks its logging calls while no viewer takes the data, so a
            // missing viewer is found out before anything is logged.
            check_viewer_listens(url)?;
            builder.connect_grpc_opts(url.clone())
        }
    }
    .map_err(|source| RecordError::Create {
        target: target.to_string(),
        source,
    })?;
    let summary = log_recording(&stream, recording)?;
    let flushed = match target {
        RecordTarget::File(_) => stream.flush_blocking(),
        RecordTarget::Viewer { .. } => stream.flush_with_timeout(STREAM_FLUSH_TIMEOUT),
    };
    match (flushed, target) {
        (Ok(()), _) => Ok(summary),
        (Err(e), RecordTarget::Viewer { url }) => Err(RecordError::NoViewer {
            url: url.clone(),
            message: e.to_string(),
        }),
        (Err(e), RecordTarget::File(_)) => Err(RecordError::Flush {
            target: target.to_string(),
            message: e.to_string(),
        }),
    }
}

/// How long [`check_viewer_listens`] waits for a TCP connection.
const VIEWER_CONNECT_TIMEOUT: Duration = Duration::from_secs(2);

/// Whether something accepts TCP connections at the `HOST:PORT` of `url`
/// (`rerun+http://HOST:PORT/proxy`).
fn check_viewer_listens(url: &str) -> Result<(), RecordError> {
    use std::net::ToSocketAddrs;
    let no_viewer = |message: String| RecordError::NoViewer {
        url: url.to_string(),
        message,
    };
    let rest = url.split_once("://").map_or(url, |(_, r)| r);
    let host_port = rest.split('/').next().unwrap_or(rest);
    let addrs: Vec<_> = host_port
        .to_socket_addrs()
        .map_err(|e| no_viewer(format!("cannot resolve {host_port}: {e}")))?
        .collect();
    let mut last = format!("{host_port} has no address");
    for addr in addrs {
        match std::net::TcpStream::connect_timeout(&addr, VIEWER_CONNECT_TIMEOUT) {
            Ok(_) => return Ok(()),
            Err(e) => last = format!("nothing listens on {addr}: {e}"),
        }
    }
    Err(no_viewer(last))
}

/// The stream and the entity paths logged so far.
struct Logger<'s> {
    rec: &'s rerun::RecordingStream,
    entities: std::collections::BTreeSet<String>,
}

impl Logger<'_> {
    fn log(
        &mut self,
        entity: &str,
        what: &impl rerun::AsComponents,
        is_static: bool,
    ) -> Result<(), RecordError> {
        let done = if is_static {
            self.rec.log_static(entity, what)
        } else {
            self.rec.log(entity, what)
        };
        done.map_err(|source| RecordError::Log {
            entity: entity.to_string(),
            source,
        })?;
        if !self.entities.contains(entity) {
            self.entities.insert(entity.to_string());
        }
        Ok(())
    }
}

fn f32x2(p: &[f64; 2]) -> [f32; 2] {
    [p[0] as f32, p[1] as f32]
}

fn f32x3(p: &[f64; 3]) -> [f32; 3] {
    [p[0] as f32, p[1] as f32, p[2] as f32]
}

fn arrow2d(arrow: &Arrow, colour: [u8; 3]) -> rerun::Arrows2D {
    rerun::Arrows2D::from_vectors([[
        (arrow.end[0] - arrow.start[0]) as f32,
        (arrow.end[1] - arrow.start[1]) as f32,
    ]])
    .with_origins([f32x2(&arrow.start)])
    .with_colors([rgb(colour)])
}

fn track_strips(tracks: &Tracks) -> Vec<Vec<[f32; 2]>> {
    let n = tracks.first().map_or(0, Vec::len);
    (0..n)
        .map(|k| {
            tracks
                .iter()
                .filter_map(|step| step.get(k).map(f32x2))
                .collect()
        })
        .collect()
}

fn quaternion(r: &UnitQuaternion<f64>) -> rerun::Quaternion {
    let q = r.quaternion();
    rerun::Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32])
}

/// Logs the robot in configuration `config` under `prefix` (boxes, cylinders, link origins), in the
/// camera frame through `camera_from_odom`.
fn log_robot(
    log: &mut Logger<'_>,
    prefix: &str,
    config: &HsrConfiguration,
    camera_from_odom: &Isometry3<f64>,
) -> Result<(), RecordError> {
    let fk = HsrFk::new(config);
    let (mut box_centres, mut box_halves, mut box_rot, mut box_colours) =
        (vec![], vec![], vec![], vec![]);
    let (mut cyl_centres, mut cyl_lengths, mut cyl_radii, mut cyl_rot, mut cyl_colours) =
        (vec![], vec![], vec![], vec![], vec![]);
    // Rerun's boxes and cylinders are centred on their own frame, a cylinder along its local z,
    // as the placed shapes are.
    for placed in placed_shapes(&fk, camera_from_odom) {
        let c = placed.frame_from_shape.translation.vector;
        let centre = [c.x as f32, c.y as f32, c.z as f32];
        let rotation = quaternion(&placed.frame_from_shape.rotation);
        let colour = rgb(placed.shape.color);
        let [sx, sy, sz] = placed.size_m;
        match placed.shape.primitive {
            Primitive::Box { .. } => {
                box_centres.push(centre);
                box_halves.push([(sx / 2.0) as f32, (sy / 2.0) as f32, (sz / 2.0) as f32]);
                box_rot.push(rotation);
                box_colours.push(colour);
            }
            Primitive::Cylinder { .. } => {
                cyl_centres.push(centre);
                cyl_lengths.push(sz as f32);
                cyl_radii.push((sx / 2.0) as f32);
                cyl_rot.push(rotation);
                cyl_colours.push(colour);
            }
        }
    }
    log.log(
        &format!("{prefix}/boxes"),
        &rerun::Boxes3D::from_centers_and_half_sizes(box_centres, box_halves)
            .with_quaternions(box_rot)
            .with_colors(box_colours)
            .with_fill_mode(rerun::FillMode::Solid),
        false,
    )?;
    log.log(
        &format!("{prefix}/cylinders"),
        &rerun::Cylinders3D::from_lengths_and_radii(cyl_lengths, cyl_radii)
            .with_centers(cyl_centres)
            .with_quaternions(cyl_rot)
            .with_colors(cyl_colours)
            .with_fill_mode(rerun::FillMode::Solid),
        false,
    )?;
    let (origins, names): (Vec<[f32; 3]>, Vec<&str>) = fk
        .links()
        .iter()
        .map(|(name, odom_from_link)| {
            let p = (camera_from_odom * odom_from_link).translation.vector;
            ([p.x as f32, p.y as f32, p.z as f32], *name)
        })
        .unzip();
    log.log(
        &format!("{prefix}/links"),
        &rerun::Points3D::new(origins)
            .with_labels(names)
            .with_radii([0.008f32]),
        false,
    )
}

/// Logs `recording` into `rec` (any sink: a file, a viewer, memory); does not flush.
pub fn log_recording(
    rec: &rerun::RecordingStream,
    recording: &Recording<'_>,
) -> Result<RecordSummary, RecordError> {
    let mut log = Logger {
        rec,
        entities: Default::default(),
    };
    let loaded = recording.loaded;
    let e = &loaded.episode;
    let scene = &loaded.scene;
    let cam = &scene.camera;
    let (w, h) = (cam.width, cam.height);
    log.log("world", &rerun::ViewCoordinates::RDF(), true)?;
    log.log(
        "world/camera",
        &rerun::Pinhole::from_focal_length_and_resolution(
            [cam.fx as f32, cam.fy as f32],
            [w as f32, h as f32],
        )
        .with_principal_point([cam.cx as f32, cam.cy as f32]),
        true,
    )?;
    log.log(
        "world/camera/image",
        &rerun::Image::from_rgb24(
            scene.rgb.as_raw().clone(),
            [scene.rgb.width(), scene.rgb.height()],
        ),
        true,
    )?;
    log.log(
        "instruction",
        &rerun::TextDocument::new(recording.instruction.to_string()),
        true,
    )?;
    if let Some(depth) = &scene.depth {
        let bytes: Vec<u8> = depth.depth_m.iter().flat_map(|d| d.to_le_bytes()).collect();
        log.log(
            "world/camera/depth",
            &rerun::DepthImage::from_data_type_and_bytes(
                bytes,
                [depth.width, depth.height],
                rerun::ChannelDatatype::F32,
            )
            .with_meter(1.0),
            true,
        )?;
        let cloud = crate::geometry::unproject(depth, &scene.rgb, cam);
        let stride = recording.cloud_stride.max(1);
        let points: Vec<[f32; 3]> = cloud
            .positions_in_camera
            .iter()
            .step_by(stride)
            .copied()
            .collect();
        let colours: Vec<rerun::Color> = cloud
            .colors
            .iter()
            .step_by(stride)
            .map(|c| rerun::Color::from_rgb(c[0], c[1], c[2]))
            .collect();
        log.log(
            "world/cloud",
            &rerun::Points3D::new(points)
                .with_colors(colours)
                .with_radii([0.002f32]),
            true,
        )?;
    }
    if let Some(arrow) = e.mllm_arrow() {
        log.log(
            "world/camera/image/mllm_arrow",
            &arrow2d(&arrow, ARROW_RED),
            true,
        )?;
    }
    if let Some(arrow) = recording.arrow {
        log.log(
            "world/camera/image/arrow",
            &arrow2d(&arrow, ARROW_IN_USE_MAGENTA),
            true,
        )?;
    }
    let tracks = recording.tracks;
    log.log(
        "world/camera/image/tracks",
        &rerun::LineStrips2D::new(track_strips(tracks)).with_colors([rgb(TRACK_YELLOW)]),
        true,
    )?;
    let traj = recording.trajectory;
    if let Some(out) = traj {
        let path: Vec<[f32; 3]> = out.ee_poses.iter().map(|p| f32x3(&p.position)).collect();
        log.log(
            "world/ee_path",
            &rerun::LineStrips3D::new([path]).with_colors([rgb(EE_PATH_BLUE)]),
            true,
        )?;
    }
    if let Some(truth) = &e.ee_trajectory {
        let gt: Vec<[f32; 3]> = truth.iter().map(|p| f32x3(&p.position)).collect();
        log.log(
            "world/ee_path_ground_truth",
            &rerun::LineStrips3D::new([gt]).with_colors([rgb(GROUND_TRUTH_GREEN)]),
            true,
        )?;
    }

    // Timeline `step`.
    for (t, step) in tracks.iter().enumerate() {
        rec.set_time_sequence("step", t as i64);
        log.log(
            "world/camera/image/points",
            &rerun::Points2D::new(step.iter().map(f32x2)).with_radii([1.5f32]),
            false,
        )?;
        let Some(out) = traj else { continue };
        if let Some(pts) = out.points_in_camera.get(t) {
            log.log(
                "world/tracks3d",
                &rerun::Points3D::new(pts.iter().flatten().map(f32x3)).with_radii([0.004f32]),
                false,
            )?;
        }
        if let Some(pose) = out.ee_poses.get(t) {
            let iso = isometry_from_pose(pose);
            let axes: Vec<[f32; 3]> = [Vector3::x(), Vector3::y(), Vector3::z()]
                .iter()
                .map(|v| {
                    let a = iso.rotation * v * 0.05;
                    [a.x as f32, a.y as f32, a.z as f32]
                })
                .collect();
            log.log(
                "world/ee",
                &rerun::Arrows3D::from_vectors(axes)
                    .with_origins([f32x3(&pose.position); 3])
                    .with_colors(AXIS_COLOURS.map(rgb)),
                false,
            )?;
        }
        if let Some(wp) = out.plan.trajectory.points.get(t) {
            for (name, q) in WHOLE_BODY_JOINTS.iter().zip(wp.positions.iter()) {
                log.log(
                    &format!("hsr/joints/{name}"),
                    &rerun::Scalars::new([*q]),
                    false,
                )?;
            }
            let config = out.start.with_whole_body(&wp.positions);
            log_robot(&mut log, "world/robot", &config, &out.camera_from_odom)?;
        }
    }
    rec.reset_time();

    // Timeline `plan_time`: the executed plan, approach and gripper included.
    let mut plan_samples = 0;
    if let Some(out) = traj {
        let smooth = &out.plan.execution.trajectory;
        let duration_s = smooth.knot_times_s.last().copied().unwrap_or(0.0);
        if duration_s.is_finite() && !smooth.knot_times_s.is_empty() {
            let n = (duration_s * PLAN_SAMPLE_HZ).ceil() as usize + 1;
            let names = executed_joint_names();
            for i in 0..n {
                let time_s = (i as f64 / PLAN_SAMPLE_HZ).min(duration_s);
                rec.set_duration_secs("plan_time", time_s);
                let state = smooth.sample(time_s);
                for (name, q) in names.iter().zip(state.positions.iter()) {
                    log.log(
                        &format!("hsr/executed/{name}"),
                        &rerun::Scalars::new([*q]),
                        false,
                    )?;
                }
                let mut whole_body = [0.0; 8];
                whole_body.copy_from_slice(&state.positions[..8]);
                let mut config = out.start.with_whole_body(&whole_body);
                config.hand_motor = state.positions[HAND_MOTOR];
                log_robot(
                    &mut log,
                    "world/robot_executed",
                    &config,
                    &out.camera_from_odom,
                )?;
                plan_samples += 1;
            }
        }
        rec.reset_time();
    }

    // Timeline `edit`.
    for step in recording.edits {
        rec.set_time_sequence("edit", step.index as i64);
        let kind = edit_kind_name(step.kind);
        let mut line = format!("#{} {kind}", step.index);
        if !step.timestamp.is_empty() {
            line.push_str(&format!(" at {}", step.timestamp));
        }
        match step.arrow {
            Some(a) => line.push_str(&format!(
                ": arrow ({:.0}, {:.0}) → ({:.0}, {:.0})",
                a.start[0], a.start[1], a.end[0], a.end[1]
            )),
            None => line.push_str(": no arrow"),
        }
        line.push_str(&format!("; \"{}\"", step.instruction));
        if let (Some(kind), Some([x0, y0, x1, y1])) = (step.kind, step.bbox) {
            if kind.is_box_edit() {
                line.push_str(&format!("; box ({x0:.0}, {y0:.0}) – ({x1:.0}, {y1:.0})"));
            }
        }
        if let Some(w) = &step.query_warning {
            line.push_str(&format!("; {w}"));
        }
        match &step.tracks {
            Ok(_) => {}
            Err(err) => line.push_str(&format!("; flow failed: {err}")),
        }
        if let Some(Err(err)) = &step.trajectory {
            line.push_str(&format!("; trajectory failed: {err}"));
        }
        log.log("edit/log", &rerun::TextLog::new(line), false)?;
        log.log(
            "edit/instruction",
            &rerun::TextDocument::new(step.instruction.clone()),
            false,
        )?;
        match step.arrow {
            Some(a) => log.log(
                "world/camera/image/edit/arrow",
                &arrow2d(&a, ARROW_IN_USE_MAGENTA),
                false,
            )?,
            None => log.log(
                "world/camera/image/edit/arrow",
                &rerun::Clear::flat(),
                false,
            )?,
        }
        match step.bbox {
            Some([x0, y0, x1, y1]) => log.log(
                "world/camera/image/edit/box",
                &rerun::Boxes2D::from_mins_and_sizes(
                    [[x0 as f32, y0 as f32]],
                    [[(x1 - x0) as f32, (y1 - y0) as f32]],
                )
                .with_colors([rgb(TARGET_BOX_CYAN)]),
                false,
            )?,
            None => log.log("world/camera/image/edit/box", &rerun::Clear::flat(), false)?,
        }
        match &step.tracks {
            Ok(t) => log.log(
                "world/camera/image/edit/tracks",
                &rerun::LineStrips2D::new(track_strips(t)).with_colors([rgb(EDIT_PATH_ORANGE)]),
                false,
            )?,
            Err(_) => log.log(
                "world/camera/image/edit/tracks",
                &rerun::Clear::flat(),
                false,
            )?,
        }
        match &step.trajectory {
            Some(Ok(out)) => {
                let path: Vec<[f32; 3]> = out.ee_poses.iter().map(|p| f32x3(&p.position)).collect();
                log.log(
                    "world/edit/ee_path",
                    &rerun::LineStrips3D::new([path]).with_colors([rgb(EDIT_PATH_ORANGE)]),
                    false,
                )?;
                log.log(
                    "edit/reachable_fraction",
                    &rerun::Scalars::new([out.plan.reachable_fraction()]),
                    false,
                )?;
            }
            _ => log.log("world/edit/ee_path", &rerun::Clear::flat(), false)?,
        }
    }
    rec.reset_time();

    Ok(RecordSummary {
        steps: tracks.len(),
        points: tracks.first().map_or(0, Vec::len),
        edit_steps: recording.edits.len(),
        plan_samples,
        refined: traj.is_some_and(|t| t.refined),
        reachable_fraction: traj.map(|t| t.plan.reachable_fraction()),
        entities: log.entities.into_iter().collect(),
    })
}
