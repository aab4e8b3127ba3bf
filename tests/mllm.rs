//! The MLLM loop end to end against the in-repo test server on 127.0.0.1 (OS-assigned port): every
//! injected fault kind against the real client, answers in each coordinate convention, the cache
//! (hit, miss, corrupt entry), resumption after an interrupted run, `--overwrite` provenance, the
//! API key never written to any file, and the offline proposer. No test needs the internet.

use std::path::{Path, PathBuf};

use lilac_core::flow::{FlowError, FlowPredictor, FlowQuery, Tracks};
use lilac_core::format::Dataset;
use lilac_core::mllm::cache::AnswerCache;
use lilac_core::mllm::client::{ClientError, MllmClient};
use lilac_core::mllm::config::{ApiKey, CoordConvention, EndpointConfig};
use lilac_core::mllm::request::build_request;
use lilac_core::mllm::runner::{prompt_set, AnswerSource, PromptOptions, PromptSummary};
use lilac_core::mllm::test_server::{FaultKind, ServerOptions, TestServer};
use lilac_core::mllm::{check_answer, parse_answer};
use lilac_core::synth::generate::{self, SynthConfig};
use lilac_core::visual_prompt::{oracle_arrow, PromptErrorLabel};
use serde_json::Value;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lilac-mllm-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A small synthetic set; with `strip`, the simulated MLLM's prompts are removed so every episode
/// needs an answer.
fn make_set(root: &Path, n: u64, strip: bool) -> Dataset {
    let cfg = SynthConfig {
        size_px: 64,
        points: 8,
        depth_noise: false,
        ..SynthConfig::default()
    };
    generate::write_set(root, n, 11, &cfg, 0.2, 0.2, |_, _| {}).unwrap();
    let ds = Dataset::open(root).unwrap();
    if strip {
        strip_prompts(&ds);
    }
    ds
}

