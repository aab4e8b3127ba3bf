//! Checkpoints: one safetensors file holding the weights and, as the u8 tensor [`CONFIG_TENSOR`], the
//! model's [`LilacConfig`] as JSON, so a checkpoint is self-describing and loads from bytes alone (wasm).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

pub use candle_core::DType;
use candle_core::{Device, Tensor};
use candle_nn::{VarBuilder, VarMap};

use super::config::{ConfigError, LilacConfig};
use super::lilac::LilacModel;

/// Name of the tensor holding the config JSON.
pub const CONFIG_TENSOR: &str = "lilac.config_json";

/// Largest checkpoint file read (4 GiB).
pub const MAX_CHECKPOINT_BYTES: u64 = 4 << 30;

/// Why a checkpoint could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{path}: cannot read: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    File {
        path: PathBuf,
        source: Box<CheckpointError>,
    },
    #[error("not a safetensors checkpoint (truncated or another format): {0}")]
    NotSafetensors(String),
    #[error("safetensors file has no `{CONFIG_TENSOR}` tensor: not a LILAC checkpoint")]
    MissingConfig,
    /// The config tensor is not JSON text of a [`LilacConfig`].
    #[error("the checkpoint's config is invalid: {0}")]
    BadConfig(String),
    /// The config parses but its parts disagree.
    #[error("the checkpoint's config is invalid: {0}")]
    InvalidConfig(#[source] ConfigError),
    #[error("the checkpoint's weights do not fit its config: {0}")]
    Weights(String),
    #[error("cannot write checkpoint: {0}")]
    Write(String),
}

fn config_tensor(cfg: &LilacConfig) -> Result<Tensor, CheckpointError> {
    let json = serde_json::to_vec(cfg).map_err(|e| CheckpointError::Write(e.to_string()))?;
    let n = json.len();
    Tensor::from_vec(json, n, &Device::Cpu).map_err(|e| CheckpointError::Write(e.to_string()))
}

/// The named tensors of a checkpoint: the weights of `varmap` plus the config.
pub fn checkpoint_tensors(
    varmap: &VarMap,
    cfg: &LilacConfig,
) -> Result<HashMap<String, Tensor>, CheckpointError> {
    let data = varmap
        .data()
        .lock()
        .map_err(|_| CheckpointError::Write("variable map is poisoned".into()))?;
    let mut map: HashMap<String, Tensor> = data
        .iter()
        .map(|(k, v)| (k.clone(), v.as_tensor().clone()))
        .collect();
    drop(data);
    map.insert(CONFIG_TENSOR.to_string(), config_tensor(cfg)?);
    Ok(map)
}

/// Writes `path` (safetensors) and, beside it, `path` with extension `json` (the config, for people).
pub fn save(varmap: &VarMap, cfg: &LilacConfig, path: &Path) -> Result<(), CheckpointError> {
    let map = checkpoint_tensors(varmap, cfg)?;
    let tmp = path.with_extension("safetensors.part");
    candle_core::safetensors::save(&map, &tmp)
        .map_err(|e| CheckpointError::Write(format!("{}: {e}", tmp.display())))?;
    std::fs::rename(&tmp, path)
        .map_err(|e| CheckpointError::Write(format!("{}: {e}", path.display())))?;
    let json =
        serde_json::to_string_pretty(cfg).map_err(|e| CheckpointError::Write(e.to_string()))?;
    let side = path.with_extension("json");
    std::fs::write(&side, json)
        .map_err(|e| CheckpointError::Write(format!("{}: {e}", side.display())))
}

/// The layers only training uses: the projections of the text encoder's pooled vector (distilled to
/// MiniLM) and of the decoder's CLS token (`L_sem`) to the teacher's 384 dimensions. Inference never
/// reads them, so a shipped checkpoint may leave them out ([`convert`]); loading fills them with
/// zeros ([`LilacModel::from_bytes`]).
pub fn training_only_tensors(cfg: &LilacConfig) -> [(String, Vec<usize>); 4] {
    let (d, s) = (cfg.decoder.d_model, cfg.decoder.sentence_dim);
    let t = cfg.text.sentence_dim;
    [
        (
            "text_encoder.sentence.weight".into(),
            vec![t, cfg.text.d_model],
        ),
        ("text_encoder.sentence.bias".into(), vec![t]),
        ("semantic_alignment_decoder.sem.weight".into(), vec![s, d]),
        ("semantic_alignment_decoder.sem.bias".into(), vec![s]),
    ]
}

