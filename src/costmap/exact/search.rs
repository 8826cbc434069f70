//! The search itself, a level (one frame of cost) at a time. Costs are
//! whole frames and every edge plays at least one, so the states of one
//! level cannot reach each other: they are expanded in parallel, and
//! their arrivals, gathered per part of the index, are applied there.
//! A state keeps its cheapest arrival and, of equal ones, the least pose
//! (see [`index`](super::index)), so the states kept, the poses they keep
//! and every cost written are the same in whatever order arrivals come:
//! on any number of threads, and as the one-thread reference's.

use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::Instant;

use rayon::prelude::*;

use super::index::{Arrival, Entry, Index, Layout, PARTITIONS};
use super::lattice::Lattice;
use super::settled::Settled;
use super::{ExactOutcome, ExactParams, ExactStats};
use crate::control::{Control, Interrupted, Phase};
#[cfg(target_arch = "x86_64")]
use crate::costmap::cells::Avx2;
use crate::costmap::cells::Portable;
use crate::costmap::grid::CostMap;
use crate::costmap::place::{CompiledEdge, Pose};
use crate::costmap::unroll::{CostMapError, Unroll};
use crate::graph::GroundPose;

/// States expanded (or starts seeded) between checks of the control.
const CHECK_EVERY: usize = 1024;

/// Fewest states per parallel task: below it, splitting costs more than
/// it saves.
const MIN_CHUNK: usize = 256;

/// The map as every thread writes it: each cell's cost as the bits of a
/// non-negative `f64`, whose order is the numbers' order, so an atomic
/// minimum of the bits is the minimum of the costs.
struct Marks {
    cells: Vec<AtomicU64>,
    /// Cells not reached yet, of those a walk could reach.
    unreached: AtomicUsize,
    /// Cells the walls hold ([`Unroll::walled`]; empty on open ground):
    /// no walk marks them, so they wait for nothing.
    walled: Vec<bool>,
}

impl Marks {
    fn new(map: &CostMap, u: &Unroll) -> Self {
        let walled: Vec<bool> = match u.env {
            Some(_) => (0..map.frames.len()).map(|i| u.walled(i)).collect(),
            None => Vec::new(),
        };
        let held = walled.iter().filter(|&&w| w).count();
        Self {
            cells: map.frames.iter().map(|f| AtomicU64::new(f.to_bits())).collect(),
            // The start's cell is reached and never held (a start in a wall
            // is refused), so nothing is counted twice.
            unreached: AtomicUsize::new((map.frames.len() - map.reached()).saturating_sub(held)),
            walled,
        }
    }

    fn walled(&self, i: usize) -> bool {
        self.walled.get(i).copied().unwrap_or(false)
    }

    /// Counts cell `i`, not reached, among those no walk can mark.
    fn wall_off(&mut self, i: usize) {
        if !self.walled(i) && self.cost(i) == f64::INFINITY {
            self.walled[i] = true;
            *self.unreached.get_mut() -= 1;
        }
    }

    #[inline]
    fn lower(&self, i: usize, cost: f64) {
        let bits = cost.to_bits();
        let cell = &self.cells[i];
        if bits < cell.load(Ordering::Relaxed) {
            let was = cell.fetch_min(bits, Ordering::Relaxed);
            if was == f64::INFINITY.to_bits() && !self.walled(i) {
                self.unreached.fetch_sub(1, Ordering::Relaxed);
            }
        }
    }

    /// Cell `i`'s cost so far.
    #[inline]
    fn cost(&self, i: usize) -> f64 {
        f64::from_bits(self.cells[i].load(Ordering::Relaxed))
    }

    fn unreached(&self) -> usize {
        self.unreached.load(Ordering::Relaxed)
    }

    /// The highest cost of the cells a walk can reach.
    fn max(&self) -> f64 {
        (0..self.cells.len()).filter(|&i| !self.walled(i)).map(|i| self.cost(i)).fold(0.0, f64::max)
    }

    fn into_map(self, mut map: CostMap) -> CostMap {
        for (f, c) in map.frames.iter_mut().zip(self.cells) {
            *f = f64::from_bits(c.into_inner());
        }
        map
    }
}

