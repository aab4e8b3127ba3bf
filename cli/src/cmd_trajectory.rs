//! `lilac trajectory` (flow → end-effector trajectory → HSR joint trajectory), `lilac train-detok`
//! (the refinement decoder) and `lilac bench ik`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use clap::Args;
use lilac_core::detok::coarse::{episode_up, pose_error, relative_rotation_error, DetokConfig};
use lilac_core::detok::refine::{RefineConfig, RefineDecoder};
use lilac_core::detok::rigid::{fit_step, RigidConfig};
use lilac_core::detok::train::{self, summarize, DetokSample, ErrorSummary, TrainConfig};
use lilac_core::eval::{episode_query, PromptMode};
use lilac_core::flow::FlowPredictor;
use lilac_core::format::{Dataset, EePose, LoadedEpisode, Split};
use lilac_core::hsr::ik::{self, IkConfig};
use lilac_core::hsr::kinematics::{whole_body_limits, HsrConfiguration, HsrFk, WHOLE_BODY_JOINTS};
use lilac_core::hsr::{isometry_from_pose, plan_from_camera_trajectory, pose_from_isometry};
use lilac_core::nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use lilac_core::pipeline::{hsr_up_in_camera, trajectory_from_flow, TrajectoryInput};
use lilac_core::rng::Rng;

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
    /// Refinement checkpoint (.safetensors with its .json); defaults to the shipped assets/models/detok.safetensors.
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Skip the refinement stage.
    #[arg(long)]
    no_refine: bool,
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
}

#[derive(Args)]
pub struct TrainDetokArgs {
    /// Robot Flow set with depth and ee_trajectory (e.g. from `lilac synth`).
    #[arg(long)]
    data: PathBuf,
    /// Output weights (.safetensors); the config is written next to it as .json.
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 3000)]
    steps: usize,
    #[arg(long, default_value_t = 64)]
    batch: usize,
    #[arg(long, default_value_t = 2e-3)]
    lr: f64,
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// At most this many training episodes.
    #[arg(long)]
    limit: Option<usize>,
    /// Also train on copies with this much track noise (px) on steps ≥ 1 (0 = off).
    #[arg(long, default_value_t = 0.0)]
    flow_noise_px: f64,
}

fn load_flow(path: &Path) -> anyhow::Result<Vec<Vec<[f64; 2]>>> {
    #[derive(serde::Deserialize)]
    struct Flow {
        tracks: Vec<Vec<[f64; 2]>>,
    }
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let f: Flow = serde_json::from_str(&text).with_context(|| {
        format!(
            "{}: expected {{\"tracks\": H x N x [x, y]}}",
            path.display()
        )
    })?;
    let n = f.tracks.first().map_or(0, |s| s.len());
    if n == 0 {
        bail!("{}: tracks are empty", path.display());
    }
    if let Some((t, s)) = f.tracks.iter().enumerate().find(|(_, s)| s.len() != n) {
        bail!(
            "{}: tracks[{t}] has {} points but tracks[0] has {n}",
            path.display(),
            s.len()
        );
    }
    if f.tracks
        .iter()
        .flatten()
        .any(|p| !(p[0].is_finite() && p[1].is_finite()))
    {
        bail!("{}: tracks hold a non-finite point", path.display());
    }
    Ok(f.tracks)
}

