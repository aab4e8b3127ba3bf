//! Suspicion ranking: how likely each MLLM arrow is wrong, with the reasons, and a suggested correction.
//!
//! Three *hard* signals make an arrow certainly wrong (suspicion 1):
//! - **no arrow**: the MLLM drew none — the "no visual prompt" category by definition;
//! - **degenerate**: start and end less than 1 px apart (0.05 px for a rotation in place, whose
//!   correct arrow is nearly a point);
//! - **off image**: an endpoint more than 4 % of the image size outside it (an arrow must point at
//!   something in it; closer to the border it is a graded input, an object may leave the view).
//!
//! The others are graded measurements ([`Features`]), each also turned into a readable [`Reason`] with a
//! suspicion in [0, 1] by a ramp chosen by reasoning (for display and ordering of the reasons only):
//! - **start outside the box**: the arrow must start on the target (0 at 10 % of the box diagonal
//!   outside the box, 1 at 50 %);
//! - **overly short**: the length against the expected motion (the no-arrow flow's mean displacement
//!   when the model predicts one, else the box diagonal): 1 below 30 %, 0 above 60 %;
//! - **against the no-arrow flow**: the flow model run *without* the arrow predicts a motion from the
//!   instruction alone; an arrow pointing against it (cosine < 0) is suspicious, in proportion to how much
//!   the model moves the points (confidence 0 at 2 px, 1 at 8 px);
//! - **end far from the no-arrow flow's end**, relative to the expected length (0 below 0.75, 1 above 2);
//! - **against the verb**: "left"/"right" in the instruction (not a rotation) fixes the sign of the
//!   horizontal motion;
//! - **arrow changes the flow**: the model's last-step prediction with the arrow against without it,
//!   relative to the expected length (0 below 1, 1 above 2.5);
//! - **RGB-D cues** ([`super::cues`]): the instruction's task class gives an expected 3-D direction
//!   (up for a pick, left/right on the table for a push, towards/away from the camera for a drawer),
//!   projected with the depth and `world_from_camera`: the arrow **against** it, **short** or long
//!   along it, or **off** it; for placing tasks, the **end away from every other object** (objects
//!   found in the depth map as pixels above the support plane); the arrow's length in metres.
//!
//! The score is `1 − (1 − h)(1 − p)`: `h` is 1 when a hard signal fires, and `p` the logistic model of
//! the episode's task class over the graded features ([`logistic_features`]: the measurements, some
//! squared, and hinges, e.g. "the component against the expected motion"), weights [`CLASS_MODELS`].
//! They were fitted by `scripts/fit-suspicion.py` on a training set only (`lilac synth --episodes 3000
//! --seed 7117`, with the bundled flow checkpoint); the regularisation was chosen on a validation set
//! (seed 5353) and every figure reported is measured on a set of a third seed (6161, see
//! `docs/labels.md`).
//!
//! The suggested correction is the arrow of the no-arrow flow: from the mean of the query points at step
//! 0 to their mean at the last step (only when the model moves them at least 2 px).

use serde::Serialize;

use super::cues::{scene_cues, task_class, CueInput, SceneCues, TaskClass};
use crate::camera::PinholeCamera;
use crate::flow::{default_query_points, FlowError, FlowPredictor, FlowQuery, Tracks};
use crate::format::{Dataset, EpisodeError};
use crate::metrics::MetricsAccumulator;
use crate::scene::DepthMap;
use crate::visual_prompt::{mean_point, Arrow, PromptErrorLabel};

mod weights;
pub use weights::CLASS_MODELS;

/// What a signal measured.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Signal {
    NoArrow,
    Degenerate,
    OffImage,
    StartOutsideBox,
    OverlyShort,
    AgainstNoArrowFlow,
    EndFarFromNoArrowFlow,
    AgainstVerb,
    ArrowChangesFlow,
    AgainstExpectedMotion,
    LengthVsExpectedMotion,
    OffExpectedMotion,
    EndAwayFromObjects,
    PastImageBorder,
}

impl Signal {
    /// Whether the signal alone makes the arrow wrong.
    pub fn is_hard(self) -> bool {
        matches!(
            self,
            Signal::NoArrow | Signal::Degenerate | Signal::OffImage
        )
    }

    /// How much the signal's reason is trusted when the reasons are ordered for display.
    pub fn weight(self) -> f64 {
        match self {
            Signal::NoArrow | Signal::Degenerate | Signal::OffImage => 1.0,
            Signal::StartOutsideBox => 0.9,
            Signal::OverlyShort => 0.7,
            Signal::AgainstNoArrowFlow | Signal::AgainstVerb => 0.8,
            Signal::EndFarFromNoArrowFlow => 0.6,
            Signal::ArrowChangesFlow => 0.5,
            Signal::AgainstExpectedMotion => 0.85,
            Signal::LengthVsExpectedMotion => 0.75,
            Signal::OffExpectedMotion => 0.7,
            Signal::EndAwayFromObjects => 0.7,
            Signal::PastImageBorder => 0.6,
        }
    }
}

