//! The search itself, a level (one frame of cost) at a time. Costs are
//! whole frames and every edge plays at least one, so the states of one
//! level cannot reach each other: they are expanded in parallel, and
//! their arrivals, gathered per part of the index, are applied in the
//! order the one-thread search would have made them (their [`Tag`]s).
//! The states kept, the poses they keep and so every cost written are the
//! same on any number of threads, and the same as that search's.

use std::f64::consts::TAU;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::Instant;

use rayon::prelude::*;

use super::index::{Arrival, Entry, Index, Key, Layout, PARTITIONS, Tag, Taken};
use super::{ExactOutcome, ExactParams, ExactStats};
use crate::control::{Control, Interrupted, Phase};
#[cfg(target_arch = "x86_64")]
use crate::costmap::cells::Avx2;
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
    unreached: AtomicUsize,
}

impl Marks {
    fn new(map: &CostMap) -> Self {
        Self {
            cells: map.frames.iter().map(|f| AtomicU64::new(f.to_bits())).collect(),
            unreached: AtomicUsize::new(map.frames.len() - map.reached()),
        }
    }

    #[inline]
    fn lower(&self, i: usize, cost: f64) {
        let bits = cost.to_bits();
        let cell = &self.cells[i];
        if bits < cell.load(Ordering::Relaxed) {
            let was = cell.fetch_min(bits, Ordering::Relaxed);
            if was == f64::INFINITY.to_bits() {
                self.unreached.fetch_sub(1, Ordering::Relaxed);
            }
        }
    }

    fn unreached(&self) -> usize {
        self.unreached.load(Ordering::Relaxed)
    }

    fn max(&self) -> f64 {
        self.cells.iter().map(|c| f64::from_bits(c.load(Ordering::Relaxed))).fold(0.0, f64::max)
    }

    fn into_map(self, mut map: CostMap) -> CostMap {
        for (f, c) in map.frames.iter_mut().zip(self.cells) {
            *f = f64::from_bits(c.into_inner());
        }
        map
    }
}

/// Root poses to lattice cells and heading bins.
struct Lattice {
    per_m: f64,
    shift: [f64; 2],
    bins: u32,
}

impl Lattice {
    fn new(u: &Unroll, params: &ExactParams) -> Self {
        let grid = u.grid();
        let side = (grid.cell_size_m / f64::from(params.subdivision)).max(params.min_lattice_m);
        // Lattice lines through the grid's lower-left corner.
        let shift = grid.origin.map(|o| (o as f64 + 0.5) * grid.cell_size_m);
        Self { per_m: 1.0 / side, shift, bins: params.heading_bins }
    }

    /// Pages over every lattice cell a state can be in (see
    /// [`Unroll::reach_extent`]), a cell of slack each way.
    fn layout(&self, u: &Unroll, nodes: usize) -> Option<Layout> {
        let [x0, x1, y0, y1] = u.reach_extent();
        let cell = |v: f64, axis: usize| ((v + self.shift[axis]) * self.per_m).floor() as i64;
        let lx = [cell(x0, 0) - 1, cell(x1, 0) + 1];
        let ly = [cell(y0, 1) - 1, cell(y1, 1) + 1];
        Layout::new(nodes, self.bins, lx, ly)
    }

