//! Property-based fuzzing of every parser a user's files reach, on stable Rust.
//!
//! Each parser gets `LILAC_FUZZ_CASES` inputs (default 10,000; `scripts/fuzz.sh` runs 1,000,000):
//! real files (the bundled default set) and generated ones (sessions, flow files, intrinsics, PGM,
//! TFRecord shards whose feature names are those of the Fractal (RT-1) and BridgeData V2 TFDS
//! datasets, checkpoint configs and headers), mutated by `arbitrary`-driven edits: bit flips, byte
//! overwrites with boundary values, insertions, deletions, splices of another seed, and for text
//! the replacement of a number by an extreme one (1e19, -1e308, 1e-300, 0, huge integers).
//!
//! Properties: no parser panics, and no input takes longer than `LILAC_FUZZ_HANG_MS` (default
//! 1000 ms; the fastest of three runs, so a process descheduled by other work is not a hang). A failing input is written to `LILAC_FUZZ_OUT` (default: the temporary folder) and
//! named in the failure. Memory is bounded by the loaders' own caps; `scripts/fuzz.sh` also runs
//! under `ulimit -v`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use arbitrary::Unstructured;
use lilac_core::format::tracks::flow_from_json_str;
use lilac_core::format::{Dataset, Episode};
use lilac_core::rlds::import::episode_from_example;
use lilac_core::rlds::tfrecord::write_record;
use lilac_core::rlds::{Example, Feature, TfRecordReader};
use lilac_core::scene::{self, DepthEncoding, Intrinsics};
use lilac_core::session::Session;

const DEFAULT_SET: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/default-set");