/// Levels in a row that reach no new cell before the cells still waited
/// for are asked whether they are walled off.
const STALL_LEVELS: u32 = 8;

/// Most cells still waited for that are asked: past it, the search is
/// still spreading, not stalled.
const MAX_ASKED: usize = 64;

/// The cells a search in a world waits for in vain: once no new cell has
/// been reached for [`STALL_LEVELS`] levels and few are left, each left
/// is asked once whether walls close it off from the start
/// ([`Unroll::walled_off`]). Those that are count as walled, so the
/// search stops when the rest are final instead of at its depth bound.
/// It only stops a search that could lower nothing more, so no map
/// changes.
struct Stall {
    unreached: usize,
    levels: u32,
    asked: Vec<bool>,
}

impl Stall {
    fn new() -> Self {
        Self { unreached: usize::MAX, levels: 0, asked: Vec::new() }
    }

    fn next_level(&mut self, u: &Unroll, marks: &mut Marks) {
        let left = marks.unreached();
        if u.env.is_none() || left == 0 {
            return;
        }
        if left != self.unreached {
            (self.unreached, self.levels) = (left, 0);
            return;
        }
        self.levels += 1;
        if self.levels < STALL_LEVELS || left > MAX_ASKED {
            return;
        }
        self.levels = 0;
        self.asked.resize(marks.cells.len(), false);
        for i in 0..marks.cells.len() {
            if !self.asked[i] && !marks.walled(i) && marks.cost(i) == f64::INFINITY {
                self.asked[i] = true;
                if u.walled_off(i) {
                    marks.wall_off(i);
                }
            }
        }
        self.unreached = marks.unreached();
    }
}

/// Plays edges with the fastest kernel the CPU has (the same cells from
/// any).
#[derive(Clone, Copy)]
pub(super) struct Player {
    #[cfg(target_arch = "x86_64")]
    avx2: Option<Avx2>,
}

impl Player {
    pub(super) fn new() -> Self {
        Self {
            #[cfg(target_arch = "x86_64")]
            avx2: Avx2::detect(),
        }
    }

    /// Plays frames `from + 1 ..= to` of `e` at `pose`, the first timed
    /// `t0 + 1`, marking each frame's cell; false if an obstacle or zone
    /// stopped it. In a world, `walls`, if given, are the polygons near a
    /// disc around `pose` that holds the frames (see [`Walls`]).
    #[inline]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn play<F: FnMut(usize, f64)>(
        self,
        u: &Unroll,
        e: &CompiledEdge,
        from: u32,
        to: u32,
        pose: &Pose,
        t0: u32,
        walls: Option<&[u32]>,
        mark: &mut F,
    ) -> bool {
        #[cfg(target_arch = "x86_64")]
        if let Some(avx2) = self.avx2 {
            return u.trace_with(avx2, e, from, to, pose, t0, walls, mark);
        }
        u.trace_with(Portable, e, from, to, pose, t0, walls, mark)
    }
}

/// The polygons that can stop the edges of one state, found once for all
/// of them (and only if one is traced): those near the disc around the
/// state's pose that holds every frame of its edges
/// ([`LocalEnvironment::walls_near`](crate::costmap::obstacles::LocalEnvironment::walls_near)).
/// Steps are then tested against those alone instead of asking the
/// obstacles' squares at every step.
#[derive(Default)]
pub(super) struct Walls {
    list: Vec<u32>,
    /// Whether `list` is of the current state.
    found: bool,
}

impl Walls {
    /// Forgets the last state's polygons.
    pub(super) fn next_state(&mut self) {
        self.found = false;
    }

    /// The current state's polygons, at `pose` with edges reaching `reach`
    /// (`None` on open ground).
    pub(super) fn of(&mut self, u: &Unroll, pose: &Pose, reach: f64) -> Option<&[u32]> {
        let env = u.env.as_ref()?;
        if !self.found {
            env.walls_near([pose.x, pose.y], reach + 1e-6, &mut self.list);
            self.found = true;
        }
        Some(&self.list)
    }
}

