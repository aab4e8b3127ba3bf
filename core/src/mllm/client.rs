//! The HTTP transport: one chat-completions call with timeouts and retries.
//!
//! Natively the call is blocking (`ureq`, rustls): each attempt has the endpoint's `timeout_ms` as
//! its whole-request deadline. A 429, a 5xx, a timeout, a refused or dropped connection, a
//! truncated body or a body that is not a chat-completions JSON is retried up to `retries` times,
//! after `Retry-After` when the server sent one (capped at [`MAX_RETRY_AFTER_MS`]), else after an
//! exponential backoff `base · 2^attempt` (capped) with jitter (×0.5–1.0, so clients that failed
//! together do not retry together). Other statuses (400, 401, 404…) are not retried.
//!
//! In the browser [`complete_async`] uses `ehttp` (the fetch API) with a callback and makes a single
//! attempt (no timers to back off with); natively it runs [`complete_blocking`] on a thread.
//!
//! Error messages never contain the API key: server replies quoted in errors are scrubbed of it.

use serde_json::Value;

use super::config::{ApiKey, EndpointConfig};

/// The longest `Retry-After` honoured, milliseconds.
pub const MAX_RETRY_AFTER_MS: u64 = 30_000;

/// Why a call failed (after its retries).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ClientError {
    #[error("timed out after {timeout_ms} ms ({attempts} attempts)")]
    Timeout { timeout_ms: u64, attempts: u32 },
    #[error("rate limited (HTTP 429, {attempts} attempts)")]
    RateLimited { attempts: u32 },
    #[error("server error HTTP {status} ({attempts} attempts): {body}")]
    Server {
        status: u16,
        attempts: u32,
        body: String,
    },
    #[error("HTTP {status}: {body}")]
    Status { status: u16, body: String },
    #[error("connection failed ({attempts} attempts): {message}")]
    Connection { message: String, attempts: u32 },
    #[error("bad response ({attempts} attempts): {message}")]
    BadResponse { message: String, attempts: u32 },
}

impl ClientError {
    /// A short reason for summaries: `timeout`, `rate_limited`, `server_error`, `http_status`,
    /// `connection`, `bad_response`.
    pub fn reason(&self) -> &'static str {
        match self {
            ClientError::Timeout { .. } => "timeout",
            ClientError::RateLimited { .. } => "rate_limited",
            ClientError::Server { .. } => "server_error",
            ClientError::Status { .. } => "http_status",
            ClientError::Connection { .. } => "connection",
            ClientError::BadResponse { .. } => "bad_response",
        }
    }
}

/// A successful call: the assistant's text and how many attempts it took.
#[derive(Clone, Debug, PartialEq)]
pub struct Completion {
    pub content: String,
    pub attempts: u32,
}

/// Backoff settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Backoff {
    pub base_ms: u64,
    pub max_ms: u64,
}

impl Default for Backoff {
    fn default() -> Self {
        Self {
            base_ms: 250,
            max_ms: 8_000,
        }
    }
}

impl Backoff {
    /// The wait before retry `attempt` (1-based) with jitter `u` ∈ [0, 1).
    pub fn delay_ms(&self, attempt: u32, u: f64) -> u64 {
        let exp = self
            .base_ms
            .saturating_mul(1u64 << attempt.saturating_sub(1).min(20));
        let capped = exp.min(self.max_ms) as f64;
        (capped * (0.5 + 0.5 * u.clamp(0.0, 1.0))) as u64
    }
}

/// `Retry-After` in milliseconds: delta-seconds (fractions accepted); HTTP dates are ignored.
pub fn parse_retry_after(v: &str) -> Option<u64> {
    let s: f64 = v.trim().parse().ok()?;
    (s.is_finite() && s >= 0.0).then(|| ((s * 1000.0) as u64).min(MAX_RETRY_AFTER_MS))
}

/// The assistant's text in a chat-completions response body: `choices[0].message.content`, a
/// string or a list of `{type: "text", text}` parts. A `null` content is an empty answer.
pub fn content_of(body: &Value) -> Option<String> {
    let msg = body.get("choices")?.get(0)?.get("message")?;
    match msg.get("content")? {
        Value::String(s) => Some(s.clone()),
        Value::Null => Some(String::new()),
        Value::Array(parts) => Some(
            parts
                .iter()
                .filter_map(|p| p.get("text").and_then(Value::as_str))
                .collect::<Vec<_>>()
                .join(""),
        ),
        _ => None,
    }
}

fn snippet(key: Option<&ApiKey>, body: &str) -> String {
    let s: String = body.chars().take(200).collect();
    match key {
        Some(k) => k.scrub(&s),
        None => s,
    }
}

