//! The HTTP transport: one chat-completions call with timeouts and retries.
//!
//! Natively the call is blocking (`ureq`, rustls): each attempt has the endpoint's `timeout_ms` as
//! its whole-request deadline. A 429, a 5xx, a timeout, a refused or dropped connection, a
//! truncated body or a body that is not a chat-completions JSON is retried up to `retries` times,
//! after `Retry-After` when the server sent one (capped at [`MAX_RETRY_AFTER_MS`]), else after an
//! exponential backoff `base · 2^attempt` (capped) with jitter (×0.5–1.0, so clients that failed
//! together do not retry together). Other statuses (400, 401, 404…) are not retried.
//!
//! In the browser [`complete_async`] uses `ehttp` (the fetch API) with a callback and retries the
//! same way, waiting with the page's `setTimeout` instead of a sleeping thread; natively it runs
//! [`complete_blocking`] on a thread. Both read a reply through [`classify_reply`], so a status or
//! body is judged the same way on both.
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

/// One attempt's outcome: done, or an error and whether it may be retried (with the server's
/// `Retry-After` wait, when it sent one).
#[derive(Clone, Debug, PartialEq)]
pub enum Attempt {
    Done(String),
    Retry(ClientError, Option<u64>),
    Fail(ClientError),
}

/// Judges a reply that arrived whole: its status, `Retry-After` (ms) and body text, for attempt `n`.
pub fn classify_reply(
    status: u16,
    retry_after_ms: Option<u64>,
    text: &str,
    key: Option<&ApiKey>,
    n: u32,
) -> Attempt {
    match status {
        200..=299 => {}
        429 => return Attempt::Retry(ClientError::RateLimited { attempts: n }, retry_after_ms),
        500..=599 => {
            return Attempt::Retry(
                ClientError::Server {
                    status,
                    attempts: n,
                    body: snippet(key, text),
                },
                retry_after_ms,
            )
        }
        _ => {
            return Attempt::Fail(ClientError::Status {
                status,
                body: snippet(key, text),
            })
        }
    }
    let parsed: Result<Value, _> = serde_json::from_str(text);
    match parsed.ok().as_ref().and_then(content_of) {
        Some(content) => Attempt::Done(content),
        None => Attempt::Retry(
            ClientError::BadResponse {
                message: format!("not a chat-completions response: {}", snippet(key, text)),
                attempts: n,
            },
            None,
        ),
    }
}

/// What to do after attempt `n` failed with a retryable error: wait this many ms and try again,
/// or give up (`None`) once `retries` retries are spent. `u` ∈ [0, 1) is the jitter.
pub fn retry_wait_ms(
    backoff: &Backoff,
    retries: u32,
    n: u32,
    retry_after_ms: Option<u64>,
    u: f64,
) -> Option<u64> {
    (n <= retries).then(|| retry_after_ms.unwrap_or_else(|| backoff.delay_ms(n, u)))
}

#[cfg(not(target_arch = "wasm32"))]
mod native {
    use std::time::Duration;

    use super::*;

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
        classify_reply(status, retry_after, &text, key, n)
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
                        let Some(ms) =
                            retry_wait_ms(&self.backoff, self.endpoint.retries, n, wait, jitter())
                        else {
                            return Err(e);
                        };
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

/// The browser's call: attempts through `fetch`, retried as natively (backoff with jitter,
/// `Retry-After` when the server exposes it to the page), the waits scheduled with `setTimeout`;
/// the result is handed to `on_done`.
#[cfg(target_arch = "wasm32")]
pub fn complete_async(
    endpoint: EndpointConfig,
    key: Option<ApiKey>,
    body: Value,
    on_done: impl FnOnce(Result<Completion, ClientError>) + Send + 'static,
) {
    web::attempt(
        std::sync::Arc::new(web::Call {
            body: body.to_string().into_bytes(),
            endpoint,
            key,
            on_done: std::sync::Mutex::new(Some(Box::new(on_done))),
        }),
        1,
    );
}

#[cfg(target_arch = "wasm32")]
mod web {
    use std::sync::{Arc, Mutex};

    use wasm_bindgen::JsCast;

    use super::*;

    type OnDone = Box<dyn FnOnce(Result<Completion, ClientError>) + Send>;

    /// One call and its retries.
    pub struct Call {
        pub body: Vec<u8>,
        pub endpoint: EndpointConfig,
        pub key: Option<ApiKey>,
        pub on_done: Mutex<Option<OnDone>>,
    }

