//! A protocol-faithful chat-completions test server that answers from the episodes' ground truth.
//!
//! `POST /v1/chat/completions` takes the request [`super::request::build_request`] makes (any
//! OpenAI-compatible client's request of that shape works) and identifies the episode by the
//! SHA-256 of the image in its data URL and the instruction in its prompt. It answers the oracle
//! arrow (the mean of the tracked points at step 0 → at the last step, as
//! [`crate::visual_prompt::oracle_arrow`]) and the target box, as JSON content in the configured
//! coordinate convention, in a standard chat-completions response. Episodes without tracks are
//! answered with their recorded `visual_prompt`, or with nulls.
//!
//! Faults are injected on demand ([`FaultSpec`]): a reply slower than the client's timeout, 429
//! with `Retry-After`, 500, a dropped connection, a truncated body, malformed JSON content, the JSON
//! buried in prose, coordinates off the image, an empty answer. `GET /stats` returns the counts
//! ([`ServerStats`]), including how many answers repeated an episode already answered.
//!
//! Minimal HTTP/1.1 over `std::net`: one thread per connection, `Connection: close` on every reply.

use std::collections::{BTreeMap, HashMap};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::cache::sha256_hex;
use super::coords::CoordConvention;
use super::request::instruction_and_image;
use crate::format::{Dataset, EpisodeError};
use crate::rng::Rng;
use crate::visual_prompt::oracle_arrow;

/// The kinds of injected fault.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// Sleeps `slow_ms` before answering (past the client's timeout).
    Slow,
    /// 429 with `Retry-After`.
    RateLimit,
    /// 500.
    ServerError,
    /// Closes the connection without a reply.
    Drop,
    /// Sends the headers and half the body, then closes.
    Truncate,
    /// The content is broken JSON.
    Malformed,
    /// The JSON is buried in a paragraph of prose.
    Prose,
    /// Coordinates off the image.
    OffImage,
    /// An empty content string.
    Empty,
}

impl FaultKind {
    pub const ALL: [FaultKind; 9] = [
        FaultKind::Slow,
        FaultKind::RateLimit,
        FaultKind::ServerError,
        FaultKind::Drop,
        FaultKind::Truncate,
        FaultKind::Malformed,
        FaultKind::Prose,
        FaultKind::OffImage,
        FaultKind::Empty,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            FaultKind::Slow => "slow",
            FaultKind::RateLimit => "rate_limit",
            FaultKind::ServerError => "server_error",
            FaultKind::Drop => "drop",
            FaultKind::Truncate => "truncate",
            FaultKind::Malformed => "malformed",
            FaultKind::Prose => "prose",
            FaultKind::OffImage => "off_image",
            FaultKind::Empty => "empty",
        }
    }

    fn parse(s: &str) -> Option<Self> {
        match s {
            "429" => Some(FaultKind::RateLimit),
            "500" => Some(FaultKind::ServerError),
            _ => Self::ALL.into_iter().find(|k| k.as_str() == s),
        }
    }
}

/// One rule of a fault spec.
#[derive(Clone, Copy, Debug, PartialEq)]
enum FaultRule {
    /// Every request.
    Always(FaultKind),
    /// Each request with probability p.
    Chance(FaultKind, f64),
    /// The first n requests.
    First(FaultKind, u64),
    /// Each request with probability p, the kind drawn uniformly from all kinds.
    Rate(f64),
}

/// Which faults to inject: comma-separated rules, the first that fires wins.
///
/// - `KIND` — every request (`slow`, `rate_limit` or `429`, `server_error` or `500`, `drop`,
///   `truncate`, `malformed`, `prose`, `off_image`, `empty`);
/// - `KIND:P` — each request with probability P;
/// - `KIND*N` — the first N requests;
/// - `rate:P` — each request with probability P, of a kind drawn uniformly;
/// - `seed:N` (the fault draws; default 0), `slow_ms:N` (default 5000), `retry_after:S` (the
///   `Retry-After` of 429s, seconds, default 1).
///
/// Example: `rate:0.2,seed:7` or `429*2` or `slow:0.05,500:0.05`.
#[derive(Clone, Debug, PartialEq)]
pub struct FaultSpec {
    rules: Vec<FaultRule>,
    pub seed: u64,
    pub slow_ms: u64,
    pub retry_after_s: f64,
}

