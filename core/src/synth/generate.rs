//! Generates synthetic Robot Flow episodes with exact ground truth and writes sets to disk.
//!
//! Episode `i` of a set with seed `s` depends only on `Rng::derived(s, i)`, so sets are byte-identical
//! for equal seeds whatever the order or the number of threads that generate them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3};

use super::mllm::SimulatedMllm;
use super::raycast::{self, point_visible, prepare, rest_poses};
use super::scene::sample_scene;
use super::tasks::{self, TaskKind};
use crate::format::{
    Dataset, DatasetIndex, EePose, Episode, EpisodeError, PromptRecord, FORMAT_VERSION,
};
use crate::rng::Rng;
use crate::scene::RgbImage;

/// Settings of a synthetic set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SynthConfig {
    /// Width and height of the square images, pixels.
    pub size_px: u32,
    /// Steps H per episode (including step 0).
    pub horizon: usize,
    /// Tracked points N per episode.
    pub points: usize,
    /// Write error-free arrows (label `ok`) instead of the simulated MLLM's.
    pub oracle_prompts: bool,
    /// Simulate sensor noise and holes in the depth image.
    pub depth_noise: bool,
}

impl Default for SynthConfig {
    fn default() -> Self {
        Self {
            size_px: 128,
            horizon: crate::DEFAULT_HORIZON,
            points: 32,
            oracle_prompts: false,
            depth_noise: true,
        }
    }
}

/// Why generation or writing failed.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error("invalid synth settings: {0}")]
    BadConfig(String),
    #[error("episode {index}: no valid scene after {attempts} attempts")]
    NoScene { index: u64, attempts: usize },
    #[error("{path}: cannot encode PNG: {message}")]
    Encode { path: PathBuf, message: String },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is not empty and is not a Robot Flow set (no dataset.json with format \"robot-flow\"); refusing to write into it")]
    NotASet { path: PathBuf },
    #[error(transparent)]
    Episode(#[from] EpisodeError),
}

/// One generated episode in memory.
#[derive(Clone, Debug)]
pub struct SynthEpisode {
    pub episode: Episode,
    pub rgb: RgbImage,
    /// Row-major raw depth in millimetres (0 = no reading).
    pub depth_mm: Vec<u16>,
}

/// The id of episode `index`.
pub fn episode_id(index: u64) -> String {
    format!("synth-{index:06}")
}

const MAX_ATTEMPTS: usize = 200;

/// Rounds to `decimals` decimal places (keeps the JSON short and its numbers clean).
fn round_to(v: f64, decimals: i32) -> f64 {
    let scale = 10f64.powi(decimals);
    (v * scale).round() / scale
}

fn round2(p: [f64; 2]) -> [f64; 2] {
    [round_to(p[0], 3), round_to(p[1], 3)]
}

fn check_config(cfg: &SynthConfig) -> Result<(), SynthError> {
    if !(16..=2048).contains(&cfg.size_px) {
        return Err(SynthError::BadConfig(format!(
            "image size must be 16..=2048 px, got {}",
            cfg.size_px
        )));
    }
    if !(2..=64).contains(&cfg.horizon) {
        return Err(SynthError::BadConfig(format!(
            "horizon must be 2..=64 steps, got {}",
            cfg.horizon
        )));
    }
    if !(1..=4096).contains(&cfg.points) {
        return Err(SynthError::BadConfig(format!(
            "points must be 1..=4096, got {}",
            cfg.points
        )));
    }
    Ok(())
}

/// Generates episode `index` of the set with `seed`.
pub fn generate_episode(
    seed: u64,
    index: u64,
    cfg: &SynthConfig,
) -> Result<SynthEpisode, SynthError> {
    check_config(cfg)?;
    let mut rng = Rng::derived(seed, index);
    for _attempt in 0..MAX_ATTEMPTS {
        if let Some(ep) = try_episode(&mut rng, index, cfg) {
            return Ok(ep);
        }
    }
    Err(SynthError::NoScene {
        index,
        attempts: MAX_ATTEMPTS,
    })
}

