//! "Ask MLLM" on the episode on screen: the visual prompt asked again, from an OpenAI-compatible
//! endpoint or from the offline proposer, without ever blocking the UI.
//!
//! The same loop as `lilac prompt` ([`lilac_core::mllm`]), one episode at a time:
//! 1. [`StudioApp::ask_mllm`] builds the chat-completions request from the episode's image file (or
//!    the decoded image re-encoded as PNG when there is no file, as for the bundled scenes) and its
//!    instruction, and sends it off the UI thread: a thread natively (with the client's retries),
//!    the browser's `fetch` on the web. The offline proposer needs no request: it reads the no-arrow
//!    flow the app has already predicted ([`lilac_core::mllm::offline::answer_from_prediction`]).
//! 2. [`StudioApp::poll_ask`] (every frame) collects the answer, parses and checks it in the
//!    endpoint's coordinate convention, and turns it into a [`Change::Asked`]: the answer's arrow
//!    becomes the MLLM arrow and, as one undoable edit, the edited arrow; its box gives a loose frame
//!    its query points; its automatic pre-label (`no_visual_prompt`, `invalid`) waits for a person
//!    to confirm it. Recording the change regenerates the MLLM and edited flows.
//! 3. When those flows arrive, the time from the click to the regenerated flow is shown.
//!
//! Answers are cached under the same key as `lilac prompt`'s
//! ([`lilac_core::mllm::cache::cache_key`]: image bytes, instruction, model, prompt id,
//! parameters): natively in the on-disk cache of `lilac.toml`'s `cache_dir` (default
//! `.lilac-cache/mllm`), shared with the CLI; in the browser in memory for the tab's lifetime.
//! Asking again the same question of the same model costs no request.
//!
//! The endpoint is persisted with the app's state; the API key never is: it is typed in (kept in
//! memory only) or, natively, read from the environment variable the endpoint names.

use std::collections::HashMap;
use std::sync::mpsc;

use lilac_core::mllm::client::ClientError;
use lilac_core::mllm::{check_answer, parse_answer, CoordConvention, EndpointConfig, PROMPT_ID};
use lilac_core::session::AskedPrompt;
use lilac_core::visual_prompt::PromptErrorLabel;
use serde::{Deserialize, Serialize};
use web_time::Instant;

use super::StudioApp;
use crate::flow_worker::FlowSlot;
use crate::sessions::Change;

/// Which proposer "Ask MLLM" asks (persisted with the app's state; never the key).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AskSettings {
    /// Ask the endpoint below; otherwise the offline proposer on the bundled flow model.
    pub use_endpoint: bool,
    pub endpoint: EndpointConfig,
    /// Answer from the cache when the same question was asked before (off: always ask again).
    pub use_cache: bool,
}

impl Default for AskSettings {
    fn default() -> Self {
        Self {
            use_endpoint: false,
            endpoint: EndpointConfig {
                retries: 2,
                ..EndpointConfig::new("http://127.0.0.1:8000/v1/chat/completions", "gpt-4o")
            },
            use_cache: true,
        }
    }
}

impl AskSettings {
    /// What is asked, for the button's tooltip and the session's `source`.
    pub fn source(&self) -> String {
        if self.use_endpoint {
            lilac_core::mllm::source_label(&self.endpoint.model, PROMPT_ID)
        } else {
            lilac_core::mllm::source_label(lilac_core::mllm::offline::OFFLINE_MODEL, PROMPT_ID)
        }
    }
}

/// Where the last ask stands.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum AskStatus {
    #[default]
    Idle,
    /// Waiting for the answer (the spinner).
    Waiting,
    /// The answer is in; the flows are being regenerated.
    Answered { message: String, answer_ms: f64 },
    /// The answer is in and the flows regenerated from it.
    Done {
        message: String,
        answer_ms: f64,
        flow_ms: f64,
    },
    /// Shown inline under the button.
    Failed(String),
}