impl Default for FaultSpec {
    fn default() -> Self {
        Self {
            rules: Vec::new(),
            seed: 0,
            slow_ms: 5000,
            retry_after_s: 1.0,
        }
    }
}

impl std::str::FromStr for FaultSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let mut spec = FaultSpec::default();
        let bad = |item: &str| format!("bad fault rule {item:?} (see `lilac mllm-serve --help`)");
        for item in s.split(',').map(str::trim).filter(|i| !i.is_empty()) {
            if let Some((k, v)) = item.split_once(':') {
                match k {
                    "seed" => spec.seed = v.parse().map_err(|_| bad(item))?,
                    "slow_ms" => spec.slow_ms = v.parse().map_err(|_| bad(item))?,
                    "retry_after" => spec.retry_after_s = v.parse().map_err(|_| bad(item))?,
                    "rate" => {
                        let p: f64 = v.parse().map_err(|_| bad(item))?;
                        if !(0.0..=1.0).contains(&p) {
                            return Err(bad(item));
                        }
                        spec.rules.push(FaultRule::Rate(p));
                    }
                    kind => {
                        let kind = FaultKind::parse(kind).ok_or_else(|| bad(item))?;
                        let p: f64 = v.parse().map_err(|_| bad(item))?;
                        if !(0.0..=1.0).contains(&p) {
                            return Err(bad(item));
                        }
                        spec.rules.push(FaultRule::Chance(kind, p));
                    }
                }
            } else if let Some((k, n)) = item.split_once('*') {
                let kind = FaultKind::parse(k).ok_or_else(|| bad(item))?;
                spec.rules
                    .push(FaultRule::First(kind, n.parse().map_err(|_| bad(item))?));
            } else {
                spec.rules.push(FaultRule::Always(
                    FaultKind::parse(item).ok_or_else(|| bad(item))?,
                ));
            }
        }
        Ok(spec)
    }
}

/// Server settings.
#[derive(Clone, Debug, Default)]
pub struct ServerOptions {
    /// Added to every answer, milliseconds.
    pub latency_ms: u64,
    pub faults: FaultSpec,
    /// The convention of the answers' coordinates.
    pub coords: CoordConvention,
}

/// What the server counted.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ServerStats {
    /// Every HTTP request (including `/stats`).
    pub requests: u64,
    /// Chat-completions requests.
    pub completions: u64,
    /// 200 replies carrying an episode's answer (faulty content included).
    pub answered: u64,
    /// Answers for an episode that had already been answered once.
    pub repeated_answers: u64,
    /// Distinct episodes answered.
    pub distinct_answered: u64,
    /// Requests whose image and instruction match no episode (answered 404).
    pub unknown: u64,
    /// Requests that were not valid JSON of the expected shape (answered 400).
    pub bad_requests: u64,
    /// Injected faults by kind.
    pub faults: BTreeMap<String, u64>,
}

#[derive(Clone, Copy, Debug)]
struct Truth {
    arrow: Option<([f64; 2], [f64; 2])>,
    bbox: Option<[f64; 4]>,
    width: u32,
    height: u32,
}

struct Shared {
    episodes: HashMap<(String, String), Truth>,
    options: ServerOptions,
    state: Mutex<State>,
    stop: AtomicBool,
}

struct State {
    stats: ServerStats,
    rng: Rng,
    first_counts: HashMap<usize, u64>,
    answered_per_episode: HashMap<(String, String), u64>,
}

/// Why the server cannot start.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    #[error(transparent)]
    Episode(#[from] EpisodeError),
    #[error("{path}: cannot read: {source}")]
    Image {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        addr: String,
        #[source]
        source: std::io::Error,
    },
}

/// A running test server; stops when dropped.
pub struct TestServer {
    addr: SocketAddr,
    shared: Arc<Shared>,
    accept: Option<std::thread::JoinHandle<()>>,
}

