//! A second, pairwise-tighter lower bound on `D` from an
//! alignment-invariant profile of each window, projected to a few
//! numbers so that short runs of windows can be boxed and the pass can
//! find the tiles worth computing without forming the others (`sparse`).
//!
//! # Why it holds
//! The alignment `T` turns about the vertical and slides on the ground,
//! so it moves no height, and after the optimal translation (centroid onto
//! centroid) it keeps every point's ground distance from its window's
//! centroid. Split `D` as in the parent module:
//! `D = Σ w (y_a − y_b)² + min_θ Σ w ‖x̃_a − R_θ x̃_b‖²` over the points
//! (frame `i`, joint `j`) of the two windows, `x̃` the ground coordinates
//! about the window's weighted centroid. Per point the reverse triangle
//! inequality gives `‖x̃_a − R_θ x̃_b‖ ≥ |r_a − r_b|`, `r = ‖x̃‖`, whatever
//! θ is. So with the profile
//!
//! `F = (√w_j (y − h_j), √w_j r)` over every point, `2·WS·J` values,
//!
//! `D(a, b) ≥ ‖F_a − F_b‖²` (heights alone are the first half of this).
//! `‖F‖² = S`, the window's moment, so rounding stays relative to `S` as
//! in `bound`. The profile bound is at least the per-joint norm bound of
//! `bound` pair by pair (the norms are norms of parts of `F`, and
//! `‖u − v‖ ≥ |‖u‖ − ‖v‖|` part by part).
//!
//! Any matrix `V` with orthonormal rows has `‖V u‖ ≤ ‖u‖`, so the
//! projection `q = V F` keeps the bound: `D(a, b) ≥ ‖q_a − q_b‖²`. `V` is
//! the [`DIMS`] leading principal directions of a sample of the profiles
//! (subspace iteration, then Gram–Schmidt: rows orthonormal to rounding,
//! or zero where the sample has fewer directions), which keeps most of
//! `‖F_a − F_b‖` in a few numbers. Over two sets of windows, the gaps of
//! their boxes in `q` bound every pair across them the same way.

use std::ops::Range;

use rayon::prelude::*;

use super::Windows;

/// Projected dimensions: enough to separate gait phase, posture and speed;
/// few enough that a box of them stays cheap to test.
pub(super) const DIMS: usize = 8;

/// Profiles in the principal-direction sample.
const SAMPLE: usize = 256;

/// Rounds of subspace iteration: the directions need not converge (any
/// orthonormal rows give a valid bound), only be good.
const ROUNDS: usize = 12;

/// The rows of `V`: [`DIMS`] directions in profile space.
pub(super) struct Projection {
    directions: Vec<Vec<f64>>,
}

/// `x · y` in [`DOT_LANES`] partial sums, so that the additions are
/// independent (and vectorise) rather than one chain of them. Any order
/// of summation rounds far inside the bound's margin (`bound::MARGIN`).
fn dot(x: &[f64], y: &[f64]) -> f64 {
    let (cx, cy) = (x.chunks_exact(DOT_LANES), y.chunks_exact(DOT_LANES));
    let tail: f64 = cx.remainder().iter().zip(cy.remainder()).map(|(a, b)| a * b).sum();
    let mut lanes = [0.0f64; DOT_LANES];
    for (a, b) in cx.zip(cy) {
        for lane in 0..DOT_LANES {
            lanes[lane] += a[lane] * b[lane];
        }
    }
    lanes.iter().sum::<f64>() + tail
}

/// Partial sums of [`dot`].
const DOT_LANES: usize = 8;

/// A window's projected profile.
pub(super) type Point = [f64; DIMS];

/// The axis-aligned box of a set of projected profiles, with the largest
/// moment among them (for the rounding margin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Boxed {
    pub lo: Point,
    pub hi: Point,
    pub moment: f64,
}

impl Boxed {
    pub const EMPTY: Boxed =
        Boxed { lo: [f64::INFINITY; DIMS], hi: [f64::NEG_INFINITY; DIMS], moment: 0.0 };

    /// The box of both.
    pub fn union(&self, other: &Boxed) -> Boxed {
        Boxed {
            lo: std::array::from_fn(|d| self.lo[d].min(other.lo[d])),
            hi: std::array::from_fn(|d| self.hi[d].max(other.hi[d])),
            moment: self.moment.max(other.moment),
        }
    }

    /// `Σ gap²` over the dimensions: at most `‖q_a − q_b‖²`, so at most
    /// `D(a, b)`, for every `a` in one box and `b` in the other.
    pub fn squared_gap(&self, other: &Boxed) -> f64 {
        let gap = |d: usize| (other.lo[d] - self.hi[d]).max(self.lo[d] - other.hi[d]).max(0.0);
        (0..DIMS).map(|d| gap(d) * gap(d)).sum()
    }
}

