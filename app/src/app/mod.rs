//! The LILAC Studio app: [`StudioApp`] and its frame loop, the one-way data flow
//! scene → prompt → flow → 3D → trajectory → robot → view. The UI stays thin over `lilac_core`.
//!
//! Where things are:
//! - [`state`]: the state structs (persisted settings, the episode on screen, flow results, playback);
//! - `select.rs`: opening a set and selecting an episode;
//! - `flow.rs`: asking the flow worker for predictions and collecting them;
//! - `record.rs`: recording edits in the session file;
//! - [`labelling`]: the keyboard labelling mode's queue, keys and review actions;
//! - [`ask`]: "Ask MLLM" on the current episode, off the UI thread;
//! - `kiosk.rs`: kiosk mode's reset and attract loop (timing in [`crate::kiosk`]);
//! - `files.rs`: opening dropped or picked files as a scene, downloads on the web;
//! - [`rerun_record`]: "Record to Rerun" / "Stream to Rerun" off the UI thread (native, feature
//!   `rerun`);
//! - [`crate::panels`]: one file per panel, the UI only; [`crate::theme`]: the colours.

pub mod ask;
mod files;
mod flow;
mod kiosk;
pub mod labelling;
mod record;
#[cfg(all(feature = "rerun", not(target_arch = "wasm32")))]
pub mod rerun_record;
mod select;
pub mod state;

use std::path::PathBuf;

pub use flow::{default_predictor, flow_job};
pub use state::{CurrentEpisode, FlowPanel, PersistedState, Playback};

use crate::catalog::Catalog;
use crate::flow_worker::FlowWorker;
use crate::panels;
use crate::sessions::SessionStore;

/// The app.
pub struct StudioApp {
    pub state: PersistedState,
    pub catalog: Option<Catalog>,
    pub current: Option<CurrentEpisode>,
    pub playback: Playback,
    /// Errors shown in the banner until dismissed (the UI never panics on bad data).
    pub errors: Vec<String>,
    pub open_dialog: Option<String>,
    pub sessions: SessionStore,
    pub flow: FlowPanel,
    next_cloud_id: u64,
    /// One line of feedback under the inspector (hovered pixel, export result).
    pub(crate) status: String,
    pub(crate) save_as_dialog: Option<String>,
    /// The keyboard labelling mode (queue, dialogs).
    pub labelling: labelling::Labelling,
    /// "Ask MLLM": the request in flight, its status, the typed key (memory only).
    pub ask: ask::Ask,
    /// Kiosk mode (a demo booth: `?kiosk` on the web), `None` for the normal app.
    pub kiosk: Option<crate::kiosk::KioskState>,
    /// Where the 3D view was drawn last frame (for picking in tests).
    pub view3d_rect: Option<egui::Rect>,
    /// "Record to Rerun" / "Stream to Rerun": the window, the job in flight, its outcome.
    #[cfg(all(feature = "rerun", not(target_arch = "wasm32")))]
    pub rerun: rerun_record::RerunRecorder,
}

/// No "press and hold" on touch screens. egui reads a touch held still for
/// `max_click_duration` (0.8 s by default) as a long press, a secondary click, and cancels the
/// drag it began. The app has no context menus, and a finger that rests on an arrow handle
/// before it moves must still drag it. The time is measured between frames, so on a slow
/// device (seconds per frame with a software renderer) even a prompt drag read as a long press.
/// A press now counts as a click however long it is held, until it moves.
pub fn touch_friendly_input(ctx: &egui::Context) {
    ctx.options_mut(|o| o.input_options.max_click_duration = 3600.0);
}

impl StudioApp {
    /// Creates the app; opens `path` if given, else the last path, else the bundled default scenes.
    pub fn new(cc: &eframe::CreationContext<'_>, path: Option<PathBuf>) -> Self {
        let state: PersistedState = cc
            .storage
            .and_then(|s| eframe::get_value(s, eframe::APP_KEY))
            .unwrap_or_default();
        touch_friendly_input(&cc.egui_ctx);
        if let Some(rs) = cc.wgpu_render_state.as_ref() {
            crate::render::install(rs);
            crate::web_hooks::set_backend(format!("{:?}", rs.adapter.get_info().backend));
        }
        #[cfg(not(target_arch = "wasm32"))]
        let sessions = SessionStore::open_default();
        #[cfg(target_arch = "wasm32")]
        let sessions = SessionStore::from_web_storage(
            cc.storage
                .and_then(|s| s.get_string(crate::sessions::WEB_STORAGE_KEY)),
        );
        let mut app = Self::with_state(state, sessions);
        let ctx = cc.egui_ctx.clone();
        // On the web the checkpoints load after the first frame (see `FlowWorker::new_deferred_until`),
        // and once the flow checkpoint has been downloaded where the build fetches it.
        #[cfg(target_arch = "wasm32")]
        let downloaded = {
            let ctx = ctx.clone();
            crate::web_models::start_flow_model_download(move || ctx.request_repaint())
        };
        #[cfg(not(target_arch = "wasm32"))]
        let downloaded = || true;
        app.flow.worker = Some(FlowWorker::new_deferred_until(
            downloaded,
            default_predictor,
            move || ctx.request_repaint(),
        ));
        app.ask.load_named_endpoints();
        match path {
            Some(p) => app.open_path(p),
            None => app.open_bundled(),
        }
        if let Some(config) = crate::kiosk::KioskConfig::from_query(&crate::web_hooks::url_query())
        {
            app.enable_kiosk(config, None);
        }
        app
    }

