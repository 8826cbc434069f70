//! The paper's baseline (Sukthankar et al. 2004 §3): a grassfire distance
//! transform on the grid, as if the agent could move in any direction at
//! one nominal speed. It is symmetric by construction, which is exactly
//! what the motion-graph maps show to be wrong; it exists to compare
//! against.
//!
//! Distances are 8-connected path lengths from the origin cell's centre
//! (side steps one cell, diagonals `√2` cells; no diagonal squeezes past a
//! blocked side neighbour), turned into frames at the behavior's nominal
//! speed, the mean root ground speed over its frames. Blocked: cells an
//! obstacle covers, and cells a terrain zone covers unless the zone admits
//! the behavior. No depth bound and no `α` term apply.
//!
//! For an agent that tires (its graph's [`Endurance`](crate::graph::Endurance)),
//! the one speed lasts while the reserve does, and the critical speed
//! holds after ([`Endurance::straight_seconds`](crate::graph::Endurance::straight_seconds)
//! along each cell's path).
//!
//! Work: its cost follows from the grid alone, so it is charged up front,
//! [`work_units`] of it (see [`crate::control`]).

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use super::grid::CostMap;
use super::unroll::Unroll;

/// Cells per unit of work charged: settling a cell (a heap pop, eight
/// neighbours tried) costs about a sixteenth of an exact-search expansion.
pub const CELLS_PER_UNIT: u64 = 16;

/// The units of work the grassfire of `unroll`'s grid costs.
#[must_use]
pub fn work_units(unroll: &Unroll) -> u64 {
    (unroll.grid().len() as u64).div_ceil(CELLS_PER_UNIT)
}

/// A cell by its distance so far, ordered as a min-heap.
#[derive(PartialEq)]
struct Front(f64, usize);

impl Eq for Front {}

impl Ord for Front {
    fn cmp(&self, other: &Self) -> Ordering {
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
    }
}

impl PartialOrd for Front {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// The grassfire map for a compiled request.
///
/// # Complexity
/// `O(n log n)` for `n` cells.
#[must_use]
pub fn grassfire(unroll: &Unroll) -> CostMap {
    let grid = unroll.grid();
    let mut map = unroll.initial_map();
    let speed = unroll.nominal_speed();
    if !(speed > 0.0 && speed.is_finite()) {
        return map;
    }
    let blocked = unroll.env.as_ref().map_or_else(
        || vec![false; grid.len()],
        |e| e.blocked_cells(&grid, unroll.primary_labels()),
    );
    let frames_per_cell = grid.cell_size_m / speed * unroll.fps();
    let (nx, ny) = (grid.cells_x as isize, grid.cells_y as isize);
    let free = |c: isize, r: isize| {
        c >= 0 && r >= 0 && c < nx && r < ny && !blocked[(r * nx + c) as usize]
    };
    let mut cells = vec![f64::INFINITY; grid.len()];
    let origin = grid.index(grid.origin[0], grid.origin[1]);
    cells[origin] = 0.0;
    let mut heap = BinaryHeap::from([Front(0.0, origin)]);
    while let Some(Front(d, i)) = heap.pop() {
        if d > cells[i] {
            continue;
        }
        let (c, r) = ((i % grid.cells_x) as isize, (i / grid.cells_x) as isize);
        for (dc, dr) in [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)] {
            let (nc, nr) = (c + dc, r + dr);
            let diagonal = dc != 0 && dr != 0;
            if !free(nc, nr) || (diagonal && !(free(nc, r) && free(c, nr))) {
                continue;
            }
            let next = d + if diagonal { std::f64::consts::SQRT_2 } else { 1.0 };
            let j = (nr * nx + nc) as usize;
            if next < cells[j] {
                cells[j] = next;
                heap.push(Front(next, j));
            }
        }
    }
    let fps = unroll.fps();
    let reserve = f64::from(unroll.reserve);
    for (slot, d) in map.frames.iter_mut().zip(cells) {
        *slot = match &unroll.endurance {
            None => d * frames_per_cell,
            Some(e) => e.straight_seconds(d * grid.cell_size_m, speed, reserve) * fps,
        };
    }
    map
}