impl Windows<'_> {
    /// The profile `F` of window `k` (see the module docs) into `out`.
    pub(super) fn profile_into(&self, k: usize, out: &mut Vec<f64>) {
        let (cx, cz) = self.centroids[k];
        out.clear();
        for frame in self.span(k).chunks_exact(self.joints) {
            for ((p, &root), h) in frame.iter().zip(&self.root_weights).zip(&self.heights) {
                out.push(root * (p.y - h));
                let (x, z) = (p.x - cx, p.z - cz);
                out.push(root * (x * x + z * z).sqrt());
            }
        }
    }

    /// [`DIMS`] orthonormal (or zero) directions in profile space: the
    /// leading principal directions of an evenly spaced sample of
    /// `windows`. Deterministic.
    ///
    /// # Complexity
    /// `O(SAMPLE · WS · J · DIMS · ROUNDS)`.
    pub(super) fn projection(&self, windows: &[Range<usize>]) -> Projection {
        let dim = 2 * self.window * self.joints;
        let total: usize = windows.iter().map(Range::len).sum();
        let step = total.div_ceil(SAMPLE).max(1);
        let mut rows: Vec<Vec<f64>> = Vec::new();
        let mut buf = Vec::with_capacity(dim);
        for k in windows.iter().flat_map(Clone::clone).step_by(step) {
            self.profile_into(k, &mut buf);
            rows.push(buf.clone());
        }
        let mut mean = vec![0.0; dim];
        for r in &rows {
            mean.iter_mut().zip(r).for_each(|(m, v)| *m += v);
        }
        mean.iter_mut().for_each(|m| *m /= rows.len().max(1) as f64);
        for r in &mut rows {
            r.iter_mut().zip(&mean).for_each(|(v, m)| *v -= m);
        }
        // Start from a fixed spread of the coordinates, so the result
        // depends on nothing but the sample.
        let mut v: Vec<Vec<f64>> = (0..DIMS)
            .map(|d| (0..dim).map(|i| ((i * (d + 1)) as f64 * 0.618_034).fract() - 0.5).collect())
            .collect();
        orthonormalise(&mut v);
        for _ in 0..ROUNDS {
            // v ← orth(Xᵀ X v): one power step of the sample covariance.
            let mut next = vec![vec![0.0; dim]; DIMS];
            for r in &rows {
                for (n, d) in next.iter_mut().zip(&v) {
                    let c = dot(r, d);
                    n.iter_mut().zip(r).for_each(|(n, x)| *n += c * x);
                }
            }
            v = next;
            orthonormalise(&mut v);
        }
        Projection { directions: v }
    }

    /// The projected profile of every window of `windows`, in order.
    ///
    /// # Complexity
    /// `O(len · WS · J · DIMS)`, in parallel.
    pub(super) fn project(&self, projection: &Projection, windows: Range<usize>) -> Vec<Point> {
        let directions = &projection.directions;
        windows
            .into_par_iter()
            .map_init(Vec::new, |buf, k| {
                self.profile_into(k, buf);
                std::array::from_fn(|d| dot(&directions[d], buf))
            })
            .collect()
    }

    /// The box of the projected profiles `points` of `windows`.
    pub(super) fn boxed(&self, windows: Range<usize>, points: &[Point]) -> Boxed {
        let mut b = Boxed::EMPTY;
        for (k, q) in windows.zip(points) {
            for ((lo, hi), &v) in b.lo.iter_mut().zip(&mut b.hi).zip(q) {
                (*lo, *hi) = (lo.min(v), hi.max(v));
            }
            b.moment = b.moment.max(self.moments[k]);
        }
        b
    }
}

/// Modified Gram–Schmidt in f64: rows orthonormal to rounding, and a row
/// that is (numerically) in the span of the ones before it set to zero,
/// which keeps `‖V u‖ ≤ ‖u‖`.
fn orthonormalise(v: &mut [Vec<f64>]) {
    for i in 0..v.len() {
        let (done, rest) = v.split_at_mut(i);
        let row = &mut rest[0];
        let before: f64 = row.iter().map(|x| x * x).sum::<f64>().sqrt();
        for _ in 0..2 {
            // Twice: one pass leaves rounding of the order of the removed
            // parts, the second makes the rows orthogonal to ~1e-16.
            for d in done.iter() {
                let c = dot(row, d);
                row.iter_mut().zip(d).for_each(|(x, y)| *x -= c * y);
            }
        }
        let norm: f64 = row.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm > 1e-9 * before && norm > 0.0 {
            row.iter_mut().for_each(|x| *x /= norm);
        } else {
            row.iter_mut().for_each(|x| *x = 0.0);
        }
    }
}
