//! A lower bound on `D` from a few numbers per window, so that the pass
//! can skip whole tiles in which no pair can be under the threshold (a run
//! against people standing, under the standing group's tiny threshold)
//! without computing them.
//!
//! Why it holds: moving window b rigidly changes none of its centred
//! lengths. Split each window by joint into `X_j` (joint j's centred
//! ground coordinates over the window) and `Y_j` (its centred heights),
//! weighted; then `D = min_θ Σ_j ‖X_aj − R_θ X_bj‖² + Σ_j ‖Y_aj − Y_bj‖²`,
//! and by the triangle inequality each term is at least the squared
//! difference of the two norms:
//! `D ≥ Σ_j (‖X_aj‖ − ‖X_bj‖)² + Σ_j (‖Y_aj‖ − ‖Y_bj‖)²`, and the same
//! with the whole `X` and `Y` in place of the joints' parts. Over a tile,
//! the gaps between the rows' and the columns' range of each norm bound
//! every pair. Per joint is tighter pair by pair, but a joint's norm swings
//! with the gait phase across a tile's windows; the whole-window norms
//! hardly move, so over a tile either can be the tighter one.

use std::ops::Range;

use super::Windows;

/// Relative margin on the bound for the rounding of the norms and of
/// [`Windows::pair`] (both far below 1e-12 of `S`).
pub(super) const MARGIN: f64 = 1e-9;

/// A run of windows: the range of each of their `2J` joint norms, of
/// their two whole-window norms, and their largest moment.
pub(crate) struct Span {
    ranges: Vec<(f64, f64)>,
    whole: [(f64, f64); 2],
    moment: f64,
}

/// `Σ gap²` over the ranges of two spans.
fn squared_gaps<'a>(
    x: impl Iterator<Item = &'a (f64, f64)>,
    y: impl Iterator<Item = &'a (f64, f64)>,
) -> f64 {
    let gap = |(x, y): (&(f64, f64), &(f64, f64))| (y.0 - x.1).max(x.0 - y.1).max(0.0);
    x.zip(y).map(gap).map(|g| g * g).sum()
}

impl Span {
    /// Whether some pair of a window here and one in `other` may have
    /// `D ≤ threshold`; `false` only when the bound rules out every pair.
    ///
    /// # Complexity
    /// `O(J)`.
    pub fn may_reach(&self, other: &Span, threshold: f64) -> bool {
        let joints = squared_gaps(self.ranges.iter(), other.ranges.iter());
        let whole = squared_gaps(self.whole.iter(), other.whole.iter());
        joints.max(whole) <= threshold + MARGIN * (self.moment + other.moment)
    }
}

impl Windows<'_> {
    /// The span of `windows`.
    ///
    /// # Complexity
    /// `O(len · J)`.
    pub(crate) fn span_of(&self, windows: Range<usize>) -> Span {
        let (j, empty) = (self.joints, (f64::INFINITY, f64::NEG_INFINITY));
        let widen = |r: &mut (f64, f64), v: f64| *r = (r.0.min(v), r.1.max(v));
        let mut ranges = vec![empty; 2 * j];
        let mut whole = [empty; 2];
        let mut moment = 0.0f64;
        for k in windows {
            let norms = &self.norms[2 * j * k..2 * j * (k + 1)];
            ranges.iter_mut().zip(norms).for_each(|(r, &v)| widen(r, v));
            for (w, part) in whole.iter_mut().zip(norms.chunks_exact(j)) {
                widen(w, part.iter().map(|n| n * n).sum::<f64>().sqrt());
            }
            moment = moment.max(self.moments[k]);
        }
        Span { ranges, whole, moment }
    }
}
