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
//! Lattice cells are the grid's cells split `subdivision` times per side
//! (side `h = cell_size / subdivision`); headings fall in `heading_bins`
//! bins of width `Δ = 2π / heading_bins`. Two arrivals merged into one
//! state differ by at most one lattice-cell diagonal `√2·h` in position and
//! `Δ` in heading; the search continues only the cheaper. Playing the same
//! edges from both, the poses `d` meters of path later differ by at most
//! `√2·h + d·Δ` (a heading error `Δ` swings a point `d` away by
//! `2d·sin(Δ/2) ≤ d·Δ`), with the same frame costs. So a cell some walk
//! reaches at cost `T` is reached by the search at cost `≤ T` in a cell
//! within `(√2·h + d·Δ) / cell_size` cells of it, `d` being at most the
//! rest of the depth bound at top speed. Merges along one path can add up
//! in the worst case; in practice a Monte Carlo map `M` and this map `E`
//! satisfy `M(c) ≥ min E(c')` over `c'` in the 3×3 block around `c`, and
//! where the map is smooth (cost growing about `cell_size · fps / speed`
//! frames per cell) `E(c) − M(c)` is at most that much. More heading bins
//! shrink the swing term, subdivision the offset term; states grow with
//! both (`nodes × lattice cells × bins`).
//!
//! # Complexity
//! `O(S log S + S·F)` for `S` states reached within the depth bound and
//! `F` frames per edge. It stops as soon as no pending state can lower any
//! cell (every cell reached and the cheapest pending cost at least the
//! map's maximum).

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};
use std::f64::consts::TAU;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use foldhash::fast::FixedState;

use super::grid::CostMap;
use super::unroll::{CostMapError, Pose, Unroll};

/// The search's discretization.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExactParams {
    /// Heading bins per full turn, 1..=1024.
    pub heading_bins: u32,
    /// Lattice cells per grid cell side, 1..=8.
    pub subdivision: u32,
}