fn cases() -> u64 {
    std::env::var("LILAC_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10_000)
}

fn hang_limit() -> Duration {
    let ms = std::env::var("LILAC_FUZZ_HANG_MS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000);
    Duration::from_millis(ms)
}

fn out_dir() -> PathBuf {
    std::env::var_os("LILAC_FUZZ_OUT")
        .map(PathBuf::from)
        .unwrap_or_else(std::env::temp_dir)
}

/// SplitMix64: the entropy fed to `Unstructured`, reproducible from the parser name and case index.
fn entropy(seed: u64, len: usize) -> Vec<u8> {
    let mut x = seed;
    let mut out = Vec::with_capacity(len + 8);
    while out.len() < len {
        x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = x;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        out.extend_from_slice(&(z ^ (z >> 31)).to_le_bytes());
    }
    out
}

const EXTREME_NUMBERS: [&str; 12] = [
    "1e19",
    "-1e19",
    "1e308",
    "-1e308",
    "1e-300",
    "0",
    "-0",
    "18446744073709551615",
    "9223372036854775807",
    "4294967296",
    "1.7976931348623157e308",
    "-1",
];

const BOUNDARY_BYTES: [u8; 8] = [0x00, 0x01, 0x7F, 0x80, 0xFF, b'"', b'[', b'{'];

/// One mutation of `data` chosen by `u` (`other` is a second seed for splices).
fn mutate_once(u: &mut Unstructured<'_>, data: &mut Vec<u8>, other: &[u8], text: bool) {
    let len = data.len();
    let at = |u: &mut Unstructured<'_>, n: usize| u.choose_index(n.max(1)).unwrap_or(0);
    match u.int_in_range(0..=7u8).unwrap_or(0) {
        0 if len > 0 => {
            let i = at(u, len);
            let bit = u.int_in_range(0..=7u8).unwrap_or(0);
            data[i] ^= 1 << bit;
        }
        1 if len > 0 => {
            let i = at(u, len);
            data[i] = *u.choose(&BOUNDARY_BYTES).unwrap_or(&0);
        }
        2 => {
            let i = at(u, len + 1).min(len);
            let n = u.int_in_range(1..=16usize).unwrap_or(1);
            let bytes: Vec<u8> = (0..n).map(|_| u.arbitrary().unwrap_or(0)).collect();
            data.splice(i..i, bytes);
        }
        3 if len > 0 => {
            let i = at(u, len);
            let n = u.int_in_range(1..=64usize).unwrap_or(1).min(len - i);
            data.drain(i..i + n);
        }
        4 if !other.is_empty() => {
            let i = at(u, len + 1).min(len);
            let j = at(u, other.len());
            let n = u
                .int_in_range(1..=256usize)
                .unwrap_or(1)
                .min(other.len() - j);
            data.splice(i..i, other[j..j + n].iter().copied());
        }
        5 if len > 0 => data.truncate(at(u, len)),
        _ if text => replace_number(u, data),
        _ => {
            // Overwrite 1, 2, 4 or 8 bytes with an extreme little-endian integer.
            if len >= 8 {
                let i = at(u, len - 7);
                let v: u64 = *u
                    .choose(&[0, u64::MAX, u32::MAX as u64, 1 << 31, 1 << 40, 0x7FFF_FFFF])
                    .unwrap_or(&0);
                data[i..i + 8].copy_from_slice(&v.to_le_bytes());
            }
        }
    }
}

/// Replaces one number token of JSON or CSV text by an extreme value.
fn replace_number(u: &mut Unstructured<'_>, data: &mut Vec<u8>) {
    let starts: Vec<usize> = (0..data.len())
        .filter(|&i| {
            (data[i].is_ascii_digit() || data[i] == b'-')
                && (i == 0 || !(data[i - 1].is_ascii_alphanumeric() || data[i - 1] == b'.'))
        })
        .collect();
    if starts.is_empty() {
        return;
    }
    let s = starts[u.choose_index(starts.len()).unwrap_or(0)];
    let mut e = s + 1;
    while e < data.len() && (data[e].is_ascii_digit() || b".eE+-".contains(&data[e])) {
        e += 1;
    }
    let with = u.choose(&EXTREME_NUMBERS).unwrap_or(&"0");
    data.splice(s..e, with.bytes());
}

/// Runs `parse` on `cases()` mutations of the seeds; fails on a panic or a slow input.
fn fuzz(name: &str, seeds: &[Vec<u8>], text: bool, parse: impl Fn(&[u8])) {
    assert!(!seeds.is_empty());
    let n = cases();
    let limit = hang_limit();
    let started = Instant::now();
    let mut slowest = Duration::ZERO;
    let name_hash = name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    });
    // The default hook would print every caught panic; failures are reported below instead.
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    for case in 0..n {
        let raw = entropy(name_hash ^ case, 256);
        let mut u = Unstructured::new(&raw);
        let seed = &seeds[u.choose_index(seeds.len()).unwrap_or(0)];
        let other = &seeds[u.choose_index(seeds.len()).unwrap_or(0)];
        let mut data = seed.clone();
        let rounds = u.int_in_range(0..=8u8).unwrap_or(1);
        for _ in 0..rounds {
            mutate_once(&mut u, &mut data, other, text);
        }
        let t0 = Instant::now();
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| parse(&data)));
        let mut took = t0.elapsed();
        // Wall time also counts the machine's other work: an input is slow only if it is slow
        // every time (the fastest of three runs), not when the process was merely descheduled.
        for _ in 0..2 {
            if took <= limit || outcome.is_err() {
                break;
            }
            let t = Instant::now();
            let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| parse(&data)));
            took = took.min(t.elapsed());
        }
        slowest = slowest.max(took);
        let failure = match outcome {
            Err(p) => Some(format!(
                "panicked: {}",
                p.downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default()
            )),
            Ok(()) if took > limit => Some(format!("took {took:?} (limit {limit:?})")),
            Ok(()) => None,
        };
        if let Some(why) = failure {
            std::panic::set_hook(hook);
            let file = out_dir().join(format!("lilac-fuzz-{name}-{case}.bin"));
            let _ = std::fs::write(&file, &data);
            panic!(
                "{name}: case {case} {why}; input saved to {}",
                file.display()
            );
        }
    }
    std::panic::set_hook(hook);
    eprintln!(
        "fuzz {name}: {n} inputs in {:.1} s, slowest {:.1} ms, no panic, no hang",
        started.elapsed().as_secs_f64(),
        slowest.as_secs_f64() * 1e3
    );
}