fn load_truth(data: &Path) -> Result<HashMap<(String, String), Truth>, ServerError> {
    let dataset = Dataset::open(data)?;
    let mut out = HashMap::new();
    for id in dataset.all_ids() {
        let ep = dataset.read_episode(&id)?;
        let img_path = dataset.episode_dir(&id).join(&ep.image);
        let bytes = std::fs::read(&img_path).map_err(|source| ServerError::Image {
            path: img_path.display().to_string(),
            source,
        })?;
        let arrow = oracle_arrow(&ep.tracks)
            .or_else(|| ep.mllm_arrow())
            .map(|a| (a.start, a.end));
        let bbox = ep.target_bbox.or(ep.mllm_bbox).or_else(|| {
            let first = ep.tracks.first()?;
            let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
            for p in first {
                x0 = x0.min(p[0]);
                y0 = y0.min(p[1]);
                x1 = x1.max(p[0]);
                y1 = y1.max(p[1]);
            }
            (x1 > x0 && y1 > y0).then_some([x0, y0, x1, y1])
        });
        out.insert(
            (sha256_hex(&bytes), ep.instruction.replace('"', "'")),
            Truth {
                arrow,
                bbox,
                width: ep.camera.width,
                height: ep.camera.height,
            },
        );
    }
    Ok(out)
}

impl TestServer {
    /// Loads the set's ground truth and listens on `addr` (`127.0.0.1:0` for an OS-assigned port).
    pub fn start(data: &Path, addr: &str, options: ServerOptions) -> Result<Self, ServerError> {
        let episodes = load_truth(data)?;
        let listener = TcpListener::bind(addr).map_err(|source| ServerError::Bind {
            addr: addr.to_string(),
            source,
        })?;
        let local = listener.local_addr().map_err(|source| ServerError::Bind {
            addr: addr.to_string(),
            source,
        })?;
        let seed = options.faults.seed;
        let shared = Arc::new(Shared {
            episodes,
            options,
            state: Mutex::new(State {
                stats: ServerStats::default(),
                rng: Rng::new(seed),
                first_counts: HashMap::new(),
                answered_per_episode: HashMap::new(),
            }),
            stop: AtomicBool::new(false),
        });
        let s = shared.clone();
        let accept = std::thread::spawn(move || {
            for stream in listener.incoming() {
                if s.stop.load(Ordering::SeqCst) {
                    break;
                }
                let Ok(stream) = stream else { continue };
                let s = s.clone();
                std::thread::spawn(move || {
                    let _ = handle(&s, stream);
                });
            }
        });
        Ok(Self {
            addr: local,
            shared,
            accept: Some(accept),
        })
    }

    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The chat-completions URL.
    pub fn url(&self) -> String {
        format!("http://{}/v1/chat/completions", self.addr)
    }

    /// Number of episodes it knows.
    pub fn episodes(&self) -> usize {
        self.shared.episodes.len()
    }

    /// The counts so far.
    pub fn stats(&self) -> ServerStats {
        self.shared
            .state
            .lock()
            .map(|s| s.stats.clone())
            .unwrap_or_default()
    }

    /// Serves until the process ends.
    pub fn wait(mut self) {
        if let Some(h) = self.accept.take() {
            let _ = h.join();
        }
    }
}

impl Drop for TestServer {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        // Wake the accept loop.
        let _ = TcpStream::connect_timeout(&self.addr, Duration::from_millis(200));
        if let Some(h) = self.accept.take() {
            let _ = h.join();
        }
    }
}

struct HttpRequest {
    method: String,
    path: String,
    body: Vec<u8>,
}

fn read_request(stream: &TcpStream) -> std::io::Result<HttpRequest> {
    let mut reader = BufReader::new(stream);
    let mut line = String::new();
    reader.read_line(&mut line)?;
    let mut parts = line.split_whitespace();
    let method = parts.next().unwrap_or("").to_string();
    let path = parts.next().unwrap_or("").to_string();
    let mut content_length = 0usize;
    loop {
        let mut h = String::new();
        if reader.read_line(&mut h)? == 0 || h == "\r\n" || h == "\n" {
            break;
        }
        if let Some((k, v)) = h.split_once(':') {
            if k.trim().eq_ignore_ascii_case("content-length") {
                content_length = v.trim().parse().unwrap_or(0);
            }
        }
    }
    let mut body = vec![0; content_length.min(64 << 20)];
    reader.read_exact(&mut body)?;
    Ok(HttpRequest { method, path, body })
}

fn respond(
    mut stream: &TcpStream,
    status: u16,
    reason: &str,
    extra: &[(&str, String)],
    body: &[u8],
) -> std::io::Result<()> {
    let mut head = format!(
        "HTTP/1.1 {status} {reason}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n",
        body.len()
    );
    for (k, v) in extra {
        head.push_str(&format!("{k}: {v}\r\n"));
    }
    head.push_str("\r\n");
    stream.write_all(head.as_bytes())?;
    stream.write_all(body)?;
    stream.flush()
}

