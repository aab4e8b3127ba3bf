//! The Robot Flow evaluation protocol (`docs/specs/robot-flow-format.md`, "Evaluation protocol").
//!
//! Only steps t ≥ 1 of visible points whose ground truth moved more than δ since the previous step
//! are evaluated: M = {(n, t ≥ 1) : ‖g(n,t) − g(n,t−1)‖ > δ, visible(n,t)}. Over M:
//! ADE = mean distance, P@K = fraction with d ≤ K, AUC = mean of P@k for k = 1..=20.
//! Results aggregate over every (episode, n, t) of a split via a mergeable [`MetricsAccumulator`].

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// Largest threshold of the P@k curve; AUC averages P@1 ..= P@20.
pub const MAX_K_PX: usize = 20;

/// Default motion threshold δ in pixels.
pub const DEFAULT_DELTA_PX: f64 = 1.0;

/// Why a prediction could not be scored.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MetricsError {
    #[error("prediction has {pred} steps but ground truth has {gt}")]
    StepCount { pred: usize, gt: usize },
    #[error("step {t}: prediction has {pred} points but ground truth has {gt}")]
    PointCount { t: usize, pred: usize, gt: usize },
    #[error("visibility is {rows} x {cols} but tracks are {steps} x {points}")]
    VisibilityShape {
        rows: usize,
        cols: usize,
        steps: usize,
        points: usize,
    },
    #[error("step {t}, point {n}: prediction {p:?} is not finite")]
    NonFinite { t: usize, n: usize, p: [f64; 2] },
}

/// Running sums over evaluated (episode, n, t) entries; merge accumulators of disjoint parts.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MetricsAccumulator {
    /// |M| so far.
    pub count: u64,
    /// Σ d over M, pixels.
    pub sum_dist_px: f64,
    /// `within[k - 1]` = #{d ≤ k}, k = 1..=20.
    pub within: [u64; MAX_K_PX],
    /// Episodes added (including those contributing no entries).
    pub episodes: u64,
}

/// Final metrics of an accumulator. Fractions are 0..1; all `NaN` when nothing was evaluated.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FlowMetrics {
    pub ade_px: f64,
    pub auc: f64,
    pub p_at_5: f64,
    pub p_at_10: f64,
    pub p_at_20: f64,
    /// |M|: evaluated (n, t) entries.
    pub points: u64,
    pub episodes: u64,
}

impl MetricsAccumulator {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds one evaluated distance.
    pub fn push_distance(&mut self, d_px: f64) {
        self.count += 1;
        self.sum_dist_px += d_px;
        for k in 1..=MAX_K_PX {
            if d_px <= k as f64 {
                self.within[k - 1] += 1;
            }
        }
    }

    /// Scores one episode: `pred` and `gt` are H × N × `[x, y]`, `visibility` H × N (None = all visible).
    /// Returns the number of entries of M this episode contributed.
    pub fn add_episode(
        &mut self,
        pred: &[Vec<[f64; 2]>],
        gt: &[Vec<[f64; 2]>],
        visibility: Option<&[Vec<bool>]>,
        delta_px: f64,
    ) -> Result<u64, MetricsError> {
        if pred.len() != gt.len() {
            return Err(MetricsError::StepCount {
                pred: pred.len(),
                gt: gt.len(),
            });
        }
        let n_points = gt.first().map_or(0, |s| s.len());
        for (t, (p, g)) in pred.iter().zip(gt).enumerate() {
            if p.len() != g.len() || g.len() != n_points {
                return Err(MetricsError::PointCount {
                    t,
                    pred: p.len(),
                    gt: g.len(),
                });
            }
        }
        if let Some(vis) = visibility {
            if vis.len() != gt.len() || vis.iter().any(|r| r.len() != n_points) {
                return Err(MetricsError::VisibilityShape {
                    rows: vis.len(),
                    cols: vis.first().map_or(0, |r| r.len()),
                    steps: gt.len(),
                    points: n_points,
                });
            }
        }
        let mut added = 0;
        for t in 1..gt.len() {
            for n in 0..n_points {
                let g = gt[t][n];
                let g_prev = gt[t - 1][n];
                let moved = ((g[0] - g_prev[0]).powi(2) + (g[1] - g_prev[1]).powi(2)).sqrt();
                let visible = visibility.is_none_or(|v| v[t][n]);
                if !(moved > delta_px && visible) {
                    continue;
                }
                let p = pred[t][n];
                if !(p[0].is_finite() && p[1].is_finite()) {
                    return Err(MetricsError::NonFinite { t, n, p });
                }
                self.push_distance(((p[0] - g[0]).powi(2) + (p[1] - g[1]).powi(2)).sqrt());
                added += 1;
            }
        }
        self.episodes += 1;
        Ok(added)
    }

    /// Adds another accumulator's sums.
    pub fn merge(&mut self, other: &MetricsAccumulator) {
        self.count += other.count;
        self.sum_dist_px += other.sum_dist_px;
        for k in 0..MAX_K_PX {
            self.within[k] += other.within[k];
        }
        self.episodes += other.episodes;
    }

    /// P@k as a fraction, `k` in 1..=20; NaN when empty or k out of range.
    pub fn precision_at(&self, k: usize) -> f64 {
        if self.count == 0 || !(1..=MAX_K_PX).contains(&k) {
            return f64::NAN;
        }
        self.within[k - 1] as f64 / self.count as f64
    }

