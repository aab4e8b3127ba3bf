//! Arrow triage: what to do with an MLLM arrow before the flow model follows it.
//!
//! The flow model takes the MLLM's arrow as an *untrusted* prompt: its untrusted head has learnt that
//! about a third of such arrows are wrong and hedges against that on every arrow. Two things are lost:
//! - a correct MLLM arrow (63 of 100 in the paper's count) is hedged against as much as a wrong one;
//!   the trusted head, which follows an arrow a person checked, would do better with it;
//! - a clearly wrong arrow (reversed, off the image, starting on another object) still pulls the flow
//!   its way, where the model's own answer from the image and the instruction alone is closer.
//!
//! Triage scores the arrow with the suspicion model of [`crate::labels::suspicion`], the same score the
//! labelling queue ranks by. It looks at the instruction, the MLLM's target box, the depth map and the
//! flow model's predictions with and without the arrow. Then, with the thresholds of [`TriageConfig`]:
//! - score ≥ `drop_above`: the flow predicted **without** the arrow ([`TriageDecision::Dropped`]);
//! - score ≤ `trust_below`: the flow predicted with the arrow **as trusted**, as if a person had
//!   checked it ([`TriageDecision::Trusted`]);
//! - otherwise: the flow with the arrow as given, untrusted ([`TriageDecision::AsGiven`]).
//!
//! A missing arrow is always `Dropped` (there is nothing to follow). The two thresholds are
//! hyper-parameters: `lilac eval --triage-sweep` measures a grid of them in one pass on a validation
//! split, and `scripts/choose-triage.sh` picks the pair with the lowest ADE there
//! ([`TriageConfig::CHOSEN`] for the bundled checkpoint). Triage needs no
//! training, but it costs two or three predictions per query instead of one.

use serde::{Deserialize, Serialize};

use crate::flow::{FlowError, FlowPredictor, FlowQuery, Tracks};
use crate::labels::suspicion::{score, SuspicionInput};
use crate::scene::DepthMap;
use crate::visual_prompt::{mean_point, Arrow};

/// The two thresholds on the suspicion score, in [0, 1].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TriageConfig {
    /// At or above this score the arrow is dropped (above 1: never).
    pub drop_above: f64,
    /// At or below this score the arrow is trusted (below 0: never).
    pub trust_below: f64,
}

impl TriageConfig {
    /// Neither drops nor trusts: the flow is the untriaged one.
    pub const OFF: TriageConfig = TriageConfig {
        drop_above: 2.0,
        trust_below: -1.0,
    };

    /// What to do with an arrow of suspicion `score` (`has_arrow: false` is always `Dropped`).
    pub fn decide(&self, score: f64, has_arrow: bool) -> TriageDecision {
        if !has_arrow || score >= self.drop_above {
            TriageDecision::Dropped
        } else if score <= self.trust_below {
            TriageDecision::Trusted
        } else {
            TriageDecision::AsGiven
        }
    }

    /// The thresholds `scripts/choose-triage.sh` chose for the bundled flow checkpoint on the val
    /// split of `lilac synth --seed 4242` (800 episodes; `scripts/bundle-flow-model.sh` writes them
    /// here, docs/results.md quotes what it printed). Another checkpoint should have its own chosen
    /// the same way.
    pub const CHOSEN: TriageConfig = TriageConfig {
        drop_above: 0.98,
        trust_below: 0.3,
    };

    /// Parses `DROP,TRUST` (e.g. `0.9,0.05`) or `chosen` ([`Self::CHOSEN`]).
    pub fn parse(s: &str) -> Option<Self> {
        if s.trim() == "chosen" {
            return Some(Self::CHOSEN);
        }
        let (d, t) = s.split_once(',')?;
        let cfg = TriageConfig {
            drop_above: d.trim().parse().ok()?,
            trust_below: t.trim().parse().ok()?,
        };
        (cfg.drop_above.is_finite() && cfg.trust_below.is_finite()).then_some(cfg)
    }