fn completion_body(model: &str, content: &str) -> Vec<u8> {
    json!({
        "id": "chatcmpl-lilac-test",
        "object": "chat.completion",
        "created": 0,
        "model": model,
        "choices": [{
            "index": 0,
            "message": {"role": "assistant", "content": content},
            "finish_reason": "stop"
        }],
        "usage": {"prompt_tokens": 0, "completion_tokens": 0, "total_tokens": 0}
    })
    .to_string()
    .into_bytes()
}

fn pick_fault(state: &mut State, rules: &[FaultRule]) -> Option<FaultKind> {
    for (i, rule) in rules.iter().enumerate() {
        match *rule {
            FaultRule::Always(k) => return Some(k),
            FaultRule::Chance(k, p) => {
                if state.rng.chance(p) {
                    return Some(k);
                }
            }
            FaultRule::First(k, n) => {
                let c = state.first_counts.entry(i).or_insert(0);
                if *c < n {
                    *c += 1;
                    return Some(k);
                }
            }
            FaultRule::Rate(p) => {
                if state.rng.chance(p) {
                    let k = FaultKind::ALL[state.rng.below(FaultKind::ALL.len())];
                    return Some(k);
                }
            }
        }
    }
    None
}

fn answer_content(truth: &Truth, coords: CoordConvention, fault: Option<FaultKind>) -> String {
    let (w, h) = (truth.width, truth.height);
    let fmt_pt = |p: [f64; 2]| {
        let q = coords.point_from_px(p, w, h);
        json!([round3(q[0]), round3(q[1])])
    };
    let bbox = truth
        .bbox
        .map(|b| coords.bbox_from_px(b, w, h).map(round3))
        .map_or(Value::Null, |b| json!(b));
    let (start, end) = match (fault, truth.arrow) {
        (Some(FaultKind::OffImage), Some((s, _))) => (
            fmt_pt(s),
            fmt_pt([w as f64 * 1.5 + 10.0, -(h as f64) * 0.5 - 10.0]),
        ),
        (_, Some((s, e))) => (fmt_pt(s), fmt_pt(e)),
        (_, None) => (Value::Null, Value::Null),
    };
    let obj = json!({"start": start, "end": end, "bbox": bbox}).to_string();
    match fault {
        Some(FaultKind::Malformed) => {
            // Cut in the middle and unbalanced: no parser can recover the arrow.
            let cut: String = obj.chars().take(obj.len() / 3).collect();
            format!("{}, \"end\": [", cut.trim_end_matches(['[', ',']))
        }
        Some(FaultKind::Prose) => format!(
            "Sure! Looking at the image, the object to move is the one named in the instruction. \
             I would draw the arrow like this: {obj}. The arrow starts on the object and ends at \
             the goal. Let me know if you need anything else."
        ),
        Some(FaultKind::Empty) => String::new(),
        _ => obj,
    }
}

