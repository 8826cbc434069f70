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
//! none (at 1.2 s instead of 0.02 s). Both maps are costs of real walks,
//! so both bound the true minimum from above; neither is a lower bound.
//!
//! `min_lattice_m` (default 0.5 m) matters on fine maps only. On the
//! CMU-16 graphs at 100×100 cells of 0.15 m, a lattice as fine as the
//! cells took 9.7M states and 7 s for run and overran 20M states for walk
//! (a quarter of the cells missed); a 0.5 m lattice takes 1.2M states and
//! 0.6 s for run, 17M and 21 s for walk, all cells reached, at costs 3%
//! higher on average than the fine lattice's for run.
//!
//! # Complexity
//! `O(S·F)` expected, for `S` states reached within the depth bound and
//! `F` frames per edge (integer frame costs make the priority queue a
//! ring of buckets, and states live in a hash map). It stops as soon as
//! no pending state can lower any
//! cell (every cell reached and the cheapest pending cost at least the
//! map's maximum).

use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::collections::hash_map::Entry;
use std::f64::consts::TAU;
use std::time::Instant;

use foldhash::fast::FixedState;

use super::grid::CostMap;
use super::place::{CompiledEdge, Pose};
use super::unroll::{CostMapError, Unroll};
use crate::control::{Control, Interrupted, Phase};
use crate::graph::GroundPose;

