//! Reference predictors for the benchmark: nothing moves, or everything follows the arrow.
//!
//! Following the arrow has a timing: [`ArrowBaseline`] slides the points at constant speed, the
//! paper's baseline; [`EasedArrowBaseline`] slides them with a smooth start and stop
//! ([`ArrowProfile::Smoothstep`], `3s² − 2s³`), the way a manipulator moves an object from rest to
//! rest. The flow model's arrow residual (`LilacConfig::arrow_profile`) is taken relative to one of
//! these profiles, so that "follow the arrow with this timing" is what it predicts when it has
//! nothing to correct.

use serde::{Deserialize, Serialize};

use crate::flow::{check_query, FlowError, FlowPredictor, FlowQuery, Tracks};

/// How far along the arrow the points are at normalised time `s ∈ [0, 1]`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ArrowProfile {
    /// Constant speed: progress `s`.
    #[default]
    Linear,
    /// Rest to rest: progress `3s² − 2s³` (zero speed at both ends).
    Smoothstep,
}

impl ArrowProfile {
    /// Progress along the arrow (0 at the start, 1 at the end) at `s`, clamped to `[0, 1]`.
    pub fn progress(self, s: f64) -> f64 {
        let s = s.clamp(0.0, 1.0);
        match self {
            ArrowProfile::Linear => s,
            ArrowProfile::Smoothstep => smoothstep(s),
        }
    }

    /// Progress at step `t` of `horizon` steps (step 0 is 0, step `horizon − 1` is 1).
    pub fn progress_at(self, t: usize, horizon: usize) -> f64 {
        self.progress(t as f64 / horizon.saturating_sub(1).max(1) as f64)
    }

    /// Parses `linear` or `smoothstep`.
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "linear" => Some(ArrowProfile::Linear),
            "smoothstep" => Some(ArrowProfile::Smoothstep),
            _ => None,
        }
    }
}

/// `3s² − 2s³` on `[0, 1]` (clamped): the rest-to-rest easing of the synthetic tasks' motions.
pub fn smoothstep(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * (3.0 - 2.0 * s)
}

/// Every query point translated along the arrow with the given timing.
fn follow_arrow(query: &FlowQuery<'_>, profile: ArrowProfile) -> Result<Tracks, FlowError> {
    check_query(query)?;
    let Some(arrow) = query.arrow.filter(|a| a.is_finite()) else {
        return ZeroBaseline.predict(query);
    };
    let (dx, dy) = (arrow.end[0] - arrow.start[0], arrow.end[1] - arrow.start[1]);
    Ok((0..query.horizon)
        .map(|t| {
            let s = profile.progress_at(t, query.horizon);
            query
                .query_points
                .iter()
                .map(|p| [p[0] + s * dx, p[1] + s * dy])
                .collect()
        })
        .collect())
}

/// Predicts that no point moves: every step equals the query points.
#[derive(Clone, Copy, Debug, Default)]
pub struct ZeroBaseline;

impl FlowPredictor for ZeroBaseline {
    fn name(&self) -> String {
        "zero".into()
    }

    fn predict(&self, query: &FlowQuery<'_>) -> Result<Tracks, FlowError> {
        check_query(query)?;
        Ok(vec![query.query_points.to_vec(); query.horizon])
    }
}

/// Translates every query point along the arrow, linearly over the steps:
/// `p(t) = p(0) + t / (H − 1) · (end − start)`. Without an arrow it predicts no motion.
#[derive(Clone, Copy, Debug, Default)]
pub struct ArrowBaseline;

impl FlowPredictor for ArrowBaseline {
    fn name(&self) -> String {
        "arrow".into()
    }

    fn predict(&self, query: &FlowQuery<'_>) -> Result<Tracks, FlowError> {
        follow_arrow(query, ArrowProfile::Linear)
    }
}

/// Translates every query point along the arrow with a rest-to-rest timing:
/// `p(t) = p(0) + smoothstep(t / (H − 1)) · (end − start)`. Without an arrow it predicts no motion.
#[derive(Clone, Copy, Debug, Default)]
pub struct EasedArrowBaseline;

impl FlowPredictor for EasedArrowBaseline {
    fn name(&self) -> String {
        "arrow-eased".into()
    }

    fn predict(&self, query: &FlowQuery<'_>) -> Result<Tracks, FlowError> {
        follow_arrow(query, ArrowProfile::Smoothstep)
    }
}

/// `inner`, except that for a *trusted* arrow (the error-free one in evaluation, one a person drew
/// or corrected in the app) its prediction is pulled towards the rest-to-rest arrow
/// ([`EasedArrowBaseline`]): `(1 − w) · inner + w · arrow`, for every point and step. An untrusted
/// arrow (the MLLM's) or none leaves `inner`'s prediction as it is.
///
/// Why: a trusted arrow is itself strong evidence of the motion, and on straight rest-to-rest
/// motions the eased arrow alone is more precise than the model, while the model adds what the
/// arrow cannot say (paths that are not a slide). Averaging two predictors with partly independent
/// errors beats either where neither dominates. `w` is a hyper-parameter: choose it on a validation
/// split (`lilac eval --trusted-arrow-weight W --split val`), never on the set you report.
#[derive(Clone, Copy, Debug)]
pub struct TrustedArrowBlend<P> {
    pub inner: P,
    /// The arrow's weight `w` in [0, 1].
    pub arrow_weight: f64,
}