fn episode_json(ds: &Dataset, id: &str) -> Value {
    let p = ds.episode_dir(id).join("episode.json");
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn strip_prompts(ds: &Dataset) {
    for id in ds.all_ids() {
        let p = ds.episode_dir(&id).join("episode.json");
        let mut v = episode_json(ds, &id);
        let o = v.as_object_mut().unwrap();
        for k in [
            "visual_prompt",
            "visual_prompt_error",
            "mllm_bbox",
            "mllm_answer_source",
            "visual_prompt_previous",
        ] {
            o.remove(k);
        }
        std::fs::write(p, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    }
}

fn endpoint(server: &TestServer) -> EndpointConfig {
    EndpointConfig {
        timeout_ms: 400,
        retries: 2,
        ..EndpointConfig::new(server.url(), "test-model")
    }
}

fn fast(client: MllmClient) -> MllmClient {
    let mut c = client;
    c.backoff.base_ms = 5;
    c.backoff.max_ms = 20;
    c
}

fn start(data: &Path, faults: &str) -> TestServer {
    TestServer::start(
        data,
        "127.0.0.1:0",
        ServerOptions {
            faults: format!("{faults},slow_ms:1200,retry_after:0.05")
                .parse()
                .unwrap(),
            ..ServerOptions::default()
        },
    )
    .unwrap()
}

/// The request for an episode of the set and its oracle arrow.
fn request_for(ds: &Dataset, ep: &EndpointConfig) -> (Value, lilac_core::Arrow, (u32, u32)) {
    let id = &ds.all_ids()[0];
    let e = ds.read_episode(id).unwrap();
    let img = std::fs::read(ds.episode_dir(id).join(&e.image)).unwrap();
    let body = build_request(ep, &img, &e.instruction, e.camera.width, e.camera.height);
    (
        body,
        oracle_arrow(&e.tracks).unwrap(),
        (e.camera.width, e.camera.height),
    )
}

fn close(a: [f64; 2], b: [f64; 2]) -> bool {
    (a[0] - b[0]).abs() < 0.01 && (a[1] - b[1]).abs() < 0.01
}

#[test]
fn transport_faults_are_retried_and_reported_when_retries_run_out() {
    let root = temp_dir("transport");
    let ds = make_set(&root, 3, true);
    for (kind, reason) in [
        (FaultKind::Slow, "timeout"),
        (FaultKind::RateLimit, "rate_limited"),
        (FaultKind::ServerError, "server_error"),
        (FaultKind::Drop, "connection"),
        (FaultKind::Truncate, "bad_response"),
    ] {
        // The first request fails, the retry succeeds with the oracle answer.
        let server = start(&root, &format!("{}*1", kind.as_str()));
        let ep = endpoint(&server);
        let (body, truth, (w, h)) = request_for(&ds, &ep);
        let client = fast(MllmClient::new(ep.clone(), None));
        let done = client
            .complete(&body)
            .unwrap_or_else(|e| panic!("{kind:?}: {e}"));
        assert_eq!(done.attempts, 2, "{kind:?}");
        let p = check_answer(parse_answer(&done.content).as_ref(), ep.coords, w, h);
        let a = p.arrow.unwrap();
        assert!(
            close(a.start, truth.start) && close(a.end, truth.end),
            "{kind:?}"
        );
        assert_eq!(p.label, None);
        assert_eq!(server.stats().faults[kind.as_str()], 1);
        assert_eq!(server.stats().answered, 1, "{kind:?}");
        // Every request fails: after 1 + retries attempts the error names the reason.
        let server = start(&root, kind.as_str());
        let ep = EndpointConfig {
            retries: 1,
            ..endpoint(&server)
        };
        let client = fast(MllmClient::new(ep.clone(), None));
        let (body, _, _) = request_for(&ds, &ep);
        let err = client.complete(&body).unwrap_err();
        assert_eq!(err.reason(), reason, "{kind:?}: {err}");
        assert_eq!(server.stats().completions, 2, "{kind:?}");
    }
}

#[test]
fn content_faults_become_pre_labels_or_are_recovered() {
    let root = temp_dir("content");
    let ds = make_set(&root, 3, true);
    for (kind, want) in [
        (FaultKind::Malformed, Some(PromptErrorLabel::NoVisualPrompt)),
        (FaultKind::Empty, Some(PromptErrorLabel::NoVisualPrompt)),
        (FaultKind::OffImage, Some(PromptErrorLabel::Invalid)),
        (FaultKind::Prose, None),
    ] {
        let server = start(&root, kind.as_str());
        let ep = endpoint(&server);
        let (body, truth, (w, h)) = request_for(&ds, &ep);
        let done = MllmClient::new(ep.clone(), None).complete(&body).unwrap();
        assert_eq!(done.attempts, 1);
        let p = check_answer(parse_answer(&done.content).as_ref(), ep.coords, w, h);
        assert_eq!(p.label, want, "{kind:?}: {:?}", done.content);
        if kind == FaultKind::Prose {
            let a = p.arrow.unwrap();
            assert!(close(a.start, truth.start) && close(a.end, truth.end));
        }
    }
}

#[test]
fn answers_in_every_coordinate_convention_come_back_as_the_oracle_in_pixels() {
    let root = temp_dir("coords");
    let ds = make_set(&root, 2, true);
    for coords in [
        CoordConvention::Pixels,
        CoordConvention::Normalized,
        CoordConvention::Normalized1000,
    ] {
        let server = TestServer::start(
            &root,
            "127.0.0.1:0",
            ServerOptions {
                coords,
                ..ServerOptions::default()
            },
        )
        .unwrap();
        let ep = EndpointConfig {
            coords,
            ..endpoint(&server)
        };
        let (body, truth, (w, h)) = request_for(&ds, &ep);
        let done = MllmClient::new(ep.clone(), None).complete(&body).unwrap();
        let a = check_answer(parse_answer(&done.content).as_ref(), coords, w, h)
            .arrow
            .unwrap();
        // The server rounds to 3 decimals of its convention: 0.001 of 64 px at worst.
        let tol = |x: f64, y: f64| (x - y).abs() < 0.07;
        assert!(
            tol(a.start[0], truth.start[0]) && tol(a.end[1], truth.end[1]),
            "{coords:?}"
        );
    }
    // An unknown image is a 404, not an answer.
    let server = start(&root, "");
    let ep = endpoint(&server);
    let (mut body, _, _) = request_for(&ds, &ep);
    body["messages"][1]["content"][0]["image_url"]["url"] = "data:image/png;base64,AAAA".into();
    let err = MllmClient::new(ep, None).complete(&body).unwrap_err();
    assert!(
        matches!(err, ClientError::Status { status: 404, .. }),
        "{err}"
    );
    assert_eq!(server.stats().unknown, 1);
}

fn run(
    ds: &Dataset,
    client: &MllmClient,
    cache: &AnswerCache,
    opts: PromptOptions,
) -> PromptSummary {
    prompt_set(
        ds,
        None,
        &AnswerSource::Remote { client, cache },
        &opts,
        &|_, _| {},
    )
}

const OPTS: PromptOptions = PromptOptions {
    concurrency: 4,
    all: false,
    overwrite: false,
};

#[test]
fn cache_hits_misses_and_corrupt_entries() {
    let root = temp_dir("cache");
    let data = root.join("set");
    let ds = make_set(&data, 6, true);
    let cache = AnswerCache::new(root.join("cache"));
    let server = start(&data, "");
    let client = MllmClient::new(endpoint(&server), None);
    let first = run(&ds, &client, &cache, OPTS);
    assert_eq!((first.answered, first.cached, first.written), (6, 0, 6));
    assert_eq!(server.stats().completions, 6);
    for id in ds.all_ids() {
        let v = episode_json(&ds, &id);
        assert_eq!(v["visual_prompt"]["source"], "test-model/arrow-v1");
        assert_eq!(v["mllm_answer_source"], "test-model/arrow-v1");
    }
    // A rerun skips everything without touching the cache or the server.
    let again = run(&ds, &client, &cache, OPTS);
    assert_eq!((again.skipped, again.answered, again.cached), (6, 0, 0));
    // The answers removed from the episodes: all come from the cache.
    strip_prompts(&ds);
    let cached = run(&ds, &client, &cache, OPTS);
    assert_eq!((cached.answered, cached.cached, cached.written), (0, 6, 6));
    assert_eq!(server.stats().completions, 6);
    // Asked again with --all: the same answers from the cache, nothing to write.
    let unchanged = run(&ds, &client, &cache, PromptOptions { all: true, ..OPTS });
    assert_eq!((unchanged.cached, unchanged.written), (6, 0));
    assert_eq!(unchanged.with_arrow, cached.with_arrow);
    // One corrupt entry: reported, asked again, repaired.
    let mut entries: Vec<PathBuf> = walk(&root.join("cache"))
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    entries.sort();
    assert_eq!(entries.len(), 6);
    std::fs::write(&entries[0], b"{\"format\": \"lilac-mllm-ans").unwrap();
    strip_prompts(&ds);
    let repaired = run(&ds, &client, &cache, OPTS);
    assert_eq!(
        (
            repaired.corrupt_cache_entries,
            repaired.answered,
            repaired.cached
        ),
        (1, 1, 5)
    );
    assert_eq!(server.stats().completions, 7);
    assert!(cache
        .get(&entries[0].file_stem().unwrap().to_string_lossy())
        .unwrap()
        .is_some());
}

fn walk(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p);
            }
        }
    }
    out
}