fn read(rel: &str) -> Vec<u8> {
    std::fs::read(Path::new(DEFAULT_SET).join(rel)).unwrap()
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn episode_seeds() -> Vec<Vec<u8>> {
    (0..3)
        .map(|i| read(&format!("episodes/synth-00000{i}/episode.json")))
        .collect()
}

#[test]
fn fuzz_episode_json() {
    let p = Path::new("episode.json");
    fuzz("episode_json", &episode_seeds(), true, |b| {
        if let Ok(ep) = Episode::from_json_str(&text(b), p) {
            // What downstream code does with an accepted episode must not panic either.
            let _ = lilac_core::flow::default_query_points(&ep, 32);
            let depth = scene::DepthMap {
                width: ep.camera.width.min(64),
                height: ep.camera.height.min(64),
                depth_m: vec![1.0; (ep.camera.width.min(64) * ep.camera.height.min(64)) as usize],
            };
            for step in &ep.tracks {
                let cfg = lilac_core::detok::LiftConfig::default();
                let _ = lilac_core::detok::lift::lift_points(&depth, &ep.camera, step, &cfg);
            }
        }
    });
}

#[test]
fn fuzz_dataset_json() {
    let seeds = vec![read("dataset.json")];
    fuzz("dataset_json", &seeds, true, |b| {
        let _ = Dataset::from_json_str(Path::new("set"), &text(b));
    });
}

fn session_seed() -> Vec<u8> {
    let mut s = Session::new();
    let arrow = lilac_core::Arrow::new([10.0, 20.0], [30.5, 40.25]);
    let e = s.episode_or_insert("set", "synth-000000", Some(arrow), "open the drawer");
    e.edit_arrow(
        lilac_core::session::EditKind::MoveEnd,
        Some(lilac_core::Arrow::new([10.0, 20.0], [50.0, 60.0])),
    );
    e.edit_instruction("close the drawer");
    e.set_notes("note");
    s.to_json_string().into_bytes()
}

#[test]
fn fuzz_session_json() {
    let seeds = vec![session_seed(), episode_seeds()[0].clone()];
    fuzz("session_json", &seeds, true, |b| {
        let _ = Session::from_json_str(&text(b), Path::new("session.json"));
    });
}

fn small_depth_png() -> Vec<u8> {
    let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(16, 12, |x, y| {
        image::Luma([(x * 100 + y) as u16])
    });
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

#[test]
fn fuzz_depth_png() {
    let seeds = vec![small_depth_png(), read("episodes/synth-000000/depth.png")];
    let p = Path::new("depth.png");
    fuzz("depth_png", &seeds, false, |b| {
        let _ = scene::decode_depth_png(b, 0.001, p);
        let _ = DepthEncoding::SunRgbd.decode(b, p);
    });
}

fn pgm(w: u32, h: u32) -> Vec<u8> {
    let mut b = format!("P5\n# NYU raw disparity\n{w} {h}\n65535\n").into_bytes();
    for i in 0..w * h {
        b.extend_from_slice(&((i * 37) as u16).to_le_bytes());
    }
    b
}

#[test]
fn fuzz_depth_pgm() {
    let seeds = vec![pgm(8, 6), pgm(1, 1)];
    let p = Path::new("depth.pgm");
    fuzz("depth_pgm", &seeds, true, |b| {
        let _ = DepthEncoding::NyuDisparity.decode(b, p);
    });
}

#[test]
fn fuzz_intrinsics() {
    let seeds = vec![
        b"525, 525, 319.5, 239.5".to_vec(),
        br#"{"fx": 525, "fy": 525, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480}"#
            .to_vec(),
        br#"{"camera": {"width": 8, "height": 6, "fx": 7, "fy": 7, "cx": 3.5, "cy": 2.5}}"#
            .to_vec(),
        br#"{"K": [[525, 0, 319.5], [0, 525, 239.5], [0, 0, 1]]}"#.to_vec(),
    ];
    let p = Path::new("intrinsics.json");
    fuzz("intrinsics", &seeds, true, |b| {
        let t = text(b);
        if let Ok(i) = Intrinsics::parse_values(&t) {
            let _ = i.camera_for(640, 480);
        }
        if let Ok(i) = Intrinsics::from_json_str(&t, p) {
            let _ = i.camera_for(640, 480);
        }
    });
}

#[test]
fn fuzz_flow_json() {
    let seeds = vec![
        br#"{"tracks": [[[1.0, 2.0], [3.5, 4.5]], [[1.5, 2.5], [3.0, 4.0]]]}"#.to_vec(),
        read("episodes/synth-000001/episode.json"),
    ];
    fuzz("flow_json", &seeds, true, |b| {
        let _ = flow_from_json_str(&text(b), Path::new("flow.json"));
    });
}

fn jpeg(w: u32, h: u32) -> Vec<u8> {
    let img = image::RgbImage::from_fn(w, h, |x, y| image::Rgb([(x * 9) as u8, (y * 9) as u8, 90]));
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new(&mut out)
        .encode_image(&img)
        .unwrap();
    out
}

/// One Fractal (RT-1, TFDS `fractal20220817_data`) episode flattened as RLDS writes it: per-step
/// features under `steps/...`, with the feature names and shapes of the TFDS spec.
pub fn fractal_example(steps: usize) -> Example {
    let mut f = BTreeMap::new();
    let img = jpeg(32, 26);
    f.insert(
        "steps/observation/image".into(),
        Feature::Bytes(vec![img; steps]),
    );
    f.insert(
        "steps/observation/natural_language_instruction".into(),
        Feature::Bytes(
            vec![b"pick rxbar chocolate from bottom drawer and place on counter".to_vec(); steps],
        ),
    );
    f.insert(
        "steps/observation/natural_language_embedding".into(),
        Feature::Float(vec![0.01; 512 * steps]),
    );
    f.insert(
        "steps/observation/base_pose_tool_reached".into(),
        Feature::Float(vec![0.1; 7 * steps]),
    );
    f.insert(
        "steps/observation/gripper_closed".into(),
        Feature::Float(vec![0.0; steps]),
    );
    f.insert(
        "steps/action/world_vector".into(),
        Feature::Float(vec![0.02; 3 * steps]),
    );
    f.insert(
        "steps/action/rotation_delta".into(),
        Feature::Float(vec![0.0; 3 * steps]),
    );
    f.insert(
        "steps/action/gripper_closedness_action".into(),
        Feature::Float(vec![1.0; steps]),
    );
    f.insert(
        "steps/action/base_displacement_vector".into(),
        Feature::Float(vec![0.0; 2 * steps]),
    );
    f.insert(
        "steps/action/base_displacement_vertical_rotation".into(),
        Feature::Float(vec![0.0; steps]),
    );
    f.insert(
        "steps/action/terminate_episode".into(),
        Feature::Int64([0, 1, 0].repeat(steps)),
    );
    let first: Vec<i64> = (0..steps).map(|i| (i == 0) as i64).collect();
    let last: Vec<i64> = (0..steps).map(|i| (i + 1 == steps) as i64).collect();
    f.insert("steps/is_first".into(), Feature::Int64(first));
    f.insert("steps/is_last".into(), Feature::Int64(last.clone()));
    f.insert("steps/is_terminal".into(), Feature::Int64(last));
    f.insert("steps/reward".into(), Feature::Float(vec![0.0; steps]));
    f.insert("steps/discount".into(), Feature::Float(vec![1.0; steps]));
    Example { features: f }
}

/// One BridgeData V2 episode (OXE/TFDS `bridge`): four camera slots, `language_instruction` at
/// step level, a 7-D state and action, and the episode metadata.
pub fn bridge_example(steps: usize) -> Example {
    let mut f = BTreeMap::new();
    let img = jpeg(32, 32);
    for k in 0..4 {
        f.insert(
            format!("steps/observation/image_{k}"),
            Feature::Bytes(vec![img.clone(); steps]),
        );
    }
    f.insert(
        "steps/observation/state".into(),
        Feature::Float(vec![0.3; 7 * steps]),
    );
    f.insert(
        "steps/language_instruction".into(),
        Feature::Bytes(vec![b"put the spoon in the pot".to_vec(); steps]),
    );
    f.insert("steps/action".into(), Feature::Float(vec![0.0; 7 * steps]));
    let first: Vec<i64> = (0..steps).map(|i| (i == 0) as i64).collect();
    f.insert("steps/is_first".into(), Feature::Int64(first));
    f.insert("steps/is_last".into(), Feature::Int64(vec![0; steps]));
    f.insert("steps/is_terminal".into(), Feature::Int64(vec![0; steps]));
    f.insert("steps/reward".into(), Feature::Float(vec![0.0; steps]));
    f.insert("steps/discount".into(), Feature::Float(vec![1.0; steps]));
    f.insert(
        "episode_metadata/file_path".into(),
        Feature::Bytes(vec![
            b"/raw/bridge_data_v2/datacol2_toykitchen7/pnp/0/traj0".to_vec(),
        ]),
    );
    f.insert(
        "episode_metadata/episode_id".into(),
        Feature::Int64(vec![7]),
    );
    for k in 0..4 {
        f.insert(
            format!("episode_metadata/has_image_{k}"),
            Feature::Int64(vec![1]),
        );
    }
    f.insert(
        "episode_metadata/has_language".into(),
        Feature::Int64(vec![1]),
    );
    Example { features: f }
}

fn shard(examples: &[Example], packed: bool) -> Vec<u8> {
    let mut out = Vec::new();
    for ex in examples {
        write_record(&mut out, &ex.encode(packed)).unwrap();
    }
    out
}

#[test]
fn shards_with_the_real_fractal_and_bridge_feature_names_import() {
    for (name, ex, instruction) in [
        (
            "fractal20220817_data-train.tfrecord-00000-of-01024",
            fractal_example(3),
            "pick rxbar chocolate from bottom drawer and place on counter",
        ),
        (
            "bridge-train.tfrecord-00000-of-01024",
            bridge_example(2),
            "put the spoon in the pot",
        ),
    ] {
        for packed in [true, false] {
            let bytes = shard(std::slice::from_ref(&ex), packed);
            let records: Vec<Vec<u8>> = TfRecordReader::new(&bytes[..])
                .collect::<Result<_, _>>()
                .unwrap();
            assert_eq!(records.len(), 1);
            let back = Example::decode(&records[0]).unwrap();
            assert_eq!(back, ex, "{name}: protobuf round trip (packed = {packed})");
            let imported = episode_from_example(&back, "ep-0", "test", Path::new(name), 0).unwrap();
            assert_eq!(imported.episode.instruction, instruction, "{name}");
            assert_eq!(
                (
                    imported.episode.camera.width,
                    imported.episode.camera.height
                ),
                if name.starts_with("bridge") {
                    (32, 32)
                } else {
                    (32, 26)
                }
            );
        }
    }
}

#[test]
fn fuzz_tfrecord() {
    let seeds = vec![
        shard(&[fractal_example(2)], true),
        shard(&[bridge_example(1), bridge_example(1)], false),
    ];
    fuzz("tfrecord", &seeds, false, |b| {
        for (index, record) in TfRecordReader::with_len(b, b.len() as u64).enumerate() {
            let Ok(payload) = record else { break };
            if let Ok(ex) = Example::decode(&payload) {
                let _ = episode_from_example(&ex, "ep", "fuzz", Path::new("shard"), index);
            }
        }
    });
}

#[test]
fn fuzz_protobuf_example() {
    let seeds = vec![
        fractal_example(1).encode(true),
        bridge_example(1).encode(false),
    ];
    fuzz("protobuf_example", &seeds, false, |b| {
        let _ = Example::decode(b);
    });
}

fn tiny_checkpoint() -> Vec<u8> {
    use candle_core::{Device, Tensor};
    let cfg = serde_json::to_vec(&lilac_core::model::LilacConfig::tiny()).unwrap();
    let n = cfg.len();
    let mut map = std::collections::HashMap::new();
    map.insert(
        lilac_core::model::checkpoint::CONFIG_TENSOR.to_string(),
        Tensor::from_vec(cfg, n, &Device::Cpu).unwrap(),
    );
    map.insert(
        "image.patch_embed.weight".to_string(),
        Tensor::zeros((4, 3), candle_core::DType::F32, &Device::Cpu).unwrap(),
    );
    let path = std::env::temp_dir().join(format!(
        "lilac-fuzz-ckpt-{}.safetensors",
        std::process::id()
    ));
    candle_core::safetensors::save(&map, &path).unwrap();
    std::fs::read(&path).unwrap()
}

#[test]
fn fuzz_checkpoint_header() {
    let seeds = vec![tiny_checkpoint()];
    fuzz("checkpoint_header", &seeds, false, |b| {
        let _ = lilac_core::model::LilacModel::from_bytes(b);
    });
}

#[test]
fn fuzz_checkpoint_configs() {
    let seeds = vec![
        serde_json::to_vec(&lilac_core::model::LilacConfig::tiny()).unwrap(),
        serde_json::to_vec(&lilac_core::detok::refine::RefineConfig::default()).unwrap(),
    ];
    fuzz("checkpoint_configs", &seeds, true, |b| {
        if let Ok(c) = serde_json::from_slice::<lilac_core::model::LilacConfig>(b) {
            let _ = c.validate();
        }
        if let Ok(c) = serde_json::from_slice::<lilac_core::detok::refine::RefineConfig>(b) {
            if c.validate().is_ok() {
                // A valid config must build (zero-initialised weights) without panicking.
                let _ = lilac_core::detok::refine::RefineDecoder::from_bytes(b"", &text(b));
            }
        }
    });
}
