//! The on-disk answer cache: one JSON file per answer.
//!
//! The key is the SHA-256 (hex) of, in order and each prefixed by its byte length: the image
//! bytes, the instruction, the model, the prompt id and the request parameters
//! ([`super::request::parameters`], JSON). The file is `<dir>/<key[0..2]>/<key>.json`:
//!
//! ```json
//! {"format": "lilac-mllm-answer", "version": 1, "key": "…", "model": "gpt-4o",
//!  "prompt": "arrow-v1", "content": "<the model's answer text, verbatim>"}
//! ```
//!
//! The cache stores the model's raw text, not the parsed arrow, so a better parser applies to old
//! answers. Writes go to a temporary file renamed into place, so a killed process leaves either the
//! whole entry or none. An unreadable or malformed entry is reported as [`CacheError::Corrupt`];
//! callers ask again and overwrite it. The API key is never part of an entry.

#[cfg(not(target_arch = "wasm32"))]
use std::path::Path;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// Format tag of a cache entry.
pub const ENTRY_FORMAT: &str = "lilac-mllm-answer";
/// Version of the entry format.
pub const ENTRY_VERSION: u32 = 1;

/// A cache problem.
#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    #[error("cache entry {path}: corrupt ({reason}); it will be asked again")]
    Corrupt { path: PathBuf, reason: String },
    #[error("cache {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// One cached answer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CacheEntry {
    pub format: String,
    pub version: u32,
    pub key: String,
    pub model: String,
    pub prompt: String,
    /// The answer text, verbatim.
    pub content: String,
}

/// The hash of everything that determines an answer.
pub fn cache_key(
    image_bytes: &[u8],
    instruction: &str,
    model: &str,
    prompt_id: &str,
    parameters: &serde_json::Value,
) -> String {
    let mut h = Sha256::new();
    let params = parameters.to_string();
    for part in [
        image_bytes,
        instruction.as_bytes(),
        model.as_bytes(),
        prompt_id.as_bytes(),
        params.as_bytes(),
    ] {
        h.update((part.len() as u64).to_le_bytes());
        h.update(part);
    }
    h.finalize()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect::<String>()
}

/// SHA-256 hex of bytes (the test server identifies images by it).
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// A cache folder (native only; the browser keeps answers in memory, keyed by [`cache_key`]).
#[cfg(not(target_arch = "wasm32"))]
#[derive(Clone, Debug)]
pub struct AnswerCache {
    pub dir: PathBuf,
}

#[cfg(not(target_arch = "wasm32"))]
impl AnswerCache {
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self { dir: dir.into() }
    }

    /// The file of `key`.
    pub fn path(&self, key: &str) -> PathBuf {
        let shard = key.get(..2).unwrap_or("00");
        self.dir.join(shard).join(format!("{key}.json"))
    }

    /// The entry of `key`: `Ok(None)` on a miss, `Err(Corrupt)` for an unreadable entry.
    pub fn get(&self, key: &str) -> Result<Option<CacheEntry>, CacheError> {
        let path = self.path(key);
        let text = match std::fs::read(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(source) => return Err(CacheError::Io { path, source }),
        };
        let corrupt = |reason: String| CacheError::Corrupt {
            path: path.clone(),
            reason,
        };
        let entry: CacheEntry =
            serde_json::from_slice(&text).map_err(|e| corrupt(format!("not JSON: {e}")))?;
        if entry.format != ENTRY_FORMAT || entry.version != ENTRY_VERSION {
            return Err(corrupt(format!(
                "format {:?} version {}",
                entry.format, entry.version
            )));
        }
        if entry.key != key {
            return Err(corrupt("key does not match the file name".into()));
        }
        Ok(Some(entry))
    }

    /// Stores an answer atomically (temporary file, then rename).
    pub fn put(
        &self,
        key: &str,
        model: &str,
        prompt_id: &str,
        content: &str,
    ) -> Result<(), CacheError> {
        let entry = CacheEntry {
            format: ENTRY_FORMAT.into(),
            version: ENTRY_VERSION,
            key: key.into(),
            model: model.into(),
            prompt: prompt_id.into(),
            content: content.into(),
        };
        let path = self.path(key);
        let text = serde_json::to_vec(&entry).map_err(|e| CacheError::Io {
            path: path.clone(),
            source: std::io::Error::other(e),
        })?;
        write_atomic(&path, &text).map_err(|source| CacheError::Io { path, source })
    }
}

/// Writes `bytes` to `path` through a unique temporary file in the same folder and a rename, so
/// readers (and a rerun after a kill) see the old file or the new one, never half of one.
#[cfg(not(target_arch = "wasm32"))]
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(
        ".{name}.{}.{}.tmp",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_depends_on_every_part() {
        let p = serde_json::json!({"temperature": 0.0});
        let k = cache_key(b"img", "push", "m", "arrow-v1", &p);
        assert_eq!(k.len(), 64);
        assert_ne!(k, cache_key(b"img2", "push", "m", "arrow-v1", &p));
        assert_ne!(k, cache_key(b"img", "pull", "m", "arrow-v1", &p));
        assert_ne!(k, cache_key(b"img", "push", "m2", "arrow-v1", &p));
        assert_ne!(k, cache_key(b"img", "push", "m", "arrow-v2", &p));
        let q = serde_json::json!({"temperature": 0.5});
        assert_ne!(k, cache_key(b"img", "push", "m", "arrow-v1", &q));
        // Length prefixes: moving bytes between parts changes the key.
        assert_ne!(
            cache_key(b"ab", "c", "m", "p", &p),
            cache_key(b"a", "bc", "m", "p", &p)
        );
    }
}
