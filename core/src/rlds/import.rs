//! Converts RLDS episodes (Fractal / BridgeData V2 TFRecord shards of `tf.train.Example`s) into
//! Robot Flow episodes: the first frame and the language instruction, without tracks or depth.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::example::{Example, ExampleError};
use super::tfrecord::{TfRecordError, TfRecordReader};
use crate::camera::PinholeCamera;
use crate::format::{Dataset, DatasetIndex, Episode, EpisodeError, FORMAT_VERSION};

/// Image features tried in order (BridgeData V2 names its main camera `image_0`, Fractal `image`).
pub const IMAGE_KEYS: [&str; 2] = ["steps/observation/image_0", "steps/observation/image"];

/// Instruction features tried in order.
pub const INSTRUCTION_KEYS: [&str; 2] = [
    "steps/language_instruction",
    "steps/observation/natural_language_instruction",
];

/// Horizontal field of view assumed for the default intrinsics (none are shipped with the data).
pub const DEFAULT_HFOV_DEG: f64 = 60.0;

/// Why an import failed.
#[derive(Debug, thiserror::Error)]
pub enum RldsError {
    #[error("{path}: cannot open: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Record {
        path: PathBuf,
        source: TfRecordError,
    },
    #[error("{path}, record {index}: not a tf.train.Example: {source}")]
    Example {
        path: PathBuf,
        index: usize,
        source: ExampleError,
    },
    #[error("{path}, record {index}: no image feature (looked for {})", IMAGE_KEYS.join(", "))]
    NoImage { path: PathBuf, index: usize },
    #[error("{path}, record {index}: first frame is not a readable image: {message}")]
    BadImage {
        path: PathBuf,
        index: usize,
        message: String,
    },
    #[error("output: {0}")]
    Output(String),
    #[error(transparent)]
    Episode(#[from] EpisodeError),
}

/// One converted episode: its JSON record and the untouched first-frame file.
#[derive(Clone, Debug)]
pub struct ImportedEpisode {
    pub episode: Episode,
    pub image_bytes: Vec<u8>,
}

/// Default intrinsics for an image without calibration: centred principal point, [`DEFAULT_HFOV_DEG`].
pub fn default_camera(width: u32, height: u32) -> PinholeCamera {
    let focal = 0.5 * width as f64 / (0.5 * DEFAULT_HFOV_DEG.to_radians()).tan();
    PinholeCamera::centred(width, height, focal)
}

/// Converts one RLDS example (a whole episode, features flattened per step).
pub fn episode_from_example(
    ex: &Example,
    id: &str,
    source: &str,
    path: &Path,
    index: usize,
) -> Result<ImportedEpisode, RldsError> {
    let image_bytes = IMAGE_KEYS
        .iter()
        .find_map(|k| ex.bytes(k).and_then(|frames| frames.first()))
        .ok_or_else(|| RldsError::NoImage {
            path: path.to_path_buf(),
            index,
        })?
        .clone();
    let is_png = image_bytes.starts_with(&[0x89, b'P', b'N', b'G']);
    let name = if is_png { "rgb.png" } else { "rgb.jpg" };
    let img = image::load_from_memory(&image_bytes).map_err(|e| RldsError::BadImage {
        path: path.to_path_buf(),
        index,
        message: e.to_string(),
    })?;
    let instruction = INSTRUCTION_KEYS
        .iter()
        .filter_map(|k| ex.bytes(k))
        .flat_map(|steps| steps.iter())
        .map(|b| String::from_utf8_lossy(b).trim().to_string())
        .find(|s| !s.is_empty())
        .unwrap_or_default();
    let mut tags = BTreeMap::new();
    tags.insert(
        "shard".to_string(),
        path.file_name()
            .map(|f| f.to_string_lossy().to_string())
            .unwrap_or_default(),
    );
    tags.insert("record".to_string(), index.to_string());
    let episode = Episode {
        format: "robot-flow-episode".into(),
        version: FORMAT_VERSION,
        id: id.to_string(),
        source: source.to_string(),
        instruction,
        image: name.into(),
        depth: None,
        depth_scale: None,
        camera: default_camera(img.width(), img.height()),
        world_from_camera: None,
        target_bbox: None,
        tracks: Vec::new(),
        visibility: None,
        visual_prompt: None,
        visual_prompt_error: None,
        mllm_bbox: None,
        ee_trajectory: None,
        tags: Some(tags),
        extensions: Default::default(),
    };
    episode.validate(&PathBuf::from(format!("{id}/episode.json")))?;
    Ok(ImportedEpisode {
        episode,
        image_bytes,
    })
}