/// One signal's contribution.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Reason {
    pub signal: Signal,
    /// The signal's suspicion in [0, 1] (before its weight).
    pub suspicion: f64,
    /// What was measured, for people.
    pub detail: String,
}

/// The raw measurements behind the signals (`None` where not measurable), kept for fitting and display.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Features {
    /// Start's distance outside the box / box diagonal.
    pub start_outside_rel: Option<f64>,
    /// Arrow length / box diagonal.
    pub length_over_box: Option<f64>,
    /// Arrow length / the no-arrow flow's motion.
    pub length_over_implied: Option<f64>,
    /// Cosine between the arrow and the no-arrow flow's motion.
    pub cos_implied: Option<f64>,
    /// Length of the no-arrow flow's motion, px.
    pub implied_length_px: Option<f64>,
    /// The arrow end's distance from the no-arrow flow's end (both from the arrow's start) / expected length.
    pub end_rel: Option<f64>,
    /// How far an endpoint lies outside the image / the image's larger side (set from 1 px on).
    pub off_image_rel: Option<f64>,
    /// Horizontal component against the instruction's left/right, in [-1, 1].
    pub against_verb: Option<f64>,
    /// Mean last-step distance between the flow with and without the arrow / expected length.
    pub change_rel: Option<f64>,
    /// The instruction's task class ([`super::cues::task_class`]).
    pub class: Option<TaskClass>,
    /// The RGB-D cues ([`super::cues::scene_cues`]).
    #[serde(flatten)]
    pub cues: SceneCues,
}

/// An arrow's score.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Suspicion {
    /// In [0, 1]; higher is more likely wrong.
    pub score: f64,
    /// Signals with a non-zero suspicion, strongest contribution first.
    pub reasons: Vec<Reason>,
    /// The arrow of the model's no-arrow prediction, if it moves the points.
    pub suggestion: Option<Arrow>,
    pub features: Features,
    /// The logistic model's inputs ([`logistic_features`], named by [`FEATURE_NAMES`]), for fitting.
    pub model_inputs: [f64; FEATURE_COUNT],
}

/// What scoring an arrow looks at.
#[derive(Clone, Copy, Debug)]
pub struct SuspicionInput<'a> {
    pub arrow: Option<Arrow>,
    /// The target's box `[x_min, y_min, x_max, y_max]` (the MLLM's), if known.
    pub bbox: Option<[f64; 4]>,
    /// `(width, height)` pixels.
    pub image_size: (u32, u32),
    pub instruction: &'a str,
    /// The flow model's prediction without the arrow (H × N), if run.
    pub flow_without_arrow: Option<&'a Tracks>,
    /// The flow model's prediction with the arrow, if run.
    pub flow_with_arrow: Option<&'a Tracks>,
    /// Intrinsics of the depth map (the scene's camera), for the RGB-D cues.
    pub camera: Option<&'a PinholeCamera>,
    /// Metric depth aligned with the image, if the episode has one.
    pub depth: Option<&'a DepthMap>,
    /// The episode's `world_from_camera` (world z up), if recorded.
    pub world_from_camera: Option<&'a [[f64; 4]; 4]>,
}

/// Number of inputs of the logistic model ([`logistic_features`]).
pub const FEATURE_COUNT: usize = 26;

/// Names of the logistic model's inputs, in order (for the fitting script and for people).
pub const FEATURE_NAMES: [&str; FEATURE_COUNT] = [
    "start_outside",
    "log_len_over_box",
    "log_len_over_box_sq",
    "along",
    "along_sq",
    "across",
    "across_sq",
    "end_to_object_dm",
    "mirror_end_to_object_dm",
    "log_len_over_10cm",
    "log_len_over_10cm_sq",
    "cos_no_arrow_flow",
    "log_len_over_no_arrow_flow",
    "end_from_no_arrow_flow",
    "arrow_changes_flow",
    "against_verb",
    "against_hinge",
    "short_along_hinge",
    "long_along_hinge",
    "across_hinge",
    "end_to_object_hinge",
    "end_farther_than_mirror",
    "short_in_metres_hinge",
    "against_beyond_noise_px",
    "off_image",
    "log_expected_10cm_px",
];

