//! The cells no frame still to be played can lower, so that the search
//! need not trace an edge that stays among them.
//!
//! Levels are taken cheapest first, and every frame played while level
//! `c` is expanded costs at least `c + 1` (whole frames, plus `α` terms
//! that only add). A cell already marked at `c + 1` or less refuses every
//! such frame, and it goes on refusing them at later levels. Where nothing
//! can stop a walk (on open ground, or in a world away from every
//! obstacle and zone: `LocalEnvironment::clear`), tracing an edge does
//! nothing but offer marks, so an edge whose every frame lands in such
//! cells, or off the grid, can be skipped whole: the map is the same, to
//! the bit.
//!
//! Most of a search's states lie behind the front where cells were first
//! reached (the front moves with the fastest walks, the states with all
//! of them), so late in a search most traces go.
//!
//! An edge is tested by a box: every cell within its radius (the farthest
//! its root gets from where it starts) of the root, widened by a cell
//! each way for the rounding of the kernels' placement.

use crate::costmap::grid::{GridSpec, floor_i32};

/// Settled cells of one map, as a bitmap a row.
pub(super) struct Settled {
    inv: f64,
    /// Added to meters × `inv` to give cell coordinates whose floor is
    /// the cell (the origin cell's centre at `origin + 0.5`).
    shift: [f64; 2],
    n: [i32; 2],
    /// Words of one row's bits.
    words: usize,
    bits: Vec<u64>,
    /// Cells not settled yet.
    open: Vec<u32>,
}

impl Settled {
    /// No cell settled.
    pub(super) fn new(grid: &GridSpec) -> Self {
        let words = grid.cells_x.div_ceil(64);
        Self {
            inv: 1.0 / grid.cell_size_m,
            shift: grid.origin.map(|o| o as f64 + 0.5),
            n: [grid.cells_x, grid.cells_y].map(|n| i32::try_from(n).unwrap_or(i32::MAX)),
            words,
            bits: vec![0; words * grid.cells_y],
            open: (0..grid.len() as u32).collect(),
        }
    }

    /// Settles every open cell whose cost (`cost(i)`) is at most `bound`.
    ///
    /// # Complexity
    /// O(open cells).
    pub(super) fn update(&mut self, bound: f64, cost: impl Fn(usize) -> f64) {
        let cells_x = self.n[0] as usize;
        let (bits, words) = (&mut self.bits, self.words);
        self.open.retain(|&i| {
            let i = i as usize;
            if cost(i) > bound {
                return true;
            }
            let (row, col) = (i / cells_x, i % cells_x);
            bits[row * words + col / 64] |= 1 << (col % 64);
            false
        });
    }

    /// Whether every cell within `radius` meters of `(x, y)` is settled
    /// or off the grid.
    #[inline]
    pub(super) fn covers(&self, x: f64, y: f64, radius: f64) -> bool {
        let span = |v: f64, axis: usize| {
            let lo = floor_i32((v - radius) * self.inv + self.shift[axis]).saturating_sub(1);
            let hi = floor_i32((v + radius) * self.inv + self.shift[axis]).saturating_add(1);
            (lo.max(0), hi.min(self.n[axis] - 1))
        };
        let ((x0, x1), (y0, y1)) = (span(x, 0), span(y, 1));
        if x0 > x1 || y0 > y1 {
            return true;
        }
        let (x0, x1) = (x0 as usize, x1 as usize);
        (y0 as usize..=y1 as usize).all(|row| {
            let row = &self.bits[row * self.words..(row + 1) * self.words];
            (x0 / 64..=x1 / 64).all(|w| {
                let lo = if w == x0 / 64 { x0 % 64 } else { 0 };
                let hi = if w == x1 / 64 { x1 % 64 } else { 63 };
                let mask = (u64::MAX >> (63 - hi)) & (u64::MAX << lo);
                row[w] & mask == mask
            })
        })
    }

    /// Whether every cell is settled.
    pub(super) fn all(&self) -> bool {
        self.open.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_is_covered_only_when_every_cell_in_it_is_settled() {
        // 130 cells a row, so rows span three words; 1 m cells, the
        // origin cell [65, 2] centred on (0, 0).
        let grid = GridSpec { cell_size_m: 1.0, cells_x: 130, cells_y: 5, origin: [65, 2] };
        let mut settled = Settled::new(&grid);
        assert!(!settled.covers(0.0, 0.0, 0.1));
        // Far off the grid: nothing there to lower.
        assert!(settled.covers(500.0, 0.0, 3.0));
        assert!(settled.covers(0.0, -40.0, 3.0));
        // Settle every cell but [10, 2], at x = -55.
        let unsettled = grid.index(10, 2);
        settled.update(5.0, |i| if i == unsettled { 9.0 } else { 5.0 });
        assert!(!settled.all());
        assert!(settled.covers(0.0, 0.0, 30.0));
        assert!(settled.covers(-50.0, 0.0, 2.9), "five cells away, with the margin");
        assert!(!settled.covers(-50.0, 0.0, 4.0));
        assert!(!settled.covers(-55.0, 1.2, 0.0), "the margin reaches a cell each way");
        assert!(settled.covers(-55.0, 2.0, 0.0), "but not two");
        settled.update(9.0, |_| 9.0);
        assert!(settled.all());
        assert!(settled.covers(0.0, 0.0, 1e3));
    }
}
