//! `lilac.toml`: the named MLLM endpoints.
//!
//! ```toml
//! # Where answers are cached (relative to the working directory); default `.lilac-cache/mllm`.
//! cache_dir = ".lilac-cache/mllm"
//!
//! [endpoints.gpt4o]
//! url = "https://api.openai.com/v1/chat/completions"
//! model = "gpt-4o"
//! coords = "pixels"            # pixels | normalized | normalized_1000
//! json_schema = true           # the server honours response_format = json_schema
//! api_key_env = "OPENAI_API_KEY"  # the NAME of the variable; the key itself is never in a file
//! timeout_ms = 60000
//! retries = 4
//! concurrency = 4
//! temperature = 0.0
//! max_tokens = 300
//! ```
//!
//! The key is read from the named environment variable when a client is made (or, in the browser,
//! typed in and kept in memory) and lives only in an [`ApiKey`], whose `Debug` and `Display` print
//! `[redacted]`. No type here serialises it.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

pub use super::coords::CoordConvention;

/// The name of the built-in endpoint answered by the offline proposer.
pub const OFFLINE_ENDPOINT: &str = "offline";

/// Why `lilac.toml` cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: cannot read: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not a valid lilac.toml: {source}")]
    Toml {
        path: String,
        #[source]
        source: Box<toml::de::Error>,
    },
    #[error("no endpoint {name:?} in the config (known: {known})")]
    UnknownEndpoint { name: String, known: String },
    #[error("endpoint {name:?}: {message}")]
    Invalid { name: String, message: String },
    #[error("endpoint {endpoint:?} needs an API key in the environment variable {var}, which is not set")]
    MissingKey { endpoint: String, var: String },
}

fn default_timeout_ms() -> u64 {
    60_000
}
fn default_retries() -> u32 {
    4
}
fn default_concurrency() -> usize {
    4
}
fn default_max_tokens() -> u32 {
    300
}

/// One named endpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EndpointConfig {
    /// The full chat-completions URL, e.g. `http://127.0.0.1:8000/v1/chat/completions`.
    pub url: String,
    /// The `model` field of the request.
    pub model: String,
    /// The coordinate convention of the model's answers.
    #[serde(default)]
    pub coords: CoordConvention,
    /// Whether the server honours `response_format: {type: json_schema}`.
    #[serde(default)]
    pub json_schema: bool,
    /// The name of the environment variable that holds the API key; none for local servers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub api_key_env: Option<String>,
    /// Per-attempt timeout, milliseconds.
    #[serde(default = "default_timeout_ms")]
    pub timeout_ms: u64,
    /// Retries after the first attempt on 429, 5xx, timeouts and broken connections.
    #[serde(default = "default_retries")]
    pub retries: u32,
    /// Requests in flight at once (`lilac prompt --concurrency` overrides it).
    #[serde(default = "default_concurrency")]
    pub concurrency: usize,
    #[serde(default)]
    pub temperature: f64,
    #[serde(default = "default_max_tokens")]
    pub max_tokens: u32,
}

impl EndpointConfig {
    /// An endpoint with the defaults for everything but the URL and the model.
    pub fn new(url: impl Into<String>, model: impl Into<String>) -> Self {
        Self {
            url: url.into(),
            model: model.into(),
            coords: CoordConvention::Pixels,
            json_schema: false,
            api_key_env: None,
            timeout_ms: default_timeout_ms(),
            retries: default_retries(),
            concurrency: default_concurrency(),
            temperature: 0.0,
            max_tokens: default_max_tokens(),
        }
    }

    /// Checks the fields (`name` names the endpoint in the error).
    pub fn check(&self, name: &str) -> Result<(), ConfigError> {
        let invalid = |message: &str| ConfigError::Invalid {
            name: name.to_string(),
            message: message.to_string(),
        };
        if !(self.url.starts_with("http://") || self.url.starts_with("https://")) {
            return Err(invalid("url must start with http:// or https://"));
        }
        if self.model.is_empty() {
            return Err(invalid("model must not be empty"));
        }
        if self.timeout_ms == 0 {
            return Err(invalid("timeout_ms must be positive"));
        }
        if self.concurrency == 0 {
            return Err(invalid("concurrency must be at least 1"));
        }
        if !self.temperature.is_finite() || self.temperature < 0.0 {
            return Err(invalid("temperature must be a non-negative number"));
        }
        Ok(())
    }

    /// Reads the key from the environment variable named by `api_key_env` (none when it names none).
    pub fn api_key_from_env(&self, name: &str) -> Result<Option<ApiKey>, ConfigError> {
        let Some(var) = &self.api_key_env else {
            return Ok(None);
        };
        match std::env::var(var) {
            Ok(k) if !k.is_empty() => Ok(Some(ApiKey::new(k))),
            _ => Err(ConfigError::MissingKey {
                endpoint: name.to_string(),
                var: var.clone(),
            }),
        }
    }
}

/// `lilac.toml`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MllmConfig {
    /// Folder of the answer cache; `.lilac-cache/mllm` when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cache_dir: Option<String>,
    #[serde(default)]
    pub endpoints: BTreeMap<String, EndpointConfig>,
}

