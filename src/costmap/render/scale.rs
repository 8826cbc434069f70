//! Colour scales for the heat maps: a sequential ramp for seconds, a
//! diverging one for who-gets-there-first, and round tick values for the
//! scale bar's labels.

use super::canvas::Rgb;

/// Viridis at nine even steps, from dark (0) to bright (1).
pub const VIRIDIS: [Rgb; 9] = [
    [68, 1, 84],
    [71, 44, 122],
    [59, 81, 139],
    [44, 113, 142],
    [33, 144, 141],
    [39, 173, 129],
    [92, 200, 99],
    [170, 220, 50],
    [253, 231, 37],
];
/// ColorBrewer RdBu, from opponent first (0, red) to agent first (1, blue).
pub const DIVERGING: [Rgb; 5] =
    [[178, 24, 43], [239, 138, 98], [247, 247, 247], [103, 169, 207], [33, 102, 172]];

/// `v` placed on `[lo, hi]` as `[0, 1]`, saturating (±∞ included); a flat
/// range maps to 0.
pub fn unit(v: f64, lo: f64, hi: f64) -> f64 {
    if hi > lo { ((v - lo) / (hi - lo)).clamp(0.0, 1.0) } else { 0.0 }
}

/// Piecewise-linear colour at `t` in `[0, 1]` through even stops.
pub fn ramp<const N: usize>(stops: &[Rgb; N], t: f64) -> Rgb {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let pos = t * (N - 1) as f64;
    let i = (pos.floor() as usize).min(N.saturating_sub(2));
    let (Some(a), Some(b)) = (stops.get(i), stops.get(i + 1)) else {
        return stops.first().copied().unwrap_or([0; 3]);
    };
    let f = pos - i as f64;
    std::array::from_fn(|k| {
        (f64::from(a[k]) + f * (f64::from(b[k]) - f64::from(a[k]))).round() as u8
    })
}

/// Round tick values spanning `[lo, hi]` with both ends included, and how
/// many decimals their labels need.
pub fn ticks(lo: f64, hi: f64) -> (Vec<f64>, usize) {
    let span = hi - lo;
    if span.is_nan() || span <= 0.0 || span.is_infinite() {
        return (vec![lo], 1);
    }
    let raw = span / 6.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0].into_iter().map(|m| m * mag).find(|s| *s >= raw);
    let step = step.unwrap_or(raw);
    let decimals = (-step.log10()).ceil().clamp(1.0, 3.0) as usize;
    let first = (lo / step).ceil() * step;
    // Counted steps, not `v += step`: at 1e17 s adding 5 s changes nothing.
    let inner = (0..8).map(|k| first + k as f64 * step);
    let inner = inner.filter(|v| *v > lo + 0.1 * span && *v < hi - 0.1 * span);
    (std::iter::once(lo).chain(inner).chain([hi]).collect(), decimals)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_cover_both_ends_in_order() {
        let (t, decimals) = ticks(0.0, 7.37);
        assert_eq!(t, vec![0.0, 2.0, 4.0, 6.0, 7.37]);
        assert_eq!(decimals, 1);
        let (t, _) = ticks(1e17, 1e17 + 16.0);
        assert!(t.len() >= 2 && t.windows(2).all(|w| w[0] < w[1]), "{t:?}");
    }

    #[test]
    fn ramps_run_between_their_ends() {
        assert_eq!(ramp(&VIRIDIS, 0.0), VIRIDIS[0]);
        assert_eq!(ramp(&VIRIDIS, 1.0), VIRIDIS[8]);
        assert_eq!(ramp(&DIVERGING, f64::NAN), DIVERGING[0]);
        assert_eq!(unit(f64::INFINITY, -1.0, 1.0), 1.0);
    }
}
