//! What the web build tells the page, for browser tests and benchmarks: `window.lilacTest`, set
//! every frame, with
//! - `frames`: frames drawn;
//! - `firstFrameMs`, `firstFlowMs`: `performance.now()` (from navigation start) when the first
//!   frame and the first flow were published (`null` until then); `modelsLoadedMs`: the first
//!   frame whose flow worker had loaded its models; `modelArrivedMs`: when a separately fetched
//!   checkpoint had downloaded (`crate::web_models`; `null` in a build that embeds it);
//! - `flowRegenerations`: edited-arrow predictions received (one per regeneration);
//! - `lastFlowMs` and `flowMs` (the last [`RECENT`]): flow inference time per regeneration
//!   (encode + decode, measured with the wasm clock in the flow worker);
//! - `endHandle`, `startHandle`: the arrow's handles in CSS pixels (`null` without an arrow);
//! - `kiosk` (`"off"`, `"visitor"`, `"attract"`), `scene`, `attractCycles` (cycles begun, over all
//!   attract loops), `wakeUps` (visitors who woke the booth from its attract loop), `errors` (the
//!   banner's messages), `backend` (the wgpu backend), `flowBusy` (predictions queued or running).
//!
//! Natively nothing is published; the counting ([`FlowCounter`]) is plain code, tested natively.

use std::collections::VecDeque;

use crate::flow_worker::FlowSlot;
use crate::StudioApp;

/// How many recent flow timings `flowMs` keeps.
pub const RECENT: usize = 256;

/// Counts the edited arrow's regenerations from the flow results the app holds.
#[derive(Clone, Debug, Default)]
pub struct FlowCounter {
    last_generation: Option<u64>,
    /// Regenerations seen.
    pub count: u64,
    /// Flow inference times of the last [`RECENT`] regenerations, oldest first.
    pub recent_ms: VecDeque<f64>,
}

impl FlowCounter {
    /// Looks at the app's edited-arrow result; counts it when it is new and succeeded.
    pub fn observe(&mut self, app: &StudioApp) {
        let Some(r) = app.flow.results.get(&FlowSlot::Edited) else {
            return;
        };
        if self.last_generation == Some(r.generation) || r.tracks.is_err() {
            return;
        }
        self.last_generation = Some(r.generation);
        self.count += 1;
        if self.recent_ms.len() == RECENT {
            self.recent_ms.pop_front();
        }
        self.recent_ms.push_back(r.duration_ms);
    }

    /// The newest timing.
    pub fn last_ms(&self) -> Option<f64> {
        self.recent_ms.back().copied()
    }
}

/// The page's URL query (`?kiosk&renderer=webgl`); empty natively.
pub fn url_query() -> crate::kiosk::UrlQuery {
    #[cfg(target_arch = "wasm32")]
    {
        let search = web_sys::window()
            .and_then(|w| w.location().search().ok())
            .unwrap_or_default();
        crate::kiosk::UrlQuery::parse(&search)
    }
    #[cfg(not(target_arch = "wasm32"))]
    crate::kiosk::UrlQuery::default()
}

#[cfg(target_arch = "wasm32")]
mod imp {
    use std::cell::RefCell;

    use js_sys::{Array, Object, Reflect};
    use wasm_bindgen::JsValue;

    use super::FlowCounter;
    use crate::kiosk::KioskPhase;
    use crate::StudioApp;

    #[derive(Default)]
    struct Hooks {
        backend: String,
        frames: u64,
        flow: FlowCounter,
        object: Option<Object>,
        /// `performance.now()` when the first frame and the first flow were published.
        first_frame_ms: Option<f64>,
        first_flow_ms: Option<f64>,
        /// `performance.now()` of the first frame whose flow worker had its models loaded.
        models_loaded_ms: Option<f64>,
    }

    thread_local! {
        static HOOKS: RefCell<Hooks> = RefCell::new(Hooks::default());
    }

    fn set(o: &Object, key: &str, v: impl Into<JsValue>) {
        // Setting a property of a plain object cannot fail; a failure only loses one test value.
        let _ = Reflect::set(o, &JsValue::from_str(key), &v.into());
    }

    pub fn set_backend(name: String) {
        HOOKS.with(|h| h.borrow_mut().backend = name);
    }