/// A remote answer's text and whether it came from a cache.
#[derive(Clone, Debug, PartialEq)]
struct RemoteAnswer {
    content: String,
    from_cache: bool,
}

enum PendingKind {
    /// The answer to come, and its cache key (so the browser's memory cache can keep it).
    Remote(mpsc::Receiver<Result<RemoteAnswer, ClientError>>, String),
    /// Waits for the no-arrow flow of the episode.
    Offline,
}

struct Pending {
    episode_id: String,
    started: Instant,
    source: String,
    coords: CoordConvention,
    kind: PendingKind,
}

/// The "Ask MLLM" state that is not persisted.
#[derive(Default)]
pub struct Ask {
    /// The API key as typed (memory only; never saved, never logged).
    pub api_key: String,
    /// The settings window is open.
    pub show_settings: bool,
    /// Named endpoints of `lilac.toml` in the working directory (natively), or why it did not load.
    pub named: Vec<(String, EndpointConfig)>,
    pub config_error: Option<String>,
    pub status: AskStatus,
    /// The pre-label of the last answer, until a person confirms or dismisses it.
    pub pre_label: Option<PromptErrorLabel>,
    pending: Option<Pending>,
    /// The on-disk answer cache natively (set from `lilac.toml` at start; `None`: no disk cache).
    pub cache_dir: Option<std::path::PathBuf>,
    /// Answers of this run by cache key (the browser's only cache; natively a shortcut past the disk).
    memory: HashMap<String, String>,
    /// The click's time and the flow generation asked after the answer, until that flow arrives.
    flow_wait: Option<(Instant, u64, f64, String)>,
}

impl Ask {
    /// Reads `lilac.toml` from the working directory natively (nothing on the web): the named
    /// endpoints and the answer cache's folder.
    pub fn load_named_endpoints(&mut self) {
        #[cfg(not(target_arch = "wasm32"))]
        {
            use lilac_core::mllm::MllmConfig;
            match MllmConfig::load(std::path::Path::new("lilac.toml")) {
                Ok(cfg) => {
                    let dir = cfg
                        .cache_dir
                        .as_deref()
                        .unwrap_or(MllmConfig::DEFAULT_CACHE_DIR);
                    self.cache_dir = Some(std::path::PathBuf::from(dir));
                    self.named = cfg.endpoints.into_iter().collect();
                }
                Err(e) => self.config_error = Some(e.to_string()),
            }
        }
    }

    pub fn is_waiting(&self) -> bool {
        self.pending.is_some()
    }

    /// Seconds since the click while waiting.
    pub fn waiting_s(&self) -> Option<f64> {
        self.pending
            .as_ref()
            .map(|p| p.started.elapsed().as_secs_f64())
    }

    /// Forgets the request in flight (its answer, if it comes, is dropped).
    pub fn cancel(&mut self) {
        if self.pending.take().is_some() {
            self.status = AskStatus::Failed("cancelled".into());
        }
    }
}

/// The request's image bytes: the episode's own file when it can be read (so a cache or a test
/// server recognises it), else the decoded image as PNG.
#[cfg(not(target_arch = "wasm32"))]
fn image_bytes(file: Option<std::path::PathBuf>, rgb: &lilac_core::scene::RgbImage) -> Vec<u8> {
    file.and_then(|p| lilac_core::limits::read_capped(&p, lilac_core::limits::MAX_FILE_BYTES).ok())
        .filter(|b| !b.is_empty())
        .or_else(|| lilac_core::mllm::request::encode_png(rgb).ok())
        .unwrap_or_default()
}