/// The split a shard belongs to, from its file name (`...-train.tfrecord-...`); `train` otherwise.
pub fn split_of_shard(path: &Path) -> &'static str {
    let name = path
        .file_name()
        .map(|f| f.to_string_lossy().to_lowercase())
        .unwrap_or_default();
    if name.contains("-val") || name.contains("_val") || name.contains("validation") {
        "val"
    } else if name.contains("-test") || name.contains("_test") {
        "test"
    } else {
        "train"
    }
}

/// Reads and converts every episode of one shard; `id_of(k)` names the k-th episode.
pub fn read_shard(
    path: &Path,
    source: &str,
    mut id_of: impl FnMut(usize) -> String,
) -> Result<Vec<ImportedEpisode>, RldsError> {
    let file = std::fs::File::open(path).map_err(|source| RldsError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let len = file.metadata().map_err(|source| RldsError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let reader = TfRecordReader::with_len(std::io::BufReader::new(file), len.len());
    let mut out = Vec::new();
    for (index, record) in reader.enumerate() {
        let payload = record.map_err(|source| RldsError::Record {
            path: path.to_path_buf(),
            source,
        })?;
        let ex = Example::decode(&payload).map_err(|source| RldsError::Example {
            path: path.to_path_buf(),
            index,
            source,
        })?;
        out.push(episode_from_example(
            &ex,
            &id_of(index),
            source,
            path,
            index,
        )?);
    }
    Ok(out)
}

/// What an import wrote.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImportSummary {
    pub episodes: usize,
    /// Episodes per split.
    pub splits: BTreeMap<String, usize>,
    /// Episodes whose instruction was empty.
    pub without_instruction: usize,
    /// Distinct image sizes, e.g. `64x64`.
    pub sizes: Vec<String>,
}

/// Imports shards into a Robot Flow set at `out` (empty, missing or an existing set, which is replaced).
/// `progress(done_shards, total_shards)` after each shard.
pub fn import_shards(
    inputs: &[PathBuf],
    out: &Path,
    source: &str,
    mut progress: impl FnMut(usize, usize),
) -> Result<ImportSummary, RldsError> {
    if inputs.is_empty() {
        return Err(RldsError::Output("no input shards given".into()));
    }
    crate::synth::generate::prepare_output_dir(out)
        .map_err(|e| RldsError::Output(e.to_string()))?;
    let mut splits: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let mut summary = ImportSummary::default();
    let mut sizes = std::collections::BTreeSet::new();
    for (s, path) in inputs.iter().enumerate() {
        let split = split_of_shard(path);
        let start = splits.get(split).map_or(0, Vec::len);
        let episodes = read_shard(path, source, |k| {
            format!("{source}-{split}-{:06}", start + k)
        })?;
        for imported in episodes {
            let ep = &imported.episode;
            let dir = out.join("episodes").join(&ep.id);
            std::fs::create_dir_all(&dir).map_err(|source| RldsError::Io {
                path: dir.clone(),
                source,
            })?;
            let img_path = dir.join(&ep.image);
            std::fs::write(&img_path, &imported.image_bytes).map_err(|source| RldsError::Io {
                path: img_path,
                source,
            })?;
            ep.write(&dir)?;
            if ep.instruction.is_empty() {
                summary.without_instruction += 1;
            }
            sizes.insert(format!("{}x{}", ep.camera.width, ep.camera.height));
            splits
                .entry(split.to_string())
                .or_default()
                .push(ep.id.clone());
            summary.episodes += 1;
        }
        progress(s + 1, inputs.len());
    }
    summary.splits = splits.iter().map(|(k, v)| (k.clone(), v.len())).collect();
    summary.sizes = sizes.into_iter().collect();
    let index = DatasetIndex {
        format: "robot-flow".into(),
        version: FORMAT_VERSION,
        horizon: crate::DEFAULT_HORIZON,
        splits,
    };
    Dataset::write_index(out, &index)?;
    Ok(summary)
}