    pub fn publish(app: &StudioApp, ctx: &egui::Context) {
        let Some(window) = web_sys::window() else {
            return;
        };
        // Screen points to CSS pixels (egui's points are CSS pixels times the zoom factor).
        let css_per_point = ctx.pixels_per_point() as f64 / window.device_pixel_ratio().max(0.1);
        HOOKS.with(|h| {
            let mut guard = h.borrow_mut();
            let h = &mut *guard;
            h.frames += 1;
            h.flow.observe(app);
            let now_ms = window.performance().map(|p| p.now());
            if h.first_frame_ms.is_none() {
                h.first_frame_ms = now_ms;
            }
            if h.first_flow_ms.is_none() && h.flow.count > 0 {
                h.first_flow_ms = now_ms;
            }
            if h.models_loaded_ms.is_none()
                && app.flow.worker.as_ref().is_some_and(|w| w.models_loaded())
            {
                h.models_loaded_ms = now_ms;
            }
            let o = h.object.get_or_insert_with(|| {
                let o = Object::new();
                let _ = Reflect::set(&window, &JsValue::from_str("lilacTest"), &o);
                o
            });
            set(o, "frames", h.frames as f64);
            for (key, v) in [
                ("firstFrameMs", h.first_frame_ms),
                ("firstFlowMs", h.first_flow_ms),
                ("modelsLoadedMs", h.models_loaded_ms),
                ("modelArrivedMs", crate::web_models::arrived_ms()),
            ] {
                set(o, key, v.map_or(JsValue::NULL, JsValue::from_f64));
            }
            set(o, "flowRegenerations", h.flow.count as f64);
            set(
                o,
                "lastFlowMs",
                h.flow.last_ms().map_or(JsValue::NULL, JsValue::from_f64),
            );
            let recent: Array = h
                .flow
                .recent_ms
                .iter()
                .map(|v| JsValue::from_f64(*v))
                .collect();
            set(o, "flowMs", recent);
            let handles = app.state.image_view.handles_on_screen;
            for (i, key) in ["startHandle", "endHandle"].iter().enumerate() {
                let v = match handles {
                    Some(hs) => {
                        let p = Object::new();
                        set(&p, "x", hs[i][0] as f64 * css_per_point);
                        set(&p, "y", hs[i][1] as f64 * css_per_point);
                        p.into()
                    }
                    None => JsValue::NULL,
                };
                set(o, key, v);
            }
            let kiosk = match app.kiosk.as_ref().map(|k| k.phase) {
                None => "off",
                Some(KioskPhase::Visitor) => "visitor",
                Some(KioskPhase::Attract { .. }) => "attract",
            };
            set(o, "kiosk", kiosk);
            let now_s = ctx.input(|i| i.time);
            set(
                o,
                "attractCycles",
                app.kiosk
                    .as_ref()
                    .map_or(0.0, |k| k.attract_cycles(now_s) as f64),
            );
            set(
                o,
                "wakeUps",
                app.kiosk.as_ref().map_or(0.0, |k| k.wake_ups as f64),
            );
            set(
                o,
                "scene",
                app.current
                    .as_ref()
                    .map_or(JsValue::NULL, |c| JsValue::from_f64(c.index as f64)),
            );
            let errors: Array = app.errors.iter().map(|e| JsValue::from_str(e)).collect();
            set(o, "errors", errors);
            set(o, "backend", h.backend.as_str());
            set(
                o,
                "flowBusy",
                app.flow.worker.as_ref().is_some_and(|w| w.busy()),
            );
        });
    }
}

/// Remembers the GPU backend's name for `window.lilacTest.backend` (web only).
pub fn set_backend(name: String) {
    #[cfg(target_arch = "wasm32")]
    imp::set_backend(name);
    #[cfg(not(target_arch = "wasm32"))]
    let _ = name;
}

/// Publishes `window.lilacTest` for this frame (web only; nothing natively).
pub fn publish(app: &StudioApp, ctx: &egui::Context) {
    #[cfg(target_arch = "wasm32")]
    imp::publish(app, ctx);
    #[cfg(not(target_arch = "wasm32"))]
    let _ = (app, ctx);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::app::PersistedState;
    use crate::flow_worker::FlowResult;
    use crate::sessions::SessionStore;

    fn result(generation: u64, ok: bool) -> FlowResult {
        FlowResult {
            generation,
            slot: FlowSlot::Edited,
            episode_id: "e".into(),
            arrow: None,
            tracks: if ok {
                Ok(vec![vec![[0.0, 0.0]]])
            } else {
                Err("bad".into())
            },
            trajectory: None,
            duration_ms: generation as f64,
            trajectory_ms: 0.0,
            stage_times: Default::default(),
            triage: None,
        }
    }

    #[test]
    fn counts_each_new_successful_regeneration_once() {
        let path =
            std::env::temp_dir().join(format!("lilac-hooks-session-{}.json", std::process::id()));
        let mut app = StudioApp::with_state(PersistedState::default(), SessionStore::open(&path));
        let mut c = FlowCounter::default();
        c.observe(&app);
        assert_eq!(c.count, 0);
        app.flow.results.insert(FlowSlot::Edited, result(3, true));
        c.observe(&app);
        c.observe(&app);
        assert_eq!((c.count, c.last_ms()), (1, Some(3.0)));
        app.flow.results.insert(FlowSlot::Edited, result(4, false));
        c.observe(&app);
        assert_eq!(c.count, 1);
        app.flow.results.insert(FlowSlot::Edited, result(5, true));
        c.observe(&app);
        assert_eq!((c.count, c.last_ms()), (2, Some(5.0)));
    }
}
