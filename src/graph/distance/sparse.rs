//! Which tiles of a pass can hold a pair under the threshold, found
//! without forming the others: an index over boxes of short runs of
//! windows in the projected profile space of `profile`.
//!
//! Why runs and not windows: a tile is computed whole or not at all, so
//! what matters is whether some pair in it may be under the threshold.
//! Consecutive windows share all but one frame, so a run of [`CHUNK`] of
//! them has a small box, and a pair of boxes is tested once for its
//! `CHUNK²` pairs. Why not boxes of whole tiles alone (as `bound` does
//! with its norm ranges): a tile of locomotion spans several strides, and
//! its box spans the whole gait; it is only the first, coarse test.
//!
//! The index is a sorted projection: the column tiles sorted by the low
//! end of their box on the first principal direction. The tiles that may
//! reach a row tile lie in one slice of that order (their first
//! coordinate within reach of the row tile's, widened by the widest
//! column box), found by two binary searches. Within the slice a tile
//! pair's boxes are tested on every dimension, then the runs of each near
//! the other's box, then those runs pairwise, and for a pair of runs that
//! is near, their windows pairwise, until one pair of windows is near. No
//! tile outside the slice and no pair of a tile left out is ever formed.
//! Exact: a tile is left out only when, for every pair of windows in it,
//! either the box gap of their runs or the distance of their projected
//! profiles, each a lower bound on the pair's `D` (see `profile`), is over
//! the threshold.
//!
//! Why windows after runs: a box test is as good as the box is small, and
//! a run's box is not small where the motion is fast. Between a walk and
//! a run at the walk's threshold, no pair of the 1 h bench is under it and
//! the projected profiles of its sampled pairs all say so, but the boxes
//! of four running windows overlap the walk's: those blocks were computed
//! at 77–100% (every tile, none of which held a pair under the threshold).
//! A pair of windows costs `DIMS` flops to test against a few hundred to
//! compute, and a tile that is left out is tested at most once per pair
//! of runs that are near.
//!
//! Why an exact check last: even window by window, a few pairs of a
//! 256² tile pass the projected test although their `D` is well over the
//! threshold, and one is enough to compute the tile (walk_left×run stayed
//! at 46%). So a pair that passes it gets its exact f64 distance
//! ([`Windows::distance`], `O(WS·J)`), at most [`EXACT_BUDGET`] of them
//! per tile pair (beyond that the tile is computed, as it would be
//! anyway): a few hundred thousand flops against the tile's tens of
//! millions. A pair counts as far only when its exact `D` exceeds the
//! threshold by twice the f32 pass's slack of both windows (`tile`),
//! `D > t + 2(s_a + s_b)`: then `D₃₂ − (s_a + s_b) > t + (s_a + s_b)`,
//! which the f32 screen rejects too, so leaving the tile out changes no
//! pair the screen passes on, not even under a candidate cap.

use std::ops::Range;

use super::Windows;
use super::bound::MARGIN;
use super::profile::{Boxed, Point};
use super::region::Region;

/// Windows per run: a small part of a stride (a walk's is about 33 at
/// 30 Hz, a run's 22), so a run's box is small.
pub(super) const CHUNK: usize = 4;

/// Exact distances one tile pair may compute before the index gives up
/// and lets the pass compute the tile.
const EXACT_BUDGET: usize = 64;

/// One window of a run: its projected profile, moment and index.
#[derive(Debug, Clone, Copy)]
pub(super) struct Window {
    q: Point,
    moment: f64,
    k: usize,
}

/// The runs of one tile, and their box.
#[derive(Clone)]
struct TileRuns {
    tile: usize,
    whole: Boxed,
    runs: Vec<Boxed>,
    /// Per run, its windows.
    windows: Vec<Vec<Window>>,
}

/// The runs of one pass, indexed for [`Reach::cols`].
pub(super) struct Reach {
    triangle: bool,
    /// The runs of each tile row.
    rows: Vec<TileRuns>,
    /// The runs of each column tile, by `whole.lo[0]` ascending.
    cols: Vec<TileRuns>,
    /// The largest `hi[0] − lo[0]` of a column tile's box.
    widest: f64,
    /// `√` of the threshold with the largest rounding margin: no column
    /// tile further than this from a row tile on the first direction
    /// reaches it.
    radius: f64,
    threshold: f64,
}

/// The runs of `range`: pieces of [`CHUNK`] cut within each tile of side
/// `block`, so that every run lies in one tile.
fn runs(range: Range<usize>, block: usize) -> Vec<(Range<usize>, usize)> {
    let (start, chunk) = (range.start, CHUNK.min(block).max(1));
    let mut out = Vec::new();
    let mut k = range.start;
    while k < range.end {
        let tile = (k - start) / block;
        let end = (k + chunk).min(range.end).min(start + (tile + 1) * block);
        out.push((k..end, tile));
        k = end;
    }
    out
}