impl Default for ExactParams {
    fn default() -> Self {
        Self {
            heading_bins: 32,
            subdivision: 1,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct ExactStats {
    /// Distinct states stored.
    pub states: usize,
    /// States expanded (popped and their out-edges played).
    pub expansions: u64,
    pub cells_reached: usize,
    pub cancelled: bool,
    pub seconds: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ExactOutcome {
    pub map: CostMap,
    pub stats: ExactStats,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct Key {
    node: u32,
    lx: i32,
    ly: i32,
    bin: u32,
}

struct State {
    node: u32,
    cost: u32,
    pose: Pose,
}

/// The search's mutable parts: the map it writes and the states it knows.
struct Search<'u> {
    u: &'u Unroll,
    params: ExactParams,
    map: CostMap,
    unreached: usize,
    states: Vec<State>,
    index: HashMap<Key, u32, FixedState>,
    heap: BinaryHeap<Reverse<(u32, u32)>>,
    extent: [f64; 4],
}

/// Runs the search to completion (or until `cancel` is set, returning the
/// map so far, a valid upper bound).
///
/// # Errors
/// Discretization parameters out of range.
pub fn exact(
    unroll: &Unroll,
    params: &ExactParams,
    cancel: &AtomicBool,
) -> Result<ExactOutcome, CostMapError> {
    if !(1..=1024).contains(&params.heading_bins) {
        return Err(CostMapError::invalid("heading_bins", "must be 1..=1024"));
    }
    if !(1..=8).contains(&params.subdivision) {
        return Err(CostMapError::invalid("subdivision", "must be 1..=8"));
    }
    let began = Instant::now();
    let map = unroll.initial_map();
    let mut s = Search {
        u: unroll,
        params: *params,
        unreached: map.frames.len() - map.reached(),
        map,
        states: Vec::new(),
        index: HashMap::with_hasher(FixedState::default()),
        heap: BinaryHeap::new(),
        extent: unroll.extent(),
    };
    let depth = unroll.depth_frames();
    let mut cancelled = cancel.load(Ordering::Relaxed);
    for start in unroll.starts.iter().filter(|_| !cancelled) {
        let e = &unroll.edges[start.edge as usize];
        let take = (e.frames - start.frame).min(depth);
        if s.play(e, start.frame, start.frame + take, &start.pose, 0)
            && take == e.frames - start.frame
        {
            s.arrive(e.to, start.pose.then(e), take);
        }
    }
    let mut expansions = 0u64;
    let mut max_cost = f64::INFINITY;
    let mut scratch = Vec::new();
    while let Some(Reverse((cost, id))) = s.heap.pop() {
        let State {
            node,
            pose,
            cost: best,
        } = s.states[id as usize];
        if cost != best {
            continue;
        }
        expansions += 1;
        let refresh = expansions.is_multiple_of(1024);
        if refresh && cancel.load(Ordering::Relaxed) {
            cancelled = true;
            break;
        }
        if s.unreached == 0 && (refresh || max_cost.is_infinite()) {
            max_cost = s.map.frames.iter().fold(0.0, |m: f64, &f| m.max(f));
        }
        // Every frame still to be played costs at least `cost + 1`; the
        // map's maximum only falls, so a stale one is merely late.
        if f64::from(cost) + 1.0 > max_cost {
            break;
        }
        for &i in unroll.candidates(node, &pose, &mut scratch) {
            let e = &unroll.edges[i as usize];
            let take = e.frames.min(depth - cost);
            if s.play(e, 0, take, &pose, cost) && take == e.frames {
                s.arrive(e.to, pose.then(e), cost + take);
            }
        }
    }
    let stats = ExactStats {
        states: s.states.len(),
        expansions,
        cells_reached: s.map.reached(),
        cancelled,
        seconds: began.elapsed().as_secs_f64(),
    };
    Ok(ExactOutcome { map: s.map, stats })
}

impl Search<'_> {
    fn play(
        &mut self,
        e: &super::unroll::CompiledEdge,
        from: u32,
        to: u32,
        pose: &Pose,
        t0: u32,
    ) -> bool {
        let (map, unreached) = (&mut self.map, &mut self.unreached);
        self.u.trace(e, from, to, pose, t0, &mut |i, c| {
            let was = map.frames[i];
            if c < was {
                *unreached -= usize::from(was.is_infinite());
                map.frames[i] = c;
            }
        })
    }

    /// Records an arrival at `node` with `pose` after `cost` frames, unless
    /// a cheaper one holds its state or it cannot reach the grid in time.
    fn arrive(&mut self, node: u32, pose: Pose, cost: u32) {
        let u = self.u;
        let depth = u.depth_frames();
        if cost >= depth {
            return;
        }
        let [x0, x1, y0, y1] = self.extent;
        let gap = (x0 - pose.x)
            .max(pose.x - x1)
            .max(0.0)
            .hypot((y0 - pose.y).max(pose.y - y1).max(0.0));
        if gap > 0.0 && f64::from(depth - cost) * u.max_step() < gap {
            return;
        }
        let grid = u.grid();
        let per_m = f64::from(self.params.subdivision) / grid.cell_size_m;
        let lattice = |v: f64, origin: usize| {
            (v * per_m + (origin as f64 + 0.5) * f64::from(self.params.subdivision)).floor()
        };
        let (lx, ly) = (
            lattice(pose.x, grid.origin[0]),
            lattice(pose.y, grid.origin[1]),
        );
        if lx.abs() > f64::from(i32::MAX) || ly.abs() > f64::from(i32::MAX) {
            return;
        }
        let bins = self.params.heading_bins;
        let bin = ((pose.heading.rem_euclid(TAU) / TAU * f64::from(bins)) as u32).min(bins - 1);
        let key = Key {
            node,
            lx: lx as i32,
            ly: ly as i32,
            bin,
        };
        let id = match self.index.get(&key) {
            Some(&id) if self.states[id as usize].cost <= cost => return,
            Some(&id) => {
                self.states[id as usize] = State { node, cost, pose };
                id
            }
            None => {
                let Ok(id) = u32::try_from(self.states.len()) else {
                    return;
                };
                self.states.push(State { node, cost, pose });
                self.index.insert(key, id);
                id
            }
        };
        self.heap.push(Reverse((cost, id)));
    }
}