    /// The grid `lilac eval --triage-sweep` measures: every drop threshold with every trust
    /// threshold, "never" included on both sides.
    pub fn sweep_grid() -> Vec<TriageConfig> {
        const DROP: [f64; 10] = [0.5, 0.7, 0.8, 0.9, 0.95, 0.98, 0.99, 0.995, 0.999, 2.0];
        const TRUST: [f64; 12] = [
            -1.0, 0.01, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9,
        ];
        DROP.iter()
            .flat_map(|&drop_above| {
                TRUST.iter().map(move |&trust_below| TriageConfig {
                    drop_above,
                    trust_below,
                })
            })
            .collect()
    }
}

/// Which flow triage chose.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TriageDecision {
    /// Predicted without the arrow.
    Dropped,
    /// Predicted with the arrow as trusted.
    Trusted,
    /// Predicted with the arrow as given (untrusted).
    AsGiven,
}

impl TriageDecision {
    pub const ALL: [TriageDecision; 3] = [
        TriageDecision::Dropped,
        TriageDecision::Trusted,
        TriageDecision::AsGiven,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            TriageDecision::Dropped => "dropped",
            TriageDecision::Trusted => "trusted",
            TriageDecision::AsGiven => "as_given",
        }
    }
}

/// The arrow with its start moved to the centroid of the query points (the tracked object's points
/// at step 0), its end kept: an arrow must start on the object it moves. With a correct arrow this
/// removes the pointing noise of its start; with one that starts on the wrong spot (the
/// `incorrect_start_point` category) it repairs it when the end is right. On the synthetic benchmark
/// the error-free arrow starts at exactly that centroid, so there the gain is larger than with a real
/// MLLM, whose wrong start often means a wrong object altogether. `None` without query points.
pub fn snap_start(arrow: Arrow, query_points: &[[f64; 2]]) -> Option<Arrow> {
    let snapped = Arrow::new(mean_point(query_points)?, arrow.end);
    snapped.is_finite().then_some(snapped)
}

/// [`snap_start`] applied to a query's arrow and query points (an arrow that cannot be snapped is
/// removed).
pub fn snap_query_start(query: &mut FlowQuery<'_>) {
    query.arrow = query.arrow.and_then(|a| snap_start(a, query.query_points));
}

/// What the suspicion score needs beyond the flow query.
#[derive(Clone, Copy, Debug, Default)]
pub struct TriageContext<'a> {
    /// The MLLM's box of the target, `[x_min, y_min, x_max, y_max]` pixels.
    pub mllm_bbox: Option<[f64; 4]>,
    /// Metric depth aligned with the image.
    pub depth: Option<&'a DepthMap>,
    /// World z up, for the RGB-D cues.
    pub world_from_camera: Option<&'a [[f64; 4]; 4]>,
}

/// Every flow triage can choose from, with the arrow's suspicion.
#[derive(Clone, Debug, PartialEq)]
pub struct TriageCandidates {
    /// In [0, 1]; 1 without an arrow.
    pub suspicion: f64,
    pub without_arrow: Tracks,
    /// `None` without an arrow.
    pub as_given: Option<Tracks>,
    /// `None` without an arrow, or when not asked for.
    pub trusted: Option<Tracks>,
}

impl TriageCandidates {
    /// The flow of `decision`; `None` when that candidate was not computed.
    pub fn flow(&self, decision: TriageDecision) -> Option<&Tracks> {
        match decision {
            TriageDecision::Dropped => Some(&self.without_arrow),
            TriageDecision::Trusted => self.trusted.as_ref(),
            TriageDecision::AsGiven => self.as_given.as_ref(),
        }
    }
}

/// A triaged prediction.
#[derive(Clone, Debug, PartialEq)]
pub struct TriagedFlow {
    pub flow: Tracks,
    pub decision: TriageDecision,
    /// The arrow's suspicion score (1 without an arrow).
    pub suspicion: f64,
}