/// What every task reads: the request, the lattice and its pages, and
/// the map.
struct Ctx<'a> {
    u: &'a Unroll,
    lattice: Lattice,
    layout: Layout,
    player: Player,
    marks: Marks,
    depth: u32,
    control: &'a Control,
}

/// One task's arrivals, by the part of the index they go to.
type Gathered = Vec<Vec<Arrival>>;

impl Ctx<'_> {
    /// Plays frames `from + 1 ..= to` of `e` at `pose`, the first timed
    /// `t0 + 1`; false if an obstacle or zone stopped it.
    #[inline]
    fn play(
        &self,
        e: &CompiledEdge,
        (from, to): (u32, u32),
        pose: &Pose,
        t0: u32,
        walls: Option<&[u32]>,
    ) -> bool {
        let mark = &mut |i, c| self.marks.lower(i, c);
        self.player.play(self.u, e, from, to, pose, t0, walls, mark)
    }

    /// An arrival at `node` with `pose` and `reserve` after `cost`
    /// frames, unless it cannot reach the grid in time or its state is
    /// closed (`index` is not written while a level expands, so that can
    /// be read here). Its state's closed bit is read [`LAG`] arrivals
    /// later (see [`Lagged`]): gathered in the same order all the same.
    #[inline]
    fn arrive(
        &self,
        index: &Index,
        out: &mut Lagged,
        node: u32,
        (pose, reserve): (Pose, f32),
        cost: u32,
    ) {
        if cost >= self.depth || self.u.out_of_reach(pose.x, pose.y, self.depth - cost) {
            return;
        }
        let key = self.lattice.key(node, pose.x, pose.y, pose.heading);
        if let Some((page, bit)) = self.layout.place(&key) {
            let entry = Entry { x: pose.x, y: pose.y, heading: pose.heading, node, reserve, bit };
            out.push(index, Arrival { entry, cost, page });
        }
    }

    /// Plays the rest of each start's edge (starts `first..` of `starts`).
    fn seed(&self, index: &Index, first: usize, out: &mut Gathered) -> Result<(), Interrupted> {
        let out = &mut Lagged::new(out);
        let starts = &self.u.starts[first..(first + CHUNK_STARTS).min(self.u.starts.len())];
        for (i, start) in starts.iter().enumerate() {
            if i % CHECK_EVERY == 0 {
                self.control.check()?;
            }
            let e = &self.u.edges[start.edge as usize];
            let Some(reserve) = self.u.spend(self.u.reserve, &start.effort) else { continue };
            let take = (e.frames - start.frame).min(self.depth);
            if self.play(e, (start.frame, start.frame + take), &start.pose, 0, None)
                && take == e.frames - start.frame
            {
                self.arrive(index, out, e.to, (start.pose.then(e), reserve), take);
            }
        }
        out.flush(index);
        Ok(())
    }

    /// Expands `states`, some of the level `cost`'s, tracing no edge that
    /// stays among `settled` cells.
    fn expand(
        &self,
        index: &Index,
        settled: &Settled,
        cost: u32,
        states: &[Entry],
        out: &mut Gathered,
    ) -> Result<(), Interrupted> {
        let out = &mut Lagged::new(out);
        let (mut scratch, mut walls) = (Vec::new(), Walls::default());
        for (i, state) in states.iter().enumerate() {
            if i % CHECK_EVERY == CHECK_EVERY - 1 {
                self.control.check()?;
            }
            let node = state.node;
            let pose = Pose::from_ground(GroundPose::new(state.x, state.y, state.heading));
            let edges = self.u.candidates(node, &pose, &mut scratch);
            // An edge among settled cells goes untraced ([`Settled`]):
            // always on open ground, and in a world wherever nothing near
            // it can stop it. One test serves all the node's edges where
            // the farthest-reaching passes (most states, late in a search).
            let skips = |r: f64| {
                settled.covers(pose.x, pose.y, r) && self.u.clear_around(pose.x, pose.y, r)
            };
            let reach =
                edges.iter().map(|&ei| self.u.edges[ei as usize].radius).fold(0.0, f64::max);
            let all_skip = skips(reach);
            walls.next_state();
            for &ei in edges {
                let e = &self.u.edges[ei as usize];
                let Some(reserve) = self.u.spend(state.reserve, &e.effort) else { continue };
                let take = e.frames.min(self.depth - cost);
                let traced = all_skip
                    || skips(e.radius)
                    || self.play(e, (0, take), &pose, cost, walls.of(self.u, &pose, reach));
                if traced && take == e.frames {
                    self.arrive(index, out, e.to, (pose.then(e), reserve), cost + take);
                }
            }
        }
        out.flush(index);
        Ok(())
    }
}

