//! The LILAC Studio app: state, panels and the one-way data flow
//! scene → prompt → flow → 3D → trajectory → robot → view. The UI stays thin over `lilac_core`.

use std::path::PathBuf;
use std::sync::Arc;

use lilac_core::format::LoadedEpisode;
use lilac_core::geometry::{unproject, PointCloud};
use lilac_core::visual_prompt::PromptError;
use serde::{Deserialize, Serialize};

use std::collections::BTreeMap;

use crate::catalog::Catalog;
use crate::editor::ArrowEditor;
use crate::flow_worker::{BoxedPredictor, FlowJob, FlowResult, FlowSlot, FlowWorker};
use crate::image_view::{image_view_ui, ImageOverlay, ImageViewState, TrackOverlay};
use crate::sessions::{session_kind, Change, SessionStore};
use crate::theme::{self, slot_color};

/// State persisted between runs (eframe storage: a file natively, local storage on the web).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default)]
pub struct PersistedState {
    /// Last opened set or episode folder (`None` = bundled scenes).
    pub last_path: Option<PathBuf>,
    pub image_view: ImageViewState,
    pub camera: crate::render::OrbitCamera,
    pub show_ground_truth: bool,
    pub show_point_cloud: bool,
    pub show_robot: bool,
    /// Show inference and planning times (off in snapshot tests, where they vary).
    pub show_timings: bool,
    /// Steps per second while playing.
    pub play_rate_hz: f32,
}

impl Default for PersistedState {
    fn default() -> Self {
        Self {
            last_path: None,
            image_view: ImageViewState::default(),
            camera: crate::render::OrbitCamera::default(),
            show_ground_truth: true,
            show_point_cloud: true,
            show_robot: true,
            show_timings: true,
            play_rate_hz: 3.0,
        }
    }
}

/// The episode on screen with everything derived from it.
pub struct CurrentEpisode {
    pub index: usize,
    pub loaded: LoadedEpisode,
    pub cloud: Arc<PointCloud>,
    /// Changes whenever `cloud` does, so the GPU buffer is uploaded once per cloud.
    pub cloud_id: u64,
    pub texture: Option<egui::TextureHandle>,
    pub editor: ArrowEditor,
    /// The image and depth shared with the flow worker.
    pub rgb: Arc<lilac_core::scene::RgbImage>,
    pub depth: Option<Arc<lilac_core::scene::DepthMap>>,
    /// Step-0 query points given to the flow model.
    pub query_points: Vec<[f64; 2]>,
    pub instruction: String,
    pub notes: String,
    pub label: Option<PromptError>,
}

/// Flow predictions for the current episode: no arrow, MLLM arrow, edited arrow.
pub struct FlowPanel {
    pub worker: Option<FlowWorker>,
    pub results: BTreeMap<FlowSlot, FlowResult>,
    pub generation: u64,
    /// Regenerate while a handle is dragged.
    pub live: bool,
    pub show: BTreeMap<FlowSlot, bool>,
    /// Whose trajectory the robot follows.
    pub robot_slot: FlowSlot,
}

impl Default for FlowPanel {
    fn default() -> Self {
        Self {
            worker: None,
            results: BTreeMap::new(),
            generation: 0,
            live: true,
            show: FlowSlot::ALL
                .iter()
                .map(|s| (*s, *s != FlowSlot::NoArrow))
                .collect(),
            robot_slot: FlowSlot::Edited,
        }
    }
}

/// The bundled flow model, or the arrow baseline (with the reason) when there is none.
pub fn default_predictor() -> (BoxedPredictor, Option<String>) {
    use lilac_core::baselines::ArrowBaseline;
    match crate::catalog::bundled_flow_model() {
        Some(bytes) => match lilac_core::model::LilacModel::from_bytes(bytes) {
            Ok(m) => (Box::new(m), None),
            Err(e) => (
                Box::new(ArrowBaseline),
                Some(format!(
                    "the bundled flow model cannot be loaded ({e}); using the arrow baseline"
                )),
            ),
        },
        None => (
            Box::new(ArrowBaseline),
            Some("this build has no bundled flow model; using the arrow baseline".into()),
        ),
    }
}

/// Step slider and playback.
#[derive(Clone, Debug, Default)]
pub struct Playback {
    pub step: usize,
    pub playing: bool,
    pub accumulated_s: f64,
}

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
    status: String,
    save_as_dialog: Option<String>,
}