/// Predicts without and with the arrow (untrusted, whatever `query.arrow_trusted` says), scores the
/// arrow, and with `with_trusted` also predicts with the arrow trusted.
pub fn triage_candidates(
    predictor: &dyn FlowPredictor,
    query: &FlowQuery<'_>,
    ctx: &TriageContext<'_>,
    with_trusted: bool,
) -> Result<TriageCandidates, FlowError> {
    let without_arrow = predictor.predict(&FlowQuery {
        arrow: None,
        arrow_trusted: false,
        ..*query
    })?;
    let Some(arrow) = query.arrow else {
        return Ok(TriageCandidates {
            suspicion: 1.0,
            without_arrow,
            as_given: None,
            trusted: None,
        });
    };
    let as_given = predictor.predict(&FlowQuery {
        arrow_trusted: false,
        ..*query
    })?;
    let suspicion = score(&SuspicionInput {
        arrow: Some(arrow),
        bbox: ctx.mllm_bbox,
        image_size: (query.rgb.width(), query.rgb.height()),
        instruction: query.instruction,
        flow_without_arrow: Some(&without_arrow),
        flow_with_arrow: Some(&as_given),
        camera: Some(query.camera),
        depth: ctx.depth,
        world_from_camera: ctx.world_from_camera,
    })
    .score;
    let trusted = if with_trusted {
        Some(predictor.predict(&FlowQuery {
            arrow_trusted: true,
            ..*query
        })?)
    } else {
        None
    };
    Ok(TriageCandidates {
        suspicion,
        without_arrow,
        as_given: Some(as_given),
        trusted,
    })
}

