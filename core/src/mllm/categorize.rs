//! Labelling an arrow with the paper's error categories by comparing it to the oracle arrow.
//!
//! The synthetic generator labels its simulated MLLM's arrows by construction
//! ([`crate::synth::mllm`]); an arrow from elsewhere (the offline proposer, a real model on a set
//! with ground truth) needs a rule. This rule follows the generator's constructions, with every
//! threshold at half the smallest perturbation the generator makes for that category, so the
//! generator's own `ok` noise (σ = 1.5 % of the width per coordinate) stays `ok`:
//!
//! 1. no arrow → `no_visual_prompt`;
//! 2. non-finite, off the image, or shorter than 1 px → `invalid` (as [`super::validate`]);
//! 3. start farther from the oracle's start than ½ · max(box diagonal, 0.15 W) →
//!    `incorrect_start_point` (the generator moves it by 1–2 × that maximum and keeps the end);
//! 4. the oracle moves at least 1 px and the arrow points against it (cosine < −0.5) with a length
//!    within ½–1½ of the oracle's → `reversed_direction` (the generator mirrors the end about the
//!    start, keeping the length);
//! 5. shorter than ½ of the oracle's length while pointing the same way (cosine > 0.5) →
//!    `overly_short` (the generator keeps 8–30 %);
//! 6. end farther from the oracle's end than ½ · max(½ oracle length, 0.2 W) →
//!    `incorrect_end_point` (the generator moves it by 1–2 × that maximum);
//! 7. otherwise `ok`.

use crate::visual_prompt::{Arrow, PromptErrorLabel};

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// The category of `arrow` against the `oracle` for a target box `bbox` (pixels) in a
/// `width_px` × `height_px` image.
pub fn categorize(
    arrow: Option<Arrow>,
    oracle: Arrow,
    bbox: Option<[f64; 4]>,
    width_px: u32,
    height_px: u32,
) -> PromptErrorLabel {
    let Some(a) = arrow else {
        return PromptErrorLabel::NoVisualPrompt;
    };
    let (w, h) = (width_px as f64, height_px as f64);
    let inside = |p: [f64; 2]| p[0] >= -0.5 && p[1] >= -0.5 && p[0] <= w - 0.5 && p[1] <= h - 0.5;
    if !a.is_finite() || !inside(a.start) || !inside(a.end) || a.length_px() < 1.0 {
        return PromptErrorLabel::Invalid;
    }
    let (lo, la) = (oracle.length_px(), a.length_px());
    let cos = if lo >= 1.0 {
        let vo = [
            oracle.end[0] - oracle.start[0],
            oracle.end[1] - oracle.start[1],
        ];
        let va = [a.end[0] - a.start[0], a.end[1] - a.start[1]];
        (vo[0] * va[0] + vo[1] * va[1]) / (lo * la)
    } else {
        1.0
    };
    let diag = bbox.map_or(0.0, |b| {
        ((b[2] - b[0]).powi(2) + (b[3] - b[1]).powi(2)).sqrt()
    });
    if dist(a.start, oracle.start) > 0.5 * diag.max(0.15 * w) {
        return PromptErrorLabel::IncorrectStartPoint;
    }
    if lo >= 1.0 && cos < -0.5 && la > 0.5 * lo && la < 1.5 * lo {
        return PromptErrorLabel::ReversedDirection;
    }
    if lo >= 1.0 && la < 0.5 * lo && cos > 0.5 {
        return PromptErrorLabel::OverlyShort;
    }
    if dist(a.end, oracle.end) > 0.5 * (0.5 * lo).max(0.2 * w) {
        return PromptErrorLabel::IncorrectEndPoint;
    }
    PromptErrorLabel::Ok
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::synth::mllm::SimulatedMllm;

    #[test]
    fn the_rule_recovers_the_simulated_mllms_labels() {
        // Straight tracks of a target in a 128 px image, many draws of the simulated MLLM.
        let tracks: Vec<Vec<[f64; 2]>> = (0..8)
            .map(|t| {
                (0..4)
                    .map(|n| [30.0 + 6.0 * t as f64 + n as f64, 60.0 + 2.0 * t as f64])
                    .collect()
            })
            .collect();
        let bbox = [26.0, 54.0, 40.0, 66.0];
        let oracle = crate::visual_prompt::oracle_arrow(&tracks).unwrap();
        let sim = SimulatedMllm::default();
        let mut rng = Rng::new(5);
        let (mut agree, mut n) = (0, 0);
        for _ in 0..2000 {
            let ans = sim.answer(&tracks, bbox, (128, 128), &mut rng).unwrap();
            let got = categorize(ans.arrow, oracle, Some(bbox), 128, 128);
            // "Invalid" corner-to-corner arrows are inside the image and are not distinguishable
            // from a wrong end point by geometry alone.
            n += 1;
            agree += (got == ans.label) as usize;
        }
        let rate = agree as f64 / n as f64;
        eprintln!("agreement with the generator's labels: {rate:.3}");
        assert!(rate > 0.9, "agreement {rate}");
    }
}

/// The categories of the recorded arrows of a split.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CategoryReport {
    pub episodes: usize,
    /// Episodes without tracks (no oracle arrow to compare to), skipped.
    pub skipped_without_tracks: usize,
    /// By [`categorize`], every label of [`PromptErrorLabel::ALL`] present (0 when none).
    pub by_rule: std::collections::BTreeMap<String, usize>,
    /// The recorded `visual_prompt_error` labels (`unlabelled` when absent).
    pub recorded: std::collections::BTreeMap<String, usize>,
    /// The `visual_prompt.source` values.
    pub sources: std::collections::BTreeMap<String, usize>,
}

/// Categorises every recorded arrow of `split` against its oracle arrow.
pub fn category_report(
    dataset: &crate::format::Dataset,
    split: crate::format::Split,
) -> Result<CategoryReport, crate::format::EpisodeError> {
    let mut r = CategoryReport::default();
    for l in PromptErrorLabel::ALL {
        r.by_rule.insert(l.as_str().into(), 0);
    }
    for id in dataset.ids(split) {
        let ep = dataset.read_episode(id)?;
        r.episodes += 1;
        let Some(oracle) = crate::visual_prompt::oracle_arrow(&ep.tracks) else {
            r.skipped_without_tracks += 1;
            continue;
        };
        let label = categorize(
            ep.mllm_arrow(),
            oracle,
            ep.target_bbox,
            ep.camera.width,
            ep.camera.height,
        );
        *r.by_rule.entry(label.as_str().into()).or_insert(0) += 1;
        *r.recorded
            .entry(
                ep.visual_prompt_error
                    .clone()
                    .unwrap_or_else(|| "unlabelled".into()),
            )
            .or_insert(0) += 1;
        let src = ep
            .visual_prompt
            .as_ref()
            .map_or("(none)".to_string(), |p| p.source.clone());
        *r.sources.entry(src).or_insert(0) += 1;
    }
    Ok(r)
}