/// The logistic model's inputs: start outside the box (capped at 2); log length over the box diagonal
/// and its square; the arrow along and across the expected 10 cm motion (capped at ±4) and their
/// squares; the end's and its mirror image's distance to another object (dm, placing tasks); log of
/// the length in metres over 10 cm and its square; the cosine, log length ratio and end distance
/// against the no-arrow flow (each times that flow's confidence); the arrow's change of the flow
/// (capped at 3); against the instruction's left/right; then hinges (0 on the plausible side) on the
/// component against the expected motion, below 0.4 and above 2.2 of it, across it beyond 0.8, the end
/// beyond 5 cm from another object and farther from one than the mirror image's end, the length below
/// 5 cm (log), the pixels against the expected motion beyond 2 px of pointing noise (per 3 px); an
/// endpoint slightly off the image (below the hard rule's 4 %, ×10 of the image size); and the log of
/// the expected 10 cm motion's pixels over 10 (how much the directional cues can be trusted).
/// Missing measurements are 0.
pub fn logistic_features(f: &Features) -> [f64; FEATURE_COUNT] {
    let lb = f.length_over_box.unwrap_or(1.0).clamp(0.01, 10.0).ln();
    let li = f.length_over_implied.unwrap_or(1.0).clamp(0.01, 10.0).ln();
    let conf = ramp(f.implied_length_px.unwrap_or(0.0), 2.0, 8.0);
    let c = &f.cues;
    let along = c.along.map_or(0.0, |v| v.clamp(-4.0, 4.0));
    let across = c.across.map_or(0.0, |v| v.min(4.0));
    let lm = c.length_m.map_or(0.0, |m| (m / 0.1).clamp(0.01, 10.0).ln());
    let relu = |x: f64| x.max(0.0);
    let hinge_along = |f: &dyn Fn(f64) -> f64| c.along.map_or(0.0, |a| relu(f(a)));
    [
        f.start_outside_rel.unwrap_or(0.0).min(2.0),
        lb,
        lb * lb,
        along,
        along * along,
        across,
        across * across,
        c.end_to_object_m.map_or(0.0, |m| 10.0 * m),
        c.mirror_end_to_object_m.map_or(0.0, |m| 10.0 * m),
        lm,
        lm * lm,
        f.cos_implied.unwrap_or(0.0) * conf,
        li * conf,
        f.end_rel.unwrap_or(0.0).min(3.0) * conf,
        f.change_rel.unwrap_or(0.0).min(3.0),
        f.against_verb.unwrap_or(0.0),
        hinge_along(&|a| -a),
        hinge_along(&|a| 0.4 - a),
        hinge_along(&|a| a - 2.2),
        c.across.map_or(0.0, |a| relu(a - 0.8)),
        c.end_to_object_m.map_or(0.0, |m| 10.0 * relu(m - 0.05)),
        match (c.end_to_object_m, c.mirror_end_to_object_m) {
            (Some(e), Some(m)) => 10.0 * relu(e - m),
            _ => 0.0,
        },
        c.length_m.map_or(0.0, |m| relu((0.05 / m.max(1e-3)).ln())),
        match (c.along, c.expected_10cm_px) {
            (Some(a), Some(e)) => relu(-a * e - 2.0) / 3.0,
            _ => 0.0,
        },
        10.0 * f.off_image_rel.unwrap_or(0.0).min(0.1),
        c.expected_10cm_px.map_or(0.0, |e| (e / 10.0).ln()),
    ]
}

/// The logistic part `p` of the score: the model of the episode's task class over
/// [`logistic_features`] ([`CLASS_MODELS`]).
pub fn logistic_probability(f: &Features) -> f64 {
    let class = f.class.unwrap_or(TaskClass::Other);
    let (bias, weights) = CLASS_MODELS[class.index()];
    let z = bias
        + logistic_features(f)
            .iter()
            .zip(weights)
            .map(|(x, w)| x * w)
            .sum::<f64>();
    1.0 / (1.0 + (-z).exp())
}

/// An endpoint farther outside the image than this fraction of its larger side makes the arrow
/// certainly wrong (closer, it is a graded input).
pub const OFF_IMAGE_HARD: f64 = 0.04;

/// Linear ramp: 0 at `lo`, 1 at `hi` (`lo < hi`), clamped.
fn ramp(x: f64, lo: f64, hi: f64) -> f64 {
    ((x - lo) / (hi - lo)).clamp(0.0, 1.0)
}

