//! The search as it was before levels ran in parallel (one thread, one
//! hash map of every state), with the rule the parallel search keeps: a
//! state keeps its cheapest arrival and, of equal ones, the least pose
//! (before, the first to come). It is the reference the tests hold the
//! parallel search to, cell for cell.

use std::collections::HashMap;
use std::collections::hash_map::Entry;
use std::f64::consts::TAU;
use std::time::Instant;

use foldhash::fast::FixedState;

use super::{ExactOutcome, ExactParams, ExactStats};
use crate::control::Control;
use crate::costmap::grid::CostMap;
use crate::costmap::place::{CompiledEdge, Pose};
use crate::costmap::unroll::{CostMapError, Unroll};
use crate::graph::GroundPose;

const CHECK_EVERY: usize = 1024;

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

/// Runs the search to completion, or until `control` stops it (the map so
/// far is returned, a valid upper bound, with the reason in its stats).
/// It stores every state (no budget: the tests' reference).
///
/// # Errors
/// Discretization parameters out of range.
pub(super) fn exact(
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
    for (i, start) in unroll.starts.iter().enumerate() {
        if i % CHECK_EVERY == 0 {
            interrupted = interrupted.or(control.check().err());
            if interrupted.is_some() {
                break;
            }
        }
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
            interrupted = control.check().err();
            if interrupted.is_some() {
                break;
            }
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
        interrupted,
        truncated: s.truncated,
        memory_bytes: 0,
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
    /// a cheaper one, or an equal one with a lesser pose, holds its state,
    /// or it cannot reach the grid in time.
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
                let held = &mut self.states[id as usize];
                let lesser = (state.x.total_cmp(&held.x))
                    .then(state.y.total_cmp(&held.y))
                    .then(state.heading.total_cmp(&held.heading))
                    .is_lt();
                if best < cost || (best == cost && !lesser) {
                    return;
                }
                *held = state;
                if best == cost {
                    // Already queued at this cost, and not yet expanded:
                    // every arrival at a cost comes before that cost's
                    // level is taken.
                    return;
                }
                slot.insert((cost, id));
                id
            }
            Entry::Vacant(slot) => {
                let Ok(id) = u32::try_from(self.states.len()) else {
                    return;
                };
                if false {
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