/// Triages `query.arrow` with `cfg` and returns the chosen flow (two predictions, three when the
/// arrow is trusted).
pub fn triaged_flow(
    predictor: &dyn FlowPredictor,
    query: &FlowQuery<'_>,
    ctx: &TriageContext<'_>,
    cfg: &TriageConfig,
) -> Result<TriagedFlow, FlowError> {
    let mut c = triage_candidates(predictor, query, ctx, false)?;
    let decision = cfg.decide(c.suspicion, query.arrow.is_some());
    let flow = match decision {
        TriageDecision::Dropped => c.without_arrow,
        TriageDecision::Trusted => predictor.predict(&FlowQuery {
            arrow_trusted: true,
            ..*query
        })?,
        TriageDecision::AsGiven => c.as_given.take().unwrap_or(c.without_arrow),
    };
    Ok(TriagedFlow {
        flow,
        decision,
        suspicion: c.suspicion,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::PinholeCamera;
    use crate::scene::RgbImage;

    /// Moves every point by `(dx, dy)` per step: (1, 0) with a trusted arrow, (0, 1) with an
    /// untrusted one, none without an arrow; so the chosen candidate can be read off the flow.
    struct Marker;

    impl FlowPredictor for Marker {
        fn name(&self) -> String {
            "marker".into()
        }
        fn predict(&self, q: &FlowQuery<'_>) -> Result<Tracks, FlowError> {
            let (dx, dy) = match (q.arrow, q.arrow_trusted) {
                (None, _) => (0.0, 0.0),
                (Some(_), true) => (1.0, 0.0),
                (Some(_), false) => (0.0, 1.0),
            };
            Ok((0..q.horizon)
                .map(|t| {
                    q.query_points
                        .iter()
                        .map(|p| [p[0] + dx * t as f64, p[1] + dy * t as f64])
                        .collect()
                })
                .collect())
        }
    }

    fn decision_of(flow: &Tracks) -> TriageDecision {
        let last = flow[flow.len() - 1][0];
        let first = flow[0][0];
        match (last[0] > first[0], last[1] > first[1]) {
            (true, _) => TriageDecision::Trusted,
            (_, true) => TriageDecision::AsGiven,
            _ => TriageDecision::Dropped,
        }
    }

    #[test]
    fn snapping_moves_the_start_to_the_points_centroid_and_keeps_the_end() {
        let a = Arrow::new([0.0, 0.0], [50.0, 60.0]);
        let s = snap_start(a, &[[10.0, 20.0], [14.0, 24.0]]).unwrap();
        assert_eq!(s.start, [12.0, 22.0]);
        assert_eq!(s.end, [50.0, 60.0]);
        assert_eq!(snap_start(a, &[]), None);
        assert_eq!(snap_start(a, &[[f64::NAN, 0.0]]), None);
    }

    #[test]
    fn thresholds_pick_drop_trust_or_as_given() {
        let cfg = TriageConfig {
            drop_above: 0.9,
            trust_below: 0.1,
        };
        assert_eq!(cfg.decide(0.95, true), TriageDecision::Dropped);
        assert_eq!(cfg.decide(0.9, true), TriageDecision::Dropped);
        assert_eq!(cfg.decide(0.05, true), TriageDecision::Trusted);
        assert_eq!(cfg.decide(0.5, true), TriageDecision::AsGiven);
        assert_eq!(cfg.decide(0.05, false), TriageDecision::Dropped);
        assert_eq!(TriageConfig::OFF.decide(1.0, true), TriageDecision::AsGiven);
        assert_eq!(TriageConfig::OFF.decide(0.0, true), TriageDecision::AsGiven);
        assert_eq!(TriageConfig::parse("0.9, 0.1"), Some(cfg));
        assert_eq!(TriageConfig::parse("0.9"), None);
        assert_eq!(TriageConfig::parse("chosen"), Some(TriageConfig::CHOSEN));
        assert_eq!(TriageConfig::parse("nan,0.1"), None);
        let grid = TriageConfig::sweep_grid();
        assert_eq!(grid.len(), 120);
        assert!(grid.contains(&TriageConfig::OFF));
    }

    #[test]
    fn the_chosen_flow_is_the_candidate_the_score_selects() {
        let rgb = RgbImage::new(64, 64);
        let camera = PinholeCamera {
            fx: 60.0,
            fy: 60.0,
            cx: 32.0,
            cy: 32.0,
            width: 64,
            height: 64,
        };
        let points = [[30.0, 30.0], [34.0, 30.0], [32.0, 34.0]];
        // Far off the image: a hard signal, suspicion 1.
        let off = Arrow::new([200.0, -100.0], [260.0, -80.0]);
        let fine = Arrow::new([32.0, 31.0], [40.0, 31.0]);
        let query = |arrow| FlowQuery {
            rgb: &rgb,
            camera: &camera,
            instruction: "push the red cube to the right",
            arrow,
            query_points: &points,
            horizon: 4,
            arrow_trusted: false,
        };
        let ctx = TriageContext {
            mllm_bbox: Some([28.0, 28.0, 36.0, 36.0]),
            ..TriageContext::default()
        };
        let always_trust = TriageConfig {
            drop_above: 0.99,
            trust_below: 0.99,
        };
        let off_flow = triaged_flow(&Marker, &query(Some(off)), &ctx, &always_trust).unwrap();
        assert_eq!(off_flow.suspicion, 1.0);
        assert_eq!(off_flow.decision, TriageDecision::Dropped);
        assert_eq!(decision_of(&off_flow.flow), TriageDecision::Dropped);

        let fine_flow = triaged_flow(&Marker, &query(Some(fine)), &ctx, &always_trust).unwrap();
        assert!(fine_flow.suspicion < 0.99, "{}", fine_flow.suspicion);
        assert_eq!(fine_flow.decision, TriageDecision::Trusted);
        assert_eq!(decision_of(&fine_flow.flow), TriageDecision::Trusted);

        let fine_off = triaged_flow(&Marker, &query(Some(fine)), &ctx, &TriageConfig::OFF).unwrap();
        assert_eq!(fine_off.decision, TriageDecision::AsGiven);
        assert_eq!(decision_of(&fine_off.flow), TriageDecision::AsGiven);

        let none = triaged_flow(&Marker, &query(None), &ctx, &always_trust).unwrap();
        assert_eq!(none.decision, TriageDecision::Dropped);

        let c = triage_candidates(&Marker, &query(Some(fine)), &ctx, true).unwrap();
        for d in TriageDecision::ALL {
            assert_eq!(decision_of(c.flow(d).unwrap()), d);
        }
    }
}