/// The arrow of a predicted flow: mean of the points at step 0 to their mean at the last step.
pub fn arrow_of_flow(flow: &Tracks) -> Option<Arrow> {
    let start = mean_point(flow.first()?)?;
    let end = mean_point(flow.last()?)?;
    let a = Arrow::new(start, end);
    a.is_finite().then_some(a)
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Distance from `p` to the box (0 inside).
fn dist_to_box(p: [f64; 2], b: [f64; 4]) -> f64 {
    let dx = (b[0] - p[0]).max(0.0).max(p[0] - b[2]);
    let dy = (b[1] - p[1]).max(0.0).max(p[1] - b[3]);
    (dx * dx + dy * dy).sqrt()
}

/// The horizontal direction the instruction names: -1 left, +1 right, `None` otherwise (and for
/// rotations, whose "to the right" is a turn).
pub fn verb_direction_x(instruction: &str) -> Option<f64> {
    let text = instruction.to_lowercase();
    let words: Vec<&str> = text
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .collect();
    let has = |w: &str| words.contains(&w);
    if [
        "rotate",
        "turn",
        "twist",
        "spin",
        "clockwise",
        "counterclockwise",
    ]
    .iter()
    .any(|w| has(w))
    {
        return None;
    }
    let left = has("left") || has("leftwards");
    let right = has("right") || has("rightwards");
    match (left, right) {
        (true, false) => Some(-1.0),
        (false, true) => Some(1.0),
        _ => None,
    }
}

/// Scores one arrow.
pub fn score(input: &SuspicionInput<'_>) -> Suspicion {
    let (w, h) = (input.image_size.0 as f64, input.image_size.1 as f64);
    let mut reasons: Vec<Reason> = Vec::new();
    let class = task_class(input.instruction);
    let mut f = Features {
        class: Some(class),
        ..Features::default()
    };
    let mut add = |signal: Signal, suspicion: f64, detail: String| {
        if suspicion > 0.0 && suspicion.is_finite() {
            reasons.push(Reason {
                signal,
                suspicion: suspicion.min(1.0),
                detail,
            });
        }
    };
    let no_arrow_flow_arrow = input.flow_without_arrow.and_then(arrow_of_flow);
    let suggestion = no_arrow_flow_arrow.filter(|a| a.length_px() >= 2.0);
    let box_diag = input
        .bbox
        .map(|b| ((b[2] - b[0]).powi(2) + (b[3] - b[1]).powi(2)).sqrt())
        .filter(|d| *d > 0.0 && d.is_finite());
    match input.arrow.filter(|a| a.is_finite()) {
        None => add(Signal::NoArrow, 1.0, "the MLLM drew no arrow".into()),
        Some(arrow) => {
            let len = arrow.length_px();
            // A rotation in place moves the object's centre hardly at all: there only coinciding
            // points make the arrow degenerate.
            let min_len = if class == TaskClass::Rotate {
                0.05
            } else {
                1.0
            };
            if len < min_len {
                add(
                    Signal::Degenerate,
                    1.0,
                    format!("start and end {len:.1} px apart"),
                );
            }
            let outside = |p: [f64; 2]| {
                (-p[0])
                    .max(p[0] - (w - 1.0))
                    .max(-p[1])
                    .max(p[1] - (h - 1.0))
            };
            let off = outside(arrow.start).max(outside(arrow.end));
            let size = w.max(h);
            if off > 1.0 {
                f.off_image_rel = Some(off / size);
                // An arrow ending just past the border may follow an object leaving the view.
                if off > OFF_IMAGE_HARD * size {
                    add(
                        Signal::OffImage,
                        1.0,
                        format!("an endpoint lies {off:.0} px outside the image"),
                    );
                } else {
                    add(
                        Signal::PastImageBorder,
                        0.5,
                        format!("an endpoint lies {off:.0} px past the image border"),
                    );
                }
            }
            if let (Some(b), Some(diag)) = (input.bbox, box_diag) {
                let d = dist_to_box(arrow.start, b) / diag;
                f.start_outside_rel = Some(d);
                f.length_over_box = Some(len / diag);
                add(
                    Signal::StartOutsideBox,
                    ramp(d, 0.1, 0.5),
                    format!(
                        "start {:.0} % of the box diagonal outside the target box",
                        100.0 * d
                    ),
                );
            }
            // The motion the instruction implies, from the model without the arrow.
            let implied = no_arrow_flow_arrow.filter(|a| a.length_px() >= 2.0);
            let expected_len = implied.map(|a| a.length_px()).or(box_diag);
            if let Some(expected) = expected_len {
                let ratio = len / expected;
                if len >= 1.0 {
                    add(
                        Signal::OverlyShort,
                        1.0 - ramp(ratio, 0.3, 0.6),
                        format!(
                            "{len:.0} px long, {:.0} % of the expected {expected:.0} px",
                            100.0 * ratio
                        ),
                    );
                }
            }
            if let Some(imp) = no_arrow_flow_arrow {
                f.implied_length_px = Some(imp.length_px());
            }
            if let Some(imp) = implied {
                let (ax, ay) = (arrow.end[0] - arrow.start[0], arrow.end[1] - arrow.start[1]);
                let (ix, iy) = (imp.end[0] - imp.start[0], imp.end[1] - imp.start[1]);
                let il = imp.length_px();
                if len >= 1.0 {
                    let cos = (ax * ix + ay * iy) / (len * il);
                    f.cos_implied = Some(cos);
                    f.length_over_implied = Some(len / il);
                    let confidence = ramp(il, 2.0, 8.0);
                    add(
                        Signal::AgainstNoArrowFlow,
                        (-cos).max(0.0) * confidence,
                        format!(
                            "{:.0}° from the motion the model predicts without the arrow",
                            cos.clamp(-1.0, 1.0).acos().to_degrees()
                        ),
                    );
                }
                // Compare ends relative to a common start (the arrow's own).
                let implied_end = [arrow.start[0] + ix, arrow.start[1] + iy];
                let rel = dist(arrow.end, implied_end) / il.max(box_diag.unwrap_or(0.0));
                f.end_rel = Some(rel);
                add(
                    Signal::EndFarFromNoArrowFlow,
                    ramp(rel, 0.75, 2.0),
                    format!(
                        "end {:.0} px from where the no-arrow motion ends",
                        dist(arrow.end, implied_end)
                    ),
                );
            }
            if let Some(sign) = verb_direction_x(input.instruction) {
                let dx = arrow.end[0] - arrow.start[0];
                if len >= 1.0 {
                    f.against_verb = Some(-sign * dx / len);
                    let against = (-sign * dx / len).max(0.0);
                    add(
                        Signal::AgainstVerb,
                        ramp(against, 0.2, 0.7),
                        format!(
                            "points {} while the instruction says {}",
                            if dx < 0.0 { "left" } else { "right" },
                            if sign < 0.0 { "left" } else { "right" }
                        ),
                    );
                }
            }
            if let (Some(with), Some(without), Some(expected)) = (
                input.flow_with_arrow,
                input.flow_without_arrow,
                expected_len,
            ) {
                if let (Some(a), Some(b)) = (with.last(), without.last()) {
                    if a.len() == b.len() && !a.is_empty() {
                        let d = a.iter().zip(b).map(|(p, q)| dist(*p, *q)).sum::<f64>()
                            / a.len() as f64;
                        f.change_rel = Some(d / expected);
                        add(
                            Signal::ArrowChangesFlow,
                            ramp(d / expected, 1.0, 2.5),
                            format!("the arrow moves the predicted end points by {d:.0} px"),
                        );
                    }
                }
            }
            if let (Some(camera), Some(depth), Some(bbox), true) =
                (input.camera, input.depth, input.bbox, len >= 1.0)
            {
                f.cues = scene_cues(
                    &arrow,
                    &CueInput {
                        class,
                        bbox,
                        camera,
                        depth,
                        world_from_camera: input.world_from_camera,
                    },
                );
                cue_reasons(class, &f.cues, &mut add);
            }
        }
    }
    reasons.sort_by(|a, b| {
        (b.suspicion * b.signal.weight()).total_cmp(&(a.suspicion * a.signal.weight()))
    });
    let hard = reasons
        .iter()
        .filter(|r| r.signal.is_hard())
        .map(|r| r.suspicion)
        .fold(0.0, f64::max);
    let p = if input.arrow.is_some_and(|a| a.is_finite()) {
        logistic_probability(&f)
    } else {
        1.0
    };
    let score = 1.0 - (1.0 - hard) * (1.0 - p);
    Suspicion {
        score: if score.is_finite() {
            score.clamp(0.0, 1.0)
        } else {
            1.0
        },
        reasons,
        suggestion,
        model_inputs: logistic_features(&f),
        features: f,
    }
}

/// The readable reasons of the RGB-D cues; each ramp is chosen by reasoning (display only, the score
/// comes from the fitted model).
fn cue_reasons(class: TaskClass, c: &SceneCues, add: &mut dyn FnMut(Signal, f64, String)) {
    let what = class.phrase();
    if let (Some(along), Some(across)) = (c.along, c.across) {
        add(
            Signal::AgainstExpectedMotion,
            ramp(-along, 0.2, 0.8),
            format!("points against the image direction of {what} ({along:+.1} × a 10 cm motion)"),
        );
        if along > 0.0 {
            add(
                Signal::LengthVsExpectedMotion,
                1.0 - ramp(along, 0.2, 0.5),
                format!("only {along:.2} × the image length of a 10 cm motion for {what}"),
            );
        }
        add(
            Signal::OffExpectedMotion,
            ramp(across, 0.7, 1.5),
            format!("{across:.1} × a 10 cm motion off the direction of {what}"),
        );
    }
    if class == TaskClass::Rotate {
        if let Some(m) = c.length_m {
            add(
                Signal::LengthVsExpectedMotion,
                ramp(m, 0.04, 0.1),
                format!("{:.0} cm long for {what}", 100.0 * m),
            );
        }
    }
    if let Some(m) = c.end_to_object_m {
        add(
            Signal::EndAwayFromObjects,
            ramp(m, 0.03, 0.1),
            format!(
                "the end is {:.0} cm from any other object, for {what}",
                100.0 * m
            ),
        );
    }
}

/// An episode of a ranked set.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RankedEpisode {
    pub episode_id: String,
    pub task: Option<String>,
    pub instruction: String,
    pub arrow: Option<Arrow>,
    #[serde(flatten)]
    pub suspicion: Suspicion,
    /// The recorded category (`visual_prompt_error`), when the set has one.
    pub truth: Option<PromptErrorLabel>,
    /// ADE (px, δ = 1 px) of the model's flow with the MLLM's arrow and with the suggestion, against the
    /// ground-truth tracks; only for episodes with tracks and a suggestion.
    pub ade_with_arrow_px: Option<f64>,
    pub ade_with_suggestion_px: Option<f64>,
}