impl StudioApp {
    /// Asks the configured proposer for the current episode's arrow (no-op while an ask is in flight).
    pub fn ask_mllm(&mut self, ctx: &egui::Context) {
        if self.ask.pending.is_some() {
            return;
        }
        let Some(cur) = &self.current else {
            return;
        };
        let settings = self.state.ask.clone();
        let episode_id = cur.loaded.episode.id.clone();
        self.ask.pre_label = None;
        self.ask.flow_wait = None;
        if !settings.use_endpoint {
            if cur.query_points.is_empty() {
                // The offline proposer turns the no-arrow flow of the query points into an arrow;
                // a loose frame with no tracks, box or arrow gets its box (and points) from depth.
                let proposal = match &cur.depth {
                    Some(depth) => {
                        lilac_core::scene::objects::propose_object(depth, &cur.loaded.scene.camera)
                            .map_err(|e| e.to_string())
                    }
                    None => Err("the frame has no depth".to_string()),
                };
                match proposal {
                    Ok(p) => {
                        let Some(cur) = self.current.as_mut() else {
                            return;
                        };
                        cur.loaded.episode.target_bbox = Some(p.bbox);
                        cur.editor.bbox = Some(p.bbox);
                        let size = [cur.rgb.width(), cur.rgb.height()];
                        // Points on the object's valid depth; the box's grid if that fails.
                        cur.query_points = lilac_core::query_points::resample_in_box(
                            p.bbox,
                            32,
                            size,
                            cur.depth.as_deref(),
                        )
                        .unwrap_or_else(|_| {
                            lilac_core::flow::default_query_points(&cur.loaded.episode, 32)
                        });
                    }
                    Err(why) => {
                        self.ask.status = AskStatus::Failed(format!(
                            "the offline proposer found no object to move ({why}): draw an \
                             arrow, or ask an MLLM endpoint (Settings...)"
                        ));
                        return;
                    }
                }
            }
            self.ask.pending = Some(Pending {
                episode_id,
                started: Instant::now(),
                source: settings.source(),
                coords: CoordConvention::Pixels,
                kind: PendingKind::Offline,
            });
            self.ask.status = AskStatus::Waiting;
            if !self.flow.results.contains_key(&FlowSlot::NoArrow) {
                self.request_flow(&[FlowSlot::NoArrow]);
            }
            return;
        }
        let endpoint = settings.endpoint.clone();
        if let Err(e) = endpoint.check("app") {
            self.ask.status = AskStatus::Failed(e.to_string());
            return;
        }
        let key = if !self.ask.api_key.trim().is_empty() {
            Some(lilac_core::mllm::ApiKey::new(self.ask.api_key.trim()))
        } else {
            #[cfg(not(target_arch = "wasm32"))]
            match endpoint.api_key_from_env("app") {
                Ok(k) => k,
                Err(e) => {
                    self.ask.status = AskStatus::Failed(e.to_string());
                    return;
                }
            }
            #[cfg(target_arch = "wasm32")]
            None
        };
        let (tx, rx) = mpsc::channel();
        let instruction = cur.instruction.clone();
        let (w, h) = (cur.rgb.width(), cur.rgb.height());
        let repaint = ctx.clone();
        // Natively the request's image is the episode's file (so the CLI's cache and the test server
        // recognise it); on the web the decoded image as PNG.
        #[cfg(not(target_arch = "wasm32"))]
        let bytes = image_bytes(
            Some(cur.loaded.dir.join(&cur.loaded.episode.image)),
            &cur.rgb,
        );
        #[cfg(target_arch = "wasm32")]
        let bytes = lilac_core::mllm::request::encode_png(&cur.rgb).unwrap_or_default();
        let cache_key = lilac_core::mllm::cache::cache_key(
            &bytes,
            &instruction,
            &endpoint.model,
            PROMPT_ID,
            &lilac_core::mllm::request::parameters(&endpoint),
        );
        if let Some(content) = self
            .ask
            .memory
            .get(&cache_key)
            .filter(|_| settings.use_cache)
        {
            let _ = tx.send(Ok(RemoteAnswer {
                content: content.clone(),
                from_cache: true,
            }));
        } else {
            #[cfg(not(target_arch = "wasm32"))]
            {
                let ep = endpoint.clone();
                let cache = self
                    .ask
                    .cache_dir
                    .clone()
                    .filter(|_| settings.use_cache)
                    .map(lilac_core::mllm::cache::AnswerCache::new);
                std::thread::spawn(move || {
                    let client = lilac_core::mllm::client::MllmClient::new(ep, key);
                    let out = match &cache {
                        Some(cache) => lilac_core::mllm::runner::ask_cached(
                            &client,
                            cache,
                            &bytes,
                            &instruction,
                            w,
                            h,
                        )
                        .map(|a| RemoteAnswer {
                            content: a.content,
                            from_cache: a.from_cache,
                        })
                        .map_err(|(e, _)| e),
                        None => {
                            let body = lilac_core::mllm::request::build_request(
                                client.endpoint(),
                                &bytes,
                                &instruction,
                                w,
                                h,
                            );
                            client.complete(&body).map(|c| RemoteAnswer {
                                content: c.content,
                                from_cache: false,
                            })
                        }
                    };
                    let _ = tx.send(out);
                    repaint.request_repaint();
                });
            }
            #[cfg(target_arch = "wasm32")]
            {
                let body =
                    lilac_core::mllm::request::build_request(&endpoint, &bytes, &instruction, w, h);
                lilac_core::mllm::client::complete_async(endpoint.clone(), key, body, move |out| {
                    let _ = tx.send(out.map(|c| RemoteAnswer {
                        content: c.content,
                        from_cache: false,
                    }));
                    repaint.request_repaint();
                });
            }
        }
        self.ask.pending = Some(Pending {
            episode_id,
            started: Instant::now(),
            source: settings.source(),
            coords: endpoint.coords,
            kind: PendingKind::Remote(rx, cache_key),
        });
        self.ask.status = AskStatus::Waiting;
    }

