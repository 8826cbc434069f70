//! Root poses to discretized states: lattice cells through the grid's
//! lower-left corner and heading bins. Every search over the states (the
//! full map's, the goal-directed one) must discretize alike, so that they
//! keep the same states.

use std::f64::consts::TAU;

use super::ExactParams;
use super::index::{Key, Layout};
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
        let bin = ((heading.rem_euclid(TAU) / TAU * f64::from(bins)) as u32).min(bins - 1);
        let lx = floor_i32((x + self.shift[0]) * self.per_m);
        let ly = floor_i32((y + self.shift[1]) * self.per_m);
        Key { node, lx, ly, bin }
    }
}

/// `v.floor() as i32` (saturating, NaN to 0) without a libm call, which
/// the baseline x86-64 target needs for `floor`.
#[inline]
pub(super) fn floor_i32(v: f64) -> i32 {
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