    /// Saturating casts: a far-off pose lands on the lattice's rim, which
    /// the reach check has already excluded.
    #[inline]
    fn key(&self, node: u32, x: f64, y: f64, heading: f64) -> Key {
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
fn floor_i32(v: f64) -> i32 {
    let t = v as i64;
    let floor = t.saturating_sub(i64::from(v < t as f64));
    floor.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32
}

/// What every task reads: the request, the lattice and its pages, and
/// the map.
struct Ctx<'a> {
    u: &'a Unroll,
    lattice: Lattice,
    layout: Layout,
    /// The CPU's AVX2, if it has it, for placing frames.
    #[cfg(target_arch = "x86_64")]
    avx2: Option<Avx2>,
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
    fn play(&self, e: &CompiledEdge, from: u32, to: u32, pose: &Pose, t0: u32) -> bool {
        let mark = &mut |i, c| self.marks.lower(i, c);
        #[cfg(target_arch = "x86_64")]
        if let Some(avx2) = self.avx2 {
            return self.u.trace_with(avx2, e, from, to, pose, t0, mark);
        }
        self.u.trace(e, from, to, pose, t0, mark)
    }

    /// An arrival at `node` with `pose` after `cost` frames, unless it
    /// cannot reach the grid in time.
    #[inline]
    fn arrive(&self, out: &mut Gathered, node: u32, pose: Pose, cost: u32, tag: Tag) {
        if cost >= self.depth || self.u.out_of_reach(pose.x, pose.y, self.depth - cost) {
            return;
        }
        let key = self.lattice.key(node, pose.x, pose.y, pose.heading);
        if let Some((page, bit)) = self.layout.place(&key) {
            let entry = Entry { x: pose.x, y: pose.y, heading: pose.heading, tag, node, bit };
            out[page as usize % PARTITIONS].push(Arrival { entry, cost, page });
        }
    }

    /// Plays the rest of each start's edge (starts `first..` of `starts`).
    fn seed(&self, first: usize, out: &mut Gathered) -> Result<(), Interrupted> {
        let starts = &self.u.starts[first..(first + CHUNK_STARTS).min(self.u.starts.len())];
        for (i, start) in starts.iter().enumerate() {
            if i % CHECK_EVERY == 0 {
                self.control.check()?;
            }
            let e = &self.u.edges[start.edge as usize];
            let take = (e.frames - start.frame).min(self.depth);
            if self.play(e, start.frame, start.frame + take, &start.pose, 0)
                && take == e.frames - start.frame
            {
                let tag = Tag { level: 0, pos: (first + i) as u32, ord: 0 };
                self.arrive(out, e.to, start.pose.then(e), take, tag);
            }
        }
        Ok(())
    }

    /// Expands `states`, the level `cost`'s states from place `first` on.
    fn expand(
        &self,
        index: &Index,
        cost: u32,
        first: usize,
        states: &[Taken],
        out: &mut Gathered,
    ) -> Result<(), Interrupted> {
        let mut scratch = Vec::new();
        for (i, state) in states.iter().enumerate() {
            let state = index.taken(state);
            if i % CHECK_EVERY == CHECK_EVERY - 1 {
                self.control.check()?;
            }
            let node = state.node;
            let pose = Pose::from_ground(GroundPose::new(state.x, state.y, state.heading));
            let pos = (first + i) as u32;
            for (ord, &ei) in self.u.candidates(node, &pose, &mut scratch).iter().enumerate() {
                let e = &self.u.edges[ei as usize];
                let take = e.frames.min(self.depth - cost);
                if self.play(e, 0, take, &pose, cost) && take == e.frames {
                    let tag = Tag { level: cost, pos, ord: ord as u32 };
                    self.arrive(out, e.to, pose.then(e), cost + take, tag);
                }
            }
        }
        Ok(())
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
    let ctx = Ctx {
        u,
        lattice,
        layout,
        #[cfg(target_arch = "x86_64")]
        avx2: Avx2::detect(),
        marks: Marks::new(&map),
        depth,
        control,
    };
    let mut pool: Vec<Gathered> = Vec::new();
    let mut level: Vec<Taken> = Vec::new();
    let mut memory = 0usize;
    let mut expansions = 0u64;
    let mut interrupted = control.check().err();

    let mut seeding = control.phase(Phase::Seed);
    let mut cost = 1u32;
    if interrupted.is_none() {
        let tasks = u.starts.len().div_ceil(CHUNK_STARTS);
        lists(&mut pool, tasks);
        interrupted = (pool[..tasks].par_iter_mut().enumerate())
            .map(|(t, out)| ctx.seed(t * CHUNK_STARTS, out))
            .find_any(Result::is_err)
            .and_then(Result::err);
        index.settle(&pool[..tasks], cost, tasks > 1);
    }
    seeding.update(1.0);

    let mut searching = control.phase(Phase::Search);
    let mut max_cost = f64::INFINITY;
    while interrupted.is_none() {
        index.order(&mut level);
        if level.is_empty() {
            if index.queued() == 0 {
                break;
            }
            cost += 1;
            index.settle(&[], cost, false);
            continue;
        }
        if ctx.marks.unreached() == 0 {
            max_cost = ctx.marks.max();
        }
        // Every frame still to be played costs at least `cost + 1`.
        if f64::from(cost) + 1.0 > max_cost {
            break;
        }
        // A state expanded is a unit of work: the level is paid for first.
        if let Err(why) = control.spend(level.len() as u64) {
            interrupted = Some(why);
            break;
        }
        let chunk = level.len().div_ceil(threads).max(MIN_CHUNK);
        let tasks = level.len().div_ceil(chunk);
        lists(&mut pool, tasks);
        let index_ref = &index;
        let expand = |(t, (states, out)): (usize, (&[Taken], &mut Gathered))| {
            ctx.expand(index_ref, cost, t * chunk, states, out)
        };
        let outcome = if tasks > 1 {
            (level.par_chunks(chunk).zip(pool[..tasks].par_iter_mut()).enumerate())
                .map(expand)
                .find_any(Result::is_err)
                .and_then(Result::err)
        } else {
            expand((0, (&level[..], &mut pool[0]))).err()
        };
        if let Some(why) = outcome {
            interrupted = Some(why);
            break;
        }
        expansions += level.len() as u64;
        let arrivals: usize = pool[..tasks].iter().flatten().map(Vec::len).sum();
        cost += 1;
        index.settle(&pool[..tasks], cost, arrivals >= MIN_CHUNK);
        let held = index.memory_bytes()
            + gathered_bytes(&pool)
            + level.capacity() * std::mem::size_of::<Taken>();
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