impl MllmConfig {
    /// The default cache folder, relative to the working directory.
    pub const DEFAULT_CACHE_DIR: &'static str = ".lilac-cache/mllm";

    /// Parses and checks config text; `path` only names it in messages.
    pub fn from_toml_str(text: &str, path: &str) -> Result<Self, ConfigError> {
        let cfg: MllmConfig = toml::from_str(text).map_err(|e| ConfigError::Toml {
            path: path.to_string(),
            source: Box::new(e),
        })?;
        for (name, ep) in &cfg.endpoints {
            if name == OFFLINE_ENDPOINT {
                return Err(ConfigError::Invalid {
                    name: name.clone(),
                    message: "the name `offline` is reserved for the offline proposer".into(),
                });
            }
            ep.check(name)?;
        }
        Ok(cfg)
    }

    /// Reads `path`; a missing file is an empty config (only `offline` is then available).
    #[cfg(not(target_arch = "wasm32"))]
    pub fn load(path: &std::path::Path) -> Result<Self, ConfigError> {
        match std::fs::read_to_string(path) {
            Ok(text) => Self::from_toml_str(&text, &path.display().to_string()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Self::default()),
            Err(source) => Err(ConfigError::Io {
                path: path.display().to_string(),
                source,
            }),
        }
    }

    /// The endpoint called `name`.
    pub fn endpoint(&self, name: &str) -> Result<&EndpointConfig, ConfigError> {
        self.endpoints
            .get(name)
            .ok_or_else(|| ConfigError::UnknownEndpoint {
                name: name.to_string(),
                known: std::iter::once(OFFLINE_ENDPOINT)
                    .chain(self.endpoints.keys().map(String::as_str))
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }
}

/// An API key. It is sent in the `Authorization` header and nowhere else: `Debug` and `Display`
/// print `[redacted]`, it has no `Serialize`, and no error message includes it.
#[derive(Clone, PartialEq, Eq)]
pub struct ApiKey(String);

impl ApiKey {
    pub fn new(key: impl Into<String>) -> Self {
        Self(key.into())
    }

    /// The `Authorization` header value.
    pub fn bearer(&self) -> String {
        format!("Bearer {}", self.0)
    }

    /// Removes every occurrence of the key from `text` (for messages built from server replies).
    pub fn scrub(&self, text: &str) -> String {
        if self.0.is_empty() {
            text.to_string()
        } else {
            text.replace(&self.0, "[redacted]")
        }
    }
}

impl std::fmt::Debug for ApiKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ApiKey([redacted])")
    }
}

impl std::fmt::Display for ApiKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("[redacted]")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXAMPLE: &str = r#"
cache_dir = "cache"
[endpoints.gpt4o]
url = "https://api.openai.com/v1/chat/completions"
model = "gpt-4o"
json_schema = true
api_key_env = "LILAC_TEST_KEY_NOT_SET_ANYWHERE"

[endpoints.qwen]
url = "http://127.0.0.1:8000/v1/chat/completions"
model = "Qwen/Qwen2.5-VL-7B-Instruct"
coords = "pixels"
timeout_ms = 1000
retries = 1
concurrency = 8
"#;

    #[test]
    fn parses_endpoints_with_defaults_and_rejects_bad_ones() {
        let cfg = MllmConfig::from_toml_str(EXAMPLE, "lilac.toml").unwrap();
        let g = cfg.endpoint("gpt4o").unwrap();
        assert!(g.json_schema);
        assert_eq!(g.timeout_ms, 60_000);
        assert_eq!(g.coords, CoordConvention::Pixels);
        let q = cfg.endpoint("qwen").unwrap();
        assert_eq!((q.timeout_ms, q.retries, q.concurrency), (1000, 1, 8));
        assert!(q.api_key_from_env("qwen").unwrap().is_none());
        assert!(matches!(
            g.api_key_from_env("gpt4o"),
            Err(ConfigError::MissingKey { .. })
        ));
        assert!(matches!(
            cfg.endpoint("nope"),
            Err(ConfigError::UnknownEndpoint { .. })
        ));
        let bad = "[endpoints.x]\nurl = \"ftp://x\"\nmodel = \"m\"\n";
        assert!(matches!(
            MllmConfig::from_toml_str(bad, "t"),
            Err(ConfigError::Invalid { .. })
        ));
        let typo = "[endpoints.x]\nurl = \"http://x\"\nmodel = \"m\"\napi_key = \"sk-oops\"\n";
        assert!(matches!(
            MllmConfig::from_toml_str(typo, "t"),
            Err(ConfigError::Toml { .. })
        ));
        let offline = "[endpoints.offline]\nurl = \"http://x\"\nmodel = \"m\"\n";
        assert!(MllmConfig::from_toml_str(offline, "t").is_err());
    }

    #[test]
    fn api_key_is_redacted_in_debug_and_display() {
        let k = ApiKey::new("sk-secret-123");
        assert_eq!(format!("{k:?}"), "ApiKey([redacted])");
        assert_eq!(format!("{k}"), "[redacted]");
        assert_eq!(k.bearer(), "Bearer sk-secret-123");
        assert_eq!(k.scrub("echo sk-secret-123!"), "echo [redacted]!");
    }
}
