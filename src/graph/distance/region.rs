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
    pub(super) fn tiling(&self, block: usize) -> Tiling {
        let (block, triangle) = (block.max(1), self.is_triangle());
        let (rows, cols) = (self.tile_rows(block), self.cols.len().div_ceil(block));
        let mut starts = Vec::with_capacity(rows + 1);
        let mut total = 0u64;
        for i in 0..rows {
            starts.push(total);
            total += (if triangle { cols.saturating_sub(i) } else { cols }) as u64;
        }
        starts.push(total);
        Tiling { region: self.clone(), block, starts }
    }
}

/// The tiles of a region, row by row, each made from its place, so that a
/// pass of many small tiles holds no list of them.
pub(super) struct Tiling {
    region: Region,
    block: usize,
    /// The number of the first tile of each tile row, then the total.
    starts: Vec<u64>,
}

impl Tiling {
    /// Number of tiles.
    pub fn len(&self) -> u64 {
        self.starts.last().copied().unwrap_or(0)
    }

    /// Number of tile rows.
    pub fn rows(&self) -> usize {
        self.starts.len().saturating_sub(1)
    }

    /// Tiles in tile row `row`.
    pub fn in_row(&self, row: usize) -> u64 {
        self.starts[row + 1] - self.starts[row]
    }

    /// Tile number `t` (below [`len`](Self::len)).
    #[cfg(test)]
    pub fn get(&self, t: u64) -> Tile {
        let row = self.starts.partition_point(|&s| s <= t).saturating_sub(1);
        let col = (t - self.starts[row]) as usize + if self.region.is_triangle() { row } else { 0 };
        self.at(row, col)
    }

    /// The `col`-th tile of tile row `row`, counting from the region's
    /// first column tile (so `col ≥ row` in a triangle).
    pub fn at(&self, row: usize, col: usize) -> Tile {
        let part = |r: &Range<usize>, i: usize| {
            let start = r.start + i * self.block;
            start..(start + self.block).min(r.end)
        };
        Tile { row, col, rows: part(&self.region.rows, row), cols: part(&self.region.cols, col) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tilings_cover_each_pair_once() {
        for region in [Region::triangle(3..40), Region::rectangle(0..13, 13..50)] {
            let mut seen = std::collections::BTreeSet::new();
            let tiling = region.tiling(8);
            for tile in (0..tiling.len()).map(|t| tiling.get(t)) {
                assert_eq!(Some(&tile.rows), region.row_tiles(8).nth(tile.row).as_ref());
                assert_eq!(Some(&tile.cols), region.col_tiles(8).nth(tile.col).as_ref());
                for a in tile.rows.clone() {
                    for b in tile.cols.clone().filter(|&b| b > a) {
                        assert!(seen.insert((a, b)), "({a}, {b}) twice");
                    }
                }
            }
            let expected: usize =
                region.rows.clone().map(|a| region.cols.clone().filter(|&b| b > a).count()).sum();
            assert_eq!(seen.len(), expected);
            assert_eq!(tiling.len(), region.tiles(8));
            let per_row: u64 = (0..tiling.rows()).map(|r| tiling.in_row(r)).sum();
            assert_eq!(per_row, tiling.len());
        }
        assert!(Region::rectangle(0..10, 5..20).check(20).is_err());
        assert!(Region::triangle(0..21).check(20).is_err());
        assert!(Region::rectangle(0..5, 5..20).check(20).is_ok());
    }
}