fn try_episode(rng: &mut Rng, index: u64, cfg: &SynthConfig) -> Option<SynthEpisode> {
    let size = cfg.size_px;
    let (w, h) = (size as usize, size as usize);
    let (wf, hf) = (size as f64, size as f64);
    let kind = TaskKind::sample(rng);
    let needs = kind.needs(rng);
    let mut scene = sample_scene(rng, size, &needs)?;
    let plan = tasks::plan(kind, &mut scene, cfg.horizon, rng)?;
    let rest = rest_poses(&scene);
    let prims0 = prepare(&scene, &rest);
    let render = raycast::render(&scene, &prims0, rng);

    // The target's visible pixels at step 0.
    let target_id = plan.target as i16;
    let pixels: Vec<usize> = (0..w * h)
        .filter(|&i| render.object_id[i] == target_id)
        .collect();
    let min_pixels = ((w * h) as f64 * 0.002).max(12.0) as usize;
    if pixels.len() < min_pixels {
        return None;
    }
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for &i in &pixels {
        let (x, y) = (i % w, i / w);
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    let bbox = [
        x0 as f64 - 0.5,
        y0 as f64 - 0.5,
        x1 as f64 + 0.5,
        y1 as f64 + 0.5,
    ];

    // Query points: N visible surface points of the target (sub-pixel), in the object frame.
    let cam_origin = Point3::from(scene.world_from_camera.translation.vector);
    let world_from_object0 = rest[plan.target];
    let mut order = pixels.clone();
    rng.shuffle(&mut order);
    let mut points_in_object: Vec<Point3<f64>> = Vec::with_capacity(cfg.points);
    for k in 0..cfg.points {
        let i = order[k % order.len()];
        let (px, py) = ((i % w) as f64, (i / w) as f64);
        let (sx, sy) = (px + rng.range(-0.45, 0.45), py + rng.range(-0.45, 0.45));
        let mut hit_point = None;
        for (qx, qy) in [(sx, sy), (px, py)] {
            let d = raycast::pixel_ray_world(&scene, qx, qy);
            if let Some(hit) = raycast::intersect_prims(&prims0, &cam_origin, &d, f64::INFINITY) {
                if prims0[hit.prim].object == plan.target {
                    hit_point = Some(cam_origin + d * hit.t);
                    break;
                }
            }
        }
        let p_world = hit_point?;
        points_in_object.push(world_from_object0.inverse_transform_point(&p_world));
    }

    // Tracks and visibility over H steps.
    let horizon = plan.target_poses.len();
    let mut tracks: crate::flow::Tracks = Vec::with_capacity(horizon);
    let mut visibility: Vec<Vec<bool>> = Vec::with_capacity(horizon);
    let mut poses = rest.clone();
    for (t, world_from_object) in plan.target_poses.iter().enumerate() {
        poses[plan.target] = *world_from_object;
        let prims_t = if t == 0 {
            prims0.clone()
        } else {
            prepare(&scene, &poses)
        };
        let mut row = Vec::with_capacity(cfg.points);
        let mut vis = Vec::with_capacity(cfg.points);
        for p in &points_in_object {
            let p_world = world_from_object * p;
            let p_cam = scene.world_from_camera.inverse_transform_point(&p_world);
            let uv = scene.camera.project([p_cam.x, p_cam.y, p_cam.z])?;
            let inside = uv[0] >= -0.5 && uv[1] >= -0.5 && uv[0] <= wf - 0.5 && uv[1] <= hf - 0.5;
            vis.push(t == 0 || (inside && point_visible(&scene, &prims_t, &p_world)));
            row.push(round2(uv));
        }
        tracks.push(row);
        visibility.push(vis);
    }
    // The object must stay mostly in view and visibly move.
    let last = tracks.last()?;
    let in_view = last
        .iter()
        .filter(|p| p[0] >= 0.0 && p[1] >= 0.0 && p[0] <= wf - 1.0 && p[1] <= hf - 1.0)
        .count();
    if in_view * 2 < last.len() {
        return None;
    }
    let oracle = crate::visual_prompt::oracle_arrow(&tracks)?;
    let max_disp = tracks[0]
        .iter()
        .zip(last)
        .map(|(a, b)| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt())
        .fold(0.0, f64::max);
    if max_disp < 2.0 || !oracle.is_finite() {
        return None;
    }

    // End-effector poses: the grasp carried rigidly by the object, in the camera frame.
    let camera_from_world = scene.world_from_camera.inverse();
    let object0_from_world = world_from_object0.inverse();
    let ee_trajectory: Vec<EePose> = plan
        .target_poses
        .iter()
        .map(|world_from_object| {
            let world_from_grasp: Isometry3<f64> =
                world_from_object * object0_from_world * plan.world_from_grasp;
            let camera_from_grasp = camera_from_world * world_from_grasp;
            let t = camera_from_grasp.translation.vector;
            let q = camera_from_grasp.rotation.into_inner().coords; // [x, y, z, w]
            EePose {
                position: [round_to(t.x, 6), round_to(t.y, 6), round_to(t.z, 6)],
                rotation: [q.x, q.y, q.z, q.w],
            }
        })
        .collect();

    // The simulated MLLM's arrow.
    let mllm = SimulatedMllm {
        inject_errors: !cfg.oracle_prompts,
        ..Default::default()
    };
    let answer = mllm.answer(&tracks, bbox, (size, size), rng)?;
    let source = if cfg.oracle_prompts {
        "oracle"
    } else {
        "simulated-mllm"
    };
    let visual_prompt = answer.arrow.map(|a| PromptRecord {
        start: round2(a.start),
        end: round2(a.end),
        source: source.into(),
    });

    let depth_mm = raycast::sensor_depth_mm(&render, w, h, cfg.depth_noise, rng);

    let m = scene.world_from_camera.to_homogeneous();
    let mut world_from_camera = [[0.0; 4]; 4];
    for (r, row) in world_from_camera.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = round_to(m[(r, c)], 9);
        }
    }
    let mut tags = BTreeMap::new();
    tags.insert("task".to_string(), kind.as_str().to_string());
    tags.insert(
        "object".to_string(),
        scene.objects[plan.target].name.clone(),
    );
    if let Some(r) = plan.reference.and_then(|r| scene.objects.get(r)) {
        tags.insert("reference".to_string(), r.name.clone());
    }
    let episode = Episode {
        format: "robot-flow-episode".into(),
        version: FORMAT_VERSION,
        id: episode_id(index),
        source: "synthetic".into(),
        instruction: plan.instruction.clone(),
        image: "rgb.png".into(),
        depth: Some("depth.png".into()),
        depth_scale: Some(0.001),
        camera: scene.camera,
        world_from_camera: Some(world_from_camera),
        target_bbox: Some(bbox),
        tracks,
        visibility: Some(visibility),
        visual_prompt,
        visual_prompt_error: Some(answer.label.as_str().to_string()),
        mllm_bbox: Some(answer.bbox),
        ee_trajectory: Some(ee_trajectory),
        tags: Some(tags),
        extensions: Default::default(),
    };
    Some(SynthEpisode {
        episode,
        rgb: render.rgb,
        depth_mm,
    })
}