#[test]
fn an_interrupted_run_resumes_without_repeating_answered_requests() {
    let root = temp_dir("resume");
    let data = root.join("set");
    let ds = make_set(&data, 10, true);
    let ids = ds.all_ids();
    let originals: Vec<(PathBuf, Vec<u8>)> = ids
        .iter()
        .map(|id| {
            let p = ds.episode_dir(id).join("episode.json");
            let b = std::fs::read(&p).unwrap();
            (p, b)
        })
        .collect();
    let cache = AnswerCache::new(root.join("cache"));
    let server = start(&data, "rate:0.3,seed:3");
    let client = fast(MllmClient::new(
        EndpointConfig {
            retries: 6,
            ..endpoint(&server)
        },
        None,
    ));
    // "Killed" after half the set: the first half answered and written.
    let half = prompt_set(
        &ds,
        Some(&ids[..5]),
        &AnswerSource::Remote {
            client: &client,
            cache: &cache,
        },
        &OPTS,
        &|_, _| {},
    );
    assert_eq!(half.written + half.failed_total(), 5);
    // …and killed between caching episode 4's answer and writing its episode.json, leaving a
    // temporary file behind.
    std::fs::write(&originals[4].0, &originals[4].1).unwrap();
    std::fs::write(
        ds.episode_dir(&ids[4]).join(".episode.json.999.0.tmp"),
        b"{",
    )
    .unwrap();
    let answered_before = server.stats().answered;
    let rest = run(&ds, &client, &cache, OPTS);
    let stats = server.stats();
    assert_eq!(stats.repeated_answers, 0, "{stats:?}");
    assert_eq!(rest.cached, 1, "episode 4 comes from the cache");
    assert!(rest.skipped >= 4);
    assert_eq!(stats.answered - answered_before, rest.answered as u64);
    // Every episode ends with an arrow or a category, and the set still loads.
    for id in &ids {
        let v = episode_json(&ds, id);
        assert!(
            !v["visual_prompt"].is_null() || !v["visual_prompt_error"].is_null(),
            "{id}: {v}"
        );
        ds.load_episode(id).unwrap();
    }
}