/// Arrivals between an arrival's making and the read of its state's
/// closed bit: its page's entry in the table is asked for when it is
/// made, read (and the bit's word asked for) [`HALF`] arrivals later,
/// and the bit read [`LAG`] arrivals later, so that the misses of many
/// overlap and the first is back when it is read.
const LAG: usize = 16;
const HALF: usize = LAG / 2;

/// An arrival on its way, and its state's closed word once looked up.
#[derive(Clone, Copy, Default)]
struct Pending {
    arrival: Arrival,
    closed: Option<(usize, usize)>,
}

/// One task's arrivals on their way to its lists: the last [`LAG`]
/// wait here (a ring), and each goes on, unless its state is closed, as
/// a newer one takes its place, so the lists get them in arrival order.
struct Lagged<'a> {
    ring: [Pending; LAG],
    pushed: usize,
    out: &'a mut Gathered,
}

impl<'a> Lagged<'a> {
    fn new(out: &'a mut Gathered) -> Self {
        Self { ring: [Pending::default(); LAG], pushed: 0, out }
    }

    #[inline]
    fn push(&mut self, index: &Index, arrival: Arrival) {
        let slot = &mut self.ring[self.pushed % LAG];
        let oldest = std::mem::replace(slot, Pending { arrival, closed: None });
        if self.pushed >= LAG {
            Self::gather(index, self.out, oldest);
        }
        index.prefetch_table(arrival.page);
        if self.pushed >= HALF {
            self.look_up(index, self.pushed - HALF);
        }
        self.pushed += 1;
    }

    /// Passes on those still waiting, oldest first.
    fn flush(&mut self, index: &Index) {
        for i in self.pushed.saturating_sub(HALF)..self.pushed {
            self.look_up(index, i);
        }
        for i in self.pushed.saturating_sub(LAG)..self.pushed {
            Self::gather(index, self.out, self.ring[i % LAG]);
        }
        self.pushed = 0;
    }

    #[inline]
    fn look_up(&mut self, index: &Index, i: usize) {
        let p = &mut self.ring[i % LAG];
        p.closed = index.closed_word(p.arrival.page, p.arrival.entry.bit);
    }

    #[inline]
    fn gather(index: &Index, out: &mut Gathered, p: Pending) {
        let a = p.arrival;
        if !p.closed.is_some_and(|at| index.is_closed(at, a.entry.bit, a.entry.reserve)) {
            out[a.page as usize % PARTITIONS].push(a);
        }
    }
}

/// Starts per seeding task.
const CHUNK_STARTS: usize = 1024;

/// Empty per-part lists for `tasks` tasks, reusing `pool`'s.
fn lists(pool: &mut Vec<Gathered>, tasks: usize) {
    pool.resize_with(tasks.max(pool.len()), || vec![Vec::new(); PARTITIONS]);
    for task in pool.iter_mut() {
        task.iter_mut().for_each(Vec::clear);
    }
}

fn gathered_bytes(pool: &[Gathered]) -> usize {
    let lists = pool.iter().flatten();
    lists.map(|l| l.capacity() * std::mem::size_of::<Arrival>()).sum()
}

