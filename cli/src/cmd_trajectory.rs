//! `lilac trajectory`: an episode's flow → end-effector trajectory → HSR joint trajectory, with the
//! errors against its ground truth (`--episode`), or the same over a split of a set (`--data`).
//! Arguments and printing only: the evaluation is `lilac_core::detok::eval`, on the pipeline the
//! app runs (`lilac_core::pipeline::trajectory_from_flow`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use clap::Args;
use lilac_core::detok::eval::{
    self, EpisodeTrajectory, ErrorSummary, SplitEvalConfig, SplitTrajectoryReport, TrackSource,
};
use lilac_core::detok::refine::RefineDecoder;
use lilac_core::detok::DetokConfig;
use lilac_core::eval::PromptMode;
use lilac_core::format::{read_flow_json, Dataset, LoadedEpisode, Split};
use lilac_core::hsr::kinematics::{HsrConfiguration, WHOLE_BODY_JOINTS};

#[derive(Args)]
pub struct TrajectoryArgs {
    /// Episode folder (holding episode.json, the image and depth).
    #[arg(long)]
    episode: Option<PathBuf>,
    /// Flow to convert, JSON {"tracks": H x N x [x, y]}; defaults to the episode's ground-truth tracks.
    #[arg(long)]
    flow: Option<PathBuf>,
    /// Print JSON instead of tables.
    #[arg(long)]
    json: bool,
    /// Head pan of the HSR when the image was taken, rad.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    head_pan: f64,
    /// Head tilt of the HSR when the image was taken, rad (negative looks down).
    #[arg(long, default_value_t = -0.6, allow_negative_numbers = true)]
    head_tilt: f64,
    /// Arm lift when the image was taken (the torso, hence the camera, rises by half of it), m.
    #[arg(long, default_value_t = 0.0)]
    arm_lift: f64,
    /// Refinement checkpoint (.safetensors with its .json); defaults to a shipped one: for predicted
    /// flow (--flow, --flow-model) assets/models/detok.safetensors, trained on predicted flow, for
    /// the episode's own tracks assets/models/detok-ground-truth.safetensors.
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Skip the refinement stage.
    #[arg(long)]
    no_refine: bool,
    /// With --episode: also write the executed plan as a trajectory_msgs/JointTrajectory-shaped JSON here.
    #[arg(long)]
    joint_trajectory: Option<PathBuf>,
    /// With --joint-trajectory: spacing of its points, s (the plan's waypoints are always included).
    #[arg(long, default_value_t = lilac_core::hsr::export::DEFAULT_SAMPLE_PERIOD_S)]
    sample_period_s: f64,
    /// Evaluate a whole split of a set instead of one episode.
    #[arg(long)]
    data: Option<PathBuf>,
    /// Split for --data.
    #[arg(long, default_value = "test")]
    split: String,
    /// With --data: print only the summary (otherwise also one line per episode).
    #[arg(long)]
    summary: bool,
    /// With --data: at most this many episodes.
    #[arg(long)]
    limit: Option<usize>,
    /// With --data: add Gaussian noise (px) to the tracks of steps ≥ 1, to mimic predicted flow.
    #[arg(long, default_value_t = 0.0)]
    flow_noise_px: f64,
    /// With --data: convert the flow this model predicts (a flow checkpoint) instead of the ground-truth tracks.
    #[arg(long)]
    flow_model: Option<PathBuf>,
    /// With --flow-model: the arrow it gets: mllm (the episode's), oracle or none.
    #[arg(long, default_value = "mllm")]
    prompt: String,
    /// With --flow-model and --prompt mllm: triage each MLLM arrow first (`lilac eval --triage`):
    /// drop it at or above suspicion DROP, trust it at or below TRUST (or `chosen`).
    #[arg(long, value_name = "DROP,TRUST", value_parser = crate::cmd_eval::parse_triage)]
    triage: Option<lilac_core::triage::TriageConfig>,
    /// With --triage: move each MLLM arrow's start to the query points' centroid first.
    #[arg(long)]
    snap_start: bool,
    /// With --data: fit every motion with six degrees of freedom and refine every motion: no planar fit for
    /// pushes, drawers and turns (`lilac_core::detok::planar`), for comparison.
    #[arg(long)]
    free_motion: bool,
    /// With --data: exit non-zero when any episode was rejected (each is always reported with
    /// its reason, and the others are evaluated).
    #[arg(long)]
    strict: bool,
}

