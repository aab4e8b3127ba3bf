//! The synthetic Robot Flow benchmark end to end: determinism, ground-truth consistency, the simulated
//! MLLM's error rates, validation of bad episodes, evaluation of the baselines and the RLDS importer.
//! Everything is generated here in temporary folders.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use lilac_core::baselines::{ArrowBaseline, ZeroBaseline};
use lilac_core::eval::{evaluate, EvalConfig, PromptMode};
use lilac_core::format::{Dataset, LoadedEpisode, Split};
use lilac_core::rlds::{self, Example, Feature};
use lilac_core::rng::Rng;
use lilac_core::synth::generate::{self, SynthConfig};
use lilac_core::synth::mllm::{SimulatedMllm, PAPER_RATES_PER_100};
use lilac_core::visual_prompt::PromptErrorLabel;
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lilac-synth-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Every file under `root`, relative path → bytes, in sorted order.
fn read_tree(root: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                let rel = path.strip_prefix(root).unwrap().display().to_string();
                out.insert(rel, std::fs::read(&path).unwrap());
            }
        }
    }
    out
}

fn small_cfg() -> SynthConfig {
    SynthConfig {
        size_px: 64,
        points: 16,
        ..SynthConfig::default()
    }
}

#[test]
fn equal_seeds_give_byte_identical_sets_and_different_seeds_differ() {
    let (a, b, c) = (temp_dir("det-a"), temp_dir("det-b"), temp_dir("det-c"));
    let cfg = small_cfg();
    generate::write_set(&a, 10, 42, &cfg, 0.2, 0.2, |_, _| {}).unwrap();
    generate::write_set(&b, 10, 42, &cfg, 0.2, 0.2, |_, _| {}).unwrap();
    generate::write_set(&c, 10, 43, &cfg, 0.2, 0.2, |_, _| {}).unwrap();
    let (ta, tb, tc) = (read_tree(&a), read_tree(&b), read_tree(&c));
    assert_eq!(ta.len(), 1 + 10 * 3);
    assert!(ta == tb, "equal seeds must give byte-identical sets");
    let differing = ta.iter().filter(|(k, v)| tc.get(*k) != Some(v)).count();
    assert!(
        differing >= 25,
        "only {differing} files differ between seeds 42 and 43"
    );
    // Generation order does not matter: episode 7 alone equals episode 7 of the set.
    let alone =
        generate::encode_episode(&generate::generate_episode(42, 7, &cfg).unwrap()).unwrap();
    assert_eq!(alone.rgb_png, ta["episodes/synth-000007/rgb.png"]);
    assert_eq!(
        alone.episode_json.as_bytes(),
        &ta["episodes/synth-000007/episode.json"][..]
    );
    // Splits are disjoint and cover the set.
    let ds = Dataset::open(&a).unwrap();
    let mut all = ds.all_ids();
    assert_eq!(
        (
            ds.ids(Split::Train).len(),
            ds.ids(Split::Val).len(),
            ds.ids(Split::Test).len()
        ),
        (6, 2, 2)
    );
    all.sort();
    all.dedup();
    assert_eq!(all.len(), 10);
    for d in [a, b, c] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

fn quat(q: [f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2]))
}

