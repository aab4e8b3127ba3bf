//! Opening a source of episodes (the bundled scenes, a set or episode folder, loose files) and
//! selecting one of its episodes: loading it, restoring its saved session entry, framing the 3D
//! camera and asking for fresh predictions.

use std::path::PathBuf;
use std::sync::Arc;

use lilac_core::geometry::{unproject, PointCloud};

use super::{CurrentEpisode, Playback, StudioApp};
use crate::catalog::Catalog;
use crate::editor::ArrowEditor;
use crate::flow_worker::FlowSlot;

impl StudioApp {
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

    pub(super) fn set_catalog(&mut self, catalog: Catalog) {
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
                let key = catalog.key();
                let saved = self.sessions.session().episode(&key, &loaded.episode.id);
                // An answer asked from the app replaces the episode's recorded arrow (and gives a
                // box to a loose frame that has none).
                let asked = saved.and_then(|s| s.asked.as_ref());
                let mllm = asked.map_or(loaded.episode.mllm_arrow(), |a| a.arrow);
                let mut loaded = loaded;
                if let Some(b) = asked.and_then(|a| a.bbox) {
                    loaded.episode.target_bbox.get_or_insert(b);
                }
                let edited_bbox = saved.and_then(|s| s.edited_bbox);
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
                let mut editor = ArrowEditor::restored(mllm, edited);
                editor.bbox = edited_bbox.or(loaded.episode.target_bbox);
                self.current = Some(CurrentEpisode {
                    rgb: Arc::new(loaded.scene.rgb.clone()),
                    depth: loaded.scene.depth.clone().map(Arc::new),
                    query_points,
                    query_warning: None,
                    selected_track: None,
                    cloud_hover_px: None,
                    index: i,
                    cloud: Arc::new(cloud),
                    cloud_id: self.next_cloud_id,
                    texture: None,
                    editor,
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
                if edited_bbox.is_some() {
                    self.resample_query_points();
                }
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
}
