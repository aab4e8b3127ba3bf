//! Flow predictions for the current episode: choosing the predictor, submitting jobs to the
//! background [`FlowWorker`](crate::flow_worker::FlowWorker) ([`StudioApp::request_flow`]),
//! collecting its results ([`StudioApp::poll_flow`]) and scoring them against the ground truth
//! ([`StudioApp::slot_ade`]).

use super::StudioApp;
use crate::flow_worker::{BoxedPredictor, FlowJob, FlowSlot};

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
        None => {
            #[cfg(target_arch = "wasm32")]
            let why = crate::web_models::missing_flow_model_reason()
                .unwrap_or_else(|| "this build has no bundled flow model".into());
            #[cfg(not(target_arch = "wasm32"))]
            let why = "this build has no bundled flow model";
            (
                Box::new(ArrowBaseline),
                Some(format!("{why}; using the arrow baseline")),
            )
        }
    }
}

/// The request for one slot's flow of the current episode: its image, instruction, query points
/// and depth, with the slot's arrow. The edited arrow counts as trusted once a person changed it
/// (or drew one where the MLLM gave none); the MLLM's own arrow never does. With `triage_mllm`
/// the MLLM slot's arrow is triaged first ([`lilac_core::triage::TriageConfig::CHOSEN`]).
pub fn flow_job(
    cur: &super::CurrentEpisode,
    slot: FlowSlot,
    generation: u64,
    horizon: usize,
    triage_mllm: bool,
) -> FlowJob {
    let arrow = match slot {
        FlowSlot::NoArrow => None,
        FlowSlot::Mllm => cur.editor.mllm,
        FlowSlot::Edited => cur.editor.edited,
    };
    let arrow_trusted =
        slot == FlowSlot::Edited && arrow.is_some() && cur.editor.edited != cur.editor.mllm;
    FlowJob {
        generation,
        slot,
        episode_id: cur.loaded.episode.id.clone(),
        rgb: cur.rgb.clone(),
        camera: cur.loaded.scene.camera,
        instruction: cur.instruction.clone(),
        arrow,
        arrow_trusted,
        query_points: cur.query_points.clone(),
        horizon,
        depth: cur.depth.clone(),
        world_from_camera: cur.loaded.episode.world_from_camera,
        triage: (triage_mllm && slot == FlowSlot::Mllm)
            .then_some(lilac_core::triage::TriageConfig::CHOSEN),
        mllm_bbox: cur.loaded.episode.mllm_bbox,
    }
}

impl StudioApp {
    /// Asks the worker for new predictions of `slots` for the current episode.
    pub fn request_flow(&mut self, slots: &[FlowSlot]) {
        let horizon = self.horizon();
        if let Some(cur) = &mut self.current {
            if cur.loaded.episode.tracks.is_empty() && cur.editor.bbox.is_none() {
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
            worker.submit(flow_job(
                cur,
                slot,
                self.flow.generation,
                horizon,
                self.state.triage_mllm,
            ));
        }
    }

    /// Collects finished predictions for the current episode.
    pub fn poll_flow(&mut self) {
        let Some(worker) = &mut self.flow.worker else {
            return;
        };
        let results = worker.poll();
        self.errors.extend(worker.take_load_warning());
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
        // Only for the ground truth's own points (not after a box edit resampled them).
        if ep.tracks.first() != Some(&cur.query_points) {
            return None;
        }
        let pred = self.flow.results.get(&slot)?.tracks.as_ref().ok()?;
        let mut acc = lilac_core::metrics::MetricsAccumulator::new();
        acc.add_episode(pred, &ep.tracks, ep.visibility.as_deref(), 1.0)
            .ok()?;
        let m = acc.finish();
        m.ade_px.is_finite().then_some(m.ade_px)
    }
}