/// The first stage's settings: the defaults, or [`DetokConfig::free_motion`] with `--free-motion`.
pub fn detok_config(free_motion: bool) -> DetokConfig {
    if free_motion {
        DetokConfig::free_motion()
    } else {
        DetokConfig::default()
    }
}

/// Seed of the track noise of `--flow-noise-px`.
const NOISE_SEED: u64 = 99;

/// The refinement decoder: none with `--no-refine`, else `checkpoint` (with its `.json` config
/// beside it) or a shipped one: for an episode's own (`ground_truth_tracks`) the one trained on
/// ground-truth tracks, else the one trained on predicted flow (the app's).
fn load_refiner(
    checkpoint: Option<&Path>,
    no_refine: bool,
    ground_truth_tracks: bool,
) -> anyhow::Result<Option<RefineDecoder>> {
    if no_refine {
        return Ok(None);
    }
    let Some(path) = checkpoint else {
        // The shipped checkpoints, embedded in lilac-core.
        let shipped = if ground_truth_tracks {
            lilac_core::detok::refine::ground_truth_refiner()
        } else {
            lilac_core::detok::refine::default_refiner()
        };
        return Ok(Some(shipped.context("the shipped refinement checkpoint")?));
    };
    let weights =
        std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let cfg_path = path.with_extension("json");
    let cfg = std::fs::read_to_string(&cfg_path)
        .with_context(|| format!("{}: cannot read the checkpoint config", cfg_path.display()))?;
    let m =
        RefineDecoder::from_bytes(&weights, &cfg).with_context(|| format!("{}", path.display()))?;
    Ok(Some(m))
}

/// The HSR's configuration when the image was taken (`--head-pan`, `--head-tilt`, `--arm-lift`).
fn start_config(a: &TrajectoryArgs) -> HsrConfiguration {
    HsrConfiguration {
        head_pan: a.head_pan,
        head_tilt: a.head_tilt,
        arm_lift: a.arm_lift,
        ..Default::default()
    }
}

/// One line of an error summary (shared with `lilac train-detok`).
pub fn print_summary(label: &str, s: &ErrorSummary) {
    println!(
        "{label:<28} median {:>7.2} mm (mean {:>7.2}; along the viewing ray {:>6.2}, across {:>6.2})  rotation {:>5.2}° since step 0; absolute {:>5.2}° (mod gripper half-turn {:>5.2}°, approach axis {:>5.2}°)  over {} poses of {} episodes",
        s.median_translation_mm, s.mean_translation_mm, s.median_along_ray_mm, s.median_across_ray_mm,
        s.median_rotation_deg, s.median_absolute_rotation_deg,
        s.median_symmetric_rotation_deg, s.median_approach_deg, s.poses, s.trajectories
    );
}

