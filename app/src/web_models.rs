//! The web build's flow checkpoint as a separate download.
//!
//! `scripts/build-web.sh` builds the wasm without the flow checkpoint and writes it beside the
//! page as `models/lilac-small.<content hash>.planes` (its byte planes, `lilac_core::byte_planes`,
//! which compress better; the server sends it brotli-compressed). `app/build.rs` bakes that
//! relative URL into the build (`LILAC_FLOW_MODEL_URL`). The content hash in the name is the
//! cache-busting: a new checkpoint gets a new name, so the file may be cached for ever
//! (`scripts/serve-web.py` marks it `immutable`) and a returning visitor's browser does not
//! download it again.
//!
//! Why: the wasm must arrive and compile before the app can draw anything, and 4.7 MB of weights
//! inside it were part of that. Fetched, the checkpoint downloads while the first frames are
//! drawn (the app asks for it as it starts; a `<link rel=preload>` in the page was measured and
//! dropped: it shares the bandwidth with the wasm and delays the first frame); the flow worker
//! ([`crate::flow_worker::FlowWorker::new_deferred_until`]) decodes it in the first frame after
//! it arrives. A network error is retried three times (after 1, 3 and 10 s); a download that
//! fails for good leaves the app on the arrow baseline with the reason shown.

use std::sync::OnceLock;

use wasm_bindgen::JsCast as _;
use wasm_bindgen_futures::JsFuture;

use crate::web_storage::js_error;

/// The download's outcome: the checkpoint's byte planes, or why it failed.
static DOWNLOAD: OnceLock<Result<Vec<u8>, String>> = OnceLock::new();
/// `performance.now()` when the download was over.
static ARRIVED_MS: OnceLock<f64> = OnceLock::new();

/// Starts downloading the flow checkpoint when this build fetches it (see the module); `on_done`
/// runs when it arrived or failed (e.g. to wake the UI). The returned function says whether
/// the download is over (always true in a build that embeds the checkpoint).
pub fn start_flow_model_download(on_done: impl Fn() + 'static) -> impl Fn() -> bool + 'static {
    let fetched = crate::catalog::FETCHED_FLOW_MODEL.is_some();
    if let Some((url, _)) = crate::catalog::FETCHED_FLOW_MODEL {
        wasm_bindgen_futures::spawn_local(async move {
            let outcome = fetch_with_retries(url)
                .await
                .map_err(|e| format!("cannot download {url}: {e}"));
            if let Err(e) = &outcome {
                log::error!("{e}");
            }
            let _ = DOWNLOAD.set(outcome);
            if let Some(now_ms) = web_sys::window()
                .and_then(|w| w.performance())
                .map(|p| p.now())
            {
                let _ = ARRIVED_MS.set(now_ms);
            }
            on_done();
        });
    }
    move || !fetched || DOWNLOAD.get().is_some()
}

/// `performance.now()` (ms from navigation start) when the download was over, if it is.
pub fn arrived_ms() -> Option<f64> {
    ARRIVED_MS.get().copied()
}

/// The downloaded checkpoint's byte planes and their count, once arrived.
pub fn downloaded_flow_model_planes() -> Option<(&'static [u8], usize)> {
    let (_, planes) = crate::catalog::FETCHED_FLOW_MODEL?;
    let bytes = DOWNLOAD.get()?.as_ref().ok()?;
    Some((bytes.as_slice(), planes))
}

/// Why this build has no flow checkpoint to load now: the download failed or is not over.
pub fn missing_flow_model_reason() -> Option<String> {
    crate::catalog::FETCHED_FLOW_MODEL?;
    Some(match DOWNLOAD.get() {
        Some(Err(e)) => e.clone(),
        Some(Ok(_)) => return None,
        None => "the flow model is still downloading".into(),
    })
}

/// Waits between download attempts after a network error (a booth's Wi-Fi may drop for a moment);
/// an HTTP error status is final.
const RETRY_DELAYS_MS: [i32; 3] = [1_000, 3_000, 10_000];

/// Why a download failed, and whether another attempt may succeed.
struct FetchError {
    message: String,
    retry: bool,
}

/// [`fetch_bytes`], tried again after [`RETRY_DELAYS_MS`] while the network fails.
async fn fetch_with_retries(url: &str) -> Result<Vec<u8>, String> {
    let mut delays = RETRY_DELAYS_MS.iter();
    loop {
        match fetch_bytes(url).await {
            Ok(bytes) => return Ok(bytes),
            Err(e) => match delays.next() {
                Some(&delay_ms) if e.retry => {
                    log::warn!("downloading {url} failed ({}); retrying", e.message);
                    sleep_ms(delay_ms).await;
                }
                _ => return Err(e.message),
            },
        }
    }
}

/// A promise resolved after `delay_ms`.
async fn sleep_ms(delay_ms: i32) {
    let promise = js_sys::Promise::new(&mut |resolve, _reject| {
        if let Some(window) = web_sys::window() {
            let _ =
                window.set_timeout_with_callback_and_timeout_and_arguments_0(&resolve, delay_ms);
        }
    });
    let _ = JsFuture::from(promise).await;
}

/// `url`'s body (relative to the page), or why not (a network error, an HTTP error status).
async fn fetch_bytes(url: &str) -> Result<Vec<u8>, FetchError> {
    let network = |e: wasm_bindgen::JsValue| FetchError {
        message: js_error(&e),
        retry: true,
    };
    let window = web_sys::window().ok_or(FetchError {
        message: "no window".into(),
        retry: false,
    })?;
    let response: web_sys::Response = JsFuture::from(window.fetch_with_str(url))
        .await
        .map_err(network)?
        .dyn_into()
        .map_err(|e| FetchError {
            message: js_error(&e),
            retry: false,
        })?;
    if !response.ok() {
        return Err(FetchError {
            message: format!("HTTP {} {}", response.status(), response.status_text()),
            retry: false,
        });
    }
    let buffer = JsFuture::from(response.array_buffer().map_err(network)?)
        .await
        .map_err(network)?;
    Ok(js_sys::Uint8Array::new(&buffer).to_vec())
}
