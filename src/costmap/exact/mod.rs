//! Exact unrolling (beyond the paper): best-first (Dijkstra) search over
//! discretized states (graph node, lattice cell, heading bin) with frame
//! costs, the same start states and depth bound as Monte Carlo. It gives
//! the minimum for its discretization in one pass, where random walks
//! only approach a minimum from above.
//!
//! Each state keeps the exact continuous pose of its cheapest arrival, and
//! every cost it writes comes from placing real edges at that pose: each
//! map value is the cost of an actual walk, so positions are never
//! snapped and rounding does not drift along a path.
//!
//! # Discretization error
//! Lattice cells are the grid's cells split `subdivision` times per side,
//! but no smaller than `min_lattice_m` (side
//! `h = max(cell_size / subdivision, min_lattice_m)`); headings fall in `heading_bins`
//! bins of width `Δ = 2π / heading_bins`. Two arrivals at the same node in
//! the same lattice cell and heading bin differ by at most `√2·h` in
//! position and `Δ` in heading, and the search continues only the cheaper.
//! Playing the same edges from both, the poses `d` meters of path later
//! differ by at most `√2·h + d·Δ` (a heading error `Δ` swings a point `d`
//! away by `2d·sin(Δ/2) ≤ d·Δ`), at the same frame costs. So where some
//! walk reaches a cell at cost `T`, the search reaches, at cost `≤ T`, a
//! point within `√2·h + d·Δ` of that walk's, `d` at most the rest of the
//! depth bound at top speed. Each merge along a walk can add its own
//! offset (after `n` edges the heading error is at most `n·Δ`), so the
//! guarantee is a neighbourhood, not a per-cell one: the exact map `E` and
//! any Monte Carlo map `M` satisfy `M(c) ≥ min E(c')` over cells `c'` near
//! `c`, while `M(c)` alone may sit below `E(c)` where `c` is thin on
//! paths. Measured (40-node synthetic graph, 32 bins): on a 10×10 map of
//! 1.5 m cells the 3×3 block around `c` always suffices and the mean difference
//! is under one frame; on a 100×100 map of 0.15 m cells a radius of 3 cells
//! (0.45 m) does, and 1 cell with `subdivision: 2` or 128 bins. More bins
//! shrink the swing term `d·Δ`, subdivision the offset term `√2·h`; states
//! grow with both (at most `nodes × lattice cells × bins`).
//!
//! On real capture the defaults are coarser than that suggests: on the
//! bundled CMU-16 run graph (paper grid, 10×10 of 1.524 m), Monte Carlo
//! beats the default search by more than a frame on 60 of 100 cells (mean
//! 3 frames); 128 bins bring that to 15 cells, 128 bins × subdivision 4 to
//! none (at 60 times the time). Both maps are costs of real walks,
//! so both bound the true minimum from above; neither is a lower bound.
//!
//! `min_lattice_m` (default 0.5 m) matters on fine maps only. On the
//! CMU-16 graphs at 100×100 cells of 0.15 m, a lattice as fine as the
//! cells takes 9.7M states for run and far more for walk; a 0.5 m lattice
//! takes 1.2M states for run and 16.4M for walk (2.7 s on two cores), all
//! cells reached, at costs 3% higher on average than the fine lattice's
//! for run.
//!
//! # How it runs
//! States live in [`index`]: a bit for every state seen, and a bucket
//! queue of the exact poses of arrivals still waiting. Expanded states are
//! only bits, so memory grows with the waiting frontier, not with every
//! state ever reached. [`search`] expands one level (one frame of cost)
//! at a time, its states in parallel. A state keeps its cheapest arrival
//! and, of equal ones, the least pose (x, then y, then heading, compared
//! as numbers): a rule of the arrivals alone, not of the order they come
//! in, so the map is the same on any number of threads and the same, cell
//! for cell, as a one-thread best-first search's (kept in `reference` for
//! the tests).
//!
//! Where nothing can stop a walk (open ground, or a world away from its
//! obstacles and zones), an edge whose every frame lands in cells already
//! holding a cost no higher than the level's next frame (or off the grid)
//! is not traced ([`settled`]): the marks it would offer are all refused.
//! Late in a search that is most edges (81–96% on the bundled soldier's
//! walk maps).
//!
//! The time goes to placing frames and to the index's cache misses (its
//! bits are far larger than the caches): each arrival's page entry and
//! closed bit are asked for when it is made and read some arrivals later,
//! and a level is sorted by one word per entry, so that misses overlap
//! rather than stall; none of it changes which arrival a state keeps.
//!
//! Until map version 4 the first arrival of equal cost won. Ties are
//! common (costs are whole frames), so the two rules keep different poses
//! in many states; the maps differ within the discretization's bound
//! above, in both directions. On the bundled soldier (paper grid, 10×10
//! and 41×41) 26–48% of cells moved, by at most 0.4 s, 0.003–0.012 s
//! lower on average: neither rule is the more accurate, but only this one
//! lets a goal-directed search, which visits states in another order,
//! give the same answers.
//!
//! # Complexity
//! `O(S·F)` for `S` states reached within the depth bound and `F` frames
//! per edge, over the threads there are. It stops as soon as no pending
//! state can lower any cell (every cell reached, but those the walls
//! hold or close off from the start, which no walk can be in, and the
//! next level at least the map's maximum). A cell closed off by several
//! walls is only known so when asked ([`enclosed`](super::enclosed)):
//! the search asks the few it is still waiting for once it stalls. Memory: one bit per state, a page of
//! `64 × heading_bins` bits per node and 8 × 8 lattice cells it visits,
//! and about 100 bytes per waiting state; the peak is in the stats and
//! held within the request's memory budget (past it new states are
//! dropped, and the map, still a valid upper bound, says `truncated`).