pub fn run(a: TrajectoryArgs) -> anyhow::Result<()> {
    if let Some(data) = a.data.clone() {
        return run_split(&a, &data);
    }
    let Some(dir) = a.episode.clone() else {
        bail!("give --episode DIR (or --data DIR for a whole split)")
    };
    let ep =
        LoadedEpisode::load(&dir).with_context(|| format!("loading episode {}", dir.display()))?;
    let e = &ep.episode;
    let flow = match &a.flow {
        Some(p) => {
            let t = read_flow_json(p)?;
            if !e.tracks.is_empty() && t[0].len() != e.num_points() {
                bail!(
                    "{}: {} points per step but the episode tracks {}",
                    p.display(),
                    t[0].len(),
                    e.num_points()
                );
            }
            Some(t)
        }
        None if e.tracks.is_empty() => bail!(
            "{}: the episode has no tracks; give --flow FLOW.json",
            dir.display()
        ),
        None => None,
    };
    let horizon = flow.as_ref().map_or(e.tracks.len(), |t| t.len());
    let refiner = load_refiner(a.checkpoint.as_deref(), a.no_refine, flow.is_none())?;
    if let Some(m) = refiner.as_ref().filter(|m| m.config().horizon != horizon) {
        eprintln!(
            "note: the checkpoint is for H = {}, the flow has {} steps; coarse only",
            m.config().horizon,
            horizon
        );
    }
    let r = eval::evaluate_episode(&ep, flow.as_deref(), start_config(&a), refiner.as_ref())
        .with_context(|| format!("episode {}", dir.display()))?;
    if let Some(path) = &a.joint_trajectory {
        let ros = lilac_core::hsr::export::ros_joint_trajectory(
            &r.execution.trajectory,
            a.sample_period_s,
        );
        std::fs::write(path, serde_json::to_string_pretty(&ros)?)
            .with_context(|| format!("{}: cannot write", path.display()))?;
        eprintln!(
            "wrote {} ({} points, {} joints, {:.2} s)",
            path.display(),
            ros.points.len(),
            ros.joint_names.len(),
            r.execution.trajectory.duration_s()
        );
    }
    if a.json {
        // Through a JSON value, so the keys come out sorted.
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::to_value(&r)?)?
        );
        return Ok(());
    }
    print_episode(&a, &r);
    Ok(())
}

fn print_episode(a: &TrajectoryArgs, r: &EpisodeTrajectory) {
    println!(
        "episode {} ({} steps, {} points, {} with depth); grasp {:?}; motion {:?}; stage: {}",
        r.episode,
        r.horizon,
        r.points,
        r.points_with_depth,
        r.grasp,
        r.motion,
        match (r.refined, r.motion) {
            (true, _) => "coarse + refined",
            (false, lilac_core::detok::coarse::MotionKind::Planar) => {
                "coarse (planar motions are not refined)"
            }
            (false, _) => "coarse",
        }
    );
    println!(
        "HSR start: head pan {:.3}, tilt {:.3}, arm lift {:.3}; up in camera {:.3?}",
        a.head_pan, a.head_tilt, a.arm_lift, r.up_in_camera
    );
    println!("\nend-effector (hand_palm_link) poses, camera frame and base_footprint frame (m, quaternion x y z w):");
    println!(
        "{:>2}  {:>26}  {:>26}  {:>32}  {:>9}",
        "t", "camera xyz", "base xyz", "base quaternion", "fit inl/rms"
    );
    for s in &r.steps {
        let (c, b) = (&s.ee_in_camera, &s.ee_in_base);
        println!(
            "{:>2}  {:>8.4} {:>8.4} {:>8.4}  {:>8.4} {:>8.4} {:>8.4}  {:>7.4} {:>7.4} {:>7.4} {:>7.4}  {:>3}/{:<3} {:.2}px",
            s.step, c.position[0], c.position[1], c.position[2], b.position[0], b.position[1],
            b.position[2], b.rotation[0], b.rotation[1], b.rotation[2], b.rotation[3], s.rigid_inliers,
            s.rigid_usable, s.rigid_rms_px
        );
    }
    println!(
        "\nHSR whole-body joint trajectory ({}):",
        WHOLE_BODY_JOINTS.join(", ")
    );
    for s in &r.steps {
        let j: Vec<String> = s
            .joint_positions
            .iter()
            .map(|v| format!("{v:>7.3}"))
            .collect();
        let flags = if s.limit_hits.is_empty() {
            String::new()
        } else {
            format!(" at limit: {}", s.limit_hits.join(", "))
        };
        println!(
            "{:>2}  t={:>6.2}s  {}  {}{}",
            s.step,
            s.time_s,
            j.join(" "),
            if s.reachable {
                "reachable"
            } else {
                "UNREACHABLE"
            },
            flags
        );
    }
    println!(
        "reachable {:.0} %, last step at {:.2} s",
        100.0 * r.reachable_fraction,
        r.duration_s
    );
    print_execution(&r.execution);
    if r.has_ground_truth {
        println!("\nerror against ee_trajectory (translation mm / rotation of the motion since step 0, deg):");
        for s in &r.steps {
            println!(
                "{:>2}  coarse {:>7.2} mm {:>6.2}°   {} {:>7.2} mm {:>6.2}°",
                s.step,
                s.coarse_error_translation_mm.unwrap_or(f64::NAN),
                s.coarse_error_rotation_deg.unwrap_or(f64::NAN),
                if r.refined { "refined" } else { "output " },
                s.error_translation_mm.unwrap_or(f64::NAN),
                s.error_rotation_deg.unwrap_or(f64::NAN)
            );
        }
    }
}