    /// An app with no window integration (tests); call `open_*` next.
    pub fn with_state(state: PersistedState, sessions: SessionStore) -> Self {
        Self {
            sessions,
            flow: FlowPanel::default(),
            save_as_dialog: None,
            state,
            catalog: None,
            current: None,
            playback: Playback::default(),
            errors: Vec::new(),
            open_dialog: None,
            next_cloud_id: 1,
            status: String::new(),
            labelling: labelling::Labelling::default(),
            ask: ask::Ask::default(),
            kiosk: None,
            view3d_rect: None,
            #[cfg(all(feature = "rerun", not(target_arch = "wasm32")))]
            rerun: Default::default(),
        }
    }

    /// Horizon of the current episode (at least 1).
    pub fn horizon(&self) -> usize {
        self.current
            .as_ref()
            .map_or(lilac_core::DEFAULT_HORIZON, |c| {
                let h = c.loaded.episode.horizon();
                if h == 0 {
                    lilac_core::DEFAULT_HORIZON
                } else {
                    h
                }
            })
    }

    /// Advances playback by `dt_s` seconds × the speed ([`Playback::advance`]); does nothing
    /// while paused. Returns whether it is playing (to request a repaint).
    pub fn advance_playback(&mut self, dt_s: f64) -> bool {
        if !self.playback.playing {
            return false;
        }
        let h = self.horizon();
        let speed = self.state.play_speed.clamp(0.25, 4.0) as f64;
        let times = self.step_times_s();
        self.playback.advance(
            dt_s * speed,
            h,
            self.state.play_rate_hz as f64,
            times.as_deref(),
            self.state.play_loop,
        );
        true
    }

    /// With real-time playback on, the plan time of each step's waypoint (the robot's slot).
    pub fn step_times_s(&self) -> Option<Vec<f64>> {
        if !self.state.play_real_time {
            return None;
        }
        let plan = self.robot_plan()?;
        (0..self.horizon())
            .map(|t| {
                let i = plan.execution.waypoint_of_step(t)?;
                plan.execution.waypoints.get(i).map(|w| w.time_s)
            })
            .collect()
    }

    /// The plan of the prediction the robot follows, when there is one.
    pub fn robot_plan(&self) -> Option<&lilac_core::hsr::HsrPlan> {
        let r = self.flow.results.get(&self.flow.robot_slot)?;
        match &r.trajectory {
            Some(Ok(t)) => Some(&t.plan),
            _ => None,
        }
    }
}

impl eframe::App for StudioApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        if self.sessions.poll() {
            self.reselect();
        }
        if self.kiosk.is_some() {
            panels::kiosk::kiosk_ui(self, ui);
            crate::web_hooks::publish(self, &ctx);
            return;
        }
        self.open_user_files(&ctx);
        self.poll_flow();
        #[cfg(all(feature = "rerun", not(target_arch = "wasm32")))]
        self.poll_rerun();
        let mut changes = self.poll_ask();
        changes.extend(panels::shortcuts::shortcuts(self, &ctx));
        self.labelling_keys(&ctx);
        self.ask_keys(&ctx);
        egui::Panel::top("menu").show(ui, |ui| panels::menu::menu_ui(self, ui));
        if !self.errors.is_empty() {
            egui::Panel::top("errors").show(ui, |ui| panels::dialogs::errors_ui(self, ui));
        }
        if self.labelling.enabled {
            egui::Panel::bottom("labelling")
                .show(ui, |ui| panels::labelling::labelling_ui(self, ui));
        }
        egui::Panel::bottom("steps").show(ui, |ui| panels::step_bar::step_bar_ui(self, ui));
        egui::Panel::left("episodes")
            .default_size(210.0)
            .show(ui, |ui| panels::episode_list::episode_list_ui(self, ui));
        egui::Panel::right("inspector")
            .default_size(300.0)
            .show(ui, |ui| {
                changes.extend(
                    egui::ScrollArea::vertical()
                        .show(ui, |ui| {
                            let mut c = panels::inspector::inspector_ui(self, ui);
                            c.extend(panels::ask::ask_ui(self, ui));
                            panels::suspicion::suspicion_ui(self, ui);
                            ui.separator();
                            panels::flow::flow_ui(self, ui);
                            panels::track::track_ui(self, ui);
                            ui.separator();
                            panels::robot::robot_ui(self, ui);
                            c
                        })
                        .inner,
                );
            });
        changes.extend(
            egui::CentralPanel::default()
                .show(ui, |ui| panels::central::central_ui(self, ui))
                .inner,
        );
        self.record(changes);
        panels::dialogs::open_dialog_ui(self, &ctx);
        panels::dialogs::save_as_dialog_ui(self, &ctx);
        panels::labelling::labelling_dialogs_ui(self, &ctx);
        panels::ask::ask_settings_ui(self, &ctx);
        panels::stats::stats_window_ui(self, &ctx);
        #[cfg(all(feature = "rerun", not(target_arch = "wasm32")))]
        panels::rerun::rerun_window_ui(self, &ctx);
        crate::web_hooks::publish(self, &ctx);
    }

    /// The session's last autosaves reach the disk before the window closes.
    #[cfg(not(target_arch = "wasm32"))]
    fn on_exit(&mut self) {
        self.sessions.flush();
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        eframe::set_value(storage, eframe::APP_KEY, &self.state);
        #[cfg(target_arch = "wasm32")]
        if !self.sessions.uses_indexed_db() {
            storage.set_string(
                crate::sessions::WEB_STORAGE_KEY,
                self.sessions.to_json_string(),
            );
        }
    }
}