/// Why ranking failed.
#[derive(Debug, thiserror::Error)]
pub enum RankError {
    #[error(transparent)]
    Episode(#[from] EpisodeError),
    #[error("episode {id}: flow prediction failed: {source}")]
    Flow {
        id: String,
        #[source]
        source: FlowError,
    },
}

fn ade_px(pred: &Tracks, gt: &Tracks, vis: Option<&[Vec<bool>]>) -> Option<f64> {
    let mut acc = MetricsAccumulator::new();
    acc.add_episode(pred, gt, vis, 1.0).ok()?;
    let m = acc.finish();
    m.ade_px.is_finite().then_some(m.ade_px)
}

/// Query points per episode for the flow model (the step-0 track points, else a grid in the box).
const QUERY_POINTS: usize = 32;

/// Scores every episode of the set (all splits) with `predictor` run with and without the arrow, worst
/// first (ties by id). `progress(done, total)` after each episode.
pub fn rank_dataset(
    dataset: &Dataset,
    predictor: &dyn FlowPredictor,
    mut progress: Option<&mut dyn FnMut(usize, usize)>,
) -> Result<Vec<RankedEpisode>, RankError> {
    let ids = dataset.all_ids();
    let mut out = Vec::with_capacity(ids.len());
    for (i, id) in ids.iter().enumerate() {
        let loaded = dataset.load_episode(id)?;
        let ep = &loaded.episode;
        let arrow = ep.mllm_arrow();
        let points = default_query_points(ep, QUERY_POINTS);
        let horizon = if ep.tracks.len() >= 2 {
            ep.tracks.len()
        } else {
            crate::DEFAULT_HORIZON
        };
        let predict = |arrow: Option<Arrow>| -> Result<Option<Tracks>, RankError> {
            if points.is_empty() {
                return Ok(None);
            }
            let q = FlowQuery {
                rgb: &loaded.scene.rgb,
                camera: &loaded.scene.camera,
                instruction: &ep.instruction,
                arrow,
                query_points: &points,
                horizon,
                arrow_trusted: false,
            };
            predictor
                .predict(&q)
                .map(Some)
                .map_err(|source| RankError::Flow {
                    id: id.clone(),
                    source,
                })
        };
        let without = predict(None)?;
        let with = match arrow {
            Some(_) => predict(arrow)?,
            None => None,
        };
        let cam = loaded.scene.camera;
        let suspicion = score(&SuspicionInput {
            arrow,
            bbox: ep.mllm_bbox.or(ep.target_bbox),
            image_size: (cam.width, cam.height),
            instruction: &ep.instruction,
            flow_without_arrow: without.as_ref(),
            flow_with_arrow: with.as_ref(),
            camera: Some(&loaded.scene.camera),
            depth: loaded.scene.depth.as_ref(),
            world_from_camera: ep.world_from_camera.as_ref(),
        });
        let has_tracks = ep.tracks.len() >= 2 && !ep.tracks[0].is_empty();
        let vis = ep.visibility.as_deref();
        let (mut ade_arrow, mut ade_sugg) = (None, None);
        if has_tracks {
            if let Some(s) = suspicion.suggestion {
                let flow_arrow = match &with {
                    Some(f) => Some(f.clone()),
                    None => without.clone(),
                };
                ade_arrow = flow_arrow.and_then(|f| ade_px(&f, &ep.tracks, vis));
                ade_sugg = predict(Some(s))?.and_then(|f| ade_px(&f, &ep.tracks, vis));
            }
        }
        out.push(RankedEpisode {
            episode_id: id.clone(),
            task: ep.tags.as_ref().and_then(|t| t.get("task").cloned()),
            instruction: ep.instruction.clone(),
            arrow,
            suspicion,
            truth: ep.prompt_error(),
            ade_with_arrow_px: ade_arrow,
            ade_with_suggestion_px: ade_sugg,
        });
        if let Some(p) = progress.as_mut() {
            p(i + 1, ids.len());
        }
    }
    sort_worst_first(&mut out);
    Ok(out)
}

/// Sorts by score, highest first, ties by id.
pub fn sort_worst_first(ranked: &mut [RankedEpisode]) {
    ranked.sort_by(|a, b| {
        b.suspicion
            .score
            .total_cmp(&a.suspicion.score)
            .then_with(|| a.episode_id.cmp(&b.episode_id))
    });
}

/// ROC AUC of `scores` for `positive` (Mann–Whitney, ties counted half). `None` without both classes.
pub fn roc_auc(scores: &[(f64, bool)]) -> Option<f64> {
    let mut sorted: Vec<(f64, bool)> = scores.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let n_pos = sorted.iter().filter(|s| s.1).count() as f64;
    let n_neg = sorted.len() as f64 - n_pos;
    if n_pos == 0.0 || n_neg == 0.0 {
        return None;
    }
    // Sum of positive ranks, average ranks for ties (1-based).
    let mut rank_sum = 0.0;
    let mut i = 0;
    while i < sorted.len() {
        let mut j = i;
        while j + 1 < sorted.len() && sorted[j + 1].0 == sorted[i].0 {
            j += 1;
        }
        let avg_rank = (i + j) as f64 / 2.0 + 1.0;
        rank_sum += sorted[i..=j].iter().filter(|s| s.1).count() as f64 * avg_rank;
        i = j + 1;
    }
    Some((rank_sum - n_pos * (n_pos + 1.0) / 2.0) / (n_pos * n_neg))
}

/// Per category: how many wrong arrows the worst part of the ranking holds.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CategoryFound {
    pub label: PromptErrorLabel,
    pub total: u64,
    pub in_worst: u64,
}