/// The executed plan: each waypoint with its time and gripper, then the issues.
fn print_execution(ex: &lilac_core::hsr::ExecutionPlan) {
    println!(
        "\nexecuted plan ({} waypoints, {:.2} s, {}; velocity and acceleration limits honoured):",
        ex.waypoints.len(),
        ex.trajectory.duration_s(),
        if ex.executable() {
            "executable"
        } else {
            "NOT EXECUTABLE"
        }
    );
    println!(
        "{:>2}  {:>9}  {:<16} {}",
        "k",
        "time",
        "role",
        lilac_core::hsr::smooth::executed_joint_names().join(", ")
    );
    for (k, w) in ex.waypoints.iter().enumerate() {
        let j: Vec<String> = w.positions.iter().map(|v| format!("{v:>7.3}")).collect();
        println!(
            "{k:>2}  t={:>6.2}s  {:<16} {}",
            w.time_s,
            w.role.to_string(),
            j.join(" ")
        );
    }
    for issue in &ex.issues {
        println!("  {issue}");
    }
}

fn run_split(a: &TrajectoryArgs, data: &Path) -> anyhow::Result<()> {
    let ds = Dataset::open(data)?;
    let split: Split = a.split.parse().map_err(anyhow::Error::msg)?;
    let refiner = load_refiner(a.checkpoint.as_deref(), a.no_refine, a.flow_model.is_none())?;
    let t0 = Instant::now();
    let model = match &a.flow_model {
        Some(p) => Some(
            lilac_core::model::LilacModel::load(p).with_context(|| format!("{}", p.display()))?,
        ),
        None => None,
    };
    let prompt: PromptMode = a.prompt.parse().map_err(anyhow::Error::msg)?;
    if a.triage.is_some() && (model.is_none() || prompt != PromptMode::Mllm) {
        anyhow::bail!("--triage applies to a --flow-model's MLLM arrows (--prompt mllm)");
    }
    if a.snap_start && a.triage.is_none() {
        anyhow::bail!("--snap-start goes with --triage");
    }
    let tracks = match (&model, a.triage) {
        (Some(m), Some(t)) => TrackSource::Triaged {
            model: m,
            triage: t,
            snap_start: a.snap_start,
        },
        (Some(m), None) => TrackSource::Model(m, prompt),
        (None, _) => TrackSource::GroundTruth {
            noise_px: a.flow_noise_px,
        },
    };
    let cfg = SplitEvalConfig {
        split,
        limit: a.limit,
        tracks,
        noise_seed: NOISE_SEED,
        start: start_config(a),
        refiner: refiner.as_ref(),
        detok: detok_config(a.free_motion),
    };
    let bar = crate::progress::bar(0, "detok");
    let mut on_progress = |done: usize, total: usize| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    };
    let r = eval::evaluate_split(&ds, &cfg, Some(&mut on_progress))?;
    bar.finish_and_clear();
    let ms_per_episode = 1000.0 * t0.elapsed().as_secs_f64() / r.episodes.len().max(1) as f64;
    let tracks_desc = match &a.flow_model {
        Some(p) => match a.triage {
            Some(t) => format!(
                "flow predicted by {} (mllm arrows{}, triaged: drop ≥ {}, trust ≤ {})",
                p.display(),
                if a.snap_start { ", starts snapped" } else { "" },
                t.drop_above,
                t.trust_below
            ),
            None => format!("flow predicted by {} ({} arrows)", p.display(), a.prompt),
        },
        None if a.flow_noise_px > 0.0 => format!("GT tracks + {:.1} px noise", a.flow_noise_px),
        None => "GT tracks".to_string(),
    };
    if a.json {
        let mut v = serde_json::to_value(&r)?;
        if let Some(obj) = v.as_object_mut() {
            obj.insert("data".into(), data.display().to_string().into());
            obj.insert("tracks".into(), tracks_desc.into());
            obj.insert(
                "flow_model".into(),
                a.flow_model
                    .as_ref()
                    .map(|p| p.display().to_string())
                    .into(),
            );
            obj.insert("prompt".into(), prompt.as_str().into());
            obj.insert("triage".into(), serde_json::to_value(a.triage)?);
            obj.insert("snap_start".into(), a.snap_start.into());
            obj.insert("flow_noise_px".into(), a.flow_noise_px.into());
            obj.insert("ms_per_episode".into(), ms_per_episode.into());
        }
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        print_split(a, data, &r, &tracks_desc, ms_per_episode);
    }
    if a.strict && !r.rejected.is_empty() {
        bail!(
            "--strict: {} of {} episodes rejected",
            r.rejected.len(),
            r.rejected.len() + r.episodes.len()
        );
    }
    Ok(())
}