/// Starts seeded or states expanded between checks of the control: a
/// thousand of either take well under a millisecond.
const CHECK_EVERY: usize = 1024;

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

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExactStats {
    /// Distinct states stored.
    pub states: usize,
    /// States expanded (popped and their out-edges played).
    pub expansions: u64,
    pub cells_reached: usize,
    /// Why the search stopped early, if it did: the map is then partial.
    pub interrupted: Option<Interrupted>,
    /// The state budget (from the request's memory budget) was hit, so
    /// some arrivals were dropped; the map is still a valid upper bound.
    pub truncated: bool,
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

/// A state's cheapest arrival. Cosine and sine are recomputed on
/// expansion: a smaller record means fewer cache misses, which is what
/// the search spends its time on.
struct State {
    x: f64,
    y: f64,
    heading: f64,
    node: u32,
    cost: u32,
}

/// Dial's bucket queue on a ring: costs are whole frames and every push
/// lies less than one edge's frames past the cost being popped, so a ring
/// of `longest edge + 1` buckets replaces a heap.
struct Buckets {
    ring: Vec<Vec<u32>>,
    cost: u32,
    pending: usize,
}

impl Buckets {
    fn new(longest_edge: u32) -> Self {
        Self { ring: vec![Vec::new(); longest_edge as usize + 1], cost: 0, pending: 0 }
    }

    fn push(&mut self, cost: u32, id: u32) {
        let n = self.ring.len();
        self.ring[cost as usize % n].push(id);
        self.pending += 1;
    }

    fn pop(&mut self) -> Option<(u32, u32)> {
        let n = self.ring.len();
        while self.pending > 0 {
            if let Some(id) = self.ring[self.cost as usize % n].pop() {
                self.pending -= 1;
                return Some((self.cost, id));
            }
            self.cost += 1;
        }
        None
    }
}

/// The search's mutable parts: the map it writes and the states it knows.
struct Search<'u> {
    u: &'u Unroll,
    params: ExactParams,
    map: CostMap,
    unreached: usize,
    states: Vec<State>,
    /// Each state's best cost (kept here too, so arrivals that lose touch
    /// no state record) and its index in `states`.
    index: HashMap<Key, (u32, u32), FixedState>,
    queue: Buckets,
    truncated: bool,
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

/// Runs the search to completion, or until `control` stops it (the map so
/// far is returned, a valid upper bound, with the reason in its stats).
/// At most the unroll's state budget of states is stored.
///
/// # Errors
/// Discretization parameters out of range.
pub fn exact(
    unroll: &Unroll,
    params: &ExactParams,
    control: &Control,
) -> Result<ExactOutcome, CostMapError> {
    params.validate()?;
    let began = Instant::now();
    let map = unroll.initial_map();
    let mut s = Search {
        u: unroll,
        params: *params,
        unreached: map.frames.len() - map.reached(),
        map,
        states: Vec::new(),
        index: HashMap::with_hasher(FixedState::default()),
        queue: Buckets::new(unroll.edges.iter().map(|e| e.frames).max().unwrap_or(0)),
        truncated: false,
    };
    let depth = unroll.depth_frames();
    let mut interrupted = control.check().err();
    let mut seeding = control.phase(Phase::Seed);
    let starts = unroll.starts.len().max(1) as f64;
    for (i, start) in unroll.starts.iter().enumerate() {
        if i % CHECK_EVERY == 0 {
            interrupted = interrupted.or(control.check().err());
            if interrupted.is_some() {
                break;
            }
            seeding.update(i as f64 / starts);
        }
        let e = &unroll.edges[start.edge as usize];
        let take = (e.frames - start.frame).min(depth);
        if s.play(e, start.frame, start.frame + take, &start.pose, 0)
            && take == e.frames - start.frame
        {
            s.arrive(e.to, start.pose.then(e), take);
        }
    }
    seeding.update(1.0);
    let mut searching = control.phase(Phase::Search);
    let mut expansions = 0u64;
    let mut max_cost = f64::INFINITY;
    let mut scratch = Vec::new();
    while interrupted.is_none()
        && let Some((cost, id)) = s.queue.pop()
    {
        let state = &s.states[id as usize];
        if state.cost != cost {
            continue;
        }
        let node = state.node;
        let pose = Pose::from_ground(GroundPose::new(state.x, state.y, state.heading));
        expansions += 1;
        let refresh = expansions.is_multiple_of(CHECK_EVERY as u64);
        if refresh {
            interrupted = control.spend(CHECK_EVERY as u64).err();
            if interrupted.is_some() {
                break;
            }
            searching.update(f64::from(cost) / f64::from(depth.max(1)));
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
    if interrupted.is_none() {
        // The expansions since the last charge: a search costs exactly its
        // expansions, one unit each.
        interrupted = control.spend(expansions % CHECK_EVERY as u64).err();
    }
    if interrupted.is_none() {
        searching.update(1.0);
    }
    let stats = ExactStats {
        states: s.states.len(),
        expansions,
        cells_reached: s.map.reached(),
        interrupted,
        truncated: s.truncated,
        seconds: began.elapsed().as_secs_f64(),
    };
    Ok(ExactOutcome { map: s.map, stats })
}

impl Search<'_> {
    fn play(&mut self, e: &CompiledEdge, from: u32, to: u32, pose: &Pose, t0: u32) -> bool {
        let (map, unreached) = (&mut self.map, &mut self.unreached);
        self.u.trace(e, from, to, pose, t0, &mut |i, c| {
            let was = map.frames[i];
            if c < was {
                *unreached -= usize::from(was.is_infinite());
                map.frames[i] = c;
            }
        })
    }

    /// The discretized state of a root pose at `node`.
    fn key(&self, node: u32, x: f64, y: f64, heading: f64) -> Key {
        let grid = self.u.grid();
        let side =
            (grid.cell_size_m / f64::from(self.params.subdivision)).max(self.params.min_lattice_m);
        let per_m = 1.0 / side;
        // Lattice lines through the grid's lower-left corner. Saturating
        // casts: a far-off pose lands on the lattice's rim, which the reach
        // check in `arrive` has already excluded.
        let lattice = |v: f64, origin: usize| {
            ((v + (origin as f64 + 0.5) * grid.cell_size_m) * per_m).floor() as i32
        };
        let bins = self.params.heading_bins;
        let bin = ((heading.rem_euclid(TAU) / TAU * f64::from(bins)) as u32).min(bins - 1);
        Key { node, lx: lattice(x, grid.origin[0]), ly: lattice(y, grid.origin[1]), bin }
    }

    /// Records an arrival at `node` with `pose` after `cost` frames, unless
    /// a cheaper one holds its state or it cannot reach the grid in time.
    fn arrive(&mut self, node: u32, pose: Pose, cost: u32) {
        let u = self.u;
        let depth = u.depth_frames();
        if cost >= depth {
            return;
        }
        if u.out_of_reach(pose.x, pose.y, depth - cost) {
            return;
        }
        let key = self.key(node, pose.x, pose.y, pose.heading);
        let state = State { x: pose.x, y: pose.y, heading: pose.heading, node, cost };
        let id = match self.index.entry(key) {
            Entry::Occupied(mut slot) => {
                let (best, id) = *slot.get();
                if best <= cost {
                    return;
                }
                slot.insert((cost, id));
                self.states[id as usize] = state;
                id
            }
            Entry::Vacant(slot) => {
                let Ok(id) = u32::try_from(self.states.len()) else {
                    return;
                };
                if self.states.len() >= self.u.max_states {
                    self.truncated = true;
                    return;
                }
                slot.insert((cost, id));
                self.states.push(state);
                id
            }
        };
        self.queue.push(cost, id);
    }
}
