//! The search as it was before levels ran in parallel (one thread, hash
//! maps of every state), with the rule the parallel search keeps: a state
//! keeps its cheapest arrival and, of equal ones, the most reserve and
//! then the least pose (before, the first to come); for an agent that
//! tires, a costlier arrival is expanded again if it brings a higher
//! reserve level than the state was expanded with. It is the reference
//! the tests hold the parallel search to, cell for cell.

use std::collections::HashMap;
use std::collections::hash_map::Entry;
use std::f64::consts::TAU;
use std::time::Instant;

use foldhash::fast::FixedState;

use super::index::closing;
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

/// A state's best arrival at one cost.
#[derive(Clone, Copy)]
struct State {
    key: Key,
    x: f64,
    y: f64,
    heading: f64,
    reserve: f32,
}

impl State {
    /// The tie rule: the most reserve, then the least pose.
    fn precedes(&self, other: &Self) -> bool {
        (other.reserve.total_cmp(&self.reserve))
            .then(self.x.total_cmp(&other.x))
            .then(self.y.total_cmp(&other.y))
            .then(self.heading.total_cmp(&other.heading))
            .is_lt()
    }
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
    /// Arrivals queued, each its state's best at its cost.
    states: Vec<State>,
    /// The queued arrival of each state at each cost.
    pending: HashMap<(Key, u32), u32, FixedState>,
    /// Each state seen, with the level it was expanded with: 0 while it
    /// was not, 1 + the reserve's level (1 for an agent that never tires).
    closed: HashMap<Key, u8, FixedState>,
    queue: Buckets,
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
        pending: HashMap::with_hasher(FixedState::default()),
        closed: HashMap::with_hasher(FixedState::default()),
        queue: Buckets::new(unroll.edges.iter().map(|e| e.frames).max().unwrap_or(0)),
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
        let Some(reserve) = unroll.spend(unroll.reserve, &start.effort) else { continue };
        let take = (e.frames - start.frame).min(depth);
        if s.play(e, start.frame, start.frame + take, &start.pose, 0)
            && take == e.frames - start.frame
        {
            s.arrive(e.to, start.pose.then(e), reserve, take);
        }
    }
    let mut expansions = 0u64;
    let mut max_cost = f64::INFINITY;
    let mut scratch = Vec::new();
    while interrupted.is_none()
        && let Some((cost, id)) = s.queue.pop()
    {
        let state = s.states[id as usize];
        s.pending.remove(&(state.key, cost));
        let closing = s.closing(state.reserve);
        let held = s.closed.entry(state.key).or_default();
        if *held >= closing {
            continue;
        }
        *held = closing;
        let node = state.key.node;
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
            let Some(reserve) = unroll.spend(state.reserve, &e.effort) else { continue };
            let take = e.frames.min(depth - cost);
            if s.play(e, 0, take, &pose, cost) && take == e.frames {
                s.arrive(e.to, pose.then(e), reserve, cost + take);
            }
        }
    }
    let stats = ExactStats {
        states: s.closed.len(),
        expansions,
        cells_reached: s.map.reached(),
        interrupted,
        truncated: false,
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

    /// What closing a state with `reserve` keeps of it.
    fn closing(&self, reserve: f32) -> u8 {
        closing(self.u.endurance.as_ref(), reserve)
    }

    /// Records an arrival at `node` with `pose` and `reserve` after
    /// `cost` frames, unless its state was expanded with as much reserve
    /// (so at no greater cost), a better one holds its state at this
    /// cost, or it cannot reach the grid in time.
    fn arrive(&mut self, node: u32, pose: Pose, reserve: f32, cost: u32) {
        let u = self.u;
        let depth = u.depth_frames();
        if cost >= depth || u.out_of_reach(pose.x, pose.y, depth - cost) {
            return;
        }
        let key = self.key(node, pose.x, pose.y, pose.heading);
        let closing = self.closing(reserve);
        if *self.closed.entry(key).or_default() >= closing {
            return;
        }
        let state = State { key, x: pose.x, y: pose.y, heading: pose.heading, reserve };
        match self.pending.entry((key, cost)) {
            Entry::Occupied(slot) => {
                let held = &mut self.states[*slot.get() as usize];
                if state.precedes(held) {
                    *held = state;
                }
            }
            Entry::Vacant(slot) => {
                let Ok(id) = u32::try_from(self.states.len()) else { return };
                slot.insert(id);
                self.states.push(state);
                self.queue.push(cost, id);
            }
        }
    }
}