fn load_refiner(
    a_checkpoint: Option<&Path>,
    no_refine: bool,
) -> anyhow::Result<Option<RefineDecoder>> {
    if no_refine {
        return Ok(None);
    }
    let Some(path) = a_checkpoint else {
        // The shipped checkpoint, embedded in lilac-core.
        return Ok(Some(
            lilac_core::detok::refine::default_refiner()
                .context("the shipped refinement checkpoint")?,
        ));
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

fn start_config(a: &TrajectoryArgs) -> HsrConfiguration {
    HsrConfiguration {
        head_pan: a.head_pan,
        head_tilt: a.head_tilt,
        arm_lift: a.arm_lift,
        ..Default::default()
    }
}

fn add_noise(tracks: &[Vec<[f64; 2]>], sigma: f64, rng: &mut Rng) -> Vec<Vec<[f64; 2]>> {
    tracks
        .iter()
        .enumerate()
        .map(|(t, s)| {
            s.iter()
                .map(|p| {
                    if t == 0 {
                        *p
                    } else {
                        [p[0] + sigma * rng.normal(), p[1] + sigma * rng.normal()]
                    }
                })
                .collect()
        })
        .collect()
}

#[derive(serde::Serialize)]
struct StepOut {
    step: usize,
    camera: EePose,
    base: EePose,
    coarse_camera: EePose,
    rigid_inliers: usize,
    rigid_usable: usize,
    rigid_rms_px: f64,
    time_s: f64,
    joints: [f64; 8],
    reachable: bool,
    limit_hits: Vec<String>,
    error_translation_mm: Option<f64>,
    error_rotation_deg: Option<f64>,
    coarse_error_translation_mm: Option<f64>,
    coarse_error_rotation_deg: Option<f64>,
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
    let tracks = match &a.flow {
        Some(p) => {
            let t = load_flow(p)?;
            if !e.tracks.is_empty() && t[0].len() != e.num_points() {
                bail!(
                    "{}: {} points per step but the episode tracks {}",
                    p.display(),
                    t[0].len(),
                    e.num_points()
                );
            }
            t
        }
        None if e.tracks.is_empty() => bail!(
            "{}: the episode has no tracks; give --flow FLOW.json",
            dir.display()
        ),
        None => e.tracks.clone(),
    };
    // Visibility only applies to the episode's own tracks.
    let vis = if a.flow.is_none() {
        e.visibility.as_deref()
    } else {
        None
    };
    let start = start_config(&a);
    let up = episode_up(e).unwrap_or_else(|| hsr_up_in_camera(&start));
    let refiner = load_refiner(a.checkpoint.as_deref(), a.no_refine)?;
    if let Some(m) = refiner
        .as_ref()
        .filter(|m| m.config().horizon != tracks.len())
    {
        eprintln!(
            "note: the checkpoint is for H = {}, the flow has {} steps; coarse only",
            m.config().horizon,
            tracks.len()
        );
    }
    // The same flow → 3D → trajectory → robot pipeline as the app.
    let out = trajectory_from_flow(&TrajectoryInput {
        camera: &e.camera,
        depth: ep.scene.depth.as_ref(),
        tracks: &tracks,
        visibility: vis,
        instruction: &e.instruction,
        world_from_camera: e.world_from_camera.as_ref(),
        start,
        rgb: Some(&ep.scene.rgb),
        refiner: refiner.as_ref(),
    })
    .with_context(|| format!("episode {}", dir.display()))?;
    let (coarse, poses, refined, plan, grasp) = (
        &out.coarse,
        &out.ee_poses,
        out.refined,
        &out.plan,
        out.grasp,
    );
    let base_from_camera = HsrFk::new(&start).base_footprint_from_camera();
    let truth = e.ee_trajectory.as_ref();
    let mut steps = Vec::new();
    for (t, p) in poses.iter().enumerate() {
        let err = |pred: &[EePose]| -> (Option<f64>, Option<f64>) {
            match truth.and_then(|g| g.get(t)) {
                Some(g) => {
                    let (et, _) = pose_error(&pred[t], g);
                    let er =
                        relative_rotation_error(pred, truth.map_or(&[][..], |v| v.as_slice()), t)
                            .unwrap_or(f64::NAN);
                    (Some(et * 1000.0), Some(er.to_degrees()))
                }
                None => (None, None),
            }
        };
        let (et, er) = err(poses);
        let (cet, cer) = err(&coarse.poses);
        let fit = &coarse.fits[t];
        let wp = &plan.trajectory.points[t];
        steps.push(StepOut {
            step: t,
            camera: *p,
            base: pose_from_isometry(&(base_from_camera * isometry_from_pose(p))),
            coarse_camera: coarse.poses[t],
            rigid_inliers: fit.inlier_count,
            rigid_usable: fit.usable_count,
            rigid_rms_px: fit.rms_px,
            time_s: wp.time_s,
            joints: wp.positions,
            reachable: plan.waypoints[t].reachable,
            limit_hits: plan.waypoints[t].limit_hits.clone(),
            error_translation_mm: et,
            error_rotation_deg: er,
            coarse_error_translation_mm: cet,
            coarse_error_rotation_deg: cer,
        });
    }
    if a.json {
        let out = serde_json::json!({
            "episode": e.id,
            "refined": refined,
            "grasp": grasp,
            "hsr_start": start,
            "joint_names": WHOLE_BODY_JOINTS,
            "reachable_fraction": plan.reachable_fraction(),
            "duration_s": plan.trajectory.duration_s(),
            "steps": steps,
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!(
        "episode {} ({} steps, {} points, {} with depth); grasp {:?}; stage: {}",
        e.id,
        tracks.len(),
        tracks[0].len(),
        coarse.lifted.valid_count(),
        grasp,
        if refined {
            "coarse + refined"
        } else {
            "coarse"
        }
    );
    println!(
        "HSR start: head pan {:.3}, tilt {:.3}, arm lift {:.3}; up in camera {:.3?}",
        a.head_pan,
        a.head_tilt,
        a.arm_lift,
        [up.x, up.y, up.z]
    );
    println!("\nend-effector (hand_palm_link) poses, camera frame and base_footprint frame (m, quaternion x y z w):");
    println!(
        "{:>2}  {:>26}  {:>26}  {:>32}  {:>9}",
        "t", "camera xyz", "base xyz", "base quaternion", "fit inl/rms"
    );
    for s in &steps {
        println!(
            "{:>2}  {:>8.4} {:>8.4} {:>8.4}  {:>8.4} {:>8.4} {:>8.4}  {:>7.4} {:>7.4} {:>7.4} {:>7.4}  {:>3}/{:<3} {:.2}px",
            s.step, s.camera.position[0], s.camera.position[1], s.camera.position[2], s.base.position[0], s.base.position[1],
            s.base.position[2], s.base.rotation[0], s.base.rotation[1], s.base.rotation[2], s.base.rotation[3], s.rigid_inliers,
            s.rigid_usable, s.rigid_rms_px
        );
    }
    println!(
        "\nHSR whole-body joint trajectory ({}):",
        WHOLE_BODY_JOINTS.join(", ")
    );
    for s in &steps {
        let j: Vec<String> = s.joints.iter().map(|v| format!("{v:>7.3}")).collect();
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
        "reachable {:.0} %, duration {:.2} s",
        100.0 * plan.reachable_fraction(),
        plan.trajectory.duration_s()
    );
    if truth.is_some() {
        println!("\nerror against ee_trajectory (translation mm / rotation of the motion since step 0, deg):");
        for s in &steps {
            println!(
                "{:>2}  coarse {:>7.2} mm {:>6.2}°   {} {:>7.2} mm {:>6.2}°",
                s.step,
                s.coarse_error_translation_mm.unwrap_or(f64::NAN),
                s.coarse_error_rotation_deg.unwrap_or(f64::NAN),
                if refined { "refined" } else { "output " },
                s.error_translation_mm.unwrap_or(f64::NAN),
                s.error_rotation_deg.unwrap_or(f64::NAN)
            );
        }
    }
    Ok(())
}

/// Which tracks the de-tokenizer reads for each episode.
#[derive(Clone, Copy)]
enum TrackSource<'a> {
    /// The ground truth, with Gaussian noise of this many pixels on steps ≥ 1 (0 = none).
    GroundTruth { noise_px: f64 },
    /// The flow a model predicts with the given arrow.
    Model(&'a dyn FlowPredictor, PromptMode),
}

/// Prepares samples of a split, skipping (and counting) episodes the de-tokenizer rejects.
fn prepare_split(
    ds: &Dataset,
    split: Split,
    limit: Option<usize>,
    rcfg: &RefineConfig,
    tracks: TrackSource<'_>,
    seed: u64,
    what: &str,
) -> anyhow::Result<(Vec<DetokSample>, Vec<String>)> {
    let ids: Vec<String> = ds
        .ids(split)
        .iter()
        .take(limit.unwrap_or(usize::MAX))
        .cloned()
        .collect();
    if ids.is_empty() {
        bail!("{}: split {} is empty", ds.root.display(), split.as_str());
    }
    let bar = crate::progress::bar(ids.len() as u64, what);
    let dcfg = DetokConfig::default();
    let fallback_up = hsr_up_in_camera(&lilac_core::pipeline::default_hsr_start());
    let mut rng = Rng::new(seed);
    let mut out = Vec::with_capacity(ids.len());
    let mut failed = Vec::new();
    for id in &ids {
        bar.inc(1);
        let ep = ds
            .load_episode(id)
            .with_context(|| format!("loading {id}"))?;
        let noisy = match tracks {
            TrackSource::Model(model, prompt) => {
                let Some(query) = episode_query(&ep, prompt) else {
                    failed.push(format!("{id}: no tracks"));
                    continue;
                };
                match model.predict(&query) {
                    Ok(t) => Some(t),
                    Err(e) => {
                        failed.push(format!("{id}: flow: {e}"));
                        continue;
                    }
                }
            }
            TrackSource::GroundTruth { noise_px } => {
                (noise_px > 0.0).then(|| add_noise(&ep.episode.tracks, noise_px, &mut rng))
            }
        };
        match train::prepare_sample(&ep, noisy.as_deref(), rcfg, &dcfg, &fallback_up) {
            Ok(s) => out.push(s),
            Err(e) => failed.push(format!("{id}: {e}")),
        }
    }
    bar.finish_and_clear();
    Ok((out, failed))
}

fn print_summary(label: &str, s: &ErrorSummary) {
    println!(
        "{label:<28} median {:>7.2} mm (mean {:>7.2})  rotation {:>5.2}° since step 0; absolute {:>5.2}° (mod gripper half-turn {:>5.2}°, approach axis {:>5.2}°)  over {} poses of {} episodes",
        s.median_translation_mm, s.mean_translation_mm, s.median_rotation_deg, s.median_absolute_rotation_deg,
        s.median_symmetric_rotation_deg, s.median_approach_deg, s.poses, s.trajectories
    );
}

fn run_split(a: &TrajectoryArgs, data: &Path) -> anyhow::Result<()> {
    let ds = Dataset::open(data)?;
    let split: Split = a.split.parse().map_err(anyhow::Error::msg)?;
    let refiner = load_refiner(a.checkpoint.as_deref(), a.no_refine)?;
    let rcfg = refiner
        .as_ref()
        .map_or_else(RefineConfig::default, |m| *m.config());
    let t0 = Instant::now();
    let (samples, failed) = {
        let model = match &a.flow_model {
            Some(p) => Some(
                lilac_core::model::LilacModel::load(p)
                    .with_context(|| format!("{}", p.display()))?,
            ),
            None => None,
        };
        let prompt: PromptMode = a.prompt.parse().map_err(anyhow::Error::msg)?;
        let tracks = match &model {
            Some(m) => TrackSource::Model(m, prompt),
            None => TrackSource::GroundTruth {
                noise_px: a.flow_noise_px,
            },
        };
        prepare_split(&ds, split, a.limit, &rcfg, tracks, 99, "detok")?
    };
    let stage1_s = t0.elapsed().as_secs_f64();
    let mut refined: Vec<Vec<EePose>> = Vec::new();
    if let Some(m) = &refiner {
        for s in &samples {
            refined.push(m.refine(&s.input, &s.coarse)?);
        }
    }
    let start = start_config(a);
    let mut reach = 0usize;
    let mut total = 0usize;
    for (k, s) in samples.iter().enumerate() {
        let poses = refined.get(k).unwrap_or(&s.coarse);
        let plan = plan_from_camera_trajectory(poses, &start, &IkConfig::default());
        reach += plan.waypoints.iter().filter(|w| w.reachable).count();
        total += plan.waypoints.len();
        if !a.summary {
            let c = summarize([(s.coarse.as_slice(), s.truth.as_slice())]);
            let r = refined
                .get(k)
                .map(|r| summarize([(r.as_slice(), s.truth.as_slice())]));
            println!(
                "{:<14} {:<14} coarse {:>7.2} mm {:>6.2}°{}  reachable {:.0} %",
                s.id,
                s.task,
                c.median_translation_mm,
                c.median_rotation_deg,
                r.map_or(String::new(), |r| format!(
                    "  refined {:>7.2} mm {:>6.2}°",
                    r.median_translation_mm, r.median_rotation_deg
                )),
                100.0 * plan.reachable_fraction()
            );
        }
    }
    println!(
        "{} split {}: {} episodes de-tokenized, {} rejected; {}; depth from the set; steps t >= 1",
        data.display(),
        split.as_str(),
        samples.len(),
        failed.len(),
        match &a.flow_model {
            Some(p) => format!("flow predicted by {} ({} arrows)", p.display(), a.prompt),
            None if a.flow_noise_px > 0.0 => format!("GT tracks + {:.1} px noise", a.flow_noise_px),
            None => "GT tracks".to_string(),
        }
    );
    for f in failed.iter().take(5) {
        println!("  rejected {f}");
    }
    print_summary(
        "motion only (GT grasp)",
        &summarize(
            samples
                .iter()
                .map(|s| (s.carried_truth.as_slice(), s.truth.as_slice())),
        ),
    );
    print_summary(
        "coarse",
        &summarize(
            samples
                .iter()
                .map(|s| (s.coarse.as_slice(), s.truth.as_slice())),
        ),
    );
    if !refined.is_empty() {
        print_summary(
            "refined",
            &summarize(
                samples
                    .iter()
                    .zip(&refined)
                    .map(|(s, r)| (r.as_slice(), s.truth.as_slice())),
            ),
        );
    }
    // Per task.
    let mut tasks: Vec<String> = samples.iter().map(|s| s.task.clone()).collect();
    tasks.sort();
    tasks.dedup();
    for t in &tasks {
        let idx: Vec<usize> = (0..samples.len())
            .filter(|&k| &samples[k].task == t)
            .collect();
        let c = summarize(
            idx.iter()
                .map(|&k| (samples[k].coarse.as_slice(), samples[k].truth.as_slice())),
        );
        let m = summarize(idx.iter().map(|&k| {
            (
                samples[k].carried_truth.as_slice(),
                samples[k].truth.as_slice(),
            )
        }));
        let r = (!refined.is_empty()).then(|| {
            summarize(
                idx.iter()
                    .map(|&k| (refined[k].as_slice(), samples[k].truth.as_slice())),
            )
        });
        println!(
            "  {:<14} n={:<4} motion {:>6.2} mm {:>5.2}°  coarse {:>6.2} mm {:>5.2}°{}",
            t,
            idx.len(),
            m.median_translation_mm,
            m.median_rotation_deg,
            c.median_translation_mm,
            c.median_rotation_deg,
            r.map_or(String::new(), |r| format!(
                "  refined {:>6.2} mm {:>5.2}°",
                r.median_translation_mm, r.median_rotation_deg
            ))
        );
    }
    println!(
        "HSR (head pan {:.2}, tilt {:.2}): {:.1} % of waypoints reachable; stage 1 took {:.1} ms per episode (incl. loading)",
        a.head_pan,
        a.head_tilt,
        100.0 * reach as f64 / total.max(1) as f64,
        1000.0 * stage1_s / samples.len().max(1) as f64
    );
    Ok(())
}

pub fn run_train_detok(a: TrainDetokArgs) -> anyhow::Result<()> {
    let ds = Dataset::open(&a.data)?;
    let rcfg = RefineConfig::default();
    let (mut train_set, failed) = prepare_split(
        &ds,
        Split::Train,
        a.limit,
        &rcfg,
        TrackSource::GroundTruth { noise_px: 0.0 },
        a.seed,
        "train",
    )?;
    if a.flow_noise_px > 0.0 {
        let (noisy, _) = prepare_split(
            &ds,
            Split::Train,
            a.limit,
            &rcfg,
            TrackSource::GroundTruth {
                noise_px: a.flow_noise_px,
            },
            a.seed + 1,
            "train+noise",
        )?;
        train_set.extend(noisy);
    }
    let (val_set, _) = prepare_split(
        &ds,
        Split::Val,
        Some(500),
        &rcfg,
        TrackSource::GroundTruth { noise_px: 0.0 },
        a.seed,
        "val",
    )?;
    println!(
        "train-detok: {} training samples ({} episodes rejected), {} val samples",
        train_set.len(),
        failed.len(),
        val_set.len()
    );
    let tcfg = TrainConfig {
        steps: a.steps,
        batch: a.batch,
        learning_rate: a.lr,
        seed: a.seed,
        ..Default::default()
    };
    let t0 = Instant::now();
    let bar = crate::progress::bar(a.steps as u64, "train");
    let (varmap, model) = train::train(&rcfg, &tcfg, &train_set, &val_set, 100, |log| {
        bar.set_position(log.step as u64);
        if log.step % 500 == 0 || log.step == a.steps {
            bar.suspend(|| {
                println!(
                    "step {:>5}  train L1 {:.4}  val L1 {:.4} (cm / 0.1 rad units)",
                    log.step, log.train_l1, log.val_l1
                )
            });
        }
    })?;
    bar.finish_and_clear();
    if let Some(dir) = a.out.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("{}: cannot create", dir.display()))?;
        }
    }
    let cfg_path = train::save_checkpoint(&varmap, &rcfg, &a.out)?;
    println!(
        "trained {} steps in {:.1} s; wrote {} and {}",
        a.steps,
        t0.elapsed().as_secs_f64(),
        a.out.display(),
        cfg_path.display()
    );
    let refined: Vec<Vec<EePose>> = val_set
        .iter()
        .map(|s| model.refine(&s.input, &s.coarse))
        .collect::<Result<_, _>>()?;
    print_summary(
        "val coarse",
        &summarize(
            val_set
                .iter()
                .map(|s| (s.coarse.as_slice(), s.truth.as_slice())),
        ),
    );
    print_summary(
        "val refined (autoregressive)",
        &summarize(
            val_set
                .iter()
                .zip(&refined)
                .map(|(s, r)| (r.as_slice(), s.truth.as_slice())),
        ),
    );
    Ok(())
}

/// Arguments of `lilac bench ik`.
#[derive(clap::Args)]
pub struct BenchIkArgs {
    /// Number of random reachable goals.
    #[arg(long, default_value_t = 1000)]
    poses: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Number of synthetic rigid-fit problems.
    #[arg(long, default_value_t = 300)]
    rigid_trials: usize,
}

fn random_whole_body(rng: &mut Rng) -> [f64; 8] {
    let lim = whole_body_limits();
    let mut q = [0.0; 8];
    q[0] = rng.range(-1.0, 1.0);
    q[1] = rng.range(-1.0, 1.0);
    q[2] = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
    for i in 3..8 {
        q[i] = rng.range(lim[i].0, lim[i].1);
    }
    q
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// `lilac bench ik`: whole-body IK success and time per solve; rigid-fit accuracy.
pub fn bench_ik(a: BenchIkArgs) -> anyhow::Result<()> {
    let mut rng = Rng::new(a.seed);
    let cfg = IkConfig::default();
    let mut times_ms = Vec::with_capacity(a.poses);
    let mut ok = 0usize;
    let mut iters = 0usize;
    let (mut max_pe, mut max_re) = (0.0f64, 0.0f64);
    for _ in 0..a.poses {
        let target = random_whole_body(&mut rng);
        let goal = ik::forward(&target);
        // A different start: another random configuration, its base within 0.5 m of the target's.
        let mut reference = random_whole_body(&mut rng);
        reference[0] = target[0] + rng.range(-0.5, 0.5);
        reference[1] = target[1] + rng.range(-0.5, 0.5);
        let t0 = Instant::now();
        let s = ik::solve(&goal, &reference, &cfg);
        times_ms.push(t0.elapsed().as_secs_f64() * 1000.0);
        iters += s.iterations;
        if s.reachable() {
            ok += 1;
            let back = ik::forward(&s.q);
            max_pe = max_pe.max((back.translation.vector - goal.translation.vector).norm());
            max_re = max_re.max(back.rotation.angle_to(&goal.rotation));
        }
    }
    let mean = times_ms.iter().sum::<f64>() / times_ms.len().max(1) as f64;
    let p95 = percentile(&mut times_ms.clone(), 0.95);
    let worst = percentile(&mut times_ms, 1.0);
    println!("bench ik: {} random reachable hand_palm goals (FK of random in-limit configurations), solved from a different start", a.poses);
    println!(
        "  success {:.1} % ({ok}/{})  time per solve mean {:.3} ms, p95 {:.3} ms, max {:.3} ms  (goals >= 99 %, <= 0.5 ms); {:.1} iterations per solve",
        100.0 * ok as f64 / a.poses.max(1) as f64,
        a.poses,
        mean,
        p95,
        worst,
        iters as f64 / a.poses.max(1) as f64
    );
    println!(
        "  worst error of the solved: {:.3} mm, {:.4}°",
        max_pe * 1000.0,
        max_re.to_degrees()
    );

    // Rigid fit on synthetic correspondences: 48 points of a 12 cm object at 0.5–0.9 m, motion up to
    // ±5 cm / ±15°, 0.5 px noise, 30 % outliers.
    let cam = lilac_core::PinholeCamera::centred(256, 256, 221.7);
    let rcfg = RigidConfig::default();
    let (mut et, mut er, mut tm) = (Vec::new(), Vec::new(), Vec::new());
    let mut fails = 0;
    let mut first_failure = None;
    for _ in 0..a.rigid_trials {
        let z = rng.range(0.5, 0.9);
        let centre = Vector3::new(rng.range(-0.1, 0.1), rng.range(-0.1, 0.1), z);
        let x0: Vec<Vector3<f64>> = (0..48)
            .map(|_| {
                centre
                    + Vector3::new(
                        rng.range(-0.06, 0.06),
                        rng.range(-0.06, 0.06),
                        rng.range(-0.04, 0.04),
                    )
            })
            .collect();
        let axis = Vector3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
        let rot = UnitQuaternion::from_scaled_axis(axis * rng.range(-15f64, 15.0).to_radians());
        let shift = Vector3::new(
            rng.range(-0.05, 0.05),
            rng.range(-0.05, 0.05),
            rng.range(-0.05, 0.05),
        );
        // Rotate about the object's centre, then shift.
        let truth = Isometry3::from_parts(Translation3::from(centre + shift), rot)
            * Isometry3::from_parts(Translation3::from(-centre), UnitQuaternion::identity());
        let obs: Vec<[f64; 2]> = x0
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let q = truth * Point3::from(*p);
                match cam.project([q.x, q.y, q.z]) {
                    Some(u) if i % 10 >= 3 => {
                        [u[0] + 0.5 * rng.normal(), u[1] + 0.5 * rng.normal()]
                    }
                    _ => [rng.range(0.0, 255.0), rng.range(0.0, 255.0)],
                }
            })
            .collect();
        let pts: Vec<Option<[f64; 3]>> = x0.iter().map(|p| Some([p.x, p.y, p.z])).collect();
        let t0 = Instant::now();
        match fit_step(
            &cam,
            &pts,
            &obs,
            None,
            &Isometry3::identity(),
            &rcfg,
            1,
            &mut rng,
        ) {
            Ok(f) => {
                tm.push(t0.elapsed().as_secs_f64() * 1000.0);
                // Error at the object's centre (what a grasp there would feel) and in rotation.
                let c_est = f.motion * Point3::from(centre);
                let c_true = truth * Point3::from(centre);
                et.push((c_est - c_true).norm() * 1000.0);
                er.push(f.motion.rotation.angle_to(&truth.rotation).to_degrees());
            }
            Err(e) => {
                fails += 1;
                first_failure.get_or_insert(e.to_string());
            }
        }
    }
    println!(
        "bench rigid fit: {} problems (48 points, 0.5 px noise, 30 % outliers): median error at the object centre {:.2} mm (p95 {:.2}), rotation {:.3}° (p95 {:.3}), {:.3} ms per fit, {} failures",
        a.rigid_trials,
        percentile(&mut et.clone(), 0.5),
        percentile(&mut et, 0.95),
        percentile(&mut er.clone(), 0.5),
        percentile(&mut er, 0.95),
        tm.iter().sum::<f64>() / tm.len().max(1) as f64,
        fails
    );
    if let Some(e) = first_failure {
        println!("  first failure: {e}");
    }
    Ok(())
}