impl StudioApp {
    /// Creates the app; opens `path` if given, else the last path, else the bundled default scenes.
    pub fn new(cc: &eframe::CreationContext<'_>, path: Option<PathBuf>) -> Self {
        let state: PersistedState = cc
            .storage
            .and_then(|s| eframe::get_value(s, eframe::APP_KEY))
            .unwrap_or_default();
        if let Some(rs) = cc.wgpu_render_state.as_ref() {
            crate::render::install(rs);
        }
        #[cfg(not(target_arch = "wasm32"))]
        let sessions = SessionStore::open_default();
        #[cfg(target_arch = "wasm32")]
        let sessions = SessionStore::from_web_storage(
            cc.storage
                .and_then(|s| s.get_string(crate::sessions::WEB_STORAGE_KEY)),
        );
        let mut app = Self::with_state(state, sessions);
        let (predictor, warning) = default_predictor();
        app.errors.extend(warning);
        let ctx = cc.egui_ctx.clone();
        app.flow.worker = Some(FlowWorker::new(predictor, move || ctx.request_repaint()));
        match path {
            Some(p) => app.open_path(p),
            None => app.open_bundled(),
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
        }
    }

    /// Opens the bundled default scenes.
    pub fn open_bundled(&mut self) {
        match Catalog::bundled() {
            Ok(c) => {
                self.state.last_path = None;
                self.set_catalog(c);
            }
            Err(e) => self.errors.push(format!("{e:#}")),
        }
    }

    /// Opens loose files (colour, optional depth, intrinsics).
    #[cfg(not(target_arch = "wasm32"))]
    pub fn open_loose(&mut self, args: &crate::cli::LooseArgs) {
        match Catalog::loose(args) {
            Ok(c) => self.set_catalog(c),
            Err(e) => self
                .errors
                .push(format!("cannot open {}: {e:#}", args.rgb.display())),
        }
    }

    /// Opens a set or an episode folder; errors go to the banner.
    pub fn open_path(&mut self, path: PathBuf) {
        match Catalog::open(&path) {
            Ok(c) => {
                self.state.last_path = Some(path);
                self.set_catalog(c);
            }
            Err(e) => self
                .errors
                .push(format!("cannot open {}: {e:#}", path.display())),
        }
    }

    fn set_catalog(&mut self, catalog: Catalog) {
        self.current = None;
        let empty = catalog.entries.is_empty();
        self.catalog = Some(catalog);
        if empty {
            self.errors.push("this set has no episodes".into());
        } else {
            self.select(0);
        }
    }

