//! Summary statistics of samples: sorting, medians, percentiles and means, in one place so every
//! figure the CLI, the app and the de-tokenizer print uses the same numerics.
//!
//! Two conventions are in use and both are kept (each figure keeps the one it always had):
//!
//! - **nearest rank** ([`percentile_nearest_rank`]): the sorted sample at index `round((n - 1) q)`
//!   (`f64::round`, halves away from zero). No interpolation: the result is always one of the
//!   samples. The benchmarks' p50/p95/max and robust geometry (the 98th percentile of heights) use it.
//!   Its `q = 0.5` is the *upper* middle sample for an even count.
//! - **midpoint median** ([`median`]): the middle sample, or the mean of the two middle samples
//!   for an even count (linear interpolation halfway). The de-tokenizer's error summaries and the
//!   depth statistics use it.
//!
//! Empty input gives `NaN` (`None` for [`mean`], zero for [`mean_or_zero`]); ordering is [`f64::total_cmp`], so a `NaN`
//! sample sorts after every number instead of panicking.

/// Sorts ascending by [`f64::total_cmp`].
pub fn sort(values: &mut [f64]) {
    values.sort_by(f64::total_cmp);
}

/// Index of the nearest-rank `q`-quantile in a sorted sample of `len` (`len > 0`), clamped to the sample.
fn nearest_rank_index(len: usize, q: f64) -> usize {
    // `as usize` saturates: q < 0 gives 0; the `min` handles q > 1.
    (((len - 1) as f64 * q).round() as usize).min(len - 1)
}

/// Nearest-rank `q`-quantile (`q` in 0..=1) of an already sorted sample; `NaN` when empty.
pub fn percentile_nearest_rank_sorted(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[nearest_rank_index(sorted.len(), q)]
}

/// Nearest-rank `q`-quantile (`q` in 0..=1); sorts `values` in place. `NaN` when empty.
pub fn percentile_nearest_rank(values: &mut [f64], q: f64) -> f64 {
    sort(values);
    percentile_nearest_rank_sorted(values, q)
}

/// Midpoint median of an already sorted sample (mean of the two middle values for an even
/// count); `NaN` when empty.
pub fn median_sorted(sorted: &[f64]) -> f64 {
    let n = sorted.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        sorted[n / 2]
    } else {
        0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
    }
}

/// Midpoint median; sorts `values` in place. `NaN` when empty.
pub fn median(values: &mut [f64]) -> f64 {
    sort(values);
    median_sorted(values)
}

/// Arithmetic mean (summed in order); `None` when empty.
pub fn mean(values: &[f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    Some(values.iter().sum::<f64>() / values.len() as f64)
}

/// `sum / max(len, 1)`: the mean, and the empty sum (zero) for an empty sample; what the
/// benchmarks print for "mean time per solve" when nothing was timed.
pub fn mean_or_zero(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_picks_a_sample_without_interpolating() {
        let mut v = vec![4.0, 1.0, 3.0, 2.0];
        // (n - 1) q = 1.5 rounds to index 2.
        assert_eq!(percentile_nearest_rank(&mut v, 0.5), 3.0);
        assert_eq!(v, [1.0, 2.0, 3.0, 4.0], "sorted in place");
        assert_eq!(percentile_nearest_rank_sorted(&v, 0.0), 1.0);
        assert_eq!(percentile_nearest_rank_sorted(&v, 1.0), 4.0);
        // 3 x 0.95 = 2.85 → index 3.
        assert_eq!(percentile_nearest_rank_sorted(&v, 0.95), 4.0);
        // 3 x 0.49 = 1.47 → index 1.
        assert_eq!(percentile_nearest_rank_sorted(&v, 0.49), 2.0);
        // Out-of-range quantiles clamp to the ends.
        assert_eq!(percentile_nearest_rank_sorted(&v, 1.5), 4.0);
        assert_eq!(percentile_nearest_rank_sorted(&v, -0.5), 1.0);
    }

    #[test]
    fn nearest_rank_matches_the_formula_on_many_sizes() {
        for n in 1..40usize {
            let sorted: Vec<f64> = (0..n).map(|i| i as f64 * 0.5).collect();
            for q in [0.0, 0.02, 0.5, 0.9, 0.95, 0.98, 1.0] {
                let i = ((n - 1) as f64 * q).round() as usize;
                assert_eq!(percentile_nearest_rank_sorted(&sorted, q), sorted[i]);
            }
        }
    }

    #[test]
    fn median_interpolates_halfway_for_even_counts() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median_sorted(&[7.0]), 7.0);
        // The midpoint is 0.5 (a + b), bit for bit.
        let (a, b) = (0.1f64, 0.7f64);
        assert_eq!(median_sorted(&[a, b]).to_bits(), (0.5 * (a + b)).to_bits());
        assert_eq!(median_sorted(&[a, b]).to_bits(), ((a + b) / 2.0).to_bits());
    }

    #[test]
    fn empty_samples_are_nan_or_none() {
        assert!(median(&mut []).is_nan());
        assert!(percentile_nearest_rank(&mut [], 0.5).is_nan());
        assert_eq!(mean(&[]), None);
        assert_eq!(mean_or_zero(&[]), 0.0);
    }

    #[test]
    fn nan_samples_sort_last_instead_of_panicking() {
        let mut v = vec![f64::NAN, 2.0, 1.0];
        assert_eq!(median(&mut v), 2.0);
        assert!(v[2].is_nan());
    }

    #[test]
    fn means() {
        assert_eq!(mean(&[1.0, 2.0, 6.0]), Some(3.0));
        assert_eq!(mean_or_zero(&[1.0, 2.0, 6.0]), 3.0);
    }
}