#[test]
fn overwrite_keeps_the_old_prompt_as_provenance() {
    let root = temp_dir("overwrite");
    let data = root.join("set");
    let ds = make_set(&data, 6, false);
    let cache = AnswerCache::new(root.join("cache"));
    let server = start(&data, "");
    let client = MllmClient::new(endpoint(&server), None);
    let with_arrow = ds
        .all_ids()
        .into_iter()
        .filter(|id| !episode_json(&ds, id)["visual_prompt"].is_null())
        .count();
    assert!(with_arrow > 0);
    // Without --all the existing arrows are left alone.
    let plain = run(&ds, &client, &cache, OPTS);
    assert_eq!(plain.skipped, with_arrow);
    // --all without --overwrite: asked (cache warmed), arrows kept.
    let all = PromptOptions { all: true, ..OPTS };
    let kept = run(&ds, &client, &cache, all);
    assert_eq!(kept.kept_existing, with_arrow);
    let before: Vec<Value> = ds
        .all_ids()
        .iter()
        .map(|id| episode_json(&ds, id))
        .collect();
    let over = run(
        &ds,
        &client,
        &cache,
        PromptOptions {
            overwrite: true,
            ..all
        },
    );
    assert_eq!(over.replaced, with_arrow);
    for (id, old) in ds.all_ids().iter().zip(before) {
        let v = episode_json(&ds, id);
        assert_eq!(v["visual_prompt"]["source"], "test-model/arrow-v1");
        if !old["visual_prompt"].is_null() && old["mllm_answer_source"].is_null() {
            let prev = &v["visual_prompt_previous"][0];
            assert_eq!(prev["visual_prompt"], old["visual_prompt"]);
            assert_eq!(prev["visual_prompt_error"], old["visual_prompt_error"]);
        }
        // Other fields survive.
        assert_eq!(v["tracks"], old["tracks"]);
        // A tool that reads and rewrites the episode (Episode::write) keeps the extension fields.
        let dir = ds.episode_dir(id);
        let ep = lilac_core::format::Episode::read(&dir.join("episode.json")).unwrap();
        ep.write(&dir).unwrap();
        let rewritten = episode_json(&ds, id);
        for k in ["mllm_answer_source", "visual_prompt_previous"] {
            assert_eq!(rewritten[k], v[k], "{k} after Episode::write");
        }
        assert!(!v["mllm_answer_source"].is_null());
    }
}