    pub fn finish(&self) -> FlowMetrics {
        let (ade_px, auc) = if self.count == 0 {
            (f64::NAN, f64::NAN)
        } else {
            let auc = (1..=MAX_K_PX).map(|k| self.precision_at(k)).sum::<f64>() / MAX_K_PX as f64;
            (self.sum_dist_px / self.count as f64, auc)
        };
        FlowMetrics {
            ade_px,
            auc,
            p_at_5: self.precision_at(5),
            p_at_10: self.precision_at(10),
            p_at_20: self.precision_at(20),
            points: self.count,
            episodes: self.episodes,
        }
    }
}

/// Accumulators overall and per value of one tag (e.g. `task`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TaggedMetrics {
    pub overall: MetricsAccumulator,
    pub per_tag: BTreeMap<String, MetricsAccumulator>,
}

impl TaggedMetrics {
    /// Scores one episode into the overall and its tag's accumulator.
    pub fn add_episode(
        &mut self,
        tag: Option<&str>,
        pred: &[Vec<[f64; 2]>],
        gt: &[Vec<[f64; 2]>],
        visibility: Option<&[Vec<bool>]>,
        delta_px: f64,
    ) -> Result<u64, MetricsError> {
        let mut acc = MetricsAccumulator::new();
        let added = acc.add_episode(pred, gt, visibility, delta_px)?;
        self.overall.merge(&acc);
        self.per_tag
            .entry(tag.unwrap_or("untagged").to_string())
            .or_default()
            .merge(&acc);
        Ok(added)
    }

    /// The finished metrics of every tag.
    pub fn finish_per_tag(&self) -> BTreeMap<String, FlowMetrics> {
        self.per_tag
            .iter()
            .map(|(k, v)| (k.clone(), v.finish()))
            .collect()
    }

    pub fn merge(&mut self, other: &TaggedMetrics) {
        self.overall.merge(&other.overall);
        for (k, v) in &other.per_tag {
            self.per_tag.entry(k.clone()).or_default().merge(v);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gt() -> crate::flow::Tracks {
        // Point 0 moves 3 px per step in x; point 1 never moves; point 2 moves 0.5 px (below δ = 1).
        vec![
            vec![[0.0, 0.0], [10.0, 10.0], [20.0, 20.0]],
            vec![[3.0, 0.0], [10.0, 10.0], [20.5, 20.0]],
            vec![[6.0, 0.0], [10.0, 10.0], [21.0, 20.0]],
        ]
    }

    #[test]
    fn hand_computed_case() {
        let mut pred = gt();
        pred[1][0] = [3.0, 4.0]; // d = 4
        pred[2][0] = [6.0 + 12.0, 5.0]; // d = 13
        pred[1][1] = [100.0, 100.0]; // static point: not evaluated
        pred[2][2] = [50.0, 50.0]; // moved 0.5 px: not evaluated
        let mut acc = MetricsAccumulator::new();
        assert_eq!(acc.add_episode(&pred, &gt(), None, 1.0).unwrap(), 2);
        let m = acc.finish();
        assert_eq!(m.points, 2);
        assert!((m.ade_px - 8.5).abs() < 1e-12);
        assert_eq!(m.p_at_5, 0.5);
        assert_eq!(m.p_at_10, 0.5);
        assert_eq!(m.p_at_20, 1.0);
        // P@k: k=1..3 → 0, k=4..12 → 0.5, k=13..20 → 1. AUC = (9·0.5 + 8·1) / 20.
        assert!(
            (m.auc - (9.0 * 0.5 + 8.0) / 20.0).abs() < 1e-12,
            "{}",
            m.auc
        );
    }

    #[test]
    fn invisible_points_and_delta_are_respected() {
        let mut vis = vec![vec![true; 3]; 3];
        vis[2][0] = false;
        let mut acc = MetricsAccumulator::new();
        assert_eq!(acc.add_episode(&gt(), &gt(), Some(&vis), 1.0).unwrap(), 1);
        assert_eq!(acc.finish().ade_px, 0.0);
        assert_eq!(acc.finish().auc, 1.0);
        // δ = 0.25 also admits the 0.5 px moves of point 2 (t = 1 and t = 2).
        let mut acc = MetricsAccumulator::new();
        assert_eq!(acc.add_episode(&gt(), &gt(), None, 0.25).unwrap(), 4);
    }

    #[test]
    fn merge_equals_joint_aggregation_not_mean_of_means() {
        let mut a = MetricsAccumulator::new();
        a.push_distance(2.0);
        let mut b = MetricsAccumulator::new();
        for _ in 0..3 {
            b.push_distance(10.0);
        }
        a.merge(&b);
        assert!((a.finish().ade_px - 8.0).abs() < 1e-12); // (2 + 30) / 4, not (2 + 10) / 2
    }

    #[test]
    fn shape_errors_and_empty_sets() {
        let mut acc = MetricsAccumulator::new();
        assert!(matches!(
            acc.add_episode(&gt()[..2], &gt(), None, 1.0),
            Err(MetricsError::StepCount { .. })
        ));
        let mut bad = gt();
        bad[1].pop();
        assert!(matches!(
            acc.add_episode(&bad, &gt(), None, 1.0),
            Err(MetricsError::PointCount { t: 1, .. })
        ));
        assert!(acc.finish().ade_px.is_nan());
    }

    #[test]
    fn tagged_metrics_split_by_tag() {
        let mut tm = TaggedMetrics::default();
        tm.add_episode(Some("pick"), &gt(), &gt(), None, 1.0)
            .unwrap();
        tm.add_episode(Some("push"), &gt(), &gt(), None, 1.0)
            .unwrap();
        assert_eq!(tm.overall.count, 4);
        assert_eq!(tm.per_tag["pick"].count, 2);
        assert_eq!(tm.per_tag.len(), 2);
    }
}