#[cfg(not(target_arch = "wasm32"))]
mod native {
    use std::time::Duration;

    use super::*;

    /// One attempt's outcome: done, or an error and whether it may be retried (with a wait).
    enum Attempt {
        Done(String),
        Retry(ClientError, Option<u64>),
        Fail(ClientError),
    }

    fn jitter() -> f64 {
        use std::sync::atomic::{AtomicU64, Ordering};
        static STATE: AtomicU64 = AtomicU64::new(0x9E37_79B9_7F4A_7C15);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos() as u64);
        let mut x = STATE.fetch_add(nanos | 1, Ordering::Relaxed) ^ nanos;
        x ^= x >> 33;
        x = x.wrapping_mul(0xff51_afd7_ed55_8ccd);
        x ^= x >> 33;
        (x >> 11) as f64 / (1u64 << 53) as f64
    }

    fn attempt(
        agent: &ureq::Agent,
        endpoint: &EndpointConfig,
        key: Option<&ApiKey>,
        body: &[u8],
        n: u32,
    ) -> Attempt {
        let mut req = agent
            .post(&endpoint.url)
            .header("Content-Type", "application/json");
        if let Some(k) = key {
            req = req.header("Authorization", k.bearer());
        }
        let timed_out = || {
            Attempt::Retry(
                ClientError::Timeout {
                    timeout_ms: endpoint.timeout_ms,
                    attempts: n,
                },
                None,
            )
        };
        let mut resp = match req.send(body) {
            Ok(r) => r,
            Err(ureq::Error::Timeout(_)) => return timed_out(),
            Err(e) => {
                return Attempt::Retry(
                    ClientError::Connection {
                        message: snippet(key, &e.to_string()),
                        attempts: n,
                    },
                    None,
                )
            }
        };
        let status = resp.status().as_u16();
        let retry_after = resp
            .headers()
            .get("retry-after")
            .and_then(|v| v.to_str().ok())
            .and_then(parse_retry_after);
        let text = match resp.body_mut().read_to_string() {
            Ok(t) => t,
            Err(ureq::Error::Timeout(_)) => return timed_out(),
            Err(e) => {
                return Attempt::Retry(
                    ClientError::BadResponse {
                        message: format!("reading the body: {}", snippet(key, &e.to_string())),
                        attempts: n,
                    },
                    None,
                )
            }
        };
        match status {
            200..=299 => {}
            429 => return Attempt::Retry(ClientError::RateLimited { attempts: n }, retry_after),
            500..=599 => {
                return Attempt::Retry(
                    ClientError::Server {
                        status,
                        attempts: n,
                        body: snippet(key, &text),
                    },
                    retry_after,
                )
            }
            _ => {
                return Attempt::Fail(ClientError::Status {
                    status,
                    body: snippet(key, &text),
                })
            }
        }
        let parsed: Result<Value, _> = serde_json::from_str(&text);
        match parsed.ok().as_ref().and_then(content_of) {
            Some(content) => Attempt::Done(content),
            None => Attempt::Retry(
                ClientError::BadResponse {
                    message: format!("not a chat-completions response: {}", snippet(key, &text)),
                    attempts: n,
                },
                None,
            ),
        }
    }

    /// A reusable blocking client for one endpoint.
    pub struct MllmClient {
        endpoint: EndpointConfig,
        key: Option<ApiKey>,
        agent: ureq::Agent,
        pub backoff: Backoff,
    }

    impl std::fmt::Debug for MllmClient {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.debug_struct("MllmClient")
                .field("endpoint", &self.endpoint)
                .field("key", &self.key)
                .finish_non_exhaustive()
        }
    }

    impl MllmClient {
        pub fn new(endpoint: EndpointConfig, key: Option<ApiKey>) -> Self {
            let agent: ureq::Agent = ureq::Agent::config_builder()
                .timeout_global(Some(Duration::from_millis(endpoint.timeout_ms)))
                .http_status_as_error(false)
                .max_idle_connections_per_host(endpoint.concurrency.max(1) * 2)
                .build()
                .into();
            Self {
                endpoint,
                key,
                agent,
                backoff: Backoff::default(),
            }
        }

        pub fn endpoint(&self) -> &EndpointConfig {
            &self.endpoint
        }

        /// Sends `body`, retrying as the module docs say.
        pub fn complete(&self, body: &Value) -> Result<Completion, ClientError> {
            let bytes = body.to_string().into_bytes();
            let mut n = 0;
            loop {
                n += 1;
                match attempt(&self.agent, &self.endpoint, self.key.as_ref(), &bytes, n) {
                    Attempt::Done(content) => {
                        return Ok(Completion {
                            content,
                            attempts: n,
                        })
                    }
                    Attempt::Fail(e) => return Err(e),
                    Attempt::Retry(e, wait) => {
                        if n > self.endpoint.retries {
                            return Err(e);
                        }
                        let ms = wait.unwrap_or_else(|| self.backoff.delay_ms(n, jitter()));
                        std::thread::sleep(Duration::from_millis(ms));
                    }
                }
            }
        }
    }

    /// [`MllmClient::complete`] for a one-off call.
    pub fn complete_blocking(
        endpoint: &EndpointConfig,
        key: Option<&ApiKey>,
        body: &Value,
    ) -> Result<Completion, ClientError> {
        MllmClient::new(endpoint.clone(), key.cloned()).complete(body)
    }

    /// Runs the call on a thread and hands the result to `on_done` there (the app's UI thread is
    /// never blocked).
    pub fn complete_async(
        endpoint: EndpointConfig,
        key: Option<ApiKey>,
        body: Value,
        on_done: impl FnOnce(Result<Completion, ClientError>) + Send + 'static,
    ) {
        std::thread::spawn(move || on_done(complete_blocking(&endpoint, key.as_ref(), &body)));
    }
}