/// Runs the search.
///
/// # Errors
/// The lattice is too fine to page within any table (see [`Layout::new`]).
pub(super) fn run(
    u: &Unroll,
    params: &ExactParams,
    control: &Control,
) -> Result<ExactOutcome, CostMapError> {
    let began = Instant::now();
    let map = u.initial_map();
    let depth = u.depth_frames();
    let longest = u.edges.iter().map(|e| e.frames).max().unwrap_or(0);
    let threads = rayon::current_num_threads().max(1);
    let lattice = Lattice::new(u, params);
    let nodes = u.edges.iter().map(|e| e.to as usize + 1).max().unwrap_or(0);
    let layout = lattice.layout(u, nodes).ok_or_else(|| {
        CostMapError::invalid(
            "min_lattice_m",
            "the search lattice is too fine for this map: raise min_lattice_m or lower subdivision",
        )
    })?;
    let mut index = Index::new(layout, longest, u.memory_bytes);
    let mut ctx = Ctx {
        u,
        lattice,
        layout,
        player: Player::new(),
        marks: Marks::new(&map, u),
        depth,
        control,
    };
    let mut settled = Settled::new(&u.grid());
    let mut pool: Vec<Gathered> = Vec::new();
    let mut memory = 0usize;
    let mut expansions = 0u64;
    let mut interrupted = control.check().err();

    let mut seeding = control.phase(Phase::Seed);
    let mut cost = 1u32;
    if interrupted.is_none() {
        let tasks = u.starts.len().div_ceil(CHUNK_STARTS);
        lists(&mut pool, tasks);
        let index_ref = &index;
        interrupted = (pool[..tasks].par_iter_mut().enumerate())
            .map(|(t, out)| ctx.seed(index_ref, t * CHUNK_STARTS, out))
            .find_any(Result::is_err)
            .and_then(Result::err);
        index.settle(&pool[..tasks], cost, tasks > 1);
    }
    seeding.update(1.0);

    let mut searching = control.phase(Phase::Search);
    let mut max_cost = f64::INFINITY;
    let mut stall = Stall::new();
    while interrupted.is_none() {
        let states = index.level_len();
        if states == 0 {
            if index.queued() == 0 {
                break;
            }
            cost += 1;
            index.settle(&[], cost, false);
            continue;
        }
        stall.next_level(u, &mut ctx.marks);
        if ctx.marks.unreached() == 0 {
            max_cost = ctx.marks.max();
        }
        // Every frame still to be played costs at least `cost + 1`: past
        // the map's maximum nothing can lower, and cells at or under it
        // are settled.
        if f64::from(cost) + 1.0 > max_cost {
            break;
        }
        if !settled.all() {
            settled.update(f64::from(cost) + 1.0, |i| ctx.marks.cost(i));
        }
        // A state expanded is a unit of work: the level is paid for first.
        if let Err(why) = control.spend(states as u64) {
            interrupted = Some(why);
            break;
        }
        // The level is expanded where the index holds it, part by part in
        // order, so its arrivals are gathered in the same order whatever
        // the split.
        let (index_ref, settled) = (&index, &settled);
        let expand = |(states, out): (&&[Entry], &mut Gathered)| {
            ctx.expand(index_ref, settled, cost, states, out)
        };
        let (tasks, outcome) = if states > MIN_CHUNK {
            let chunk = states.div_ceil(threads).max(MIN_CHUNK);
            let chunks: Vec<&[Entry]> = index.level(chunk).collect();
            lists(&mut pool, chunks.len());
            let outcome = (chunks.par_iter().zip(&mut pool[..chunks.len()]))
                .map(expand)
                .find_any(Result::is_err)
                .and_then(Result::err);
            (chunks.len(), outcome)
        } else {
            lists(&mut pool, 1);
            let out = &mut pool[0];
            (1, index.level(states).try_for_each(|part| expand((&part, out))).err())
        };
        if let Some(why) = outcome {
            interrupted = Some(why);
            break;
        }
        expansions += states as u64;
        let arrivals: usize = pool[..tasks].iter().flatten().map(Vec::len).sum();
        cost += 1;
        index.settle(&pool[..tasks], cost, arrivals >= MIN_CHUNK);
        let held = index.memory_bytes() + gathered_bytes(&pool);
        memory = memory.max(held);
        searching.update(f64::from(cost) / f64::from(depth.max(1)));
    }
    if interrupted.is_none() {
        searching.update(1.0);
    }
    let map = ctx.marks.into_map(map);
    let stats = ExactStats {
        states: index.states(),
        expansions,
        cells_reached: map.reached(),
        interrupted,
        truncated: index.truncated(),
        memory_bytes: memory as u64,
        seconds: began.elapsed().as_secs_f64(),
    };
    Ok(ExactOutcome { map, stats })
}
