//! Which tiles of a pass can hold a pair under the threshold, found
//! without forming the others: an index over boxes of short runs of
//! windows in the projected profile space of `profile`.
//!
//! Why runs and not windows: a tile is computed whole or not at all, so
//! what matters is whether some pair in it may be under the threshold.
//! Consecutive windows share all but one frame, so a run of [`CHUNK`] of
//! them has a small box, and a pair of boxes is tested once for its
//! `CHUNK²` pairs. Why not boxes of whole tiles (as `bound` does with its
//! norm ranges): a tile of locomotion spans several strides, and its box
//! spans the whole gait.
//!
//! The index is a sorted projection: the column runs sorted by the low
//! end of their box on the first principal direction. The runs that may
//! reach a row run lie in one slice of that order (their first coordinate
//! within reach of the row run's, widened by the widest column box), found
//! by two binary searches; only those are tested on every dimension, and
//! no run outside the slice, no tile without a reachable run, and no pair
//! of such a tile is ever formed. Exact: a tile is left out only when the
//! box gap of every pair of runs in it, a lower bound on each pair's `D`
//! (see `profile`), is over the threshold.

use std::ops::Range;

use super::Windows;
use super::bound::MARGIN;
use super::profile::{Boxed, Point};
use super::region::Region;

/// Windows per run: well under a stride (about a second at 30 Hz), so a
/// run's box is small; a tile of 256 windows holds 16 of them.
pub(super) const CHUNK: usize = 16;

/// The runs of one pass, indexed for [`Reach::cols`].
pub(super) struct Reach {
    triangle: bool,
    /// The boxes of each tile row's runs.
    rows: Vec<Vec<Boxed>>,
    /// The column runs' boxes and tile columns, by `lo[0]` ascending.
    cols: Vec<(Boxed, usize)>,
    /// Column tiles of the region.
    col_tiles: usize,
    /// The largest `hi[0] − lo[0]` of a column box.
    widest: f64,
    /// `√` of the threshold with the largest rounding margin: no column
    /// run further than this from a row run on the first direction reaches
    /// it.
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
    /// `O(N · WS · J · DIMS)` for the profiles, then `O(N/CHUNK · log)`.
    pub fn new(set: &Windows<'_>, region: &Region, block: usize, threshold: f64) -> Reach {
        let block = block.max(1);
        let triangle = region.rows == region.cols;
        let sides: &[Range<usize>] = if triangle {
            std::slice::from_ref(&region.rows)
        } else {
            &[region.rows.clone(), region.cols.clone()]
        };
        let projection = set.projection(sides);
        let boxes = |range: &Range<usize>| -> Vec<(Boxed, usize)> {
            let points: Vec<Point> = set.project(&projection, range.clone());
            runs(range.clone(), block)
                .into_iter()
                .map(|(r, tile)| {
                    let from = r.start - range.start;
                    (set.boxed(r.clone(), &points[from..from + r.len()]), tile)
                })
                .collect()
        };
        let row_runs = boxes(&region.rows);
        let mut cols = if triangle { row_runs.clone() } else { boxes(&region.cols) };
        let mut rows = vec![Vec::new(); region.tile_rows(block)];
        for (b, tile) in row_runs {
            rows[tile].push(b);
        }
        cols.sort_by(|x, y| x.0.lo[0].total_cmp(&y.0.lo[0]).then(x.1.cmp(&y.1)));
        let widest = cols.iter().map(|(b, _)| b.hi[0] - b.lo[0]).fold(0.0, f64::max);
        let largest = |v: &mut dyn Iterator<Item = f64>| v.fold(0.0, f64::max);
        let moment = largest(&mut rows.iter().flatten().map(|b| b.moment))
            + largest(&mut cols.iter().map(|(b, _)| b.moment));
        let radius = (threshold + MARGIN * moment).max(0.0).sqrt();
        let col_tiles = region.cols.len().div_ceil(block);
        Reach { triangle, rows, cols, col_tiles, widest, radius, threshold }
    }

    /// The column tiles of tile row `row` that some pair of runs may
    /// reach, ascending (in a triangle, only those on or above the
    /// diagonal). `marks` is scratch.
    ///
    /// # Complexity
    /// `O(runs in the row · (log + runs in its slices))`.
    pub fn cols(&self, row: usize, marks: &mut Vec<bool>) -> Vec<usize> {
        marks.clear();
        marks.resize(self.col_tiles, false);
        let first = if self.triangle { row } else { 0 };
        for r in &self.rows[row] {
            let from =
                self.cols.partition_point(|(c, _)| c.lo[0] < r.lo[0] - self.radius - self.widest);
            let to = self.cols.partition_point(|(c, _)| c.lo[0] <= r.hi[0] + self.radius);
            for (c, tile) in &self.cols[from..to.max(from)] {
                if *tile >= first
                    && !marks[*tile]
                    && r.squared_gap(c) <= self.threshold + MARGIN * (r.moment + c.moment)
                {
                    marks[*tile] = true;
                }
            }
        }
        (first..self.col_tiles).filter(|&t| marks[t]).collect()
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