#[test]
fn ground_truth_is_consistent_with_depth_box_and_end_effector() {
    let cfg = SynthConfig {
        depth_noise: false,
        ..SynthConfig::default()
    };
    let root = temp_dir("gt");
    generate::write_set(&root, 12, 5, &cfg, 0.0, 0.0, |_, _| {}).unwrap();
    let ds = Dataset::open(&root).unwrap();
    let mut tasks = std::collections::BTreeSet::new();
    let mut errors_px = Vec::new();
    for id in ds.all_ids() {
        let le = ds.load_episode(&id).unwrap();
        let ep = &le.episode;
        assert_eq!(ep.horizon(), cfg.horizon);
        assert_eq!(ep.num_points(), cfg.points);
        tasks.insert(ep.tags.as_ref().unwrap()["task"].clone());
        assert!(ep.tags.as_ref().unwrap().contains_key("object"));
        assert!(!ep.instruction.is_empty());
        let vis = ep.visibility.as_ref().unwrap();
        assert!(
            vis[0].iter().all(|v| *v),
            "{id}: query points are visible at step 0"
        );
        let b = ep.target_bbox.unwrap();
        for p in &ep.tracks[0] {
            assert!(
                p[0] >= b[0] && p[0] <= b[2] && p[1] >= b[1] && p[1] <= b[3],
                "{id}: query point {p:?} outside box {b:?}"
            );
        }
        // Lift the query points with the depth image, move them with the end effector's relative
        // motion, and compare with the ground-truth tracks: the grasp is carried rigidly.
        let depth = le.scene.depth.as_ref().unwrap();
        let cam = ep.camera;
        let traj = ep.ee_trajectory.as_ref().unwrap();
        let pose = |t: usize| {
            let p = traj[t].position;
            Isometry3::from_parts(Translation3::new(p[0], p[1], p[2]), quat(traj[t].rotation))
        };
        let grasp0_inv = pose(0).inverse();
        for (n, q) in ep.tracks[0].iter().enumerate() {
            let Some(z) = depth.get(q[0].round() as i64, q[1].round() as i64) else {
                continue;
            };
            let p0 = Point3::from(cam.unproject(*q, z as f64));
            for (t, vis_t) in vis.iter().enumerate().skip(1) {
                if !vis_t[n] {
                    continue;
                }
                let pt = pose(t) * (grasp0_inv * p0);
                let uv = cam.project([pt.x, pt.y, pt.z]).unwrap();
                let g = ep.tracks[t][n];
                errors_px.push(((uv[0] - g[0]).powi(2) + (uv[1] - g[1]).powi(2)).sqrt());
            }
        }
    }
    errors_px.sort_by(f64::total_cmp);
    let median = errors_px[errors_px.len() / 2];
    assert!(
        errors_px.len() > 500 && median < 1.0,
        "median reprojection error {median} px over {}",
        errors_px.len()
    );
    assert!(tasks.len() >= 4, "only tasks {tasks:?} in 12 episodes");
    std::fs::remove_dir_all(root).unwrap();
}

#[test]
fn simulated_mllm_error_rates_match_the_paper_within_5_points() {
    let mllm = SimulatedMllm::default();
    let tracks = vec![
        vec![[30.0, 40.0], [34.0, 42.0]],
        vec![[60.0, 50.0], [64.0, 52.0]],
    ];
    let n = 2000;
    let mut counts: BTreeMap<PromptErrorLabel, u32> = BTreeMap::new();
    for i in 0..n {
        let mut rng = Rng::derived(2024, i);
        let a = mllm
            .answer(&tracks, [28.0, 38.0, 36.0, 44.0], (128, 128), &mut rng)
            .unwrap();
        assert_eq!(
            a.arrow.is_none(),
            a.label == PromptErrorLabel::NoVisualPrompt
        );
        *counts.entry(a.label).or_default() += 1;
    }
    for (label, per_100) in PAPER_RATES_PER_100 {
        let measured = 100.0 * counts.get(&label).copied().unwrap_or(0) as f64 / n as f64;
        eprintln!(
            "{:<22} measured {measured:5.1} %  paper {per_100} %",
            label.as_str()
        );
        assert!(
            (measured - per_100 as f64).abs() <= 5.0,
            "{}: {measured:.1} % vs paper {per_100} %",
            label.as_str()
        );
    }
    let failures: u32 = counts
        .iter()
        .filter(|(l, _)| **l != PromptErrorLabel::Ok)
        .map(|(_, c)| *c)
        .sum();
    let rate = 100.0 * failures as f64 / n as f64;
    assert!(
        (rate - 37.0).abs() <= 5.0,
        "failure rate {rate:.1} % vs paper 37 %"
    );
}

