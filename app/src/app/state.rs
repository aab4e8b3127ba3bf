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
    /// Steps per second while playing.
    pub play_rate_hz: f32,
    /// The joint panel window (View → Joint panel).
    pub show_joint_panel: bool,
    /// The labelling mode's annotator name, auto-advance and keys.
    pub labelling: super::labelling::LabellingSettings,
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
            show_joint_panel: false,
            labelling: Default::default(),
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
    pub accumulated_s: f64,
}