impl<P: FlowPredictor> FlowPredictor for TrustedArrowBlend<P> {
    fn name(&self) -> String {
        format!("{}+arrow{:.2}", self.inner.name(), self.arrow_weight)
    }

    fn predict(&self, query: &FlowQuery<'_>) -> Result<Tracks, FlowError> {
        let mut tracks = self.inner.predict(query)?;
        let w = self.arrow_weight.clamp(0.0, 1.0);
        if !query.arrow_trusted || query.arrow.is_none() || w == 0.0 {
            return Ok(tracks);
        }
        let arrow = EasedArrowBaseline.predict(query)?;
        for (step, arrow_step) in tracks.iter_mut().zip(&arrow) {
            for (p, a) in step.iter_mut().zip(arrow_step) {
                *p = [(1.0 - w) * p[0] + w * a[0], (1.0 - w) * p[1] + w * a[1]];
            }
        }
        Ok(tracks)
    }
}

/// A baseline by its CLI name (`baseline:zero`, `baseline:arrow`, `baseline:arrow-eased`), or `None`.
pub fn baseline_by_name(name: &str) -> Option<Box<dyn FlowPredictor>> {
    match name {
        "baseline:zero" => Some(Box::new(ZeroBaseline)),
        "baseline:arrow" => Some(Box::new(ArrowBaseline)),
        "baseline:arrow-eased" => Some(Box::new(EasedArrowBaseline)),
        _ => None,
    }
}

/// The names [`baseline_by_name`] knows, for error messages.
pub const BASELINE_NAMES: &str = "baseline:zero, baseline:arrow or baseline:arrow-eased";

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::PinholeCamera;
    use crate::scene::RgbImage;
    use crate::visual_prompt::Arrow;

    const PTS: [[f64; 2]; 2] = [[1.0, 2.0], [3.0, 4.0]];

    fn scene() -> (RgbImage, PinholeCamera) {
        (RgbImage::new(8, 8), PinholeCamera::centred(8, 8, 8.0))
    }

    /// Two points, an arrow (6, −3) from the origin, four steps.
    fn query<'a>(rgb: &'a RgbImage, cam: &'a PinholeCamera, trusted: bool) -> FlowQuery<'a> {
        FlowQuery {
            rgb,
            camera: cam,
            instruction: "push",
            arrow: Some(Arrow::new([0.0, 0.0], [6.0, -3.0])),
            query_points: &PTS,
            horizon: 4,
            arrow_trusted: trusted,
        }
    }

    #[test]
    fn the_trusted_arrow_blend_mixes_only_trusted_arrows() {
        let (rgb, cam) = scene();
        let mut q = query(&rgb, &cam, true);
        // The zero baseline as the model: a quarter of the way to the eased arrow.
        let blend = TrustedArrowBlend {
            inner: ZeroBaseline,
            arrow_weight: 0.25,
        };
        let eased = EasedArrowBaseline.predict(&q).unwrap();
        let mixed = blend.predict(&q).unwrap();
        for (t, step) in mixed.iter().enumerate() {
            for (i, p) in step.iter().enumerate() {
                for k in 0..2 {
                    let want = 0.75 * PTS[i][k] + 0.25 * eased[t][i][k];
                    assert!((p[k] - want).abs() < 1e-12, "step {t} point {i}");
                }
            }
        }
        // The MLLM's arrow (untrusted) and no arrow leave the model's prediction as it is.
        let zero = ZeroBaseline.predict(&q).unwrap();
        q.arrow_trusted = false;
        assert_eq!(blend.predict(&q).unwrap(), zero);
        q.arrow_trusted = true;
        q.arrow = None;
        assert_eq!(blend.predict(&q).unwrap(), zero);
    }

    #[test]
    fn baselines_follow_their_definitions() {
        let (rgb, cam) = scene();
        let mut q = query(&rgb, &cam, false);
        let zero = ZeroBaseline.predict(&q).unwrap();
        assert_eq!(zero.len(), 4);
        assert!(zero.iter().all(|s| s == &PTS.to_vec()));
        let arrow = ArrowBaseline.predict(&q).unwrap();
        assert_eq!(arrow[0], PTS.to_vec());
        assert_eq!(arrow[1][0], [3.0, 1.0]);
        assert_eq!(arrow[3][1], [9.0, 1.0]);
        let eased = EasedArrowBaseline.predict(&q).unwrap();
        assert_eq!(eased[0], PTS.to_vec());
        assert_eq!(eased[3], arrow[3]);
        // One third of the way in time is 7/27 of the way along the arrow (3s² − 2s³).
        assert!((eased[1][0][0] - (1.0 + 6.0 * 7.0 / 27.0)).abs() < 1e-12);
        assert!((eased[1][0][1] - (2.0 - 3.0 * 7.0 / 27.0)).abs() < 1e-12);
        q.arrow = None;
        assert_eq!(ArrowBaseline.predict(&q).unwrap(), zero);
        assert_eq!(EasedArrowBaseline.predict(&q).unwrap(), zero);
        q.horizon = 1;
        assert!(matches!(
            ArrowBaseline.predict(&q),
            Err(FlowError::BadHorizon(1))
        ));
    }
}
