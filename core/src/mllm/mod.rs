//! Asking a multimodal LLM for the visual prompt: the arrow from the object to its goal and the
//! target's box, over any OpenAI-compatible `POST /v1/chat/completions` endpoint (OpenAI, vLLM,
//! llama.cpp's server, Ollama, LM Studio), plus an offline proposer for when there is none.
//!
//! The loop, one concern per file:
//! 1. [`request`]: the chat-completions body — a system message, the user message with the image as
//!    a base64 data URL and the instruction rendered into the versioned prompt template
//!    (`assets/prompts/arrow-v1.txt`, id [`request::PROMPT_ID`]); `response_format` with a JSON
//!    schema where the endpoint supports it.
//! 2. [`client`]: the transport (`ureq` natively, `ehttp` in the browser), timeouts, retries with
//!    exponential backoff and jitter on 429/5xx honouring `Retry-After`.
//! 3. [`parse`]: the answer text → start, end, box, whatever shape the model chose.
//! 4. [`coords`]: the endpoint's coordinate convention (pixels, 0–1, 0–1000) → the episode's pixels.
//! 5. [`validate`]: finite, inside the image, non-degenerate; the automatic pre-labels
//!    (`no_visual_prompt`, `invalid`) a person then confirms.
//! 6. [`cache`]: one JSON file per answer keyed by a hash of everything that determines it.
//! 7. [`config`]: `lilac.toml`, the named endpoints; the API key is read from the environment
//!    variable the config names and is never written anywhere.
//!
//! [`runner`] fills a whole set (`lilac prompt`), [`test_server`] is a protocol-faithful
//! chat-completions server answering from the episodes' ground truth with injectable faults, and
//! [`offline`] derives an arrow from the bundled flow model when no endpoint is configured.

pub mod cache;
pub mod categorize;
pub mod client;
pub mod config;
pub mod coords;
pub mod offline;
pub mod parse;
pub mod request;
#[cfg(not(target_arch = "wasm32"))]
pub mod runner;
#[cfg(not(target_arch = "wasm32"))]
pub mod test_server;
pub mod validate;

pub use config::{ApiKey, CoordConvention, EndpointConfig, MllmConfig};
pub use parse::{parse_answer, ParsedAnswer};
pub use request::PROMPT_ID;
pub use validate::{check_answer, Proposal};

/// The `source` recorded in `visual_prompt.source` for an answer of `model` under prompt `prompt_id`:
/// `model/prompt_id`, e.g. `gpt-4o/arrow-v1`.
pub fn source_label(model: &str, prompt_id: &str) -> String {
    format!("{model}/{prompt_id}")
}