impl Reach {
    /// The runs of `region` tiled by `block`, against `threshold`.
    ///
    /// # Complexity
    /// `O(N · WS · J · DIMS)` for the profiles, then `O(N/CHUNK)`.
    pub fn new(set: &Windows<'_>, region: &Region, block: usize, threshold: f64) -> Reach {
        let block = block.max(1);
        let triangle = region.rows == region.cols;
        let sides: &[Range<usize>] = if triangle {
            std::slice::from_ref(&region.rows)
        } else {
            &[region.rows.clone(), region.cols.clone()]
        };
        let projection = set.projection(sides);
        let tiles = |range: &Range<usize>| -> Vec<TileRuns> {
            let points: Vec<Point> = set.project(&projection, range.clone());
            let count = range.len().div_ceil(block);
            let mut out: Vec<TileRuns> = (0..count)
                .map(|tile| TileRuns {
                    tile,
                    whole: Boxed::EMPTY,
                    runs: Vec::new(),
                    windows: Vec::new(),
                })
                .collect();
            for (r, tile) in runs(range.clone(), block) {
                let from = r.start - range.start;
                let b = set.boxed(r.clone(), &points[from..from + r.len()]);
                out[tile].whole = out[tile].whole.union(&b);
                out[tile].runs.push(b);
                let windows = r.clone().zip(&points[from..from + r.len()]);
                out[tile]
                    .windows
                    .push(windows.map(|(k, &q)| Window { q, moment: set.moments[k], k }).collect());
            }
            out
        };
        let rows = tiles(&region.rows);
        let mut cols = if triangle { rows.clone() } else { tiles(&region.cols) };
        cols.sort_by(|x, y| x.whole.lo[0].total_cmp(&y.whole.lo[0]).then(x.tile.cmp(&y.tile)));
        let widest = cols.iter().map(|t| t.whole.hi[0] - t.whole.lo[0]).fold(0.0, f64::max);
        let largest = |v: &[TileRuns]| v.iter().map(|t| t.whole.moment).fold(0.0, f64::max);
        let radius = (threshold + MARGIN * (largest(&rows) + largest(&cols))).max(0.0).sqrt();
        Reach { triangle, rows, cols, widest, radius, threshold }
    }

    /// Whether the boxes `x` and `y` may hold a pair within the threshold.
    fn near(&self, x: &Boxed, y: &Boxed) -> bool {
        x.squared_gap(y) <= self.threshold + MARGIN * (x.moment + y.moment)
    }

    /// Whether some window of `xs` and one of `ys` may be within the
    /// threshold: their projected profiles are near, and then (while
    /// `budget` lasts) `far(a, b)` does not say their exact distance is
    /// over it. An exhausted budget counts as near.
    fn windows_near(
        &self,
        xs: &[Window],
        ys: &[Window],
        budget: &mut usize,
        far: &impl Fn(usize, usize) -> bool,
    ) -> bool {
        xs.iter().any(|x| {
            ys.iter().any(|y| {
                let d: f64 = x.q.iter().zip(&y.q).map(|(a, b)| (a - b) * (a - b)).sum();
                if d > self.threshold + MARGIN * (x.moment + y.moment) {
                    return false;
                }
                if *budget == 0 {
                    return true;
                }
                *budget -= 1;
                !far(x.k, y.k)
            })
        })
    }

    /// The column tiles of tile row `row` that some pair of windows may
    /// reach, ascending (in a triangle, only those on or above the
    /// diagonal). `far(a, b)` says window pair `(a, b)` is certainly over
    /// the threshold (see the module docs); `near_rows` is scratch.
    ///
    /// # Complexity
    /// `O(log + Σ over the column tiles in the row's slice of the runs of
    /// both tiles near the other's box, multiplied, and [`CHUNK`]² for each
    /// pair of them that is near), plus `O(EXACT_BUDGET·WS·J)` per column
    /// tile`.
    pub fn cols<'s>(
        &'s self,
        row: usize,
        near_rows: &mut Vec<(Boxed, &'s [Window])>,
        far: &impl Fn(usize, usize) -> bool,
    ) -> Vec<usize> {
        let first = if self.triangle { row } else { 0 };
        let r = &self.rows[row];
        let lo = r.whole.lo[0] - self.radius - self.widest;
        let from = self.cols.partition_point(|c| c.whole.lo[0] < lo);
        let to = self.cols.partition_point(|c| c.whole.lo[0] <= r.whole.hi[0] + self.radius);
        let mut out = Vec::new();
        for c in self.cols[from..to.max(from)].iter().filter(|c| c.tile >= first) {
            if !self.near(&r.whole, &c.whole) {
                continue;
            }
            // Only runs near the other tile's box can be near its runs.
            near_rows.clear();
            near_rows.extend(
                r.runs
                    .iter()
                    .zip(&r.windows)
                    .filter(|(x, _)| self.near(x, &c.whole))
                    .map(|(x, windows)| (*x, windows.as_slice())),
            );
            let mut budget = EXACT_BUDGET;
            let reached =
                c.runs.iter().zip(&c.windows).filter(|(y, _)| self.near(y, &r.whole)).any(
                    |(y, ys)| {
                        near_rows.iter().any(|(x, xs)| {
                            self.near(x, y) && self.windows_near(xs, ys, &mut budget, far)
                        })
                    },
                );
            if reached {
                out.push(c.tile);
            }
        }
        out.sort_unstable();
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_stay_inside_their_tiles() {
        let got = runs(5..60, 20);
        let mut k = 5;
        for (r, tile) in &got {
            assert_eq!(r.start, k);
            assert!(r.len() <= CHUNK);
            assert_eq!((r.start - 5) / 20, *tile);
            assert_eq!((r.end - 1 - 5) / 20, *tile);
            k = r.end;
        }
        assert_eq!(k, 60);
        assert_eq!(runs(0..7, 3).len(), 3);
    }
}