#[test]
fn the_api_key_is_never_written_to_any_file() {
    const KEY: &str = "sk-lilac-fake-key-7f3a9c21d4e8b6";
    std::env::set_var("LILAC_TEST_FAKE_API_KEY", KEY);
    let root = temp_dir("key");
    let data = root.join("set");
    let ds = make_set(&data, 6, true);
    let cache = AnswerCache::new(root.join("cache"));
    let server = start(&data, "rate:0.5,seed:9");
    let ep = EndpointConfig {
        api_key_env: Some("LILAC_TEST_FAKE_API_KEY".into()),
        retries: 1,
        ..endpoint(&server)
    };
    let key = ep.api_key_from_env("fake").unwrap();
    assert_eq!(key, Some(ApiKey::new(KEY)));
    let client = fast(MllmClient::new(ep, key));
    assert!(!format!("{client:?}").contains(KEY));
    let summary = run(&ds, &client, &cache, OPTS);
    // Write everything a run reports, errors included, like `lilac prompt --json` does.
    std::fs::write(
        root.join("summary.json"),
        serde_json::to_vec(&summary).unwrap(),
    )
    .unwrap();
    std::fs::write(root.join("summary.txt"), format!("{summary:?}")).unwrap();
    let files = walk(&root);
    assert!(files.len() > 6 * 3);
    for f in files {
        let bytes = std::fs::read(&f).unwrap();
        let hit = bytes.windows(KEY.len()).any(|w| w == KEY.as_bytes());
        assert!(!hit, "{} contains the API key", f.display());
    }
}

/// A predictor that returns the episode's ground truth (looked up by its first query point).
struct TruthPredictor(Vec<Tracks>);

impl FlowPredictor for TruthPredictor {
    fn name(&self) -> String {
        "truth".into()
    }
    fn predict(&self, q: &FlowQuery<'_>) -> Result<Tracks, FlowError> {
        Ok(self
            .0
            .iter()
            .find(|t| t[0][0] == q.query_points[0])
            .cloned()
            .unwrap_or_else(|| vec![q.query_points.to_vec(); q.horizon]))
    }
}

#[test]
fn the_offline_proposer_turns_a_flow_into_an_arrow() {
    let root = temp_dir("offline");
    let ds = make_set(&root, 4, true);
    let truths: Vec<Tracks> = ds
        .all_ids()
        .iter()
        .map(|id| ds.read_episode(id).unwrap().tracks)
        .collect();
    let truth = TruthPredictor(truths);
    let s = prompt_set(
        &ds,
        None,
        &AnswerSource::Offline {
            predictor: &truth,
            horizon: 8,
        },
        &OPTS,
        &|_, _| {},
    );
    assert_eq!((s.answered, s.written), (4, 4));
    for id in ds.all_ids() {
        let e = ds.read_episode(&id).unwrap();
        let a = e.mllm_arrow().unwrap();
        let o = oracle_arrow(&e.tracks).unwrap();
        assert!(close(a.start, o.start) && close(a.end, o.end));
        assert_eq!(e.visual_prompt.unwrap().source, "offline-flow/flow-mean-v1");
        assert!(e.mllm_bbox.is_some());
    }
    // A flow that does not move gives a degenerate arrow: pre-labelled invalid.
    strip_prompts(&ds);
    let zero = lilac_core::baselines::ZeroBaseline;
    let s = prompt_set(
        &ds,
        None,
        &AnswerSource::Offline {
            predictor: &zero,
            horizon: 8,
        },
        &OPTS,
        &|_, _| {},
    );
    assert_eq!(s.labels.get("invalid"), Some(&4));
}
