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

    /// Embeddings of many sentences, one after the other (sentences are short; no padding needed);
    /// `done` is called after each one (a progress bar).
    pub fn embed_all(
        &self,
        sentences: &[String],
        mut done: impl FnMut(),
    ) -> Result<Vec<Vec<f32>>, TeacherError> {
        sentences
            .iter()
            .map(|s| {
                let e = self.embed(s);
                done();
                e
            })
            .collect()
    }
}

/// Teacher embeddings remembered beside the teacher's files (`embeddings-cache.json` in its
/// folder), so every training run on any set reuses the sentences an earlier run embedded: MiniLM
/// on one CPU thread takes minutes for a set's few thousand instructions.
///
/// The file records a fingerprint of `model.safetensors` (its length and a SHA-256 of its first
/// and last 64 KiB); a cache written for other weights, or one that cannot be read as JSON, is
/// set aside (reported by [`EmbeddingCache::open`]) and rebuilt, never trusted and never fatal.
pub struct EmbeddingCache {
    path: PathBuf,
    fingerprint: String,
    entries: std::collections::BTreeMap<String, Vec<f32>>,
}

#[derive(serde::Serialize, serde::Deserialize)]
struct EmbeddingCacheFile {
    fingerprint: String,
    embeddings: std::collections::BTreeMap<String, Vec<f32>>,
}

impl EmbeddingCache {
    /// The cache's file name inside the teacher folder.
    pub const FILE: &'static str = "embeddings-cache.json";

    /// The cache of the teacher in `dir` and, when an existing cache file was not used, why.
    pub fn open(dir: &Path) -> (Self, Option<String>) {
        let path = dir.join(Self::FILE);
        let fingerprint = weights_fingerprint(&dir.join(TEACHER_FILES[0])).unwrap_or_default();
        let mut cache = Self {
            path,
            fingerprint,
            entries: Default::default(),
        };
        let text = match std::fs::read_to_string(&cache.path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return (cache, None),
            Err(e) => {
                let note = format!(
                    "{}: cannot read ({e}); embedding again",
                    cache.path.display()
                );
                return (cache, Some(note));
            }
        };
        let note = match serde_json::from_str::<EmbeddingCacheFile>(&text) {
            Ok(f) if f.fingerprint == cache.fingerprint => {
                cache.entries = f.embeddings;
                None
            }
            Ok(_) => Some(format!(
                "{}: written for other teacher weights; embedding again",
                cache.path.display()
            )),
            Err(e) => Some(format!(
                "{}: not a valid cache ({e}); embedding again",
                cache.path.display()
            )),
        };
        (cache, note)
    }

    /// How many sentences are remembered.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The sentences of `sentences` not remembered yet (each once, in order).
    pub fn missing(&self, sentences: &[String]) -> Vec<String> {
        let mut seen = std::collections::BTreeSet::new();
        sentences
            .iter()
            .filter(|s| !self.entries.contains_key(*s) && seen.insert(s.as_str()))
            .cloned()
            .collect()
    }

    /// Remembers `embeddings[i]` for `sentences[i]`.
    pub fn insert(&mut self, sentences: &[String], embeddings: Vec<Vec<f32>>) {
        self.entries
            .extend(sentences.iter().cloned().zip(embeddings));
    }

    /// The remembered embedding of each sentence (`None` where there is none).
    pub fn lookup(&self, sentences: &[String]) -> Vec<Option<Vec<f32>>> {
        sentences
            .iter()
            .map(|s| self.entries.get(s).cloned())
            .collect()
    }

    /// Writes the cache atomically (a temporary file, then a rename).
    pub fn save(&self) -> std::io::Result<()> {
        let file = EmbeddingCacheFile {
            fingerprint: self.fingerprint.clone(),
            embeddings: self.entries.clone(),
        };
        let text = serde_json::to_string(&file).map_err(std::io::Error::other)?;
        let tmp = self.path.with_extension("json.tmp");
        std::fs::write(&tmp, text)?;
        std::fs::rename(&tmp, &self.path)
    }
}

/// Length and SHA-256 of the first and last 64 KiB of `path`, hex; `None` when unreadable.
fn weights_fingerprint(path: &Path) -> Option<String> {
    use sha2::{Digest, Sha256};
    use std::io::{Read, Seek, SeekFrom};
    const EDGE: u64 = 64 * 1024;
    let mut f = std::fs::File::open(path).ok()?;
    let len = f.metadata().ok()?.len();
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; EDGE.min(len) as usize];
    f.read_exact(&mut buf).ok()?;
    hasher.update(&buf);
    if len > EDGE {
        f.seek(SeekFrom::Start(len - EDGE.min(len))).ok()?;
        f.read_exact(&mut buf).ok()?;
        hasher.update(&buf);
    }
    let digest = hasher.finalize();
    let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
    Some(format!("{len}:{hex}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("lilac-emb-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("temp dir");
        std::fs::write(d.join(TEACHER_FILES[0]), vec![7u8; 100_000]).expect("weights");
        d
    }

    fn s(v: &[&str]) -> Vec<String> {
        v.iter().map(|x| x.to_string()).collect()
    }

    #[test]
    fn remembered_embeddings_survive_a_reopen_and_only_new_sentences_are_missing() {
        let d = dir("reopen");
        let (mut c, note) = EmbeddingCache::open(&d);
        assert!(note.is_none() && c.is_empty());
        let asked = s(&["open the drawer", "pick up the cup", "open the drawer"]);
        let missing = c.missing(&asked);
        assert_eq!(missing, s(&["open the drawer", "pick up the cup"]));
        c.insert(&missing, vec![vec![1.0, 0.0], vec![0.0, 1.0]]);
        c.save().expect("saved");
        let (c, note) = EmbeddingCache::open(&d);
        assert!(note.is_none());
        assert_eq!(c.len(), 2);
        assert!(c.missing(&asked).is_empty());
        assert_eq!(
            c.missing(&s(&["push the box left"])),
            s(&["push the box left"])
        );
        assert_eq!(
            c.lookup(&s(&["pick up the cup", "unknown"])),
            vec![Some(vec![0.0, 1.0]), None]
        );
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_corrupt_cache_or_one_for_other_weights_is_rebuilt_with_a_note() {
        let d = dir("corrupt");
        std::fs::write(d.join(EmbeddingCache::FILE), "{ not json").expect("write");
        let (c, note) = EmbeddingCache::open(&d);
        assert!(c.is_empty());
        assert!(note.expect("a note").contains("not a valid cache"));
        let mut c = c;
        c.insert(&s(&["a"]), vec![vec![0.5]]);
        c.save().expect("saved");
        assert_eq!(EmbeddingCache::open(&d).0.len(), 1);
        // New weights: the old embeddings are not used.
        std::fs::write(d.join(TEACHER_FILES[0]), vec![8u8; 100_000]).expect("weights");
        let (c, note) = EmbeddingCache::open(&d);
        assert!(c.is_empty());
        assert!(note.expect("a note").contains("other teacher weights"));
        let _ = std::fs::remove_dir_all(&d);
    }
}
