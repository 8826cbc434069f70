//! Root poses to discretized states: lattice cells through the grid's
//! lower-left corner and heading bins. Every search over the states (the
//! full map's, the goal-directed one) must discretize alike, so that they
//! keep the same states.

use std::f64::consts::TAU;

use super::ExactParams;
use super::index::{Key, Layout};
use crate::costmap::grid::floor_i32;
use crate::costmap::unroll::Unroll;

/// Root poses to lattice cells and heading bins.
pub(super) struct Lattice {
    per_m: f64,
    shift: [f64; 2],
    bins: u32,
}

impl Lattice {
    pub(super) fn new(u: &Unroll, params: &ExactParams) -> Self {
        let grid = u.grid();
        let side = (grid.cell_size_m / f64::from(params.subdivision)).max(params.min_lattice_m);
        // Lattice lines through the grid's lower-left corner.
        let shift = grid.origin.map(|o| (o as f64 + 0.5) * grid.cell_size_m);
        Self { per_m: 1.0 / side, shift, bins: params.heading_bins }
    }

    /// Pages over every lattice cell a state can be in (see
    /// [`Unroll::reach_extent`]), a cell of slack each way.
    pub(super) fn layout(&self, u: &Unroll, nodes: usize) -> Option<Layout> {
        let [x0, x1, y0, y1] = u.reach_extent();
        let cell = |v: f64, axis: usize| ((v + self.shift[axis]) * self.per_m).floor() as i64;
        let lx = [cell(x0, 0) - 1, cell(x1, 0) + 1];
        let ly = [cell(y0, 1) - 1, cell(y1, 1) + 1];
        Some(Layout::new(nodes, self.bins, lx, ly)?.tiring(u.endurance))
    }

    /// A lattice cell's side, meters.
    pub(super) fn side(&self) -> f64 {
        1.0 / self.per_m
    }

    /// The centre of a state's lattice cell, local meters.
    #[inline]
    pub(super) fn centre(&self, key: &Key) -> [f64; 2] {
        let side = self.side();
        let at = |l: i32, axis: usize| (f64::from(l) + 0.5) * side - self.shift[axis];
        [at(key.lx, 0), at(key.ly, 1)]
    }

    /// Saturating casts: a far-off pose lands on the lattice's rim, which
    /// the reach check has already excluded.
    #[inline]
    pub(super) fn key(&self, node: u32, x: f64, y: f64, heading: f64) -> Key {
        let bins = self.bins;
        let bin = ((turn_of(heading) / TAU * f64::from(bins)) as u32).min(bins - 1);
        let lx = floor_i32((x + self.shift[0]) * self.per_m);
        let ly = floor_i32((y + self.shift[1]) * self.per_m);
        Key { node, lx, ly, bin }
    }
}

/// `heading.rem_euclid(TAU)`, to the bit, without its `fmod` call for a
/// heading within a turn of zero (nearly all: headings add up edge by
/// edge from the start's): there `%` returns the heading itself.
#[inline]
fn turn_of(heading: f64) -> f64 {
    if (0.0..TAU).contains(&heading) {
        heading
    } else if heading < 0.0 && heading > -TAU {
        heading + TAU
    } else {
        heading.rem_euclid(TAU)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_turn_is_rem_euclid_to_the_bit() {
        let edges = [0.0, -0.0, TAU, -TAU, 1e-300, -1e-300, -1e-17, f64::MAX, f64::NAN];
        let steps = (-4000..4000).map(|k| f64::from(k) * 0.0123_f64.sqrt());
        for h in edges.into_iter().chain(steps).chain(edges.map(|h| TAU - h)) {
            assert_eq!(turn_of(h).to_bits(), h.rem_euclid(TAU).to_bits(), "{h}");
        }
    }
}