mod goal;
mod index;
mod lattice;
#[cfg(test)]
mod reference;
mod search;
mod settled;
#[cfg(test)]
mod tests;

pub use goal::{GoalOutcome, GoalStats, exact_at};
use serde::{Deserialize, Serialize};

use super::grid::CostMap;
use super::unroll::{CostMapError, Unroll};
use crate::control::{Control, Interrupted};

/// The search's discretization.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ExactParams {
    /// Heading bins per full turn, 1..=1024.
    pub heading_bins: u32,
    /// Lattice cells per grid cell side, 1..=8.
    pub subdivision: u32,
    /// Lattice cells are never smaller than this, meters: on fine maps a
    /// lattice as fine as the cells multiplies states past any budget (see
    /// the module docs for what it costs in accuracy).
    pub min_lattice_m: f64,
}

impl Default for ExactParams {
    fn default() -> Self {
        Self { heading_bins: 32, subdivision: 1, min_lattice_m: 0.5 }
    }
}

impl ExactParams {
    /// Checks the discretization.
    ///
    /// # Errors
    /// The first parameter out of range, by name.
    pub fn validate(&self) -> Result<(), CostMapError> {
        if !(1..=1024).contains(&self.heading_bins) {
            return Err(CostMapError::invalid("heading_bins", "must be 1..=1024"));
        }
        if !(self.min_lattice_m.is_finite() && self.min_lattice_m >= 0.0) {
            return Err(CostMapError::invalid("min_lattice_m", "must be finite and non-negative"));
        }
        if !(1..=8).contains(&self.subdivision) {
            return Err(CostMapError::invalid("subdivision", "must be 1..=8"));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExactStats {
    /// Distinct states reached.
    pub states: usize,
    /// States expanded (their out-edges played).
    pub expansions: u64,
    pub cells_reached: usize,
    /// Why the search stopped early, if it did: the map is then partial.
    pub interrupted: Option<Interrupted>,
    /// The memory budget was hit, so some arrivals were dropped; the map
    /// is still a valid upper bound.
    pub truncated: bool,
    /// Most bytes the search held at once (its index, queue and arrival
    /// lists).
    pub memory_bytes: u64,
    pub seconds: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ExactOutcome {
    pub map: CostMap,
    pub stats: ExactStats,
}

/// Runs the search to completion, or until `control` stops it (the map so
/// far is returned, a valid upper bound, with the reason in its stats),
/// on the rayon pool's threads.
///
/// # Errors
/// Discretization parameters out of range, or a lattice too fine to page.
pub fn exact(
    unroll: &Unroll,
    params: &ExactParams,
    control: &Control,
) -> Result<ExactOutcome, CostMapError> {
    params.validate()?;
    search::run(unroll, params, control)
}