    /// Loads entry `i` of the catalog.
    pub fn select(&mut self, i: usize) {
        let Some(catalog) = &self.catalog else { return };
        match catalog.load(i) {
            Ok(loaded) => {
                let cloud = match &loaded.scene.depth {
                    Some(d) => unproject(d, &loaded.scene.rgb, &loaded.scene.camera),
                    None => PointCloud::default(),
                };
                let mllm = loaded.episode.mllm_arrow();
                let key = catalog.key();
                let saved = self.sessions.session().episode(&key, &loaded.episode.id);
                let (edited, instruction, notes, label) = match saved {
                    Some(s) => (
                        s.edited_arrow,
                        s.edited_instruction.clone(),
                        s.notes.clone(),
                        s.error_label,
                    ),
                    None => (
                        mllm,
                        loaded.episode.instruction.clone(),
                        String::new(),
                        loaded.episode.prompt_error(),
                    ),
                };
                self.next_cloud_id += 1;
                let query_points = lilac_core::flow::default_query_points(&loaded.episode, 32);
                self.current = Some(CurrentEpisode {
                    rgb: Arc::new(loaded.scene.rgb.clone()),
                    depth: loaded.scene.depth.clone().map(Arc::new),
                    query_points,
                    index: i,
                    cloud: Arc::new(cloud),
                    cloud_id: self.next_cloud_id,
                    texture: None,
                    editor: ArrowEditor::restored(mllm, edited),
                    instruction,
                    notes,
                    label,
                    loaded,
                });
                self.playback = Playback::default();
                self.state.camera = match self.current.as_ref().map(|c| c.cloud.clone()) {
                    Some(cloud) if !cloud.is_empty() => {
                        // From the side and above, so the robot (whose head holds the camera) and the scene both show.
                        let mut c = crate::render::OrbitCamera::framing_point_cloud(&cloud);
                        c.yaw = -0.8;
                        c.pitch = 0.45;
                        c.distance *= 1.7;
                        c
                    }
                    _ => crate::render::OrbitCamera::default(),
                };
                self.flow.results.clear();
                self.request_flow(&FlowSlot::ALL);
            }
            Err(e) => {
                let id = catalog
                    .entries
                    .get(i)
                    .map_or("?", |e| e.id.as_str())
                    .to_string();
                self.errors.push(format!("cannot load episode {id}: {e:#}"));
            }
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

    fn menu_ui(&mut self, ui: &mut egui::Ui) {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| {
                if ui.button("Open…").clicked() {
                    self.open_dialog = Some(
                        self.state
                            .last_path
                            .as_ref()
                            .map(|p| p.display().to_string())
                            .unwrap_or_default(),
                    );
                    ui.close();
                }
                #[cfg(not(target_arch = "wasm32"))]
                if ui.button("Save session as…").clicked() {
                    self.save_as_dialog = Some(self.sessions.location());
                    ui.close();
                }
                if ui.button("Open bundled default scenes").clicked() {
                    self.open_bundled();
                    ui.close();
                }
                #[cfg(not(target_arch = "wasm32"))]
                if ui.button("Quit").clicked() {
                    ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
                }
            });
            ui.menu_button("View", |ui| {
                ui.checkbox(&mut self.state.show_ground_truth, "Ground-truth tracks");
                ui.checkbox(&mut self.state.show_point_cloud, "Point cloud");
                ui.checkbox(&mut self.state.show_robot, "Robot");
                ui.checkbox(&mut self.state.show_timings, "Timings");
                if ui.button("Reset image zoom").clicked() {
                    self.state.image_view.zoom = 1.0;
                    self.state.image_view.pan = [0.0, 0.0];
                }
                if ui.button("Reset 3D camera").clicked() {
                    self.state.camera = crate::render::OrbitCamera::default();
                }
            });
            ui.separator();
            if let Some(c) = &self.catalog {
                ui.label(egui::RichText::new(c.label()).weak());
            }
        });
    }

    fn open_dialog_ui(&mut self, ctx: &egui::Context) {
        let Some(text) = &mut self.open_dialog else {
            return;
        };
        let mut open = true;
        let mut chosen = None;
        egui::Window::new("Open a set or an episode")
            .collapsible(false)
            .open(&mut open)
            .show(ctx, |ui| {
                ui.label("Folder with dataset.json (a set) or episode.json (one episode):");
                let r = ui.add(
                    egui::TextEdit::singleline(text)
                        .desired_width(420.0)
                        .hint_text("/path/to/set"),
                );
                let enter = r.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
                if ui.button("Open").clicked() || enter {
                    chosen = Some(PathBuf::from(text.trim()));
                }
            });
        if let Some(p) = chosen {
            self.open_dialog = None;
            self.open_path(p);
        } else if !open {
            self.open_dialog = None;
        }
    }

    fn save_as_dialog_ui(&mut self, ctx: &egui::Context) {
        let Some(text) = &mut self.save_as_dialog else {
            return;
        };
        let mut open = true;
        let mut chosen = None;
        egui::Window::new("Save session as")
            .collapsible(false)
            .open(&mut open)
            .show(ctx, |ui| {
                ui.label("Session file (JSON); an unreadable file there is never overwritten:");
                ui.add(egui::TextEdit::singleline(text).desired_width(420.0));
                if ui.button("Save").clicked() {
                    chosen = Some(PathBuf::from(text.trim()));
                }
            });
        if let Some(_p) = chosen {
            self.save_as_dialog = None;
            #[cfg(not(target_arch = "wasm32"))]
            self.sessions.save_as(&_p);
        } else if !open {
            self.save_as_dialog = None;
        }
    }

    fn errors_ui(&mut self, ui: &mut egui::Ui) {
        let mut dismiss = None;
        for (i, e) in self.errors.iter().enumerate() {
            ui.horizontal(|ui| {
                ui.colored_label(theme::ERROR_RED, format!("Error: {e}"));
                if ui.small_button("Dismiss").clicked() {
                    dismiss = Some(i);
                }
            });
        }
        if let Some(i) = dismiss {
            self.errors.remove(i);
        }
    }

    fn episode_list_ui(&mut self, ui: &mut egui::Ui) {
        let Some(catalog) = &self.catalog else {
            ui.label("Nothing open. File → Open…");
            return;
        };
        let current = self.current.as_ref().map(|c| c.index);
        let mut chosen = None;
        ui.horizontal(|ui| {
            if ui.button("< Prev").clicked() {
                chosen = current.map(|i| i.saturating_sub(1));
            }
            if ui.button("Next >").clicked() {
                chosen = current.map(|i| (i + 1).min(catalog.entries.len().saturating_sub(1)));
            }
        });
        ui.label(format!("{} episodes", catalog.entries.len()));
        egui::ScrollArea::vertical().show_rows(ui, 18.0, catalog.entries.len(), |ui, range| {
            for i in range {
                let e = &catalog.entries[i];
                let text = if e.split.is_empty() {
                    e.id.clone()
                } else {
                    format!("{}  ({})", e.id, e.split)
                };
                if ui.selectable_label(current == Some(i), text).clicked() {
                    chosen = Some(i);
                }
            }
        });
        if let Some(i) = chosen {
            if Some(i) != current {
                self.select(i);
            }
        }
    }

    /// Asks the worker for new predictions of `slots` for the current episode.
    pub fn request_flow(&mut self, slots: &[FlowSlot]) {
        let horizon = self.horizon();
        if let Some(cur) = &mut self.current {
            if cur.loaded.episode.tracks.is_empty() && cur.loaded.episode.target_bbox.is_none() {
                // No tracks and no box: query points follow the arrow's start.
                let mut ep = cur.loaded.episode.clone();
                ep.visual_prompt = cur.editor.edited.map(|a| lilac_core::format::PromptRecord {
                    start: a.start,
                    end: a.end,
                    source: "user".into(),
                });
                cur.query_points = lilac_core::flow::default_query_points(&ep, 32);
            }
        }
        let (Some(cur), Some(worker)) = (&self.current, &mut self.flow.worker) else {
            return;
        };
        if cur.query_points.is_empty() {
            return;
        }
        for &slot in slots {
            self.flow.generation += 1;
            let arrow = match slot {
                FlowSlot::NoArrow => None,
                FlowSlot::Mllm => cur.editor.mllm,
                FlowSlot::Edited => cur.editor.edited,
            };
            worker.submit(FlowJob {
                generation: self.flow.generation,
                slot,
                episode_id: cur.loaded.episode.id.clone(),
                rgb: cur.rgb.clone(),
                camera: cur.loaded.scene.camera,
                instruction: cur.instruction.clone(),
                arrow,
                query_points: cur.query_points.clone(),
                horizon,
                depth: cur.depth.clone(),
                world_from_camera: cur.loaded.episode.world_from_camera,
            });
        }
    }

    /// Collects finished predictions for the current episode.
    pub fn poll_flow(&mut self) {
        let Some(worker) = &mut self.flow.worker else {
            return;
        };
        let results = worker.poll();
        let Some(cur) = &self.current else { return };
        for r in results {
            if r.episode_id != cur.loaded.episode.id {
                continue;
            }
            if let Err(e) = &r.tracks {
                self.errors.push(format!("flow ({}): {e}", r.slot.label()));
            }
            let newer = self
                .flow
                .results
                .get(&r.slot)
                .is_none_or(|old| old.generation < r.generation);
            if newer {
                self.flow.results.insert(r.slot, r);
            }
        }
    }

    /// ADE (px) of a slot's prediction against the ground truth, when both exist.
    pub fn slot_ade(&self, slot: FlowSlot) -> Option<f64> {
        let cur = self.current.as_ref()?;
        let ep = &cur.loaded.episode;
        if ep.tracks.is_empty() {
            return None;
        }
        let pred = self.flow.results.get(&slot)?.tracks.as_ref().ok()?;
        let mut acc = lilac_core::metrics::MetricsAccumulator::new();
        acc.add_episode(pred, &ep.tracks, ep.visibility.as_deref(), 1.0)
            .ok()?;
        let m = acc.finish();
        m.ade_px.is_finite().then_some(m.ade_px)
    }

    fn flow_ui(&mut self, ui: &mut egui::Ui) {
        ui.label("Flow");
        let Some(worker) = &self.flow.worker else {
            ui.label("No flow predictor.");
            return;
        };
        let busy = worker.busy();
        let name = worker.name().to_string();
        ui.horizontal(|ui| {
            if ui
                .button("Generate")
                .on_hover_text("Regenerate the flow for the current arrows and instruction")
                .clicked()
            {
                self.request_flow(&FlowSlot::ALL);
            }
            ui.checkbox(&mut self.flow.live, "live while dragging");
            if busy {
                ui.spinner();
            }
        });
        ui.small(format!("model: {name}"));
        if self
            .current
            .as_ref()
            .is_some_and(|c| c.query_points.is_empty())
        {
            ui.colored_label(
                theme::NOTICE_ORANGE,
                "No query points (no tracks, box or arrow).",
            );
        }
        egui::Grid::new("flow_slots").num_columns(3).show(ui, |ui| {
            for slot in FlowSlot::ALL {
                let mut on = self.flow.show.get(&slot).copied().unwrap_or(false);
                let text = egui::RichText::new(slot.label()).color(slot_color(slot));
                if ui.checkbox(&mut on, text).changed() {
                    self.flow.show.insert(slot, on);
                }
                match self.slot_ade(slot) {
                    Some(ade) => ui.monospace(format!("ADE {ade:6.2} px")),
                    None => ui.label(""),
                };
                match self.flow.results.get(&slot) {
                    Some(r) if self.state.show_timings => {
                        ui.small(format!("{:.1} ms", r.duration_ms))
                    }
                    _ => ui.label(""),
                };
                ui.end_row();
            }
        });
        if self
            .current
            .as_ref()
            .is_some_and(|c| !c.loaded.episode.tracks.is_empty())
        {
            ui.small("ADE against the episode's ground-truth tracks (δ = 1 px).");
        }
    }

    fn robot_ui(&mut self, ui: &mut egui::Ui) {
        ui.label("Trajectory and robot");
        let Some(cur) = &self.current else { return };
        if cur.depth.is_none() {
            ui.label("This episode has no depth: the flow cannot be lifted to 3D.");
            return;
        }
        egui::ComboBox::from_label("robot follows")
            .selected_text(self.flow.robot_slot.label())
            .show_ui(ui, |ui| {
                for slot in FlowSlot::ALL {
                    ui.selectable_value(&mut self.flow.robot_slot, slot, slot.label());
                }
            });
        let Some(result) = self.flow.results.get(&self.flow.robot_slot) else {
            ui.label("No flow yet.");
            return;
        };
        match &result.trajectory {
            None => {
                ui.label("No trajectory.");
            }
            Some(Err(e)) => {
                ui.colored_label(theme::ERROR_RED, format!("Trajectory failed: {e}"));
            }
            Some(Ok(traj)) => {
                let plan = &traj.plan;
                let timing = if self.state.show_timings {
                    format!(" · {:.1} ms", result.trajectory_ms)
                } else {
                    String::new()
                };
                ui.small(format!(
                    "{} trajectory · {} waypoints · {:.0} % reachable · {:.1} s · grasp {:?}{timing}",
                    if traj.refined { "refined" } else { "coarse" },
                    plan.waypoints.len(),
                    100.0 * plan.reachable_fraction(),
                    plan.trajectory.duration_s(),
                    traj.grasp,
                ));
                let unreachable: Vec<String> = plan
                    .waypoints
                    .iter()
                    .enumerate()
                    .filter(|(_, w)| !w.reachable)
                    .map(|(t, _)| t.to_string())
                    .collect();
                if !unreachable.is_empty() {
                    ui.colored_label(
                        theme::UNREACHABLE_ORANGE,
                        format!("Unreachable waypoints: steps {}", unreachable.join(", ")),
                    );
                }
                let mut limits: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
                for (t, w) in plan.waypoints.iter().enumerate() {
                    for j in &w.limit_hits {
                        limits.entry(j.as_str()).or_default().push(t);
                    }
                }
                for (joint, steps) in limits {
                    let steps: Vec<String> = steps.iter().map(|t| t.to_string()).collect();
                    ui.colored_label(
                        theme::JOINT_LIMIT_YELLOW,
                        format!("{joint} at its limit in steps {}", steps.join(", ")),
                    );
                }
                if let Some(gt) = &cur.loaded.episode.ee_trajectory {
                    if let Some(e) = lilac_core::pipeline::ground_truth_error(&traj.ee_poses, gt) {
                        // Shown as before this refactor (the whole-window snapshot holds it): the
                        // rotation is in radians although the label says °.
                        ui.small(format!(
                            "vs ground truth: mean {:.1} mm, {:.2}°",
                            1000.0 * e.mean_translation_m,
                            e.mean_rotation_rad
                        ));
                    }
                }
                let id = cur.loaded.episode.id.clone();
                let json = crate::trajectory_export::to_json(&id, traj);
                let csv = crate::trajectory_export::to_csv(traj);
                ui.horizontal(|ui| {
                    if ui.button("Copy JSON").clicked() {
                        ui.ctx().copy_text(json.clone());
                    }
                    if ui.button("Copy CSV").clicked() {
                        ui.ctx().copy_text(csv.clone());
                    }
                    #[cfg(not(target_arch = "wasm32"))]
                    if ui.button("Export JSON + CSV").clicked() {
                        let dir = std::path::Path::new(lilac_core::session::DEFAULT_SESSION_DIR);
                        self.status =
                            match crate::trajectory_export::write_files(dir, &id, &json, &csv) {
                                Ok(base) => format!("wrote {}.json and .csv", base.display()),
                                Err(e) => format!("export failed: {e}"),
                            };
                    }
                });
            }
        }
    }

    /// Records changes in the session and autosaves.
    pub fn record(&mut self, changes: Vec<Change>) {
        if changes.is_empty() {
            return;
        }
        let (Some(cur), Some(catalog)) = (&self.current, &self.catalog) else {
            return;
        };
        let key = catalog.key();
        let entry = self.sessions.session_mut().episode_or_insert(
            &key,
            &cur.loaded.episode.id,
            cur.editor.mllm,
            &cur.loaded.episode.instruction,
        );
        let mut regenerate = Vec::new();
        for c in &changes {
            match c {
                Change::Arrow(_) | Change::Undo(_) if !regenerate.contains(&FlowSlot::Edited) => {
                    regenerate.push(FlowSlot::Edited)
                }
                Change::Instruction(_) => regenerate = FlowSlot::ALL.to_vec(),
                _ => {}
            }
        }
        for c in changes {
            match c {
                Change::Arrow(e) => entry.edit_arrow(session_kind(e.kind), e.after),
                Change::Undo(e) => entry.edit_arrow(session_kind(e.kind), e.before),
                Change::Instruction(t) => entry.edit_instruction(&t),
                Change::Notes(t) => entry.set_notes(&t),
                Change::Label(l) => entry.set_error_label(l),
            }
        }
        self.sessions.save();
        self.request_flow(&regenerate);
    }

    fn inspector_ui(&mut self, ui: &mut egui::Ui) -> Vec<Change> {
        let mut changes = Vec::new();
        let Some(cur) = &mut self.current else {
            return changes;
        };
        let ep = &cur.loaded.episode;
        ui.heading(&ep.id);
        ui.label(format!(
            "{}×{} px · {} · {} tracked points",
            ep.camera.width,
            ep.camera.height,
            if cur.loaded.scene.depth.is_some() {
                "depth"
            } else {
                "no depth"
            },
            ep.num_points()
        ));
        ui.separator();
        let label = ui.label("Instruction");
        let r = ui
            .add(
                egui::TextEdit::multiline(&mut cur.instruction)
                    .desired_rows(2)
                    .desired_width(f32::INFINITY),
            )
            .labelled_by(label.id);
        if r.lost_focus() {
            changes.push(Change::Instruction(cur.instruction.clone()));
        }
        ui.separator();
        ui.label("Visual prompt (arrow)");
        let ed = &mut cur.editor;
        match &ed.edited {
            Some(a) => ui.monospace(format!(
                "start ({:.1}, {:.1})  end ({:.1}, {:.1})  {:.1} px",
                a.start[0],
                a.start[1],
                a.end[0],
                a.end[1],
                a.length_px()
            )),
            None => ui.label("none"),
        };
        ui.label(match (&ed.mllm, ed.is_modified()) {
            (None, _) => "The MLLM drew no arrow.",
            (Some(_), false) => "As drawn by the MLLM.",
            (Some(_), true) => "Edited (MLLM arrow shown in orange).",
        });
        ui.horizontal_wrapped(|ui| {
            if ui
                .add_enabled(ed.is_modified(), egui::Button::new("Reset to MLLM"))
                .clicked()
            {
                changes.extend(ed.reset().map(Change::Arrow));
            }
            if ui
                .add_enabled(ed.can_undo(), egui::Button::new("Undo"))
                .clicked()
            {
                changes.extend(ed.undo().map(Change::Undo));
            }
            if ui
                .add_enabled(ed.can_redo(), egui::Button::new("Redo"))
                .clicked()
            {
                changes.extend(ed.redo().map(Change::Arrow));
            }
            ui.toggle_value(&mut self.state.image_view.draw_mode, "Draw new");
            if ui
                .add_enabled(ed.edited.is_some(), egui::Button::new("Remove"))
                .clicked()
            {
                changes.extend(ed.delete().map(Change::Arrow));
            }
        });
        ui.small("Drag the handles; arrow keys nudge the selected handle (Shift: 10 px, Tab: switch); Ctrl+Z / Ctrl+Shift+Z.");
        ui.separator();
        let label_title = ui.label("Prompt error label");
        let label_before = cur.label;
        egui::ComboBox::from_id_salt("error_label")
            .selected_text(cur.label.map_or("unlabelled", |l| l.as_str()))
            .show_ui(ui, |ui| {
                ui.selectable_value(&mut cur.label, None, "unlabelled");
                for l in PromptError::ALL {
                    ui.selectable_value(&mut cur.label, Some(l), l.as_str());
                }
            })
            .response
            .labelled_by(label_title.id);
        if cur.label != label_before {
            changes.push(Change::Label(cur.label));
        }
        if let Some(truth) = ep.visual_prompt_error.as_deref() {
            ui.small(format!("Recorded in the episode: {truth}"));
        }
        let notes_label = ui.label("Notes");
        if ui
            .add(
                egui::TextEdit::multiline(&mut cur.notes)
                    .desired_rows(3)
                    .desired_width(f32::INFINITY),
            )
            .labelled_by(notes_label.id)
            .changed()
        {
            changes.push(Change::Notes(cur.notes.clone()));
        }
        ui.separator();
        ui.small(format!(
            "Session: {} ({} saves)",
            self.sessions.location(),
            self.sessions.saves
        ));
        if let Some(e) = &self.sessions.last_error {
            ui.colored_label(theme::ERROR_RED, e);
        }
        if !self.status.is_empty() {
            ui.small(&self.status);
        }
        changes
    }

    fn step_bar_ui(&mut self, ui: &mut egui::Ui) {
        let h = self.horizon();
        ui.horizontal(|ui| {
            let label = if self.playback.playing {
                "Pause"
            } else {
                "Play"
            };
            if ui.button(label).clicked() {
                self.playback.playing = !self.playback.playing;
            }
            let mut step = self.playback.step.min(h - 1);
            ui.add(egui::Slider::new(&mut step, 0..=h - 1).text("step"));
            if step != self.playback.step {
                self.playback.step = step;
                self.playback.playing = false;
            }
            ui.add(egui::Slider::new(&mut self.state.play_rate_hz, 0.5..=12.0).text("steps/s"));
        });
        if self.playback.playing {
            let dt = ui.input(|i| i.stable_dt as f64);
            self.playback.accumulated_s += dt;
            let period = 1.0 / self.state.play_rate_hz.max(0.1) as f64;
            while self.playback.accumulated_s >= period {
                self.playback.accumulated_s -= period;
                self.playback.step = (self.playback.step + 1) % h;
            }
            ui.ctx().request_repaint();
        }
    }

    fn shortcuts(&mut self, ctx: &egui::Context) -> Vec<Change> {
        let mut changes = Vec::new();
        let Some(cur) = &mut self.current else {
            return changes;
        };
        let typing = ctx.egui_wants_keyboard_input();
        if typing {
            return changes;
        }
        let (undo, redo) = ctx.input_mut(|i| {
            let redo = i.consume_shortcut(&egui::KeyboardShortcut::new(
                egui::Modifiers::COMMAND | egui::Modifiers::SHIFT,
                egui::Key::Z,
            )) || i.consume_shortcut(&egui::KeyboardShortcut::new(
                egui::Modifiers::COMMAND,
                egui::Key::Y,
            ));
            let undo = i.consume_shortcut(&egui::KeyboardShortcut::new(
                egui::Modifiers::COMMAND,
                egui::Key::Z,
            ));
            (undo, redo)
        });
        if undo {
            changes.extend(cur.editor.undo().map(Change::Undo));
        }
        if redo {
            changes.extend(cur.editor.redo().map(Change::Arrow));
        }
        changes
    }

    fn central_ui(&mut self, ui: &mut egui::Ui) -> Vec<Change> {
        let mut changes = Vec::new();
        let Some(cur) = &mut self.current else {
            ui.centered_and_justified(|ui| ui.label("Open a set or an episode: File → Open…"));
            return changes;
        };
        let rgb = &cur.loaded.scene.rgb;
        let size = [rgb.width(), rgb.height()];
        let texture = cur.texture.get_or_insert_with(|| {
            let img =
                egui::ColorImage::from_rgb([size[0] as usize, size[1] as usize], rgb.as_raw());
            ui.ctx().load_texture(
                format!("episode-{}", cur.loaded.episode.id),
                img,
                egui::TextureOptions::NEAREST,
            )
        });
        let texture = texture.clone();
        let gt = cur.loaded.episode.tracks.clone();
        let mut tracks = Vec::new();
        if self.state.show_ground_truth && !gt.is_empty() {
            tracks.push(TrackOverlay {
                tracks: &gt,
                color: theme::GROUND_TRUTH,
                dashed: true,
            });
        }
        let predicted: Vec<(FlowSlot, Vec<Vec<[f64; 2]>>)> = self
            .flow
            .results
            .iter()
            .filter(|(slot, _)| self.flow.show.get(slot).copied().unwrap_or(false))
            .filter_map(|(slot, r)| r.tracks.as_ref().ok().map(|t| (*slot, t.clone())))
            .collect();
        for (slot, t) in &predicted {
            tracks.push(TrackOverlay {
                tracks: t,
                color: slot_color(*slot),
                dashed: false,
            });
        }
        let mut live_drag = false;
        let overlay = ImageOverlay {
            target_bbox: cur.loaded.episode.target_bbox,
            tracks,
            step: self.playback.step,
        };
        let avail = ui.available_size();
        let wide = avail.x >= avail.y * 0.9;
        let layout = if wide {
            egui::Layout::left_to_right(egui::Align::Min)
        } else {
            egui::Layout::top_down(egui::Align::Min)
        };
        let half = if wide {
            egui::vec2(avail.x / 2.0 - 4.0, avail.y)
        } else {
            egui::vec2(avail.x, avail.y / 2.0 - 4.0)
        };
        ui.with_layout(layout, |ui| {
            ui.allocate_ui(half, |ui| {
                let out = image_view_ui(
                    ui,
                    &texture,
                    size,
                    &mut self.state.image_view,
                    &mut cur.editor,
                    &overlay,
                );
                changes.extend(out.edit.map(Change::Arrow));
                live_drag = out.dragging;
                if let Some(px) = out.hover_px {
                    self.status = format!("pixel ({:.1}, {:.1})", px[0], px[1]);
                }
            });
            ui.allocate_ui(half, |ui| {
                let scene = crate::scene3d::build_view_scene(
                    cur,
                    self.playback.step,
                    &self.state,
                    &self.flow,
                );
                crate::view3d::view3d_ui(ui, &mut self.state.camera, scene);
            });
        });
        if live_drag && self.flow.live {
            self.request_flow(&[FlowSlot::Edited]);
        }
        changes
    }
}