/// The ranking against recorded categories.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RankingBench {
    pub episodes: u64,
    pub wrong: u64,
    /// ROC AUC of the score for "the arrow is wrong" (recorded category ≠ ok).
    pub auc: Option<f64>,
    /// Fraction of the set inspected (e.g. 0.3).
    pub worst_fraction: f64,
    /// Share of the wrong arrows among the worst `worst_fraction` of the ranking.
    pub wrong_found_in_worst: f64,
    /// Failure categories in [`super::PAPER_ORDER`].
    pub per_category: Vec<CategoryFound>,
    /// Episodes with both ADEs (a suggestion and tracks).
    pub suggestion_episodes: u64,
    /// Of those, how many the suggestion lowers the ADE of.
    pub suggestion_improves: u64,
    /// Mean ADE change (suggestion − arrow), px; negative is better.
    pub suggestion_mean_delta_ade_px: Option<f64>,
    /// The same over the wrong arrows only.
    pub suggestion_wrong_episodes: u64,
    pub suggestion_wrong_improves: u64,
    pub suggestion_wrong_mean_delta_ade_px: Option<f64>,
    /// The same over the correct arrows only.
    pub suggestion_ok_episodes: u64,
    pub suggestion_ok_improves: u64,
    pub suggestion_ok_mean_delta_ade_px: Option<f64>,
}

