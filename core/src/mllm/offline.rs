//! The offline proposer: an arrow without any MLLM, from the bundled flow model's own prediction.
//!
//! The flow model is run with no arrow (the paper's "no visual prompt" condition) on the episode's
//! query points ([`crate::flow::default_query_points`]: the tracked step-0 points, else a grid in
//! the target box, else none). The arrow goes from the query points' mean at step 0 to their mean
//! at the last step — the same construction as the oracle arrow
//! ([`crate::visual_prompt::oracle_arrow`]) applied to the prediction instead of the ground truth.
//! The box is the target box when the episode has one, else the query points' bounds.
//!
//! A loose RGB-D frame has none of tracks, box or arrow. There the box comes from depth alone
//! ([`crate::scene::objects::propose_object`]: the object nearest the image centre standing on the
//! support plane), and the query points are a grid in it. Without depth, or with nothing found
//! on a support surface, the answer has no arrow (the pre-label `no_visual_prompt`).
//!
//! The answer is produced as the same JSON text an MLLM would return (in pixels), so it goes
//! through the same parsing, checking and pre-labelling as remote answers.

use serde_json::json;

use crate::flow::{default_query_points, FlowError, FlowPredictor, FlowQuery};
use crate::format::LoadedEpisode;

/// The source recorded for offline answers' model part.
pub const OFFLINE_MODEL: &str = "offline-flow";

/// Query points used when the episode has no tracks (a grid in the target box).
pub const OFFLINE_GRID_POINTS: usize = 64;

fn mean(pts: &[[f64; 2]]) -> Option<[f64; 2]> {
    if pts.is_empty() {
        return None;
    }
    let n = pts.len() as f64;
    let s = pts
        .iter()
        .fold([0.0, 0.0], |a, p| [a[0] + p[0], a[1] + p[1]]);
    Some([s[0] / n, s[1] / n])
}

/// The offline arrow and box of an episode in pixels, as answer JSON text (`{"start": null, …}`
/// when the episode has no query points).
pub fn offline_answer(
    predictor: &dyn FlowPredictor,
    loaded: &LoadedEpisode,
    horizon: usize,
) -> Result<String, FlowError> {
    let mut ep = loaded.episode.clone();
    let mut query_points = default_query_points(&ep, OFFLINE_GRID_POINTS);
    if query_points.is_empty() {
        if let Some(b) = box_from_depth(loaded) {
            ep.target_bbox = Some(b);
            query_points = default_query_points(&ep, OFFLINE_GRID_POINTS);
        }
    }
    if query_points.is_empty() {
        return Ok(json!({"start": null, "end": null, "bbox": null}).to_string());
    }
    let horizon = if ep.horizon() >= 2 {
        ep.horizon()
    } else {
        horizon
    };
    let tracks = predictor.predict(&FlowQuery {
        rgb: &loaded.scene.rgb,
        camera: &loaded.scene.camera,
        instruction: &ep.instruction,
        arrow: None,
        query_points: &query_points,
        horizon,
    })?;
    Ok(answer_from_prediction(
        &query_points,
        &tracks,
        ep.target_bbox,
    ))
}

/// The target box of a frame that has none, from its depth ([`crate::scene::objects`]); `None`
/// without depth or when no object stands on a support surface.
pub fn box_from_depth(loaded: &LoadedEpisode) -> Option<[f64; 4]> {
    let depth = loaded.scene.depth.as_ref()?;
    crate::scene::objects::propose_object(depth, &loaded.scene.camera)
        .ok()
        .map(|p| p.bbox)
}

/// The offline answer from a no-arrow prediction already made: the arrow from the query points'
/// mean at step 0 to the prediction's mean at its last step, the box `target_bbox` or else the
/// query points' bounds. The app uses this on the no-arrow flow it has already computed, so asking
/// the offline proposer there costs nothing.
pub fn answer_from_prediction(
    query_points: &[[f64; 2]],
    tracks: &[Vec<[f64; 2]>],
    target_bbox: Option<[f64; 4]>,
) -> String {
    let start = mean(query_points);
    let end = tracks.last().and_then(|s| mean(s));
    let bbox = target_bbox.or_else(|| {
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for p in query_points {
            x0 = x0.min(p[0]);
            y0 = y0.min(p[1]);
            x1 = x1.max(p[0]);
            y1 = y1.max(p[1]);
        }
        (x1 > x0 && y1 > y0).then_some([x0, y0, x1, y1])
    });
    json!({"start": start, "end": end, "bbox": bbox}).to_string()
}