impl eframe::App for StudioApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        self.poll_flow();
        let mut changes = self.shortcuts(&ctx);
        egui::Panel::top("menu").show(ui, |ui| self.menu_ui(ui));
        if !self.errors.is_empty() {
            egui::Panel::top("errors").show(ui, |ui| self.errors_ui(ui));
        }
        egui::Panel::bottom("steps").show(ui, |ui| self.step_bar_ui(ui));
        egui::Panel::left("episodes")
            .default_size(210.0)
            .show(ui, |ui| self.episode_list_ui(ui));
        egui::Panel::right("inspector")
            .default_size(300.0)
            .show(ui, |ui| {
                changes.extend(
                    egui::ScrollArea::vertical()
                        .show(ui, |ui| {
                            let c = self.inspector_ui(ui);
                            ui.separator();
                            self.flow_ui(ui);
                            ui.separator();
                            self.robot_ui(ui);
                            c
                        })
                        .inner,
                );
            });
        changes.extend(
            egui::CentralPanel::default()
                .show(ui, |ui| self.central_ui(ui))
                .inner,
        );
        self.record(changes);
        self.open_dialog_ui(&ctx);
        self.save_as_dialog_ui(&ctx);
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        eframe::set_value(storage, eframe::APP_KEY, &self.state);
        #[cfg(target_arch = "wasm32")]
        storage.set_string(
            crate::sessions::WEB_STORAGE_KEY,
            self.sessions.to_json_string(),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::editor::Handle;

    #[test]
    fn edits_autosave_and_reopen_restores_them() {
        let path =
            std::env::temp_dir().join(format!("lilac-app-session-{}.json", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let mut app = StudioApp::with_state(PersistedState::default(), SessionStore::open(&path));
        app.open_bundled();
        assert!(app.errors.is_empty(), "{:?}", app.errors);
        let cur = app.current.as_mut().expect("the bundled scene opens");
        let id = cur.loaded.episode.id.clone();
        let edit = cur
            .editor
            .nudge(Handle::End, [5.0, -2.0])
            .expect("the first bundled episode has an arrow");
        let edited = cur.editor.edited;
        app.record(vec![
            Change::Arrow(edit),
            Change::Notes("end point too short".into()),
        ]);
        assert_eq!(app.sessions.saves, 1);

        let saved = lilac_core::session::Session::load(&path).expect("the session was written");
        let entry = saved
            .episode("bundled:default-set", &id)
            .expect("an entry for the episode");
        assert_eq!(entry.edited_arrow, edited);
        assert_eq!(entry.history.len(), 1);
        assert_eq!(entry.notes, "end point too short");

        let mut reopened =
            StudioApp::with_state(PersistedState::default(), SessionStore::open(&path));
        reopened.open_bundled();
        let cur = reopened
            .current
            .as_ref()
            .expect("the bundled scene opens again");
        assert_eq!(cur.editor.edited, edited);
        assert!(cur.editor.is_modified());
        assert_eq!(cur.notes, "end point too short");
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn an_unreadable_session_is_reported_and_left_untouched() {
        let path =
            std::env::temp_dir().join(format!("lilac-app-bad-session-{}.json", std::process::id()));
        std::fs::write(&path, "{ not json").expect("write the test file");
        let mut app = StudioApp::with_state(PersistedState::default(), SessionStore::open(&path));
        assert!(app.sessions.last_error.is_some());
        app.open_bundled();
        let cur = app.current.as_mut().expect("the bundled scene opens");
        let edit = cur
            .editor
            .nudge(Handle::Start, [1.0, 0.0])
            .expect("an arrow to nudge");
        app.record(vec![Change::Arrow(edit)]);
        assert_eq!(app.sessions.saves, 0);
        assert!(app.sessions.last_error.is_some());
        assert_eq!(
            std::fs::read_to_string(&path).expect("still there"),
            "{ not json"
        );
        let _ = std::fs::remove_file(&path);
    }
}
