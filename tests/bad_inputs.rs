//! A catalogue of bad inputs: every kind of broken file a user can hand the loaders, each loaded from
//! a real file in a temporary folder. Every case asserts that loading fails (no panic, no hang, no
//! unbounded allocation) and that the message names the file and the problem.
//!
//! The valid starting point is the bundled default set (`assets/default-set`), copied and then broken
//! one field at a time.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use lilac_core::format::{read_flow_json, Dataset, LoadedEpisode};
use lilac_core::rlds::import::read_shard;
use lilac_core::rlds::tfrecord::write_record;
use lilac_core::scene::{DepthEncoding, Intrinsics};
use lilac_core::session::Session;
use serde_json::{json, Value};

const DEFAULT_SET: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/default-set");
const EPISODE: &str = "synth-000000";

/// A fresh copy of the default set's first episode (episode.json, rgb.png, depth.png) in its own folder.
fn episode_copy(case: &str) -> PathBuf {
    let root = std::env::temp_dir().join(format!("lilac-bad-{}-{case}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let dir = root.join("episodes").join(EPISODE);
    std::fs::create_dir_all(&dir).unwrap();
    let src = Path::new(DEFAULT_SET).join("episodes").join(EPISODE);
    for f in ["episode.json", "rgb.png", "depth.png"] {
        std::fs::copy(src.join(f), dir.join(f)).unwrap();
    }
    std::fs::copy(
        Path::new(DEFAULT_SET).join("dataset.json"),
        root.join("dataset.json"),
    )
    .unwrap();
    dir
}

fn temp_dir(case: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lilac-bad-{}-{case}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn episode_value(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("episode.json")).unwrap()).unwrap()
}

/// Copies the episode, applies `edit` to its JSON, loads it, and returns the error message.
fn load_edited(case: &str, edit: impl FnOnce(&mut Value, &Path)) -> (PathBuf, String) {
    let dir = episode_copy(case);
    let mut v = episode_value(&dir);
    edit(&mut v, &dir);
    let json = dir.join("episode.json");
    std::fs::write(&json, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    match LoadedEpisode::load(&dir) {
        Ok(_) => panic!("{case}: loading should fail"),
        Err(e) => (json, e.to_string()),
    }
}

fn assert_mentions(case: &str, msg: &str, parts: &[&str]) {
    // Printed so that `--no-capture` lists every message of the catalogue.
    eprintln!("{case}: {msg}");
    for p in parts {
        assert!(
            msg.contains(p),
            "{case}: error {msg:?} should mention {p:?}"
        );
    }
}

/// One episode.json case: edit the JSON, expect an error naming a file of the episode folder
/// (`episode.json` itself, or the image it names) and each part of the problem.
fn episode_case(case: &str, edit: impl FnOnce(&mut Value, &Path), parts: &[&str]) {
    let (json, msg) = load_edited(case, edit);
    let dir = json.parent().unwrap();
    let mut all = vec![dir.to_str().unwrap()];
    all.extend_from_slice(parts);
    assert_mentions(case, &msg, &all);
}

macro_rules! episode_cases {
    ($($name:ident: |$v:ident, $d:ident| $edit:block => [$($part:expr),*];)*) => {
        $(
            #[test]
            fn $name() {
                #[allow(unused_variables)]
                episode_case(stringify!($name), |$v: &mut Value, $d: &Path| $edit, &[$($part),*]);
            }
        )*
    };
}

episode_cases! {
    episode_wrong_format: |v, d| { v["format"] = json!("robot-flow"); } => ["format", "robot-flow-episode"];
    episode_wrong_version: |v, d| { v["version"] = json!(7); } => ["version 7"];
    episode_missing_image_field: |v, d| { v.as_object_mut().unwrap().remove("image"); } => ["image"];
    episode_fx_zero: |v, d| { v["camera"]["fx"] = json!(0.0); } => ["fx"];
    episode_fx_tiny: |v, d| { v["camera"]["fx"] = json!(1e-300); } => ["fx", "1e-300"];
    episode_fy_huge: |v, d| { v["camera"]["fy"] = json!(1e300); } => ["fy"];
    episode_cx_huge: |v, d| { v["camera"]["cx"] = json!(1e19); } => ["cx"];
    episode_width_zero: |v, d| { v["camera"]["width"] = json!(0); } => ["0x256"];
    episode_width_huge: |v, d| { v["camera"]["width"] = json!(4_000_000_000u64); } => ["width", "4000000000"];
    episode_depth_scale_negative: |v, d| { v["depth_scale"] = json!(-1.0); } => ["depth_scale"];
    episode_target_bbox_inverted: |v, d| { v["target_bbox"] = json!([50.0, 50.0, 10.0, 10.0]); } => ["target_bbox"];
    episode_target_bbox_huge: |v, d| { v["target_bbox"] = json!([1e19, 1e19, 1e19, 1e19]); } => ["target_bbox"];
    episode_track_point_huge: |v, d| { v["tracks"][3][0] = json!([1e19, 5.0]); } => ["tracks[3]", "1e19"];
    episode_tracks_ragged: |v, d| { v["tracks"][2].as_array_mut().unwrap().pop(); } => ["tracks[2]"];
    episode_visibility_shape: |v, d| { v["visibility"] = json!([[true]]); } => ["visibility"];
    episode_visual_prompt_huge: |v, d| { v["visual_prompt"] = json!({"start": [1e19, 0.0], "end": [3.0, 4.0]}); } => ["visual_prompt"];
    episode_visual_prompt_error_unknown: |v, d| { v["visual_prompt_error"] = json!("wrong-vibes"); } => ["visual_prompt_error", "wrong-vibes"];
    episode_mllm_bbox_huge: |v, d| { v["mllm_bbox"] = json!([0.0, 0.0, 1e19, 1e19]); } => ["mllm_bbox"];
    episode_ee_rotation_not_unit: |v, d| { v["ee_trajectory"][0]["rotation"] = json!([0.0, 0.0, 0.0, 2.0]); } => ["ee_trajectory[0]"];
    episode_image_parent_dir: |v, d| { v["image"] = json!("../../../rgb.png"); } => ["episode.json", "image", "..", "outside"];
    episode_image_absolute: |v, d| { v["image"] = json!("/etc/hostname"); } => ["episode.json", "image", "/etc/hostname", "absolute"];
    episode_image_dev_zero: |v, d| { v["image"] = json!("/dev/zero"); } => ["image", "/dev/zero"];
    episode_depth_parent_dir: |v, d| { v["depth"] = json!("../other/depth.png"); } => ["depth", "outside"];
    episode_image_empty_name: |v, d| { v["image"] = json!(""); } => ["image", "empty"];
    episode_image_missing_file: |v, d| { v["image"] = json!("nope.png"); } => ["nope.png"];
    episode_image_not_an_image: |v, d| { std::fs::write(d.join("junk.png"), b"not a png at all").unwrap(); v["image"] = json!("junk.png"); } => ["junk.png"];
    episode_image_camera_size_mismatch: |v, d| { image::RgbImage::new(128, 256).save(d.join("small.png")).unwrap(); v["image"] = json!("small.png"); } => ["128x256", "small.png", "256x256"];
    episode_depth_not_16bit: |v, d| { std::fs::copy(d.join("rgb.png"), d.join("d8.png")).unwrap(); v["depth"] = json!("d8.png"); } => ["d8.png"];
}

#[test]
fn episode_json_not_json() {
    let dir = episode_copy("not-json");
    let json = dir.join("episode.json");
    std::fs::write(&json, "{ this is not json").unwrap();
    let msg = LoadedEpisode::load(&dir).unwrap_err().to_string();
    assert_mentions(
        "not-json",
        &msg,
        &[json.to_str().unwrap(), "not valid episode JSON"],
    );
}

#[cfg(unix)]
#[test]
fn episode_image_symlink_escaping_the_set() {
    let (_, msg) = load_edited("symlink-out", |v, d| {
        std::os::unix::fs::symlink("/etc/hostname", d.join("link.png")).unwrap();
        v["image"] = json!("link.png");
    });
    assert_mentions("symlink-out", &msg, &["link.png", "outside"]);
}

#[cfg(unix)]
#[test]
fn episode_image_symlink_to_a_device_that_never_ends() {
    let (_, msg) = load_edited("symlink-zero", |v, d| {
        std::os::unix::fs::symlink("/dev/zero", d.join("zero.png")).unwrap();
        v["image"] = json!("zero.png");
    });
    assert_mentions("symlink-zero", &msg, &["zero.png"]);
}

#[cfg(unix)]
#[test]
fn episode_json_is_a_device() {
    let dir = temp_dir("json-dev");
    std::os::unix::fs::symlink("/dev/zero", dir.join("episode.json")).unwrap();
    let msg = LoadedEpisode::load(&dir).unwrap_err().to_string();
    assert_mentions("json-dev", &msg, &["episode.json", "not a regular file"]);
}

#[test]
fn dataset_json_missing() {
    let dir = temp_dir("ds-missing");
    let msg = Dataset::open(&dir).unwrap_err().to_string();
    assert_mentions("ds-missing", &msg, &["dataset.json", "cannot read"]);
}

#[test]
fn dataset_json_wrong_format() {
    let dir = temp_dir("ds-format");
    std::fs::write(
        dir.join("dataset.json"),
        r#"{"format": "nope", "version": 1, "horizon": 8, "splits": {}}"#,
    )
    .unwrap();
    let msg = Dataset::open(&dir).unwrap_err().to_string();
    assert_mentions("ds-format", &msg, &["dataset.json", "nope"]);
}

#[test]
fn dataset_episode_id_escaping_the_set() {
    let ep = episode_copy("ds-escape");
    let root = ep.parent().unwrap().parent().unwrap();
    std::fs::write(
        root.join("dataset.json"),
        r#"{"format": "robot-flow", "version": 1, "horizon": 8, "splits": {"test": ["../../../etc"]}}"#,
    )
    .unwrap();
    let msg = Dataset::open(root).unwrap_err().to_string();
    assert_mentions(
        "ds-escape",
        &msg,
        &["dataset.json", "../../../etc", "outside"],
    );
}

#[test]
fn dataset_horizon_zero() {
    let dir = temp_dir("ds-h0");
    std::fs::write(
        dir.join("dataset.json"),
        r#"{"format": "robot-flow", "version": 1, "horizon": 0, "splits": {}}"#,
    )
    .unwrap();
    let msg = Dataset::open(&dir).unwrap_err().to_string();
    assert_mentions("ds-h0", &msg, &["dataset.json", "horizon"]);
}

fn session_error(case: &str, text: &str) -> (PathBuf, String) {
    let dir = temp_dir(case);
    let path = dir.join("session.json");
    std::fs::write(&path, text).unwrap();
    (path.clone(), Session::load(&path).unwrap_err().to_string())
}

fn session_with_arrow(start: [f64; 2]) -> String {
    json!({"schema_version": 1, "created": "", "modified": "", "episodes": [{
        "set_path": "s", "episode_id": "e", "original_instruction": "", "edited_instruction": "",
        "created": "", "modified": "",
        "mllm_arrow": {"start": start, "end": [1.0, 2.0]}
    }]})
    .to_string()
}

#[test]
fn session_not_json() {
    let (p, msg) = session_error("sess-junk", "[[[");
    assert_mentions("sess-junk", &msg, &[p.to_str().unwrap()]);
}

#[test]
fn session_no_schema_version() {
    let (p, msg) = session_error("sess-nov", "{}");
    assert_mentions("sess-nov", &msg, &[p.to_str().unwrap(), "schema_version"]);
}

#[test]
fn session_newer_schema() {
    let (p, msg) = session_error("sess-new", r#"{"schema_version": 99}"#);
    assert_mentions("sess-new", &msg, &[p.to_str().unwrap(), "99"]);
}

#[test]
fn session_arrow_huge() {
    let (p, msg) = session_error("sess-huge", &session_with_arrow([1e19, 0.0]));
    assert_mentions(
        "sess-huge",
        &msg,
        &[p.to_str().unwrap(), "episodes[0]", "arrow"],
    );
}

#[test]
fn session_is_a_device() {
    let dir = temp_dir("sess-dev");
    let path = dir.join("session.json");
    #[cfg(unix)]
    std::os::unix::fs::symlink("/dev/zero", &path).unwrap();
    #[cfg(not(unix))]
    std::fs::write(&path, "").unwrap();
    let msg = Session::load(&path).unwrap_err().to_string();
    assert_mentions("sess-dev", &msg, &["session.json"]);
}

#[test]
fn intrinsics_values_tiny_focal() {
    let msg = Intrinsics::parse_values("1e-300,500,320,240")
        .unwrap_err()
        .to_string();
    assert_mentions("intr-tiny", &msg, &["fx", "1e-300"]);
}

#[test]
fn intrinsics_values_wrong_count() {
    let msg = Intrinsics::parse_values("500,500").unwrap_err().to_string();
    assert_mentions("intr-count", &msg, &["4", "fx,fy,cx,cy"]);
}

#[test]
fn intrinsics_json_huge_principal_point() {
    let dir = temp_dir("intr-json");
    let path = dir.join("intrinsics.json");
    std::fs::write(&path, r#"{"fx": 500, "fy": 500, "cx": 1e19, "cy": 240}"#).unwrap();
    let msg = Intrinsics::read_json(&path).unwrap_err().to_string();
    assert_mentions("intr-json", &msg, &["intrinsics.json", "cx"]);
}

#[test]
fn depth_pgm_bad_header() {
    let dir = temp_dir("pgm");
    let path = dir.join("depth.pgm");
    std::fs::write(&path, b"P5\n640 480\n255\n\x00\x01").unwrap();
    let msg = DepthEncoding::NyuDisparity
        .load(&path)
        .unwrap_err()
        .to_string();
    assert_mentions("pgm", &msg, &["depth.pgm"]);
}

fn flow_error(case: &str, text: &str) -> (PathBuf, String) {
    let dir = temp_dir(case);
    let path = dir.join("flow.json");
    std::fs::write(&path, text).unwrap();
    (path.clone(), read_flow_json(&path).unwrap_err().to_string())
}

#[test]
fn flow_point_huge() {
    let (p, msg) = flow_error("flow-huge", r#"{"tracks": [[[1.0, 2.0]], [[1e19, 2.0]]]}"#);
    assert_mentions(
        "flow-huge",
        &msg,
        &[p.to_str().unwrap(), "tracks[1]", "1e19"],
    );
}

#[test]
fn flow_empty() {
    let (p, msg) = flow_error("flow-empty", r#"{"tracks": []}"#);
    assert_mentions("flow-empty", &msg, &[p.to_str().unwrap(), "empty"]);
}

#[test]
fn flow_not_json() {
    let (p, msg) = flow_error("flow-junk", "tracks");
    assert_mentions("flow-junk", &msg, &[p.to_str().unwrap(), "tracks"]);
}

fn shard_error(case: &str, bytes: &[u8]) -> (PathBuf, String) {
    let dir = temp_dir(case);
    let path = dir.join("fractal-train.tfrecord-00000-of-00001");
    std::fs::write(&path, bytes).unwrap();
    let msg = match read_shard(&path, "test", |k| format!("ep-{k}")) {
        Ok(_) => panic!("{case}: reading should fail"),
        Err(e) => e.to_string(),
    };
    (path, msg)
}

/// A record header claiming `length` bytes with a correct length checksum.
fn header_claiming(length: u64) -> Vec<u8> {
    let mut full = Vec::new();
    write_record(&mut full, &[]).unwrap();
    let len = length.to_le_bytes();
    let mut out = len.to_vec();
    let crc = lilac_core::rlds::tfrecord::masked_crc32c(&len);
    out.extend_from_slice(&crc.to_le_bytes());
    out.extend_from_slice(&[0u8; 4]);
    out
}

#[test]
fn tfrecord_length_beyond_the_file() {
    // 16 bytes claiming a 1 GiB record: must fail before allocating it.
    let (p, msg) = shard_error("tfr-long", &header_claiming(1 << 30));
    assert_mentions("tfr-long", &msg, &[p.to_str().unwrap(), "1073741824"]);
}

#[test]
fn tfrecord_length_absurd() {
    let (p, msg) = shard_error("tfr-absurd", &header_claiming(u64::MAX));
    assert_mentions("tfr-absurd", &msg, &[p.to_str().unwrap(), "length"]);
}

#[test]
fn tfrecord_payload_checksum() {
    let mut buf = Vec::new();
    write_record(&mut buf, b"hello").unwrap();
    buf[13] ^= 0x40;
    let (p, msg) = shard_error("tfr-crc", &buf);
    assert_mentions("tfr-crc", &msg, &[p.to_str().unwrap(), "checksum"]);
}

#[test]
fn tfrecord_truncated() {
    let mut buf = Vec::new();
    write_record(&mut buf, &[1u8; 64]).unwrap();
    buf.truncate(40);
    let (p, msg) = shard_error("tfr-trunc", &buf);
    assert_mentions(
        "tfr-trunc",
        &msg,
        &[p.to_str().unwrap(), "runs past the end"],
    );
}

#[test]
fn tfrecord_payload_not_an_example() {
    let mut buf = Vec::new();
    write_record(&mut buf, &[0x0a, 0xff, 0xff, 0xff, 0xff, 0x0f, 1, 2]).unwrap();
    let (p, msg) = shard_error("tfr-proto", &buf);
    assert_mentions("tfr-proto", &msg, &[p.to_str().unwrap(), "record 0"]);
}

/// Writes a flow-model checkpoint file holding only the given config JSON.
fn checkpoint_with_config(case: &str, config: &str) -> (PathBuf, String) {
    use candle_core::{Device, Tensor};
    let dir = temp_dir(case);
    let path = dir.join("model.safetensors");
    let bytes = config.as_bytes().to_vec();
    let n = bytes.len();
    let mut map = HashMap::new();
    map.insert(
        lilac_core::model::checkpoint::CONFIG_TENSOR.to_string(),
        Tensor::from_vec(bytes, n, &Device::Cpu).unwrap(),
    );
    candle_core::safetensors::save(&map, &path).unwrap();
    let msg = match lilac_core::model::LilacModel::load(&path) {
        Ok(_) => panic!("{case}: loading should fail"),
        Err(e) => e.to_string(),
    };
    (path, msg)
}

fn tiny_config_with(edit: impl FnOnce(&mut Value)) -> String {
    let mut v = serde_json::to_value(lilac_core::model::LilacConfig::tiny()).unwrap();
    edit(&mut v);
    v.to_string()
}

#[test]
fn checkpoint_trigrams_per_word_huge() {
    let cfg = tiny_config_with(|v| v["text"]["trigrams_per_word"] = json!(1u64 << 40));
    let (p, msg) = checkpoint_with_config("ckpt-trigrams", &cfg);
    assert_mentions(
        "ckpt-trigrams",
        &msg,
        &[p.to_str().unwrap(), "trigrams_per_word"],
    );
}

#[test]
fn checkpoint_patch_zero() {
    let cfg = tiny_config_with(|v| v["image"]["patch"] = json!(0));
    let (p, msg) = checkpoint_with_config("ckpt-patch", &cfg);
    assert_mentions("ckpt-patch", &msg, &[p.to_str().unwrap(), "patch 0"]);
}

#[test]
fn checkpoint_not_safetensors() {
    let dir = temp_dir("ckpt-junk");
    let path = dir.join("model.safetensors");
    std::fs::write(&path, [0xffu8; 64]).unwrap();
    let msg = lilac_core::model::LilacModel::load(&path)
        .unwrap_err()
        .to_string();
    assert_mentions("ckpt-junk", &msg, &["model.safetensors"]);
}

fn detok_config_error(case: &str, edit: impl FnOnce(&mut Value)) -> String {
    let mut v = serde_json::to_value(lilac_core::detok::refine::RefineConfig::default()).unwrap();
    edit(&mut v);
    let dir = temp_dir(case);
    let path = dir.join("detok.json");
    std::fs::write(&path, v.to_string()).unwrap();
    std::fs::write(dir.join("detok.safetensors"), b"").unwrap();
    match lilac_core::detok::refine::RefineDecoder::load(&dir.join("detok.safetensors")) {
        Ok(_) => panic!("{case}: loading should fail"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn detok_sidecar_patch_zero() {
    let msg = detok_config_error("detok-patch", |v| v["image"]["patch"] = json!(0));
    assert_mentions("detok-patch", &msg, &["detok.json", "patch"]);
}

#[test]
fn detok_sidecar_heads_zero() {
    let msg = detok_config_error("detok-heads", |v| v["heads"] = json!(0));
    assert_mentions("detok-heads", &msg, &["detok.json", "heads"]);
}

#[test]
fn detok_sidecar_buckets_huge() {
    let msg = detok_config_error("detok-buckets", |v| {
        v["text"]["buckets"] = json!(1u64 << 40)
    });
    assert_mentions("detok-buckets", &msg, &["detok.json", "buckets"]);
}

/// The bundled set's index names twelve episodes but ships three folders: a split with missing and
/// broken episodes. Batch evaluation reports each bad one with its reason and scores the others.
fn set_with_bad_episodes(case: &str) -> PathBuf {
    let ep = episode_copy(case);
    let root = ep.parent().unwrap().parent().unwrap().to_path_buf();
    // A second, broken episode: its track point is 1e19.
    let bad = root.join("episodes").join("synth-000002");
    std::fs::create_dir_all(&bad).unwrap();
    let mut v = episode_value(&ep);
    v["id"] = json!("synth-000002");
    v["tracks"][1][0] = json!([1e19, 0.0]);
    std::fs::write(bad.join("episode.json"), v.to_string()).unwrap();
    root
}

#[test]
fn flow_eval_reports_each_bad_episode_and_scores_the_rest() {
    let root = set_with_bad_episodes("eval-batch");
    let ds = Dataset::open(&root).unwrap();
    let cfg = lilac_core::eval::EvalConfig {
        split: lilac_core::Split::Train,
        ..Default::default()
    };
    let r =
        lilac_core::eval::evaluate(&ds, &lilac_core::baselines::ZeroBaseline, &cfg, None).unwrap();
    assert_eq!(r.episodes, 1, "synth-000000 is scored");
    let ids: Vec<&str> = r.rejected.iter().map(|x| x.id.as_str()).collect();
    assert_eq!(ids.len(), ds.ids(lilac_core::Split::Train).len() - 1);
    let bad = r.rejected.iter().find(|x| x.id == "synth-000002").unwrap();
    assert_mentions(
        "eval-batch",
        &bad.reason,
        &["synth-000002", "episode.json", "tracks[1]"],
    );
    let missing = r.rejected.iter().find(|x| x.id == "synth-000003").unwrap();
    assert_mentions(
        "eval-batch",
        &missing.reason,
        &["synth-000003", "cannot read"],
    );
}

#[test]
fn triage_sweep_reports_each_bad_episode_and_measures_the_rest() {
    let root = set_with_bad_episodes("sweep-batch");
    let ds = Dataset::open(&root).unwrap();
    let cfg = lilac_core::eval::EvalConfig {
        split: lilac_core::Split::Train,
        ..Default::default()
    };
    let grid = lilac_core::triage::TriageConfig::sweep_grid();
    let s = lilac_core::eval::evaluate_triage_sweep(
        &ds,
        &lilac_core::baselines::ZeroBaseline,
        &cfg,
        &grid,
        None,
    )
    .unwrap();
    assert_eq!(s.episodes, 1, "synth-000000 is measured");
    assert_eq!(s.rejected.len(), ds.ids(lilac_core::Split::Train).len() - 1);
    let bad = s.rejected.iter().find(|x| x.id == "synth-000002").unwrap();
    assert_mentions(
        "sweep-batch",
        &bad.reason,
        &["synth-000002", "episode.json", "tracks[1]"],
    );
    // Every row counts the one measured episode once.
    for row in &s.rows {
        assert_eq!(row.decisions.values().sum::<usize>(), 1);
    }
}

#[test]
fn trajectory_eval_reports_each_bad_episode_and_scores_the_rest() {
    use lilac_core::detok::eval::{evaluate_split, SplitEvalConfig, TrackSource};
    let root = set_with_bad_episodes("traj-batch");
    let ds = Dataset::open(&root).unwrap();
    let cfg = SplitEvalConfig {
        split: lilac_core::Split::Train,
        limit: None,
        tracks: TrackSource::GroundTruth { noise_px: 0.0 },
        noise_seed: 0,
        start: lilac_core::pipeline::default_hsr_start(),
        refiner: None,
        detok: lilac_core::detok::DetokConfig::default(),
    };
    let r = evaluate_split(&ds, &cfg, None).unwrap();
    assert_eq!(r.episodes.len(), 1, "synth-000000 is de-tokenized");
    let bad = r.rejected.iter().find(|x| x.id == "synth-000002").unwrap();
    assert_mentions(
        "traj-batch",
        &bad.reason,
        &["episode.json", "tracks[1]", "1e19"],
    );
    assert!(r.rejected.iter().any(|x| x.id == "synth-000011"));
}