    /// Collects a finished ask (call every frame, after [`StudioApp::poll_flow`]); the changes go to
    /// [`StudioApp::record`].
    pub fn poll_ask(&mut self) -> Vec<Change> {
        self.poll_ask_flow();
        let Some(p) = &self.ask.pending else {
            return Vec::new();
        };
        let current_id = self.current.as_ref().map(|c| c.loaded.episode.id.clone());
        if current_id.as_deref() != Some(p.episode_id.as_str()) {
            self.ask.pending = None;
            self.ask.status = AskStatus::Failed("cancelled: another episode was opened".into());
            return Vec::new();
        }
        let content = match &p.kind {
            PendingKind::Remote(rx, key) => match rx.try_recv() {
                Ok(Ok(a)) => {
                    self.ask.memory.insert(key.clone(), a.content.clone());
                    Ok((a.content, a.from_cache))
                }
                Ok(Err(e)) => Err(format!("{} failed: {e}", p.source)),
                Err(mpsc::TryRecvError::Empty) => return Vec::new(),
                Err(mpsc::TryRecvError::Disconnected) => {
                    Err("the request stopped without an answer".to_string())
                }
            },
            PendingKind::Offline => {
                let Some(cur) = &self.current else {
                    return Vec::new();
                };
                match self.flow.results.get(&FlowSlot::NoArrow).map(|r| &r.tracks) {
                    None => return Vec::new(),
                    Some(Err(e)) => Err(format!("the offline proposer failed: {e}")),
                    Some(Ok(tracks)) => Ok((
                        lilac_core::mllm::offline::answer_from_prediction(
                            &cur.query_points,
                            tracks,
                            cur.editor.bbox,
                        ),
                        false,
                    )),
                }
            }
        };
        let Some(p) = self.ask.pending.take() else {
            return Vec::new();
        };
        let answer_ms = p.started.elapsed().as_secs_f64() * 1e3;
        match content {
            Err(e) => {
                self.ask.status = AskStatus::Failed(e);
                Vec::new()
            }
            Ok((text, from_cache)) => self.apply_answer(&text, from_cache, p, answer_ms),
        }
    }