fn round3(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

fn handle(shared: &Shared, stream: TcpStream) -> std::io::Result<()> {
    stream.set_read_timeout(Some(Duration::from_secs(30)))?;
    let req = read_request(&stream)?;
    let bump = |f: &dyn Fn(&mut State)| {
        if let Ok(mut s) = shared.state.lock() {
            f(&mut s);
        }
    };
    bump(&|s| s.stats.requests += 1);
    if req.method == "GET" && req.path.starts_with("/stats") {
        let stats = shared
            .state
            .lock()
            .map(|s| s.stats.clone())
            .unwrap_or_default();
        let body = serde_json::to_vec(&stats).unwrap_or_default();
        return respond(&stream, 200, "OK", &[], &body);
    }
    if req.method != "POST" || !req.path.ends_with("/chat/completions") {
        return respond(&stream, 404, "Not Found", &[], br#"{"error":"not found"}"#);
    }
    bump(&|s| s.stats.completions += 1);
    let body: Option<Value> = serde_json::from_slice(&req.body).ok();
    let model = body
        .as_ref()
        .and_then(|b| b.get("model"))
        .and_then(Value::as_str)
        .unwrap_or("test")
        .to_string();
    let Some((instruction, image)) = body.as_ref().and_then(instruction_and_image) else {
        bump(&|s| s.stats.bad_requests += 1);
        return respond(
            &stream,
            400,
            "Bad Request",
            &[],
            br#"{"error":{"message":"expected a chat-completions request with an image and an instruction"}}"#,
        );
    };
    let key = (sha256_hex(&image), instruction);
    let Some(truth) = shared.episodes.get(&key).copied() else {
        bump(&|s| s.stats.unknown += 1);
        return respond(
            &stream,
            404,
            "Not Found",
            &[],
            br#"{"error":{"message":"no episode has this image and instruction"}}"#,
        );
    };
    let fault = shared.state.lock().ok().and_then(|mut s| {
        let f = pick_fault(&mut s, &shared.options.faults.rules);
        if let Some(k) = f {
            *s.stats.faults.entry(k.as_str().to_string()).or_insert(0) += 1;
        }
        f
    });
    if shared.options.latency_ms > 0 {
        std::thread::sleep(Duration::from_millis(shared.options.latency_ms));
    }
    match fault {
        Some(FaultKind::Slow) => {
            std::thread::sleep(Duration::from_millis(shared.options.faults.slow_ms));
        }
        Some(FaultKind::RateLimit) => {
            return respond(
                &stream,
                429,
                "Too Many Requests",
                &[(
                    "Retry-After",
                    shared.options.faults.retry_after_s.to_string(),
                )],
                br#"{"error":{"message":"rate limit reached","type":"requests"}}"#,
            );
        }
        Some(FaultKind::ServerError) => {
            return respond(
                &stream,
                500,
                "Internal Server Error",
                &[],
                br#"{"error":{"message":"the server had an error"}}"#,
            );
        }
        Some(FaultKind::Drop) => {
            let _ = stream.shutdown(std::net::Shutdown::Both);
            return Ok(());
        }
        _ => {}
    }
    let content = answer_content(&truth, shared.options.coords, fault);
    let reply = completion_body(&model, &content);
    if fault == Some(FaultKind::Truncate) {
        let head = format!(
            "HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
            reply.len()
        );
        let mut w = &stream;
        w.write_all(head.as_bytes())?;
        w.write_all(&reply[..reply.len() / 2])?;
        w.flush()?;
        let _ = stream.shutdown(std::net::Shutdown::Both);
        return Ok(());
    }
    // A slow reply usually lands after the client gave up: it is a fault, not an answer.
    if fault == Some(FaultKind::Slow) {
        return respond(&stream, 200, "OK", &[], &reply);
    }
    // Counted before the reply goes out, so that a client which has its answer always sees it
    // in the stats; taken back if the reply cannot be written.
    let count = |s: &mut State, up: bool| {
        let n = s.answered_per_episode.entry(key.clone()).or_insert(0);
        if up {
            s.stats.answered += 1;
            *n += 1;
            if *n > 1 {
                s.stats.repeated_answers += 1;
            } else {
                s.stats.distinct_answered += 1;
            }
        } else {
            s.stats.answered -= 1;
            if *n > 1 {
                s.stats.repeated_answers -= 1;
            } else {
                s.stats.distinct_answered -= 1;
            }
            *n -= 1;
        }
    };
    if let Ok(mut s) = shared.state.lock() {
        count(&mut s, true);
    }
    if let Err(e) = respond(&stream, 200, "OK", &[], &reply) {
        if let Ok(mut s) = shared.state.lock() {
            count(&mut s, false);
        }
        return Err(e);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_specs_parse() {
        let s: FaultSpec = "rate:0.2,seed:7,429*2,slow:0.5,slow_ms:300,retry_after:0.1"
            .parse()
            .unwrap();
        assert_eq!(s.seed, 7);
        assert_eq!(s.slow_ms, 300);
        assert_eq!(s.retry_after_s, 0.1);
        assert_eq!(
            s.rules,
            vec![
                FaultRule::Rate(0.2),
                FaultRule::First(FaultKind::RateLimit, 2),
                FaultRule::Chance(FaultKind::Slow, 0.5)
            ]
        );
        assert!("nonsense".parse::<FaultSpec>().is_err());
        assert!("rate:2".parse::<FaultSpec>().is_err());
        assert_eq!(
            "prose".parse::<FaultSpec>().unwrap().rules,
            vec![FaultRule::Always(FaultKind::Prose)]
        );
    }
}
