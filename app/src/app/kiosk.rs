//! Applying the kiosk's events to the episode on screen: the idle timer's wake-up resets the booth
//! to its first screen, the attract loop moves the arrow between the MLLM's mistake and its
//! correction (the flow and the robot follow). The timing logic is in [`crate::kiosk`].

use lilac_core::visual_prompt::{oracle_arrow, Arrow, PromptErrorLabel};

use super::StudioApp;
use crate::editor::ArrowEditor;
use crate::flow_worker::FlowSlot;
use crate::kiosk::{
    attract_scene, lerp_arrow, KioskConfig, KioskEvent, KioskInput, KioskState,
    ATTRACT_FLOW_PERIOD_S,
};

impl StudioApp {
    /// Turns kiosk mode on; the idle timer starts at `now_s` (egui's input time), or at the first
    /// frame when `None`.
    pub fn enable_kiosk(&mut self, config: KioskConfig, now_s: Option<f64>) {
        self.kiosk = Some(KioskState::new(config, now_s));
        self.kiosk_reset();
    }

    /// Advances the kiosk's timer to `now_s` (the frame's wall time) with the frame's `input`, and
    /// applies its events and the attract loop (once per frame).
    pub fn kiosk_tick(&mut self, now_s: f64, input: KioskInput) {
        let Some(k) = &mut self.kiosk else { return };
        match k.update(now_s, input) {
            KioskEvent::Nothing => {}
            KioskEvent::AttractStarted => {
                if k.attract_scenes.is_none() {
                    let scenes = self.mistake_scenes();
                    if let Some(k) = &mut self.kiosk {
                        k.attract_scenes = Some(scenes);
                    }
                }
            }
            KioskEvent::WokeUp => self.kiosk_reset(),
        }
        self.attract_step(now_s);
        // The robot plays its plan all the time in kiosk mode (there is no step bar).
        self.playback.playing = true;
    }

    /// Back to the booth's first screen: the first scene, the MLLM's arrow, fit-to-view.
    pub fn kiosk_reset(&mut self) {
        self.state.image_view.zoom = 1.0;
        self.state.image_view.pan = [0.0, 0.0];
        self.state.image_view.touch_mode = true;
        self.state.image_view.draw_mode = false;
        self.kiosk_select(0);
    }

    /// Selects scene `i` with the MLLM's arrow (kiosk edits are never saved, nor restored).
    pub fn kiosk_select(&mut self, i: usize) {
        self.select(i);
        if let Some(cur) = &mut self.current {
            let mllm = cur.loaded.episode.mllm_arrow();
            let own_bbox = cur.loaded.episode.target_bbox;
            let box_edited = cur.editor.bbox != own_bbox;
            if cur.editor.edited != mllm || box_edited {
                cur.editor = ArrowEditor::new(mllm, None);
                cur.editor.bbox = own_bbox;
                if box_edited {
                    self.resample_query_points();
                    self.request_flow(&FlowSlot::ALL);
                } else {
                    self.request_flow(&[FlowSlot::Edited]);
                }
            }
        }
    }

    /// Loads the episode on screen again (its session entry changed under it); kiosk mode keeps
    /// the MLLM's arrow.
    pub fn reselect(&mut self) {
        let Some(i) = self.current.as_ref().map(|c| c.index) else {
            return;
        };
        if self.kiosk.is_some() {
            self.kiosk_select(i);
        } else {
            self.select(i);
        }
    }

    /// Catalog indices of the scenes whose MLLM arrow is labelled a mistake and that have a
    /// correction (ground-truth tracks); all scenes when none qualifies.
    fn mistake_scenes(&self) -> Vec<usize> {
        let Some(catalog) = &self.catalog else {
            return Vec::new();
        };
        let n = catalog.entries.len();
        let mistakes: Vec<usize> = (0..n)
            .filter(|&i| {
                catalog.load(i).is_ok_and(|l| {
                    let e = &l.episode;
                    let mistake = e.prompt_error().is_some_and(|p| {
                        !matches!(p, PromptErrorLabel::Ok | PromptErrorLabel::NoVisualPrompt)
                    });
                    mistake && e.mllm_arrow().is_some() && oracle_arrow(&e.tracks).is_some()
                })
            })
            .collect();
        if mistakes.is_empty() {
            (0..n).collect()
        } else {
            mistakes
        }
    }

