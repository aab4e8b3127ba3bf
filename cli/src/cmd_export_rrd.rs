//! `lilac export-rrd`: an episode as a Rerun recording (feature `rerun`).
//!
//! Logs, in the camera frame (RDF): the pinhole camera with the colour and depth images, the coloured
//! point cloud, the MLLM arrow, the 2D tracks, and per step (timeline `step`) the 2D and 3D track
//! points, the end-effector pose with its gripper axes, and the HSR joint positions as scalars.
//! Open the file with `rerun FILE.rrd`.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use lilac_core::eval::{episode_query, PromptMode};
use lilac_core::flow::FlowPredictor;
use lilac_core::format::LoadedEpisode;
use lilac_core::hsr::isometry_from_pose;
use lilac_core::hsr::kinematics::WHOLE_BODY_JOINTS;
use lilac_core::nalgebra::Vector3;
use lilac_core::pipeline::{default_hsr_start, trajectory_from_flow, TrajectoryInput};

#[derive(Args)]
pub struct ExportRrdArgs {
    /// Episode directory (Robot Flow format).
    #[arg(long)]
    pub episode: PathBuf,
    /// Output recording.
    #[arg(long)]
    pub out: PathBuf,
    /// Use this flow model's prediction instead of the episode's tracks.
    #[arg(long)]
    pub flow_model: Option<PathBuf>,
    /// Arrow given to the flow model: mllm, oracle or none.
    #[arg(long, default_value = "mllm")]
    pub prompt: String,
    /// Keep every n-th valid depth pixel in the point cloud.
    #[arg(long, default_value_t = 1)]
    pub cloud_stride: usize,
}

fn f32x2(p: &[f64; 2]) -> [f32; 2] {
    [p[0] as f32, p[1] as f32]
}

fn f32x3(p: &[f64; 3]) -> [f32; 3] {
    [p[0] as f32, p[1] as f32, p[2] as f32]
}

