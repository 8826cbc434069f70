//! Bounds on what one cost-map request may ask for, so that an absurd or
//! hostile request is refused before it costs anything: grid size, walk
//! depth and count, environment size, and the memory the search may use.
//! The defaults suit a shared server; whoever hosts the library can change
//! them. Going past one is a [`LimitExceeded`] naming it.

use crate::limit::LimitExceeded;

/// What a cost-map request may ask for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapLimits {
    /// Cells per grid side.
    pub max_cells_per_side: usize,
    /// Smallest cell side, meters: finer than a foot's length says nothing
    /// about where a body is.
    pub min_cell_m: f64,
    /// Widest map, meters: clips last seconds, so farther costs would be
    /// extrapolation (and walks to fill them would never end).
    pub max_side_m: f64,
    /// Longest walk or search depth, frames.
    pub max_depth_frames: u32,
    /// Most Monte Carlo walks one request may ask for.
    pub max_walks: u64,
    /// Obstacles in one environment (polygons and cell lists).
    pub max_obstacles: usize,
    /// Vertices over all obstacle and zone polygons.
    pub max_vertices: usize,
    /// Blocked cells over all cell lists.
    pub max_blocked_cells: usize,
    /// Terrain zones (at most 64: zones are bits in the hot loop).
    pub max_zones: usize,
    /// Memory one request may use, bytes: the exact search's index and
    /// queue are the large part (it drops new states past it).
    pub memory_bytes: usize,
}

impl Default for MapLimits {
    fn default() -> Self {
        Self {
            max_cells_per_side: 1024,
            min_cell_m: 0.01,
            max_side_m: 1000.0,
            max_depth_frames: 1 << 20,
            max_walks: 1 << 32,
            max_obstacles: 1024,
            max_vertices: 1 << 16,
            max_blocked_cells: 1 << 20,
            max_zones: 64,
            memory_bytes: 2 << 30,
        }
    }
}

impl MapLimits {
    /// `count` of `what` within `max` for `limit`.
    pub(crate) fn check(
        limit: &'static str,
        what: &str,
        count: usize,
        max: usize,
    ) -> Result<(), LimitExceeded> {
        LimitExceeded::check(limit, what, count as f64, max as f64)
    }
}
