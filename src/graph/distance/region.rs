//! Which window pairs one distance pass covers, and how it cuts them into
//! tiles. A motion graph of a mixed class runs one pass per pair of
//! behavior groups (`graph::blocks`): the pairs inside one group are a
//! triangle of the pair matrix, the pairs between two groups a rectangle.

use std::ops::Range;

use super::DistanceError;

/// A part of the pair matrix: the pairs `a < b` with `a` in `rows` and `b`
/// in `cols`. Either `rows == cols` (every pair within one range: a
/// triangle) or `rows` ends where or before `cols` starts (every pair of
/// the two: a rectangle).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Region {
    pub rows: Range<usize>,
    pub cols: Range<usize>,
}

/// One tile of a pass: `rows × cols`, the `col`-th tile of tile row `row`
/// (counting from the region's first column tile).
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) struct Tile {
    pub row: usize,
    pub col: usize,
    pub rows: Range<usize>,
    pub cols: Range<usize>,
}

/// `r` cut into runs of `block`.
fn cut(r: &Range<usize>, block: usize) -> impl Iterator<Item = Range<usize>> + use<> {
    let (end, block) = (r.end, block.max(1));
    r.clone().step_by(block).map(move |s| s..(s + block).min(end))
}

impl Region {
    /// Every pair `a < b` of `windows`.
    #[must_use]
    pub fn triangle(windows: Range<usize>) -> Self {
        Region { rows: windows.clone(), cols: windows }
    }

    /// Every pair of a row window and a column window; `rows` must end
    /// where or before `cols` starts.
    #[must_use]
    pub fn rectangle(rows: Range<usize>, cols: Range<usize>) -> Self {
        Region { rows, cols }
    }

    fn is_triangle(&self) -> bool {
        self.rows == self.cols
    }

    /// Checks the shape against a set of `windows` windows.
    pub(super) fn check(&self, windows: usize) -> Result<(), DistanceError> {
        let inside = |r: &Range<usize>| r.start <= r.end && r.end <= windows;
        if !(inside(&self.rows) && inside(&self.cols)) {
            return Err(DistanceError::Params(format!(
                "region {:?} × {:?} is not within {windows} windows",
                self.rows, self.cols
            )));
        }
        if !(self.is_triangle() || self.rows.end <= self.cols.start) {
            return Err(DistanceError::Params(format!(
                "region {:?} × {:?} is neither one range nor two in order",
                self.rows, self.cols
            )));
        }
        Ok(())
    }

    /// Rows of tiles of side `block`.
    #[must_use]
    pub fn tile_rows(&self, block: usize) -> usize {
        self.rows.len().div_ceil(block.max(1))
    }

    /// Tiles of side `block` the pass computes.
    #[must_use]
    pub fn tiles(&self, block: usize) -> u64 {
        let (r, c) = (self.tile_rows(block) as u64, self.cols.len().div_ceil(block.max(1)) as u64);
        if self.is_triangle() { r * (r + 1) / 2 } else { r * c }
    }

    /// The row ranges of the tiles, in tile-row order.
    pub(super) fn row_tiles(&self, block: usize) -> impl Iterator<Item = Range<usize>> + use<> {
        cut(&self.rows, block)
    }

    /// The column ranges of the tiles, in tile-column order.
    pub(super) fn col_tiles(&self, block: usize) -> impl Iterator<Item = Range<usize>> + use<> {
        cut(&self.cols, block)
    }

    /// The tiles, row by row: a triangle keeps the tiles on and above its
    /// diagonal, a rectangle all of them.
    pub(super) fn tiling(&self, block: usize) -> Vec<Tile> {
        let triangle = self.is_triangle();
        let cols: Vec<Range<usize>> = self.col_tiles(block).collect();
        self.row_tiles(block)
            .enumerate()
            .flat_map(|(i, rows)| {
                let skip = if triangle { i } else { 0 };
                cols.iter().enumerate().skip(skip).map(move |(j, c)| Tile {
                    row: i,
                    col: j,
                    rows: rows.clone(),
                    cols: c.clone(),
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tilings_cover_each_pair_once() {
        for region in [Region::triangle(3..40), Region::rectangle(0..13, 13..50)] {
            let mut seen = std::collections::BTreeSet::new();
            for tile in region.tiling(8) {
                for a in tile.rows.clone() {
                    for b in tile.cols.clone().filter(|&b| b > a) {
                        assert!(seen.insert((a, b)), "({a}, {b}) twice");
                    }
                }
            }
            let expected: usize =
                region.rows.clone().map(|a| region.cols.clone().filter(|&b| b > a).count()).sum();
            assert_eq!(seen.len(), expected);
            assert_eq!(region.tiling(8).len() as u64, region.tiles(8));
        }
        assert!(Region::rectangle(0..10, 5..20).check(20).is_err());
        assert!(Region::triangle(0..21).check(20).is_err());
        assert!(Region::rectangle(0..5, 5..20).check(20).is_ok());
    }
}