/// An episode encoded as the files of its folder.
#[derive(Clone, Debug, PartialEq)]
pub struct EncodedEpisode {
    pub id: String,
    pub episode_json: String,
    pub rgb_png: Vec<u8>,
    pub depth_png: Vec<u8>,
}

/// Puts every innermost JSON array (one holding no array or object) of pretty-printed JSON on one
/// line, so tracks read as `[x, y]` pairs instead of one number per line.
pub fn compact_leaf_arrays(pretty: &str) -> String {
    let mut out = String::with_capacity(pretty.len());
    let mut i = 0;
    let mut in_string = false;
    let mut escaped = false;
    while let Some(c) = pretty[i..].chars().next() {
        let next = i + c.len_utf8();
        if in_string {
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == '"' {
                in_string = false;
            }
        } else if c == '"' {
            in_string = true;
        } else if c == '[' {
            // An innermost array: the next bracket-like character is its closing ']'.
            let rest = &pretty[next..];
            if let Some(end) = rest.find(['[', ']', '{', '"']) {
                if rest.as_bytes()[end] == b']' {
                    let items: Vec<&str> = rest[..end]
                        .split(',')
                        .map(str::trim)
                        .filter(|s| !s.is_empty())
                        .collect();
                    out.push('[');
                    out.push_str(&items.join(", "));
                    out.push(']');
                    i = next + end + 1;
                    continue;
                }
            }
        }
        out.push(c);
        i = next;
    }
    out
}

fn encode_png(
    bytes: &[u8],
    w: u32,
    h: u32,
    colour: image::ExtendedColorType,
    name: &str,
) -> Result<Vec<u8>, SynthError> {
    use image::ImageEncoder;
    let mut out = Vec::new();
    let enc = image::codecs::png::PngEncoder::new_with_quality(
        &mut out,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Adaptive,
    );
    enc.write_image(bytes, w, h, colour)
        .map_err(|e| SynthError::Encode {
            path: PathBuf::from(name),
            message: e.to_string(),
        })?;
    Ok(out)
}