    impl Call {
        fn finish(&self, out: Result<Completion, ClientError>) {
            let f = self.on_done.lock().ok().and_then(|mut f| f.take());
            if let Some(f) = f {
                f(out);
            }
        }
    }

    /// Runs `f` after `ms` milliseconds on the page's (or worker's) `setTimeout`; `false` when
    /// there is no timer to use.
    fn set_timeout(ms: u64, f: impl FnOnce() + 'static) -> bool {
        let cb = wasm_bindgen::closure::Closure::once_into_js(f);
        let global = js_sys::global();
        let Ok(set) = js_sys::Reflect::get(&global, &"setTimeout".into()) else {
            return false;
        };
        let Some(set) = set.dyn_ref::<js_sys::Function>() else {
            return false;
        };
        set.call2(&global, &cb, &(ms as f64).into()).is_ok()
    }

    pub fn attempt(call: Arc<Call>, n: u32) {
        let mut req = ehttp::Request::post(&call.endpoint.url, call.body.clone());
        req.headers.insert("Content-Type", "application/json");
        if let Some(k) = &call.key {
            req.headers.insert("Authorization", k.bearer());
        }
        req.timeout = Some(std::time::Duration::from_millis(call.endpoint.timeout_ms));
        let c = call.clone();
        ehttp::fetch(req, move |res| {
            let key = c.key.as_ref();
            let outcome = match res {
                // The fetch API reports timeouts, refused and dropped connections alike.
                Err(e) => Attempt::Retry(
                    ClientError::Connection {
                        message: snippet(key, &e),
                        attempts: n,
                    },
                    None,
                ),
                Ok(r) => {
                    let retry_after = r.headers.get("retry-after").and_then(parse_retry_after);
                    let text = String::from_utf8_lossy(&r.bytes).into_owned();
                    classify_reply(r.status, retry_after, &text, key, n)
                }
            };
            match outcome {
                Attempt::Done(content) => c.finish(Ok(Completion {
                    content,
                    attempts: n,
                })),
                Attempt::Fail(e) => c.finish(Err(e)),
                Attempt::Retry(e, wait) => {
                    let u = js_sys::Math::random();
                    match retry_wait_ms(&Backoff::default(), c.endpoint.retries, n, wait, u) {
                        None => c.finish(Err(e)),
                        Some(ms) => {
                            let again = c.clone();
                            if !set_timeout(ms, move || attempt(again, n + 1)) {
                                c.finish(Err(e));
                            }
                        }
                    }
                }
            }
        });
    }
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
    fn replies_are_judged_once_for_both_transports() {
        let ok = r#"{"choices": [{"message": {"content": "{\"start\": [1, 2]}"}}]}"#;
        assert_eq!(
            classify_reply(200, None, ok, None, 1),
            Attempt::Done("{\"start\": [1, 2]}".into())
        );
        assert_eq!(
            classify_reply(429, Some(1500), "", None, 2),
            Attempt::Retry(ClientError::RateLimited { attempts: 2 }, Some(1500))
        );
        assert!(matches!(
            classify_reply(503, None, "busy", None, 1),
            Attempt::Retry(ClientError::Server { status: 503, .. }, None)
        ));
        assert!(matches!(
            classify_reply(401, None, "no", None, 1),
            Attempt::Fail(ClientError::Status { status: 401, .. })
        ));
        assert!(matches!(
            classify_reply(200, None, "{\"choices\": [", None, 1),
            Attempt::Retry(ClientError::BadResponse { .. }, None)
        ));
        // The key is scrubbed from quoted bodies.
        let key = ApiKey::new("sk-secret-123");
        let Attempt::Fail(e) = classify_reply(400, None, "bad key sk-secret-123", Some(&key), 1)
        else {
            panic!("a 400 is not retried");
        };
        assert!(!e.to_string().contains("sk-secret-123"), "{e}");
    }

    #[test]
    fn retries_wait_for_retry_after_else_back_off_and_stop_when_spent() {
        let b = Backoff {
            base_ms: 100,
            max_ms: 1000,
        };
        assert_eq!(retry_wait_ms(&b, 2, 1, Some(700), 0.0), Some(700));
        assert_eq!(retry_wait_ms(&b, 2, 1, None, 1.0), Some(100));
        assert_eq!(retry_wait_ms(&b, 2, 2, None, 1.0), Some(200));
        assert_eq!(retry_wait_ms(&b, 2, 3, None, 1.0), None);
        assert_eq!(retry_wait_ms(&b, 0, 1, Some(5), 0.5), None);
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