    fn apply_answer(
        &mut self,
        text: &str,
        from_cache: bool,
        p: Pending,
        answer_ms: f64,
    ) -> Vec<Change> {
        let Some(cur) = &mut self.current else {
            return Vec::new();
        };
        let (w, h) = (cur.rgb.width(), cur.rgb.height());
        let proposal = check_answer(parse_answer(text).as_ref(), p.coords, w, h);
        if let Some(b) = proposal.bbox {
            if cur.editor.bbox.is_none() {
                cur.loaded.episode.target_bbox = Some(b);
                cur.editor.bbox = Some(b);
                if cur.loaded.episode.tracks.is_empty() {
                    cur.query_points =
                        lilac_core::flow::default_query_points(&cur.loaded.episode, 32);
                }
            }
        }
        cur.editor.set_mllm(proposal.arrow);
        let mut message = match proposal.arrow {
            Some(a) => format!(
                "{}: ({:.0}, {:.0}) -> ({:.0}, {:.0})",
                p.source, a.start[0], a.start[1], a.end[0], a.end[1]
            ),
            None => format!("{}: no arrow", p.source),
        };
        if from_cache {
            message.push_str(" (cached answer)");
        }
        for n in &proposal.notes {
            message.push_str("; ");
            message.push_str(n);
        }
        self.ask.pre_label = proposal.label;
        self.ask.status = AskStatus::Answered {
            message: message.clone(),
            answer_ms,
        };
        // The flows asked by `record` get the next generations; the last one is the edited slot.
        let generation_after = self.flow.generation;
        self.ask.flow_wait = Some((p.started, generation_after, answer_ms, message));
        vec![Change::Asked(AskedPrompt {
            source: p.source,
            arrow: proposal.arrow,
            bbox: proposal.bbox,
            pre_label: proposal.label,
            asked_at: lilac_core::session::now_rfc3339(),
        })]
    }

    /// Marks the ask done once the flows asked after its answer have arrived.
    fn poll_ask_flow(&mut self) {
        let Some((started, after, answer_ms, message)) = &self.ask.flow_wait else {
            return;
        };
        let arrived = [FlowSlot::Mllm, FlowSlot::Edited].iter().all(|s| {
            self.flow
                .results
                .get(s)
                .is_some_and(|r| r.generation > *after)
        });
        let no_flow = self.flow.worker.is_none()
            || self
                .current
                .as_ref()
                .is_none_or(|c| c.query_points.is_empty());
        if arrived || no_flow {
            let flow_ms = started.elapsed().as_secs_f64() * 1e3;
            self.ask.status = if arrived {
                AskStatus::Done {
                    message: message.clone(),
                    answer_ms: *answer_ms,
                    flow_ms,
                }
            } else {
                AskStatus::Answered {
                    message: message.clone(),
                    answer_ms: *answer_ms,
                }
            };
            self.ask.flow_wait = None;
        }
    }

    /// The "Ask MLLM" shortcut (M), ignored while a text field has the keyboard.
    pub fn ask_keys(&mut self, ctx: &egui::Context) {
        if ctx.egui_wants_keyboard_input() || self.labelling.enabled {
            return;
        }
        if ctx.input_mut(|i| i.consume_key(egui::Modifiers::NONE, egui::Key::M)) {
            self.ask_mllm(ctx);
        }
    }
}

#[cfg(test)]
mod tests {
    use std::path::{Path, PathBuf};

    use egui_kittest::kittest::Queryable;
    use egui_kittest::Harness;
    use lilac_core::mllm::test_server::{ServerOptions, TestServer};
    use lilac_core::synth::{generate, SynthConfig};

    use super::*;
    use crate::app::PersistedState;
    use crate::flow_worker::FlowWorker;
    use crate::sessions::SessionStore;