#[test]
fn generated_sets_carry_the_labels_and_oracle_mode_is_error_free() {
    let cfg = SynthConfig {
        size_px: 48,
        points: 8,
        ..SynthConfig::default()
    };
    let mut labels: BTreeMap<String, u32> = BTreeMap::new();
    for i in 0..300 {
        let ep = generate::generate_episode(9, i, &cfg).unwrap().episode;
        let label = ep.visual_prompt_error.clone().unwrap();
        assert_eq!(ep.visual_prompt.is_none(), label == "no_visual_prompt");
        assert!(ep.mllm_bbox.is_some());
        *labels.entry(label).or_default() += 1;
    }
    let ok = 100.0 * labels["ok"] as f64 / 300.0;
    assert!(
        (ok - 63.0).abs() < 9.0,
        "ok rate {ok:.1} % in a 300-episode set ({labels:?})"
    );
    assert_eq!(labels.len(), 7, "{labels:?}");
    let oracle = SynthConfig {
        oracle_prompts: true,
        ..cfg
    };
    for i in 0..20 {
        let ep = generate::generate_episode(9, i, &oracle).unwrap().episode;
        assert_eq!(ep.visual_prompt_error.as_deref(), Some("ok"));
        let arrow = ep.mllm_arrow().unwrap();
        let truth = lilac_core::visual_prompt::oracle_arrow(&ep.tracks).unwrap();
        assert!(
            (arrow.start[0] - truth.start[0]).abs() < 1e-2
                && (arrow.end[1] - truth.end[1]).abs() < 1e-2
        );
    }
}

/// Writes one good synthetic episode into `dir` and returns its JSON as a value.
fn good_episode(dir: &Path) -> serde_json::Value {
    let enc =
        generate::encode_episode(&generate::generate_episode(1, 0, &small_cfg()).unwrap()).unwrap();
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("episode.json"), &enc.episode_json).unwrap();
    std::fs::write(dir.join("rgb.png"), &enc.rgb_png).unwrap();
    std::fs::write(dir.join("depth.png"), &enc.depth_png).unwrap();
    serde_json::from_str(&enc.episode_json).unwrap()
}