    /// One frame of the attract loop (nothing while a visitor uses the booth).
    fn attract_step(&mut self, now_s: f64) {
        let Some(k) = &mut self.kiosk else { return };
        let Some(pose) = k.attract_pose(now_s) else {
            return;
        };
        let scene = attract_scene(pose.cycle, k.attract_scenes.as_deref().unwrap_or(&[]));
        if self.current.as_ref().map(|c| c.index) != Some(scene) {
            self.kiosk_select(scene);
        }
        let Some(k) = &mut self.kiosk else { return };
        let Some(cur) = &mut self.current else { return };
        let (Some(mistake), Some(correction)) = (
            cur.loaded.episode.mllm_arrow(),
            oracle_arrow(&cur.loaded.episode.tracks),
        ) else {
            return;
        };
        let arrow = lerp_arrow(mistake, correction, pose.mix);
        // The arrow follows the pose every frame. The flow is regenerated when the arrow moved by
        // a tenth of a pixel or more since the last request, at most every ATTRACT_FLOW_PERIOD_S
        // (on the web a prediction runs on the page's only thread, and a visitor's touch must not
        // wait behind a prediction per frame), and always at the keyframes, so the mistake's and
        // the correction's flows are shown exactly.
        cur.editor.edited = Some(arrow);
        let moved = k
            .attract_flow_arrow
            .is_none_or(|a| arrow_distance_px(a, arrow) >= 0.1);
        let keyframe = pose.mix <= 0.0 || pose.mix >= 1.0;
        let due = k
            .attract_flow_requested_s
            .is_none_or(|t| now_s - t >= ATTRACT_FLOW_PERIOD_S || now_s < t);
        if moved && (keyframe || due) {
            k.attract_flow_requested_s = Some(now_s);
            k.attract_flow_arrow = Some(arrow);
            self.request_flow(&[FlowSlot::Edited]);
        }
    }
}

/// The larger of the two end-point distances between two arrows, in pixels.
fn arrow_distance_px(a: Arrow, b: Arrow) -> f64 {
    let d = |p: [f64; 2], q: [f64; 2]| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
    d(a.start, b.start).max(d(a.end, b.end))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::app::PersistedState;
    use crate::sessions::SessionStore;

    fn kiosk_app() -> StudioApp {
        let path =
            std::env::temp_dir().join(format!("lilac-kiosk-session-{}.json", std::process::id()));
        let mut app = StudioApp::with_state(PersistedState::default(), SessionStore::open(&path));
        app.open_bundled();
        app.enable_kiosk(
            KioskConfig {
                idle_after_s: 60.0,
                attract_cycle_s: 10.0,
                max_hold_s: 120.0,
            },
            Some(0.0),
        );
        app
    }

    #[test]
    fn attract_loop_moves_the_arrow_to_the_correction_and_a_touch_resets_the_booth() {
        let mut app = kiosk_app();
        // A visitor drags the arrow on the third scene and zooms in.
        app.kiosk_select(2);
        if let Some(cur) = &mut app.current {
            cur.editor.nudge(crate::editor::Handle::End, [5.0, 5.0]);
        }
        app.state.image_view.zoom = 4.0;
        app.kiosk_tick(1.0, KioskInput::EVENT);
        // Nobody touches the screen for a minute: the attract loop starts on a mistake scene.
        app.kiosk_tick(61.0, KioskInput::NONE);
        let scenes = app
            .kiosk
            .as_ref()
            .and_then(|k| k.attract_scenes.clone())
            .unwrap_or_default();
        assert!(!scenes.is_empty());
        let cur = app.current.as_ref().unwrap();
        assert_eq!(cur.index, scenes[0]);
        let mistake = cur.loaded.episode.mllm_arrow().unwrap();
        let correction = oracle_arrow(&cur.loaded.episode.tracks).unwrap();
        assert_eq!(cur.editor.edited, Some(mistake));
        // Halfway through the cycle the arrow holds the correction.
        app.kiosk_tick(61.0 + 6.0, KioskInput::NONE);
        assert_eq!(
            app.current.as_ref().unwrap().editor.edited,
            Some(correction)
        );
        assert!(app.playback.playing);
        // A touch resets to the first scene, the MLLM's arrow and fit-to-view.
        app.kiosk_tick(70.0, KioskInput::EVENT);
        let cur = app.current.as_ref().unwrap();
        assert_eq!(cur.index, 0);
        assert_eq!(cur.editor.edited, cur.loaded.episode.mllm_arrow());
        assert_eq!(app.state.image_view.zoom, 1.0);
        assert_eq!(
            app.kiosk.as_ref().map(|k| k.phase),
            Some(crate::kiosk::KioskPhase::Visitor)
        );
    }
}