/// Rewrites the checkpoint `src` as `dst` for shipping: every weight stored as `dtype` (e.g. `F16` to
/// halve the file; loading converts back to f32) and the training-only layers
/// ([`training_only_tensors`]) left out. The config tensor is kept; the JSON sidecar is written.
pub fn convert(src: &Path, dst: &Path, dtype: DType) -> Result<(), CheckpointError> {
    let bytes = crate::limits::read_capped(src, MAX_CHECKPOINT_BYTES).map_err(|source| {
        CheckpointError::Io {
            path: src.to_path_buf(),
            source,
        }
    })?;
    let tensors = candle_core::safetensors::load_buffer(&bytes, &Device::Cpu).map_err(|e| {
        CheckpointError::File {
            path: src.to_path_buf(),
            source: Box::new(CheckpointError::NotSafetensors(e.to_string())),
        }
    })?;
    let cfg = config_from_tensors(&tensors).map_err(|e| CheckpointError::File {
        path: src.to_path_buf(),
        source: Box::new(e),
    })?;
    let training_only: Vec<String> = training_only_tensors(&cfg)
        .into_iter()
        .map(|(name, _)| name)
        .collect();
    let mut out = HashMap::with_capacity(tensors.len());
    for (name, t) in tensors {
        if training_only.contains(&name) {
            continue;
        }
        let t = if name == CONFIG_TENSOR {
            t
        } else {
            t.to_dtype(dtype)
                .map_err(|e| CheckpointError::Write(e.to_string()))?
        };
        out.insert(name, t);
    }
    candle_core::safetensors::save(&out, dst)
        .map_err(|e| CheckpointError::Write(format!("{}: {e}", dst.display())))?;
    let json =
        serde_json::to_string_pretty(&cfg).map_err(|e| CheckpointError::Write(e.to_string()))?;
    let side = dst.with_extension("json");
    std::fs::write(&side, json)
        .map_err(|e| CheckpointError::Write(format!("{}: {e}", side.display())))
}

/// Reads the config stored in checkpoint tensors.
pub fn config_from_tensors(
    tensors: &HashMap<String, Tensor>,
) -> Result<LilacConfig, CheckpointError> {
    let t = tensors
        .get(CONFIG_TENSOR)
        .ok_or(CheckpointError::MissingConfig)?;
    let bytes: Vec<u8> = t
        .to_dtype(DType::U8)
        .and_then(|t| t.to_vec1::<u8>())
        .map_err(|e| CheckpointError::BadConfig(e.to_string()))?;
    let cfg: LilacConfig =
        serde_json::from_slice(&bytes).map_err(|e| CheckpointError::BadConfig(e.to_string()))?;
    cfg.validate().map_err(CheckpointError::InvalidConfig)?;
    Ok(cfg)
}

impl LilacModel {
    /// Loads a checkpoint from its bytes (no filesystem access, so it runs in wasm).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, CheckpointError> {
        let device = Device::Cpu;
        let mut tensors = candle_core::safetensors::load_buffer(bytes, &device)
            .map_err(|e| CheckpointError::NotSafetensors(e.to_string()))?;
        let cfg = config_from_tensors(&tensors)?;
        tensors.remove(CONFIG_TENSOR);
        for (name, shape) in training_only_tensors(&cfg) {
            if let std::collections::hash_map::Entry::Vacant(slot) = tensors.entry(name) {
                let zeros = Tensor::zeros(shape, DType::F32, &device)
                    .map_err(|e| CheckpointError::Weights(e.to_string()))?;
                slot.insert(zeros);
            }
        }
        let vb = VarBuilder::from_tensors(tensors, DType::F32, &device);
        LilacModel::new(cfg, vb).map_err(|e| CheckpointError::Weights(e.to_string()))
    }

    /// Loads a checkpoint file; errors name the file.
    pub fn load(path: &Path) -> Result<Self, CheckpointError> {
        let bytes = crate::limits::read_capped(path, MAX_CHECKPOINT_BYTES).map_err(|source| {
            CheckpointError::Io {
                path: path.to_path_buf(),
                source,
            }
        })?;
        Self::from_bytes(&bytes).map_err(|e| CheckpointError::File {
            path: path.to_path_buf(),
            source: Box::new(e),
        })
    }
}
