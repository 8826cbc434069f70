//! Order statistics every layer needs: one median and one quantile, so that
//! "the median" means the same thing in a clip's height, a capability
//! envelope and a validation's tightness.

/// The median of `values`, NaNs left out: the middle value, or the mean of
/// the middle two for an even count. `None` when no value is left.
///
/// # Complexity
/// O(n) expected (a selection, not a sort).
#[must_use]
pub fn median(values: impl IntoIterator<Item = f64>) -> Option<f64> {
    let mut values: Vec<f64> = values.into_iter().filter(|v| !v.is_nan()).collect();
    let n = values.len();
    if n == 0 {
        return None;
    }
    let (below, &mut upper, _) = values.select_nth_unstable_by(n / 2, f64::total_cmp);
    if n % 2 == 1 {
        return Some(upper);
    }
    let lower = below.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Some(0.5 * (lower + upper))
}

/// The `q`-quantile of `values` (`q` in `[0, 1]`, 0.5 the median), NaNs
/// left out, interpolated linearly between the two nearest ranks. `None`
/// when no value is left.
///
/// # Complexity
/// O(n log n).
#[must_use]
pub fn quantile(values: impl IntoIterator<Item = f64>, q: f64) -> Option<f64> {
    let mut values: Vec<f64> = values.into_iter().filter(|v| !v.is_nan()).collect();
    values.sort_by(f64::total_cmp);
    let last = values.len().checked_sub(1)?;
    let rank = q.clamp(0.0, 1.0) * last as f64;
    let (lo, hi) = (rank.floor() as usize, rank.ceil() as usize);
    Some(values[lo] + (values[hi] - values[lo]) * (rank - lo as f64))
}

#[cfg(test)]
mod tests {
    use super::{median, quantile};

    #[test]
    fn quantiles_interpolate_between_ranks() {
        assert_eq!(quantile([], 0.9), None);
        assert_eq!(quantile([5.0], 0.9), Some(5.0));
        assert_eq!(quantile([1.0, 2.0, 3.0, 4.0, 5.0], 0.5), Some(3.0));
        assert_eq!(quantile([1.0, 2.0, 3.0, 4.0, 5.0], 0.9), Some(4.6));
        assert_eq!(quantile([4.0, 1.0, 2.0, 3.0], 0.0), Some(1.0));
        assert_eq!(quantile([4.0, 1.0, 2.0, 3.0], 1.0), Some(4.0));
        assert_eq!(quantile([4.0, 1.0, 2.0, 3.0], 0.5), median([4.0, 1.0, 2.0, 3.0]));
    }

    #[test]
    fn medians_of_odd_even_empty_and_nan() {
        assert_eq!(median([]), None);
        assert_eq!(median([f64::NAN]), None);
        assert_eq!(median([3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median([4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median([4.0, f64::NAN, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median([-1.0, -1.0]), Some(-1.0));
    }
}
