//! Reference predictors for the benchmark: nothing moves, or everything follows the arrow.

use crate::flow::{check_query, FlowError, FlowPredictor, FlowQuery, Tracks};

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
        check_query(query)?;
        let Some(arrow) = query.arrow.filter(|a| a.is_finite()) else {
            return ZeroBaseline.predict(query);
        };
        let (dx, dy) = (arrow.end[0] - arrow.start[0], arrow.end[1] - arrow.start[1]);
        let last = (query.horizon - 1) as f64;
        Ok((0..query.horizon)
            .map(|t| {
                let s = t as f64 / last;
                query
                    .query_points
                    .iter()
                    .map(|p| [p[0] + s * dx, p[1] + s * dy])
                    .collect()
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::PinholeCamera;
    use crate::scene::RgbImage;
    use crate::visual_prompt::Arrow;

    #[test]
    fn baselines_follow_their_definitions() {
        let rgb = RgbImage::new(8, 8);
        let cam = PinholeCamera::centred(8, 8, 8.0);
        let pts = [[1.0, 2.0], [3.0, 4.0]];
        let mut q = FlowQuery {
            rgb: &rgb,
            camera: &cam,
            instruction: "push",
            arrow: Some(Arrow::new([0.0, 0.0], [6.0, -3.0])),
            query_points: &pts,
            horizon: 4,
        };
        let zero = ZeroBaseline.predict(&q).unwrap();
        assert_eq!(zero.len(), 4);
        assert!(zero.iter().all(|s| s == &pts.to_vec()));
        let arrow = ArrowBaseline.predict(&q).unwrap();
        assert_eq!(arrow[0], pts.to_vec());
        assert_eq!(arrow[1][0], [3.0, 1.0]);
        assert_eq!(arrow[3][1], [9.0, 1.0]);
        q.arrow = None;
        assert_eq!(ArrowBaseline.predict(&q).unwrap(), zero);
        q.horizon = 1;
        assert!(matches!(
            ArrowBaseline.predict(&q),
            Err(FlowError::BadHorizon(1))
        ));
    }
}