    fn temp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("lilac-ask-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    /// A small set whose recorded prompts are removed (so any arrow shown came from the ask).
    fn set(root: &Path) {
        let cfg = SynthConfig {
            size_px: 96,
            points: 16,
            depth_noise: false,
            ..SynthConfig::default()
        };
        generate::write_set(root, 2, 5, &cfg, 0.0, 0.0, |_, _| {}).expect("the set is written");
        let ds = lilac_core::format::Dataset::open(root).expect("the set opens");
        for id in ds.all_ids() {
            let p = ds.episode_dir(&id).join("episode.json");
            let text = std::fs::read_to_string(&p).expect("episode.json");
            let mut v: serde_json::Value = serde_json::from_str(&text).expect("json");
            if let Some(o) = v.as_object_mut() {
                o.remove("visual_prompt");
                o.remove("visual_prompt_error");
            }
            std::fs::write(&p, v.to_string()).expect("episode.json is written");
        }
    }

    fn app_on(root: &Path, session: &Path, endpoint: Option<EndpointConfig>) -> StudioApp {
        let mut state = PersistedState::default();
        if let Some(ep) = endpoint {
            state.ask.use_endpoint = true;
            state.ask.endpoint = ep;
        }
        let mut app = StudioApp::with_state(state, SessionStore::open(session));
        let (predictor, _) = crate::app::default_predictor();
        app.flow.worker = Some(FlowWorker::new(predictor, || {}));
        app.open_path(root.to_path_buf());
        assert!(app.errors.is_empty(), "{:?}", app.errors);
        app
    }

    /// Runs frames (the ask panel and the frame loop's polling) until `done` or ~10 s.
    fn run_until(h: &mut Harness<'_, StudioApp>, done: impl Fn(&StudioApp) -> bool) {
        for _ in 0..1000 {
            // `step`, not `run`: the spinner repaints while waiting.
            h.step();
            if done(h.state()) {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        panic!("timed out; status {:?}", h.state().ask.status);
    }

    fn harness(app: StudioApp) -> Harness<'static, StudioApp> {
        Harness::builder()
            .with_size(egui::vec2(420.0, 300.0))
            .build_ui_state(
                |ui, app: &mut StudioApp| {
                    let ctx = ui.ctx().clone();
                    app.poll_flow();
                    let changes = app.poll_ask();
                    app.record(changes);
                    app.ask_keys(&ctx);
                    crate::panels::ask::ask_ui(app, ui);
                },
                app,
            )
    }

    #[test]
    fn ask_on_the_test_server_sets_the_arrow_records_it_and_regenerates_the_flow() {
        let root = temp("server");
        set(&root);
        let server = TestServer::start(&root, "127.0.0.1:0", ServerOptions::default())
            .expect("the test server starts");
        let session = root.join("session.json");
        let app = app_on(
            &root,
            &session,
            Some(EndpointConfig::new(server.url(), "test-model")),
        );
        let truth = {
            let cur = app.current.as_ref().expect("an episode is open");
            lilac_core::visual_prompt::oracle_arrow(&cur.loaded.episode.tracks)
                .expect("the episode has tracks")
        };
        assert_eq!(app.current.as_ref().and_then(|c| c.editor.mllm), None);
        let mut h = harness(app);
        h.run();
        h.get_by_label_contains("Ask MLLM").click();
        run_until(&mut h, |a| matches!(a.ask.status, AskStatus::Done { .. }));
        let cur = h.state().current.as_ref().expect("still open");
        let a = cur
            .editor
            .mllm
            .expect("the answer's arrow is the MLLM arrow");
        assert!(
            (a.start[0] - truth.start[0]).abs() < 0.01 && (a.end[1] - truth.end[1]).abs() < 0.01
        );
        assert_eq!(cur.editor.edited, Some(a), "the editable copy follows");
        assert!(cur.editor.can_undo(), "the ask is one undoable edit");
        let entry = h
            .state()
            .sessions
            .session()
            .episodes
            .first()
            .cloned()
            .expect("the ask was recorded");
        assert_eq!(
            entry.asked.as_ref().map(|x| x.source.as_str()),
            Some("test-model/arrow-v1")
        );
        assert_eq!(entry.mllm_arrow, Some(a));
        // The regenerated flow arrives from the worker after the answer (it may lag under load).
        run_until(&mut h, |a| {
            !a.flow.worker.as_ref().is_some_and(|w| w.busy())
                && a.flow.results.contains_key(&FlowSlot::Mllm)
        });
        let flows = &h.state().flow.results;
        assert!(flows.get(&FlowSlot::Mllm).is_some_and(|r| r.tracks.is_ok()));
        assert_eq!(server.stats().answered, 1);
        // Reopening the episode keeps the asked arrow (no lost work).
        let mut app = app_on(&root, &session, None);
        app.select(0);
        assert_eq!(app.current.as_ref().and_then(|c| c.editor.mllm), Some(a));
        drop(h);
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn a_failing_endpoint_shows_the_error_inline_and_the_ui_keeps_running() {
        let root = temp("fail");
        set(&root);
        let server = TestServer::start(
            &root,
            "127.0.0.1:0",
            ServerOptions {
                faults: "500:1.0".parse().expect("a fault spec"),
                ..ServerOptions::default()
            },
        )
        .expect("the test server starts");
        let ep = EndpointConfig {
            retries: 0,
            ..EndpointConfig::new(server.url(), "test-model")
        };
        let app = app_on(&root, &root.join("session.json"), Some(ep));
        let mut h = harness(app);
        h.run();
        h.key_press(egui::Key::M);
        run_until(&mut h, |a| matches!(a.ask.status, AskStatus::Failed(_)));
        let AskStatus::Failed(msg) = &h.state().ask.status else {
            unreachable!("run_until checked it")
        };
        assert!(msg.contains("500"), "{msg}");
        h.step();
        h.get_by_label_contains("HTTP 500");
        assert_eq!(
            h.state().current.as_ref().and_then(|c| c.editor.mllm),
            None,
            "a failure changes no arrow"
        );
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn the_offline_proposer_answers_from_the_no_arrow_flow() {
        let root = temp("offline");
        set(&root);
        let app = app_on(&root, &root.join("session.json"), None);
        let mut h = harness(app);
        h.run();
        h.key_press(egui::Key::M);
        run_until(&mut h, |a| matches!(a.ask.status, AskStatus::Done { .. }));
        let cur = h.state().current.as_ref().expect("still open");
        let no_arrow = h.state().flow.results[&FlowSlot::NoArrow]
            .tracks
            .as_ref()
            .expect("the no-arrow flow");
        let text = lilac_core::mllm::offline::answer_from_prediction(
            &cur.query_points,
            no_arrow,
            cur.loaded.episode.target_bbox,
        );
        let expected = check_answer(
            parse_answer(&text).as_ref(),
            CoordConvention::Pixels,
            cur.rgb.width(),
            cur.rgb.height(),
        )
        .arrow;
        assert!(expected.is_some());
        assert_eq!(cur.editor.mllm, expected);
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn the_offline_proposer_without_query_points_or_depth_says_so_at_once() {
        let root = temp("offline-nopoints");
        set(&root);
        let app = app_on(&root, &root.join("session.json"), None);
        let mut h = harness(app);
        h.run();
        if let Some(cur) = h.state_mut().current.as_mut() {
            cur.query_points.clear();
            cur.depth = None;
        }
        h.key_press(egui::Key::M);
        h.step();
        let AskStatus::Failed(msg) = &h.state().ask.status else {
            panic!(
                "expected an immediate failure, got {:?}",
                h.state().ask.status
            )
        };
        assert!(msg.contains("no depth"), "{msg}");
        assert!(h.state().ask.pending.is_none(), "nothing left in flight");
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn on_a_loose_frame_the_offline_proposer_boxes_an_object_from_depth() {
        let root = temp("offline-loose");
        set(&root);
        let app = app_on(&root, &root.join("session.json"), None);
        let mut h = harness(app);
        h.run();
        // A frame with nothing but colour and depth: no tracks, no box, no arrow.
        if let Some(cur) = h.state_mut().current.as_mut() {
            cur.loaded.episode.tracks.clear();
            cur.loaded.episode.target_bbox = None;
            cur.editor.bbox = None;
            cur.query_points.clear();
        }
        h.key_press(egui::Key::M);
        run_until(&mut h, |a| matches!(a.ask.status, AskStatus::Done { .. }));
        let cur = h.state().current.as_ref().expect("still open");
        let b = cur.loaded.episode.target_bbox.expect("a box from depth");
        let (w, hgt) = (cur.rgb.width() as f64, cur.rgb.height() as f64);
        assert!(
            b[0] >= 0.0 && b[1] >= 0.0 && b[2] <= w && b[3] <= hgt && b[2] > b[0] && b[3] > b[1]
        );
        assert!(!cur.query_points.is_empty());
        assert!(cur
            .query_points
            .iter()
            .all(|p| p[0] >= b[0] && p[0] <= b[2] && p[1] >= b[1] && p[1] <= b[3]));
        assert!(cur.editor.mllm.is_some(), "the answer gave an arrow");
        let _ = std::fs::remove_dir_all(&root);
    }

    /// Click → regenerated flow against the test server answering after 200 ms (the issue's
    /// goal: ≤ 300 ms), and the longest frame meanwhile; reported, not asserted.
    /// `cargo test -p lilac-studio ask_latency -- --ignored --nocapture`
    #[test]
    #[ignore = "measurement; run by hand"]
    fn ask_latency_on_a_200_ms_server() {
        let root = temp("latency");
        set(&root);
        let server = TestServer::start(
            &root,
            "127.0.0.1:0",
            ServerOptions {
                latency_ms: 200,
                ..ServerOptions::default()
            },
        )
        .expect("the test server starts");
        let mut totals = Vec::new();
        let mut answers = Vec::new();
        let mut worst_frame_ms: f64 = 0.0;
        // Frames over 1/60 s, by the ask's state when the frame began.
        let mut slow_frames = std::collections::BTreeMap::new();
        for k in 0..10 {
            let session = root.join(format!("session-{k}.json"));
            let app = app_on(
                &root,
                &session,
                Some(EndpointConfig::new(server.url(), "test-model")),
            );
            let mut h = harness(app);
            // The episode's first three flows (opening it) are done before the ask.
            run_until(&mut h, |a| a.flow.results.len() == FlowSlot::ALL.len());
            h.key_press(egui::Key::M);
            for _ in 0..2000 {
                let status_before = match h.state().ask.status {
                    AskStatus::Idle => "idle",
                    AskStatus::Waiting => "waiting",
                    AskStatus::Answered { .. } => "answered",
                    AskStatus::Done { .. } => "done",
                    AskStatus::Failed(_) => "failed",
                };
                let t = Instant::now();
                h.step();
                let frame_ms = t.elapsed().as_secs_f64() * 1e3;
                worst_frame_ms = worst_frame_ms.max(frame_ms);
                if frame_ms > 1000.0 / 60.0 {
                    *slow_frames.entry(status_before).or_insert(0usize) += 1;
                }
                if let AskStatus::Done {
                    answer_ms, flow_ms, ..
                } = h.state().ask.status
                {
                    answers.push(answer_ms);
                    totals.push(flow_ms);
                    break;
                }
                std::thread::sleep(std::time::Duration::from_millis(2));
            }
        }
        totals.sort_by(f64::total_cmp);
        answers.sort_by(f64::total_cmp);
        println!(
            "ask -> regenerated flow on a 200 ms server: median {:.0} ms (answer {:.0} ms), max {:.0} ms over {} asks; longest frame meanwhile {:.1} ms",
            totals[totals.len() / 2],
            answers[answers.len() / 2],
            totals[totals.len() - 1],
            totals.len(),
            worst_frame_ms
        );
        println!("frames over 1/60 s, by the ask's state as the frame began: {slow_frames:?}");
        let _ = std::fs::remove_dir_all(&root);
    }
}
