//! The app's state, apart from the logic that changes it: what is persisted between runs
//! ([`PersistedState`]), the episode on screen ([`CurrentEpisode`]), the flow predictions
//! ([`FlowPanel`]) and the step slider ([`Playback`]).
//!
//! A leaf module: it depends on the widgets' state types, never on the panels or the 3D scene
//! builder, so [`crate::scene3d`] can read it without an import cycle.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use lilac_core::format::LoadedEpisode;
use lilac_core::geometry::PointCloud;
use lilac_core::visual_prompt::PromptErrorLabel;
use serde::{Deserialize, Serialize};

use crate::editor::ArrowEditor;
use crate::flow_worker::{FlowResult, FlowSlot, FlowWorker};
use crate::image_view::ImageViewState;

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
    /// Triage the MLLM's arrow before its flow is predicted ([`lilac_core::triage`], the
    /// thresholds of `TriageConfig::CHOSEN`): off by default, so the MLLM slot shows what the
    /// model does with the MLLM's arrow as it is.
    pub triage_mllm: bool,
    /// Steps per second while playing evenly spaced (at speed 1×).
    pub play_rate_hz: f32,
    /// Playback speed, 0.25×–4×.
    pub play_speed: f32,
    /// Start again after the last step (the default: a one-shot playback reads as a partial path).
    pub play_loop: bool,
    /// Play at the plan's own timing (its time parameterisation) instead of evenly spaced steps.
    pub play_real_time: bool,
    /// The ghost trail: the robot at every n-th other step as outlines (0 = off).
    pub ghost_every: usize,
    /// The joint panel window (View → Joint panel).
    pub show_joint_panel: bool,
    /// The labelling mode's annotator name, auto-advance and keys.
    pub labelling: super::labelling::LabellingSettings,
    /// Which proposer "Ask MLLM" asks (never the API key).
    pub ask: super::ask::AskSettings,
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
            triage_mllm: false,
            play_rate_hz: 3.0,
            play_speed: 1.0,
            play_loop: true,
            play_real_time: false,
            show_joint_panel: false,
            ghost_every: 0,
            labelling: Default::default(),
            ask: Default::default(),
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
    /// Why the query points could not be resampled in the edited box (shown over the views);
    /// the previous points stay in use meanwhile.
    pub query_warning: Option<String>,
    /// The track selected in the image or 3D view (index of its query point), highlighted in both.
    pub selected_track: Option<usize>,
    /// The pixel of the cloud point under the cursor in the 3D view (marked in the image view).
    pub cloud_hover_px: Option<[f64; 2]>,
    pub instruction: String,
    pub notes: String,
    pub label: Option<PromptErrorLabel>,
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

/// Step slider and playback.
#[derive(Clone, Debug, Default)]
pub struct Playback {
    pub step: usize,
    pub playing: bool,
    /// Evenly spaced: time since the last step change, seconds.
    pub accumulated_s: f64,
    /// Real time: the plan's clock since step 0's waypoint, seconds.
    pub time_s: f64,
}

/// How long the last step is held before a loop starts again, seconds of plan time.
pub const LOOP_HOLD_S: f64 = 0.5;

impl Playback {
    /// Advances by `dt_s` seconds (already scaled by the speed) over `horizon` steps: evenly
    /// spaced at `rate_hz`, or, with `step_times_s` (one per step, non-decreasing), at the plan's
    /// timing. Wraps to step 0 when `looped`, else stops at the last step.
    pub fn advance(
        &mut self,
        dt_s: f64,
        horizon: usize,
        rate_hz: f64,
        step_times_s: Option<&[f64]>,
        looped: bool,
    ) {
        let last = horizon.max(1) - 1;
        match step_times_s.filter(|t| t.len() == horizon && horizon > 0) {
            Some(times) => {
                let t0 = times[0];
                let end = times[last] - t0;
                self.time_s += dt_s.max(0.0);
                if self.time_s > end + LOOP_HOLD_S {
                    if looped {
                        self.time_s = 0.0;
                    } else {
                        self.time_s = end;
                        self.playing = false;
                    }
                }
                self.step = times
                    .iter()
                    .rposition(|t| t - t0 <= self.time_s)
                    .unwrap_or(0);
            }
            None => {
                self.accumulated_s += dt_s.max(0.0);
                let period = 1.0 / rate_hz.max(0.1);
                while self.accumulated_s >= period {
                    self.accumulated_s -= period;
                    if self.step < last {
                        self.step += 1;
                    } else if looped {
                        self.step = 0;
                    } else {
                        self.playing = false;
                        self.accumulated_s = 0.0;
                        break;
                    }
                }
            }
        }
    }

    /// Jumps to `step` (the slider, the step keys): pauses and puts the plan clock there.
    pub fn seek(&mut self, step: usize, step_times_s: Option<&[f64]>) {
        self.step = step;
        self.playing = false;
        self.accumulated_s = 0.0;
        self.time_s = step_times_s
            .and_then(|t| Some(t.get(step)? - t.first()?))
            .unwrap_or(0.0);
    }
}