fn print_split(
    a: &TrajectoryArgs,
    data: &Path,
    r: &SplitTrajectoryReport,
    tracks_desc: &str,
    ms_per_episode: f64,
) {
    if !a.summary {
        for s in &r.episodes {
            println!(
                "{:<14} {:<14} coarse {:>7.2} mm {:>6.2}°{}  reachable {:.0} %",
                s.id,
                s.task,
                s.coarse.median_translation_mm,
                s.coarse.median_rotation_deg,
                s.refined.map_or(String::new(), |r| format!(
                    "  refined {:>7.2} mm {:>6.2}°",
                    r.median_translation_mm, r.median_rotation_deg
                )),
                100.0 * s.reachable_fraction
            );
        }
    }
    println!(
        "{} split {}: {} episodes de-tokenized, {} rejected; {tracks_desc}; depth from the set; steps t >= 1",
        data.display(),
        r.split.as_str(),
        r.episodes.len(),
        r.rejected.len(),
    );
    for f in &r.rejected {
        println!("  rejected {f}");
    }
    print_summary("motion only (GT grasp)", &r.motion_only);
    print_summary("coarse", &r.coarse);
    if let Some(refined) = &r.refined {
        print_summary("refined", refined);
        if !a.free_motion {
            println!(
                "  (pushes, drawers and turns are fitted as planar motions and not refined: their refined figures are the coarse ones; --free-motion refines every motion)"
            );
        }
    }
    for t in &r.per_task {
        println!(
            "  {:<14} n={:<4} motion {:>6.2} mm {:>5.2}°  coarse {:>6.2} mm {:>5.2}°{}",
            t.task,
            t.episodes,
            t.motion_only.median_translation_mm,
            t.motion_only.median_rotation_deg,
            t.coarse.median_translation_mm,
            t.coarse.median_rotation_deg,
            t.refined.map_or(String::new(), |r| format!(
                "  refined {:>6.2} mm {:>5.2}°",
                r.median_translation_mm, r.median_rotation_deg
            ))
        );
    }
    println!(
        "HSR (head pan {:.2}, tilt {:.2}): {:.1} % of waypoints reachable; the pipeline took {:.1} ms per episode (incl. loading)",
        a.head_pan, a.head_tilt, r.reachable_waypoint_percent, ms_per_episode
    );
}
