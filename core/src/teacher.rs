//! The frozen language teacher: sentence-transformers/all-MiniLM-L6-v2 run with candle's BERT.
//!
//! `embed` reproduces the sentence-transformers pipeline: WordPiece tokens → 6-layer BERT → mean
//! pooling over the attention mask → L2 normalisation, giving a 384-d unit vector. The teacher only
//! trains the flow model (`L_sem` targets and the in-checkpoint text encoder's distillation targets);
//! the shipped model does not need it. Its files come from `scripts/fetch-minilm.sh`.

use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;
use candle_transformers::models::bert::{BertModel, Config};
use tokenizers::Tokenizer;

/// Width of a teacher embedding.
pub const TEACHER_DIM: usize = 384;

/// The files a teacher folder must hold.
pub const TEACHER_FILES: [&str; 3] = ["model.safetensors", "tokenizer.json", "config.json"];

/// Why the teacher could not be loaded or run.
#[derive(Debug, thiserror::Error)]
pub enum TeacherError {
    #[error(
        "MiniLM teacher not found: {path} is missing (run scripts/fetch-minilm.sh, or set LILAC_MINILM_DIR to a folder \
         holding model.safetensors, tokenizer.json and config.json)"
    )]
    Missing { path: PathBuf },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error("tokenizer: {0}")]
    Tokenizer(String),
    #[error("teacher forward: {0}")]
    Candle(#[from] candle_core::Error),
}

/// The folder the teacher is read from: `$LILAC_MINILM_DIR`, else `$HOME/.cache/lilac/minilm`.
pub fn default_teacher_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("LILAC_MINILM_DIR") {
        return PathBuf::from(dir);
    }
    let home = std::env::var_os("HOME")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("."));
    home.join(".cache").join("lilac").join("minilm")
}

/// The frozen MiniLM sentence encoder.
pub struct MiniLmTeacher {
    bert: BertModel,
    tokenizer: Tokenizer,
    device: Device,
}

impl MiniLmTeacher {
    /// Loads `model.safetensors`, `tokenizer.json` and `config.json` from `dir`.
    pub fn load(dir: &Path) -> Result<Self, TeacherError> {
        for f in TEACHER_FILES {
            let path = dir.join(f);
            if !path.is_file() {
                return Err(TeacherError::Missing { path });
            }
        }
        let config_path = dir.join("config.json");
        let text = std::fs::read_to_string(&config_path).map_err(|e| TeacherError::Invalid {
            path: config_path.clone(),
            message: e.to_string(),
        })?;
        let config: Config = serde_json::from_str(&text).map_err(|e| TeacherError::Invalid {
            path: config_path.clone(),
            message: e.to_string(),
        })?;
        if config.hidden_size != TEACHER_DIM {
            return Err(TeacherError::Invalid {
                path: config_path,
                message: format!(
                    "hidden_size is {}, expected {TEACHER_DIM} (all-MiniLM-L6-v2)",
                    config.hidden_size
                ),
            });
        }
        let tok_path = dir.join("tokenizer.json");
        let mut tokenizer = Tokenizer::from_file(&tok_path).map_err(|e| TeacherError::Invalid {
            path: tok_path.clone(),
            message: e.to_string(),
        })?;
        tokenizer.with_padding(None);
        tokenizer
            .with_truncation(None)
            .map_err(|e| TeacherError::Invalid {
                path: tok_path,
                message: e.to_string(),
            })?;
        let device = Device::Cpu;
        let weights_path = dir.join("model.safetensors");
        let bytes = std::fs::read(&weights_path).map_err(|e| TeacherError::Invalid {
            path: weights_path.clone(),
            message: e.to_string(),
        })?;
        let vb =
            VarBuilder::from_buffered_safetensors(bytes, DType::F32, &device).map_err(|e| {
                TeacherError::Invalid {
                    path: weights_path.clone(),
                    message: e.to_string(),
                }
            })?;
        let bert = BertModel::load(vb, &config).map_err(|e| TeacherError::Invalid {
            path: weights_path,
            message: e.to_string(),
        })?;
        Ok(Self {
            bert,
            tokenizer,
            device,
        })
    }

    /// Loads from [`default_teacher_dir`].
    pub fn load_default() -> Result<Self, TeacherError> {
        Self::load(&default_teacher_dir())
    }

    /// The unit-length 384-d embedding of one sentence.
    pub fn embed(&self, sentence: &str) -> Result<Vec<f32>, TeacherError> {
        let enc = self
            .tokenizer
            .encode(sentence, true)
            .map_err(|e| TeacherError::Tokenizer(e.to_string()))?;
        let ids = enc.get_ids();
        let n = ids.len();
        if n == 0 {
            return Err(TeacherError::Tokenizer(format!(
                "{sentence:?} gave no tokens"
            )));
        }
        let mask: Vec<u32> = enc.get_attention_mask().to_vec();
        let input_ids = Tensor::new(ids, &self.device)?.unsqueeze(0)?; // (1, n)
        let type_ids = input_ids.zeros_like()?; // (1, n)
        let mask_t = Tensor::new(mask.as_slice(), &self.device)?.unsqueeze(0)?; // (1, n)
        let hidden = self.bert.forward(&input_ids, &type_ids, Some(&mask_t))?; // (1, n, 384)
        let mask_f = mask_t.to_dtype(DType::F32)?.unsqueeze(2)?; // (1, n, 1)
        let summed = hidden.broadcast_mul(&mask_f)?.sum(1)?; // (1, 384)
        let count = mask_f.sum(1)?.clamp(1e-9, f64::MAX)?; // (1, 1)
        let pooled = summed.broadcast_div(&count)?; // (1, 384)
        let norm = pooled
            .sqr()?
            .sum_keepdim(1)?
            .sqrt()?
            .clamp(1e-12, f64::MAX)?;
        let unit = pooled.broadcast_div(&norm)?.squeeze(0)?; // (384,)
        Ok(unit.to_vec1::<f32>()?)
    }

    /// Embeddings of many sentences, one after the other (sentences are short; no padding needed).
    pub fn embed_all(&self, sentences: &[String]) -> Result<Vec<Vec<f32>>, TeacherError> {
        sentences.iter().map(|s| self.embed(s)).collect()
    }
}
