//! The grid a cost map lives on, in the agent's local frame, and the map
//! itself: frames to reach each cell, or unreachable.
//!
//! Local frame: the agent stands at the centre of the origin cell facing
//! +x; +y is to its left. Meters throughout. Cells are stored rows by
//! increasing y, each row by increasing x: `index = row * cells_x + col`.

use serde::{Deserialize, Serialize};

use crate::graph::GroundPose;
use crate::limit::LimitExceeded;

/// Geometry of a square-celled grid around the agent.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GridSpec {
    /// Side of one cell, meters.
    pub cell_size_m: f64,
    pub cells_x: usize,
    pub cells_y: usize,
    /// The agent's cell as `[col, row]`.
    pub origin: [usize; 2],
}

impl GridSpec {
    /// A square grid `size_m` wide with `cells` per side, agent at the
    /// centre cell (for even counts, the cell just above and right of the
    /// centre point).
    #[must_use]
    pub fn square(size_m: f64, cells: usize) -> Self {
        Self {
            cell_size_m: size_m / cells as f64,
            cells_x: cells,
            cells_y: cells,
            origin: [cells / 2, cells / 2],
        }
    }

    #[must_use]
    pub fn len(&self) -> usize {
        self.cells_x * self.cells_y
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    #[must_use]
    pub fn index(&self, col: usize, row: usize) -> usize {
        row * self.cells_x + col
    }

    /// Centre of a cell in the local frame, meters.
    #[must_use]
    pub fn cell_center(&self, col: usize, row: usize) -> (f64, f64) {
        (
            (col as f64 - self.origin[0] as f64) * self.cell_size_m,
            (row as f64 - self.origin[1] as f64) * self.cell_size_m,
        )
    }

    /// This grid if every point within `reach_m` of the agent lies on it,
    /// else the square grid of the same cells, agent at the centre, that
    /// holds them all.
    ///
    /// # Errors
    /// `max_cells_per_side`, when that grid would be wider than `max_cells`
    /// cells (computed without overflow for any reach).
    pub fn covering(&self, reach_m: f64, max_cells: usize) -> Result<GridSpec, LimitExceeded> {
        let half = (reach_m.max(0.0) / self.cell_size_m + 0.5).ceil();
        let side = 2.0 * half + 1.0;
        // A NaN reach or cell size lands here too: NaN is never in range.
        if side.is_nan() || side > max_cells as f64 {
            let what = "cells a side to cover the reach";
            return Err(LimitExceeded::new("max_cells_per_side", what, side, max_cells as f64));
        }
        let half = half as usize;
        let [col, row] = self.origin;
        let covered =
            col >= half && row >= half && self.cells_x - col > half && self.cells_y - row > half;
        if covered {
            return Ok(*self);
        }
        let cells = 2 * half + 1;
        Ok(GridSpec {
            cell_size_m: self.cell_size_m,
            cells_x: cells,
            cells_y: cells,
            origin: [half, half],
        })
    }

    /// The cell holding local point `(x, y)`, if it is on the grid.
    #[must_use]
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let col = (x / self.cell_size_m + self.origin[0] as f64 + 0.5).floor();
        let row = (y / self.cell_size_m + self.origin[1] as f64 + 0.5).floor();
        let in_range = |v: f64, n: usize| v >= 0.0 && v < n as f64;
        (in_range(col, self.cells_x) && in_range(row, self.cells_y))
            .then_some((col as usize, row as usize))
    }
}

/// Best cost to reach each cell, in frames (`f64::INFINITY` where nothing
/// reached it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CostMap {
    pub grid: GridSpec,
    /// Frames per second of the graph the map came from.
    pub fps: f64,
    /// Cost per cell in frames (plus any α end-distance term), row-major.
    pub frames: Vec<f64>,
    /// The world pose the map was computed at, for a map with obstacles or
    /// terrain: it holds only there. `None` for an open map, which holds
    /// at any pose.
    pub anchor: Option<GroundPose>,
}

impl CostMap {
    /// A map with every cell unreachable.
    #[must_use]
    pub fn unreachable(grid: GridSpec, fps: f64) -> Self {
        Self { grid, fps, frames: vec![f64::INFINITY; grid.len()], anchor: None }
    }

    /// Seconds to reach a cell, `None` if unreachable.
    #[must_use]
    pub fn seconds(&self, col: usize, row: usize) -> Option<f64> {
        let f = self.frames[self.grid.index(col, row)];
        f.is_finite().then(|| f / self.fps)
    }

    /// Seconds to reach local point `(x, y)`: `None` if it is off the grid
    /// or unreachable.
    #[must_use]
    pub fn seconds_at(&self, x: f64, y: f64) -> Option<f64> {
        let (col, row) = self.grid.cell_of(x, y)?;
        self.seconds(col, row)
    }

    /// Cells with a finite cost.
    #[must_use]
    pub fn reached(&self) -> usize {
        self.frames.iter().filter(|f| f.is_finite()).count()
    }

    /// Lowers a cell's cost; true if it improved.
    pub fn improve(&mut self, index: usize, frames: f64) -> bool {
        let slot = &mut self.frames[index];
        if frames < *slot {
            *slot = frames;
            true
        } else {
            false
        }
    }

    /// Rows of seconds by increasing y, `None` where unreachable.
    #[must_use]
    pub fn seconds_rows(&self) -> Vec<Vec<Option<f64>>> {
        (0..self.grid.cells_y)
            .map(|row| (0..self.grid.cells_x).map(|col| self.seconds(col, row)).collect())
            .collect()
    }
}

/// `v.floor() as i32` (saturating, NaN to 0) without a libm call, which
/// the baseline x86-64 target needs for `floor`: the loops that find
/// lattice cells and obstacle buckets call it per frame.
#[inline]
pub(crate) fn floor_i32(v: f64) -> i32 {
    let t = v as i64;
    let floor = t.saturating_sub(i64::from(v < t as f64));
    floor.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32
}

#[cfg(test)]
mod tests {
    use super::floor_i32;

    #[test]
    fn floor_is_the_saturating_cast_of_floor() {
        let odd = [f64::NAN, f64::INFINITY, -f64::INFINITY, 1e300, -1e300, 3e9, -3e9, 0.0, -0.0];
        let near =
            (-40..40).map(|i| f64::from(i) * 0.25).flat_map(|v| [v, v.next_up(), v.next_down()]);
        for v in odd.into_iter().chain(near) {
            assert_eq!(floor_i32(v), v.floor() as i32, "{v}");
        }
    }
}