fn load_with(dir: &Path, edit: impl FnOnce(&mut serde_json::Value)) -> String {
    let mut v = good_episode(dir);
    edit(&mut v);
    std::fs::write(dir.join("episode.json"), serde_json::to_string(&v).unwrap()).unwrap();
    match LoadedEpisode::load(dir) {
        Ok(_) => panic!("bad episode in {} loaded without error", dir.display()),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_episodes_give_clear_errors() {
    let root = temp_dir("bad");
    let dir = root.join("ep");
    LoadedEpisode::load(&{
        good_episode(&dir);
        dir.clone()
    })
    .unwrap();

    let msg = load_with(&dir, |_| std::fs::remove_file(dir.join("rgb.png")).unwrap());
    assert!(
        msg.contains("rgb.png") && msg.contains("cannot read"),
        "{msg}"
    );

    let msg = load_with(&dir, |v| {
        v["tracks"][3].as_array_mut().unwrap().pop();
    });
    assert!(msg.contains("tracks[3]") && msg.contains("H x N"), "{msg}");

    let msg = load_with(&dir, |v| {
        v["target_bbox"] = serde_json::json!([500.0, 500.0, 600.0, 600.0])
    });
    assert!(
        msg.contains("target_bbox") && msg.contains("outside"),
        "{msg}"
    );

    let msg = load_with(&dir, |v| v["visual_prompt_error"] = "wrong_colour".into());
    assert!(
        msg.contains("wrong_colour") && msg.contains("incorrect_end_point"),
        "{msg}"
    );

    let msg = load_with(&dir, |v| v["version"] = 2.into());
    assert!(
        msg.contains("version 2") && msg.contains("episode.json"),
        "{msg}"
    );

    let msg = load_with(&dir, |v| {
        v["visibility"]
            .as_array_mut()
            .unwrap()
            .pop()
            .map(|_| ())
            .unwrap()
    });
    assert!(msg.contains("visibility"), "{msg}");

    let msg = load_with(&dir, |v| {
        v["mllm_bbox"] = serde_json::json!([10.0, 10.0, 5.0, 5.0])
    });
    assert!(msg.contains("mllm_bbox"), "{msg}");

    // A folder that is neither empty nor a set is refused by the writer.
    let err = generate::write_set(&root, 2, 0, &small_cfg(), 0.0, 0.0, |_, _| {}).unwrap_err();
    assert!(err.to_string().contains("not a Robot Flow set"), "{err}");
    std::fs::remove_dir_all(root).unwrap();
}

#[test]
fn baselines_evaluate_as_expected() {
    let root = temp_dir("eval");
    let cfg = SynthConfig {
        size_px: 96,
        ..SynthConfig::default()
    };
    generate::write_set(&root, 40, 3, &cfg, 0.0, 0.5, |_, _| {}).unwrap();
    let ds = Dataset::open(&root).unwrap();
    let run = |p: &dyn lilac_core::flow::FlowPredictor, prompt| {
        let mut calls = 0;
        let mut progress = |_: usize, _: usize| calls += 1;
        let cfg = EvalConfig {
            prompt,
            ..EvalConfig::default()
        };
        let r = evaluate(&ds, p, &cfg, Some(&mut progress)).unwrap();
        assert_eq!(calls, 20);
        r
    };
    let zero = run(&ZeroBaseline, PromptMode::Mllm);
    let arrow_oracle = run(&ArrowBaseline, PromptMode::Oracle);
    let arrow_mllm = run(&ArrowBaseline, PromptMode::Mllm);
    let arrow_none = run(&ArrowBaseline, PromptMode::None);
    assert_eq!(zero.episodes, 20);
    assert_eq!(zero.resolutions, vec!["96x96".to_string()]);
    assert!(zero.points > 1000);
    // The evaluated set M depends on the ground truth only, not on the predictor or the prompt.
    assert_eq!(zero.points, arrow_oracle.points);
    // Without an arrow the arrow baseline is the zero baseline.
    assert_eq!(arrow_none.overall, zero.overall);
    // The error-free arrow helps; MLLM errors cost accuracy.
    assert!(
        arrow_oracle.overall.ade_px < zero.overall.ade_px,
        "{:?} vs {:?}",
        arrow_oracle.overall,
        zero.overall
    );
    assert!(arrow_oracle.overall.ade_px < arrow_mllm.overall.ade_px);
    let per_task_points: u64 = zero.per_tag.values().map(|m| m.points).sum();
    assert_eq!(per_task_points, zero.points);
    std::fs::remove_dir_all(root).unwrap();
}

#[test]
fn triage_sweep_rows_match_triaged_evaluations_and_slices_by_prompt_error() {
    use lilac_core::eval::{evaluate_triage_sweep, PROMPT_ERROR_TAG};
    use lilac_core::triage::{TriageConfig, TriageDecision};
    let root = temp_dir("triage");
    let cfg = SynthConfig {
        size_px: 96,
        ..SynthConfig::default()
    };
    generate::write_set(&root, 60, 5, &cfg, 0.0, 0.5, |_, _| {}).unwrap();
    let ds = Dataset::open(&root).unwrap();
    let eval_cfg = EvalConfig {
        tag: PROMPT_ERROR_TAG.into(),
        ..EvalConfig::default()
    };
    let grid = [
        TriageConfig::OFF,
        TriageConfig {
            drop_above: 0.9,
            trust_below: 0.2,
        },
    ];
    let sweep = evaluate_triage_sweep(&ds, &ArrowBaseline, &eval_cfg, &grid, None).unwrap();
    assert_eq!(sweep.rows.len(), 2);
    let plain = evaluate(&ds, &ArrowBaseline, &eval_cfg, None).unwrap();
    // "Never drop, never trust" is the untriaged evaluation (a missing arrow predicts without one
    // either way).
    assert_eq!(sweep.rows[0].overall, plain.overall);
    assert_eq!(sweep.episodes, plain.episodes);
    // Every other row is what `evaluate` gives with that triage.
    let triaged = evaluate(
        &ds,
        &ArrowBaseline,
        &EvalConfig {
            triage: Some(grid[1]),
            ..eval_cfg.clone()
        },
        None,
    )
    .unwrap();
    assert_eq!(sweep.rows[1].overall, triaged.overall);
    assert_eq!(sweep.rows[1].decisions, triaged.triage_decisions);
    assert_eq!(
        triaged.triage_decisions.values().sum::<usize>(),
        triaged.episodes
    );
    // The off-image and degenerate arrows the simulated MLLM draws are dropped.
    assert!(
        triaged
            .triage_decisions
            .get(&TriageDecision::Dropped)
            .copied()
            .unwrap_or(0)
            > 0
    );
    // Snapped starts move the arrows (the same points are scored) and are recorded in the report.
    let snapped = evaluate(
        &ds,
        &ArrowBaseline,
        &EvalConfig {
            snap_start: true,
            ..eval_cfg.clone()
        },
        None,
    )
    .unwrap();
    assert!(snapped.snap_start && !plain.snap_start);
    assert_eq!(snapped.points, plain.points);
    assert_ne!(snapped.overall, plain.overall);
    // Slices are the recorded categories.
    assert!(
        plain.per_tag.contains_key("ok"),
        "{:?}",
        plain.per_tag.keys()
    );
    for k in plain.per_tag.keys() {
        assert!(PromptErrorLabel::parse(k).is_some(), "{k}");
    }
    std::fs::remove_dir_all(root).unwrap();
}

/// Records whether every image it is shown is flat grey and whether it got an arrow, then predicts
/// as the arrow baseline.
struct ImageProbe {
    grey: std::cell::Cell<usize>,
    coloured: std::cell::Cell<usize>,
    with_arrow: std::cell::Cell<usize>,
}

impl lilac_core::flow::FlowPredictor for ImageProbe {
    fn name(&self) -> String {
        "probe".into()
    }
    fn predict(
        &self,
        q: &lilac_core::flow::FlowQuery<'_>,
    ) -> Result<lilac_core::flow::Tracks, lilac_core::flow::FlowError> {
        let flat = q
            .rgb
            .pixels()
            .all(|p| p.0 == [lilac_core::eval::GREY_LEVEL; 3]);
        let c = if flat { &self.grey } else { &self.coloured };
        c.set(c.get() + 1);
        if q.arrow.is_some() {
            self.with_arrow.set(self.with_arrow.get() + 1);
        }
        ArrowBaseline.predict(q)
    }
}

#[test]
fn grey_image_ablation_hides_the_scene_and_keeps_the_arrow() {
    let root = temp_dir("eval-grey");
    generate::write_set(&root, 30, 5, &small_cfg(), 0.0, 0.5, |_, _| {}).unwrap();
    let ds = Dataset::open(&root).unwrap();
    let run = |grey_images| {
        let probe = ImageProbe {
            grey: 0.into(),
            coloured: 0.into(),
            with_arrow: 0.into(),
        };
        let cfg = EvalConfig {
            prompt: PromptMode::Oracle,
            grey_images,
            ..EvalConfig::default()
        };
        let r = evaluate(&ds, &probe, &cfg, None).unwrap();
        (r, probe)
    };
    let (plain, p) = run(false);
    assert!(!plain.grey_images);
    assert_eq!((p.grey.get(), p.coloured.get()), (0, plain.episodes));
    let (grey, p) = run(true);
    assert!(grey.grey_images);
    assert_eq!((p.grey.get(), p.coloured.get()), (grey.episodes, 0));
    assert_eq!(
        p.with_arrow.get(),
        grey.episodes,
        "the arrow is still given"
    );
    // A predictor that ignores the image scores the same either way.
    assert_eq!(plain.overall, grey.overall);
    std::fs::remove_dir_all(root).unwrap();
}

fn rlds_example(instruction: &str, w: u32, h: u32) -> Example {
    let img = image::RgbImage::from_fn(w, h, |x, y| image::Rgb([(x * 4) as u8, (y * 4) as u8, 90]));
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new(&mut jpeg)
        .encode_image(&img)
        .unwrap();
    let mut features = BTreeMap::new();
    features.insert(
        "steps/observation/image_0".into(),
        Feature::Bytes(vec![jpeg.clone(), jpeg]),
    );
    features.insert(
        "steps/language_instruction".into(),
        Feature::Bytes(vec![instruction.as_bytes().to_vec(); 2]),
    );
    features.insert("steps/action".into(), Feature::Float(vec![0.0; 14]));
    features.insert("steps/is_first".into(), Feature::Int64(vec![1, 0]));
    Example { features }
}

#[test]
fn rlds_shards_import_as_episodes_without_tracks() {
    let root = temp_dir("rlds");
    std::fs::create_dir_all(&root).unwrap();
    let shard = root.join("toy_dataset-val.tfrecord-00000-of-00001");
    let mut bytes = Vec::new();
    rlds::tfrecord::write_record(
        &mut bytes,
        &rlds_example("put carrot on plate", 40, 30).encode(true),
    )
    .unwrap();
    rlds::tfrecord::write_record(
        &mut bytes,
        &rlds_example("open the drawer", 40, 30).encode(false),
    )
    .unwrap();
    std::fs::write(&shard, &bytes).unwrap();
    let out = root.join("set");
    let summary =
        rlds::import_shards(std::slice::from_ref(&shard), &out, "bridge", |_, _| {}).unwrap();
    assert_eq!(summary.episodes, 2);
    assert_eq!(summary.sizes, vec!["40x30".to_string()]);
    let ds = Dataset::open(&out).unwrap();
    let ids = ds.ids(Split::Val).to_vec();
    assert_eq!(
        ids,
        vec![
            "bridge-val-000000".to_string(),
            "bridge-val-000001".to_string()
        ]
    );
    let le = ds.load_episode(&ids[1]).unwrap();
    assert_eq!(le.episode.instruction, "open the drawer");
    assert_eq!(le.episode.source, "bridge");
    assert!(le.episode.tracks.is_empty() && le.scene.depth.is_none());
    assert_eq!((le.scene.camera.cx, le.scene.camera.cy), (19.5, 14.5));

    // A flipped payload byte is caught by the checksum and named.
    let mut bad = bytes.clone();
    bad[20] ^= 0x40;
    std::fs::write(&shard, &bad).unwrap();
    let err =
        rlds::import_shards(std::slice::from_ref(&shard), &out, "bridge", |_, _| {}).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("checksum") && msg.contains("toy_dataset-val"),
        "{msg}"
    );
    std::fs::remove_dir_all(root).unwrap();
}

#[test]
fn detok_samples_can_come_from_a_flow_model_instead_of_the_ground_truth() {
    use lilac_core::detok::refine::RefineConfig;
    use lilac_core::detok::train::{prepare_split, SplitSamples};
    let root = temp_dir("detok-flow");
    generate::write_set(&root, 12, 9, &SynthConfig::default(), 0.0, 0.0, |_, _| {}).unwrap();
    let ds = Dataset::open(&root).unwrap();
    let start = lilac_core::pipeline::default_hsr_start();
    let prepare = |flow| {
        let which = SplitSamples {
            split: Split::Train,
            limit: None,
            noise_px: 0.0,
            noise_seed: 0,
            flow,
            detok: lilac_core::detok::DetokConfig::default(),
        };
        prepare_split(&ds, &which, &RefineConfig::default(), &start, None).unwrap()
    };
    let moved = |s: &lilac_core::detok::train::DetokSample| {
        let p0 = s.coarse[0].position;
        s.coarse.iter().any(|p| {
            (0..3)
                .map(|i| (p.position[i] - p0[i]).powi(2))
                .sum::<f64>()
                .sqrt()
                > 1e-6
        })
    };
    let (truth, _) = prepare(None);
    assert!(!truth.is_empty());
    assert!(
        truth.iter().any(moved),
        "ground-truth tracks move the object"
    );
    // Tracks that stay put (the zero baseline's prediction) give a coarse trajectory that stays put;
    // the targets are still the episodes' ground truth.
    let (zero, rejected) = prepare(Some((&ZeroBaseline, PromptMode::Mllm)));
    assert_eq!(zero.len() + rejected.len(), truth.len());
    assert!(!zero.is_empty());
    assert!(!zero.iter().any(moved));
    for z in &zero {
        let t = truth.iter().find(|t| t.id == z.id).unwrap();
        assert_eq!(z.truth, t.truth);
    }
    std::fs::remove_dir_all(root).unwrap();
}

/// Moves every point 5 px right when the instruction says "right", left when it says "left":
/// a predictor that reads nothing but the words.
struct WordMover;

impl lilac_core::flow::FlowPredictor for WordMover {
    fn name(&self) -> String {
        "word-mover".into()
    }

    fn predict(
        &self,
        q: &lilac_core::flow::FlowQuery<'_>,
    ) -> Result<lilac_core::flow::Tracks, lilac_core::flow::FlowError> {
        let text = q.instruction.to_lowercase();
        let dx = if text.contains("right") {
            5.0
        } else if text.contains("left") {
            -5.0
        } else {
            0.0
        };
        Ok((0..q.horizon)
            .map(|t| {
                let s = t as f64 / (q.horizon - 1).max(1) as f64;
                q.query_points
                    .iter()
                    .map(|p| [p[0] + dx * s, p[1]])
                    .collect()
            })
            .collect())
    }
}

#[test]
fn swapped_words_change_only_what_reads_the_instruction() {
    let root = temp_dir("swap-words");
    let cfg = SynthConfig {
        size_px: 96,
        ..SynthConfig::default()
    };
    generate::write_set(&root, 80, 77, &cfg, 0.0, 1.0, |_, _| {}).unwrap();
    let ds = Dataset::open(&root).unwrap();
    let plain_cfg = EvalConfig::default();
    let swap_cfg = EvalConfig {
        swap_words: Some(["left".into(), "right".into()]),
        ..EvalConfig::default()
    };
    // The arrow baseline never reads the instruction: the same figures, and the report says so.
    let plain = evaluate(&ds, &ArrowBaseline, &plain_cfg, None).unwrap();
    let swapped = evaluate(&ds, &ArrowBaseline, &swap_cfg, None).unwrap();
    assert_eq!(plain.overall, swapped.overall);
    assert_eq!(
        swapped.swapped_words,
        Some(["left".to_string(), "right".to_string()])
    );
    assert_eq!(plain.swapped_words, None);
    // A predictor that follows the words loses on the pushes once they are swapped.
    let words = evaluate(&ds, &WordMover, &plain_cfg, None).unwrap();
    let words_swapped = evaluate(&ds, &WordMover, &swap_cfg, None).unwrap();
    let pushes = |r: &lilac_core::eval::EvalReport| {
        ["push_left", "push_right"]
            .iter()
            .filter_map(|t| r.per_tag.get(*t).map(|m| m.ade_px))
            .collect::<Vec<f64>>()
    };
    let (before, after) = (pushes(&words), pushes(&words_swapped));
    assert!(!before.is_empty(), "the set has no pushes");
    for (b, a) in before.iter().zip(&after) {
        assert!(a > b, "push ADE {b} -> {a} with the words swapped");
    }
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn jittered_arrows_cost_the_arrow_baseline_and_are_the_same_every_run() {
    let root = temp_dir("arrow-jitter");
    let cfg = SynthConfig {
        size_px: 96,
        ..SynthConfig::default()
    };
    generate::write_set(&root, 60, 78, &cfg, 0.0, 1.0, |_, _| {}).unwrap();
    let ds = Dataset::open(&root).unwrap();
    let oracle = EvalConfig {
        prompt: PromptMode::Oracle,
        ..EvalConfig::default()
    };
    let jitter = |px: f64| EvalConfig {
        arrow_jitter_px: px,
        ..oracle.clone()
    };
    let exact = evaluate(&ds, &ArrowBaseline, &oracle, None).unwrap();
    let small = evaluate(&ds, &ArrowBaseline, &jitter(2.0), None).unwrap();
    let again = evaluate(&ds, &ArrowBaseline, &jitter(2.0), None).unwrap();
    let large = evaluate(&ds, &ArrowBaseline, &jitter(6.0), None).unwrap();
    // The same noise per episode in every run, and the report records it.
    assert_eq!(small.overall, again.overall);
    assert_eq!(small.arrow_jitter_px, 2.0);
    assert_eq!(exact.arrow_jitter_px, 0.0);
    // The error-free arrow is the arrow baseline's best input: noise on it costs, more noise more.
    assert!(
        exact.overall.ade_px < small.overall.ade_px && small.overall.ade_px < large.overall.ade_px,
        "ADE exact {} / σ 2 px {} / σ 6 px {}",
        exact.overall.ade_px,
        small.overall.ade_px,
        large.overall.ade_px
    );
    assert_eq!(
        exact,
        evaluate(&ds, &ArrowBaseline, &jitter(0.0), None).unwrap()
    );
    let _ = std::fs::remove_dir_all(&root);
}