pub fn run(a: ExportRrdArgs) -> anyhow::Result<()> {
    let ep = LoadedEpisode::load(&a.episode)
        .with_context(|| format!("loading episode {}", a.episode.display()))?;
    let e = &ep.episode;
    let tracks = match &a.flow_model {
        Some(p) => {
            let model = lilac_core::model::LilacModel::load(p)
                .with_context(|| format!("{}", p.display()))?;
            let prompt: PromptMode = a.prompt.parse().map_err(anyhow::Error::msg)?;
            let query =
                episode_query(&ep, prompt).context("the episode has no step-0 points to track")?;
            model.predict(&query)?
        }
        None if e.tracks.is_empty() => anyhow::bail!(
            "{}: the episode has no tracks; give --flow-model CKPT",
            a.episode.display()
        ),
        None => e.tracks.clone(),
    };
    let refiner = lilac_core::detok::refine::default_refiner()?;
    let out = trajectory_from_flow(&TrajectoryInput {
        camera: &e.camera,
        depth: ep.scene.depth.as_ref(),
        tracks: &tracks,
        // Visibility belongs to the episode's own tracks.
        visibility: if a.flow_model.is_none() {
            e.visibility.as_deref()
        } else {
            None
        },
        instruction: &e.instruction,
        world_from_camera: e.world_from_camera.as_ref(),
        start: default_hsr_start(),
        rgb: Some(&ep.scene.rgb),
        refiner: Some(&refiner),
    })
    .with_context(|| format!("episode {}", a.episode.display()))?;

    let rec = rerun::RecordingStreamBuilder::new("lilac-studio")
        .save(&a.out)
        .with_context(|| format!("creating {}", a.out.display()))?;
    let cam = &e.camera;
    let (w, h) = (cam.width, cam.height);
    rec.log_static("world", &rerun::ViewCoordinates::RDF())?;
    rec.log_static(
        "world/camera",
        &rerun::Pinhole::from_focal_length_and_resolution(
            [cam.fx as f32, cam.fy as f32],
            [w as f32, h as f32],
        )
        .with_principal_point([cam.cx as f32, cam.cy as f32]),
    )?;
    rec.log_static(
        "world/camera/image",
        &rerun::Image::from_rgb24(ep.scene.rgb.as_raw().clone(), [w, h]),
    )?;
    rec.log_static(
        "instruction",
        &rerun::TextDocument::new(e.instruction.clone()),
    )?;
    if let Some(depth) = &ep.scene.depth {
        let bytes: Vec<u8> = depth.depth_m.iter().flat_map(|d| d.to_le_bytes()).collect();
        rec.log_static(
            "world/camera/depth",
            &rerun::DepthImage::from_data_type_and_bytes(
                bytes,
                [w, h],
                rerun::ChannelDatatype::F32,
            )
            .with_meter(1.0),
        )?;
        let cloud = lilac_core::geometry::unproject(depth, &ep.scene.rgb, cam);
        let stride = a.cloud_stride.max(1);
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
        rec.log_static(
            "world/cloud",
            &rerun::Points3D::new(points)
                .with_colors(colours)
                .with_radii([0.002f32]),
        )?;
    }
    if let Some(arrow) = e.mllm_arrow() {
        rec.log_static(
            "world/camera/image/mllm_arrow",
            &rerun::Arrows2D::from_vectors([[
                (arrow.end[0] - arrow.start[0]) as f32,
                (arrow.end[1] - arrow.start[1]) as f32,
            ]])
            .with_origins([f32x2(&arrow.start)])
            .with_colors([rerun::Color::from_rgb(230, 60, 40)]),
        )?;
    }
    let n = tracks.first().map_or(0, Vec::len);
    let strips: Vec<Vec<[f32; 2]>> = (0..n)
        .map(|k| tracks.iter().map(|step| f32x2(&step[k])).collect())
        .collect();
    rec.log_static(
        "world/camera/image/tracks",
        &rerun::LineStrips2D::new(strips).with_colors([rerun::Color::from_rgb(250, 200, 40)]),
    )?;
    let path: Vec<[f32; 3]> = out.ee_poses.iter().map(|p| f32x3(&p.position)).collect();
    rec.log_static(
        "world/ee_path",
        &rerun::LineStrips3D::new([path]).with_colors([rerun::Color::from_rgb(80, 200, 255)]),
    )?;
    if let Some(truth) = &e.ee_trajectory {
        let gt: Vec<[f32; 3]> = truth.iter().map(|p| f32x3(&p.position)).collect();
        rec.log_static(
            "world/ee_path_ground_truth",
            &rerun::LineStrips3D::new([gt]).with_colors([rerun::Color::from_rgb(120, 220, 120)]),
        )?;
    }
    for (t, step) in tracks.iter().enumerate() {
        rec.set_time_sequence("step", t as i64);
        rec.log(
            "world/camera/image/points",
            &rerun::Points2D::new(step.iter().map(f32x2)).with_radii([1.5f32]),
        )?;
        if let Some(pts) = out.points_in_camera.get(t) {
            rec.log(
                "world/tracks3d",
                &rerun::Points3D::new(pts.iter().flatten().map(f32x3)).with_radii([0.004f32]),
            )?;
        }
        if let Some(pose) = out.ee_poses.get(t) {
            let iso = isometry_from_pose(pose);
            let origin = f32x3(&pose.position);
            let axes: Vec<[f32; 3]> = [Vector3::x(), Vector3::y(), Vector3::z()]
                .iter()
                .map(|v| {
                    let a = iso.rotation * v * 0.05;
                    [a.x as f32, a.y as f32, a.z as f32]
                })
                .collect();
            rec.log(
                "world/ee",
                &rerun::Arrows3D::from_vectors(axes)
                    .with_origins([origin; 3])
                    .with_colors([
                        rerun::Color::from_rgb(230, 50, 50),
                        rerun::Color::from_rgb(50, 200, 50),
                        rerun::Color::from_rgb(60, 90, 240),
                    ]),
            )?;
        }
        if let Some(wp) = out.plan.trajectory.points.get(t) {
            for (name, q) in WHOLE_BODY_JOINTS.iter().zip(wp.positions.iter()) {
                rec.log(format!("hsr/{name}"), &rerun::Scalars::new([*q]))?;
            }
        }
    }
    rec.flush_blocking()?;
    println!(
        "wrote {}: {} steps, {} points, {} trajectory ({:.0} % reachable); open it with `rerun {}`",
        a.out.display(),
        tracks.len(),
        n,
        if out.refined { "refined" } else { "coarse" },
        100.0 * out.plan.reachable_fraction(),
        a.out.display()
    );
    Ok(())
}