/// Scores a ranking (worst first) against the recorded categories; episodes without one are left out.
pub fn bench_ranking(ranked: &[RankedEpisode], worst_fraction: f64) -> RankingBench {
    let known: Vec<&RankedEpisode> = ranked.iter().filter(|r| r.truth.is_some()).collect();
    let is_wrong = |r: &RankedEpisode| r.truth.is_some_and(|t| t != PromptErrorLabel::Ok);
    let scores: Vec<(f64, bool)> = known
        .iter()
        .map(|r| (r.suspicion.score, is_wrong(r)))
        .collect();
    let wrong = scores.iter().filter(|s| s.1).count() as u64;
    let cut = ((known.len() as f64) * worst_fraction).round() as usize;
    let worst = &known[..cut.min(known.len())];
    let found = worst.iter().filter(|r| is_wrong(r)).count() as u64;
    let per_category = super::PAPER_ORDER
        .iter()
        .filter(|l| **l != PromptErrorLabel::Ok)
        .map(|l| CategoryFound {
            label: *l,
            total: known.iter().filter(|r| r.truth == Some(*l)).count() as u64,
            in_worst: worst.iter().filter(|r| r.truth == Some(*l)).count() as u64,
        })
        .collect();
    let deltas = |filter: &dyn Fn(&RankedEpisode) -> bool| {
        let d: Vec<f64> = known
            .iter()
            .filter(|r| filter(r))
            .filter_map(|r| Some(r.ade_with_suggestion_px? - r.ade_with_arrow_px?))
            .collect();
        let improves = d.iter().filter(|x| **x < 0.0).count() as u64;
        let mean = (!d.is_empty()).then(|| d.iter().sum::<f64>() / d.len() as f64);
        (d.len() as u64, improves, mean)
    };
    let (n_all, imp_all, mean_all) = deltas(&|_| true);
    let (n_wrong, imp_wrong, mean_wrong) = deltas(&|r| is_wrong(r));
    let (n_ok, imp_ok, mean_ok) = deltas(&|r| !is_wrong(r));
    RankingBench {
        episodes: known.len() as u64,
        wrong,
        auc: roc_auc(&scores),
        worst_fraction,
        wrong_found_in_worst: if wrong == 0 {
            0.0
        } else {
            found as f64 / wrong as f64
        },
        per_category,
        suggestion_episodes: n_all,
        suggestion_improves: imp_all,
        suggestion_mean_delta_ade_px: mean_all,
        suggestion_wrong_episodes: n_wrong,
        suggestion_wrong_improves: imp_wrong,
        suggestion_wrong_mean_delta_ade_px: mean_wrong,
        suggestion_ok_episodes: n_ok,
        suggestion_ok_improves: imp_ok,
        suggestion_ok_mean_delta_ade_px: mean_ok,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input(arrow: Option<Arrow>) -> SuspicionInput<'static> {
        SuspicionInput {
            arrow,
            bbox: Some([40.0, 40.0, 60.0, 60.0]),
            image_size: (128, 128),
            instruction: "push the block to the left",
            flow_without_arrow: None,
            flow_with_arrow: None,
            camera: None,
            depth: None,
            world_from_camera: None,
        }
    }

    #[test]
    fn each_geometric_signal_fires() {
        let good = score(&input(Some(Arrow::new([50.0, 50.0], [20.0, 50.0]))));
        assert!(good.score < 0.3, "{good:?}");
        assert!(good.reasons.is_empty(), "{good:?}");
        assert_eq!(score(&input(None)).score, 1.0);
        let degenerate = score(&input(Some(Arrow::new([50.0, 50.0], [50.2, 50.0]))));
        assert_eq!(degenerate.reasons[0].signal, Signal::Degenerate);
        let off = score(&input(Some(Arrow::new([50.0, 50.0], [-40.0, 50.0]))));
        assert_eq!(off.reasons[0].signal, Signal::OffImage);
        let outside = score(&input(Some(Arrow::new([100.0, 100.0], [70.0, 100.0]))));
        assert_eq!(outside.reasons[0].signal, Signal::StartOutsideBox);
        // Only the start differs from `good`, so the score must rise. By how much is the fitted
        // model's: its rows always had the flow model's predictions and depth, which this input
        // lacks, and with them the start explains less on its own.
        assert!(outside.score > good.score, "{outside:?} vs {good:?}");
        let short = score(&input(Some(Arrow::new([50.0, 50.0], [45.0, 50.0]))));
        assert_eq!(short.reasons[0].signal, Signal::OverlyShort);
        let reversed = score(&input(Some(Arrow::new([50.0, 50.0], [80.0, 50.0]))));
        assert_eq!(reversed.reasons[0].signal, Signal::AgainstVerb);
        assert!(reversed.score > good.score + 0.1, "{reversed:?}");
    }

    #[test]
    fn no_arrow_flow_gives_direction_and_suggestion() {
        // The model moves the points 20 px left without the arrow.
        let flow: Tracks = vec![
            vec![[48.0, 50.0], [52.0, 50.0]],
            vec![[28.0, 50.0], [32.0, 50.0]],
        ];
        let mut inp = input(Some(Arrow::new([50.0, 50.0], [50.0, 30.0])));
        inp.instruction = "move it";
        inp.flow_without_arrow = Some(&flow);
        let s = score(&inp);
        assert_eq!(s.suggestion, Some(Arrow::new([50.0, 50.0], [30.0, 50.0])));
        // 90° off: no "against" suspicion, but the end is 28 px from the implied end.
        assert!(!s
            .reasons
            .iter()
            .any(|r| r.signal == Signal::AgainstNoArrowFlow));
        inp.arrow = Some(Arrow::new([50.0, 50.0], [70.0, 50.0]));
        let s = score(&inp);
        assert_eq!(s.reasons[0].signal, Signal::AgainstNoArrowFlow);
        // The reasons follow the no-arrow flow; the fitted score does not trust its direction much
        // (on the training set an arrow along it is not more often correct), so only the reasons
        // are checked here.
        inp.arrow = Some(Arrow::new([50.0, 50.0], [31.0, 50.0]));
        let along = score(&inp);
        assert!(along.reasons.is_empty(), "{along:?}");
    }

    #[test]
    fn rotation_and_image_border_exceptions() {
        let signals = |s: &Suspicion| s.reasons.iter().map(|r| r.signal).collect::<Vec<_>>();
        let tiny = Some(Arrow::new([50.0, 50.0], [50.5, 50.0]));
        let push = score(&input(tiny));
        assert!(signals(&push).contains(&Signal::Degenerate), "{push:?}");
        assert_eq!(push.score, 1.0);
        let mut rotate = input(tiny);
        rotate.instruction = "rotate the block clockwise";
        let rotate = score(&rotate);
        assert!(
            !signals(&rotate).contains(&Signal::Degenerate),
            "{rotate:?}"
        );
        assert!(rotate.score < 1.0, "{rotate:?}");
        // 2 px past the border of a 128 px image is graded, 20 px is certainly wrong.
        let near = score(&input(Some(Arrow::new([50.0, 50.0], [-2.0, 50.0]))));
        assert!(
            signals(&near).contains(&Signal::PastImageBorder),
            "{near:?}"
        );
        assert!(!signals(&near).contains(&Signal::OffImage), "{near:?}");
        let far = score(&input(Some(Arrow::new([50.0, 50.0], [-20.0, 50.0]))));
        assert_eq!(far.reasons[0].signal, Signal::OffImage);
        assert_eq!(far.score, 1.0);
    }

    #[test]
    fn auc_matches_hand_counts() {
        assert_eq!(roc_auc(&[(0.9, true), (0.1, false)]), Some(1.0));
        assert_eq!(roc_auc(&[(0.1, true), (0.9, false)]), Some(0.0));
        assert_eq!(roc_auc(&[(0.5, true), (0.5, false)]), Some(0.5));
        // Positives 0.8, 0.4; negatives 0.6, 0.2: pairs won 1 + 1 + 0 + 1 = 3 of 4.
        assert_eq!(
            roc_auc(&[(0.8, true), (0.4, true), (0.6, false), (0.2, false)]),
            Some(0.75)
        );
        assert_eq!(roc_auc(&[(0.8, true)]), None);
    }

    #[test]
    fn verbs() {
        assert_eq!(verb_direction_x("push the cup to the left"), Some(-1.0));
        assert_eq!(verb_direction_x("Slide the box right, please"), Some(1.0));
        assert_eq!(verb_direction_x("twist the lid to the right"), None);
        assert_eq!(verb_direction_x("pick up the cup"), None);
    }
}