#[cfg(not(target_arch = "wasm32"))]
pub use native::{complete_async, complete_blocking, MllmClient};

/// The browser's call: one attempt through `fetch`, the result handed to `on_done`.
#[cfg(target_arch = "wasm32")]
pub fn complete_async(
    endpoint: EndpointConfig,
    key: Option<ApiKey>,
    body: Value,
    on_done: impl FnOnce(Result<Completion, ClientError>) + Send + 'static,
) {
    let mut req = ehttp::Request::post(&endpoint.url, body.to_string().into_bytes());
    req.headers.insert("Content-Type", "application/json");
    if let Some(k) = &key {
        req.headers.insert("Authorization", k.bearer());
    }
    req.timeout = Some(std::time::Duration::from_millis(endpoint.timeout_ms));
    ehttp::fetch(req, move |res| {
        let out = match res {
            Err(e) => Err(ClientError::Connection {
                message: snippet(key.as_ref(), &e),
                attempts: 1,
            }),
            Ok(r) => {
                let text = String::from_utf8_lossy(&r.bytes).into_owned();
                match r.status {
                    200..=299 => serde_json::from_str::<Value>(&text)
                        .ok()
                        .as_ref()
                        .and_then(content_of)
                        .map(|content| Completion {
                            content,
                            attempts: 1,
                        })
                        .ok_or(ClientError::BadResponse {
                            message: snippet(key.as_ref(), &text),
                            attempts: 1,
                        }),
                    429 => Err(ClientError::RateLimited { attempts: 1 }),
                    s @ 500..=599 => Err(ClientError::Server {
                        status: s,
                        attempts: 1,
                        body: snippet(key.as_ref(), &text),
                    }),
                    s => Err(ClientError::Status {
                        status: s,
                        body: snippet(key.as_ref(), &text),
                    }),
                }
            }
        };
        on_done(out);
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_grows_caps_and_jitters() {
        let b = Backoff {
            base_ms: 100,
            max_ms: 1000,
        };
        assert_eq!(b.delay_ms(1, 1.0), 100);
        assert_eq!(b.delay_ms(2, 1.0), 200);
        assert_eq!(b.delay_ms(3, 0.0), 200);
        assert_eq!(b.delay_ms(10, 1.0), 1000);
        assert_eq!(parse_retry_after("2"), Some(2000));
        assert_eq!(parse_retry_after("0.5"), Some(500));
        assert_eq!(parse_retry_after("9999"), Some(MAX_RETRY_AFTER_MS));
        assert_eq!(parse_retry_after("Wed, 21 Oct 2015 07:28:00 GMT"), None);
    }

    #[test]
    fn content_is_read_from_strings_parts_and_null() {
        let s = serde_json::json!({"choices": [{"message": {"content": "hi"}}]});
        assert_eq!(content_of(&s).as_deref(), Some("hi"));
        let p = serde_json::json!({"choices": [{"message": {"content": [{"type": "text", "text": "a"}, {"type": "text", "text": "b"}]}}]});
        assert_eq!(content_of(&p).as_deref(), Some("ab"));
        let n = serde_json::json!({"choices": [{"message": {"content": null}}]});
        assert_eq!(content_of(&n).as_deref(), Some(""));
        assert_eq!(content_of(&serde_json::json!({"error": "x"})), None);
    }
}