/// Encodes an episode's JSON, colour PNG and 16-bit depth PNG.
pub fn encode_episode(ep: &SynthEpisode) -> Result<EncodedEpisode, SynthError> {
    let id = ep.episode.id.clone();
    let json_name = format!("{id}/episode.json");
    let episode_json = compact_leaf_arrays(&serde_json::to_string_pretty(&ep.episode).map_err(
        |source| EpisodeError::Json {
            path: PathBuf::from(&json_name),
            source,
        },
    )?);
    let (w, h) = ep.rgb.dimensions();
    let rgb_png = encode_png(
        ep.rgb.as_raw(),
        w,
        h,
        image::ExtendedColorType::Rgb8,
        &format!("{id}/rgb.png"),
    )?;
    // The encoder takes 16-bit samples in native byte order (it writes PNG's big-endian itself).
    let depth_bytes: Vec<u8> = ep.depth_mm.iter().flat_map(|v| v.to_ne_bytes()).collect();
    let depth_png = encode_png(
        &depth_bytes,
        w,
        h,
        image::ExtendedColorType::L16,
        &format!("{id}/depth.png"),
    )?;
    Ok(EncodedEpisode {
        id,
        episode_json,
        rgb_png,
        depth_png,
    })
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), SynthError> {
    std::fs::write(path, bytes).map_err(|source| SynthError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes `root/episodes/<id>/{episode.json, rgb.png, depth.png}`.
pub fn write_episode(root: &Path, enc: &EncodedEpisode) -> Result<(), SynthError> {
    let dir = root.join("episodes").join(&enc.id);
    std::fs::create_dir_all(&dir).map_err(|source| SynthError::Io {
        path: dir.clone(),
        source,
    })?;
    write_file(&dir.join("episode.json"), enc.episode_json.as_bytes())?;
    write_file(&dir.join("rgb.png"), &enc.rgb_png)?;
    write_file(&dir.join("depth.png"), &enc.depth_png)
}

/// Deterministic train/val/test split of `n` episodes: a seeded shuffle cut into test, val, train.
pub fn make_splits(
    n: u64,
    seed: u64,
    val_frac: f64,
    test_frac: f64,
) -> Result<BTreeMap<String, Vec<String>>, SynthError> {
    if !(0.0..=1.0).contains(&val_frac)
        || !(0.0..=1.0).contains(&test_frac)
        || val_frac + test_frac > 1.0
    {
        return Err(SynthError::BadConfig(format!(
            "val fraction {val_frac} and test fraction {test_frac} must be in 0..1 and sum to at most 1"
        )));
    }
    let mut idx: Vec<u64> = (0..n).collect();
    Rng::derived(seed, u64::MAX).shuffle(&mut idx);
    let n_test = (n as f64 * test_frac).round() as usize;
    let n_val = (n as f64 * val_frac).round() as usize;
    let n_val = n_val.min(idx.len() - n_test.min(idx.len()));
    let n_test = n_test.min(idx.len());
    let cut = |from: usize, to: usize| {
        let mut v: Vec<u64> = idx[from..to].to_vec();
        v.sort_unstable();
        v.into_iter().map(episode_id).collect::<Vec<_>>()
    };
    let test = cut(0, n_test);
    let val = cut(n_test, n_test + n_val);
    let train = cut(n_test + n_val, idx.len());
    let mut splits = BTreeMap::new();
    splits.insert("train".to_string(), train);
    splits.insert("val".to_string(), val);
    splits.insert("test".to_string(), test);
    Ok(splits)
}

/// Prepares `root` for a new set: creates it if missing, accepts an empty folder, and clears an
/// existing Robot Flow set (its `dataset.json` and episode folders). Any other non-empty folder is refused.
pub fn prepare_output_dir(root: &Path) -> Result<(), SynthError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| SynthError::Io { path, source }
    };
    if !root.exists() {
        return std::fs::create_dir_all(root).map_err(io(root));
    }
    let mut entries = std::fs::read_dir(root).map_err(io(root))?;
    if entries.next().is_none() {
        return Ok(());
    }
    if Dataset::open(root).is_err() {
        return Err(SynthError::NotASet {
            path: root.to_path_buf(),
        });
    }
    let episodes = root.join("episodes");
    if episodes.is_dir() {
        for entry in std::fs::read_dir(&episodes).map_err(io(&episodes))? {
            let dir = entry.map_err(io(&episodes))?.path();
            if dir.join("episode.json").is_file() {
                std::fs::remove_dir_all(&dir).map_err(io(&dir))?;
            }
        }
    }
    let index = root.join("dataset.json");
    std::fs::remove_file(&index).map_err(io(&index))
}

/// Writes `dataset.json` for a set of `n` episodes.
pub fn write_index(
    root: &Path,
    horizon: usize,
    splits: BTreeMap<String, Vec<String>>,
) -> Result<(), SynthError> {
    let index = DatasetIndex {
        format: "robot-flow".into(),
        version: FORMAT_VERSION,
        horizon,
        splits,
    };
    Ok(Dataset::write_index(root, &index)?)
}

/// Generates and writes a whole set on the calling thread; `progress(done, total)` after each episode.
pub fn write_set(
    root: &Path,
    episodes: u64,
    seed: u64,
    cfg: &SynthConfig,
    val_frac: f64,
    test_frac: f64,
    mut progress: impl FnMut(u64, u64),
) -> Result<(), SynthError> {
    check_config(cfg)?;
    let splits = make_splits(episodes, seed, val_frac, test_frac)?;
    prepare_output_dir(root)?;
    for i in 0..episodes {
        let enc = encode_episode(&generate_episode(seed, i, cfg)?)?;
        write_episode(root, &enc)?;
        progress(i + 1, episodes);
    }
    write_index(root, cfg.horizon, splits)
}
