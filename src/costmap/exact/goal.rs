//! The exact map's value at one cell, without the rest of the map: a
//! best-first search toward that cell (A*), for path costs from poses no
//! map was made at (in a world, every query has its own start).
//!
//! It must give the full map's value to the bit, so it keeps the states
//! that search keeps, with the same poses. Two things make that possible.
//!
//! - **The tie rule.** A state keeps its cheapest arrival and, of equal
//!   ones, the least pose (see [`index`](super::index)): a rule of the
//!   arrivals, not of the order they come in.
//! - **A heuristic of the state, not of its pose**, and consistent. `h(s)`
//!   is `⌊κ · max(0, d(c_s, T) − r)⌋` frames: `c_s` the centre of the
//!   state's lattice cell, `r` half its diagonal, `T` the target cell's
//!   square, and `κ = min(1/σ, min_e n_e / (L_e + 2r))` frames per meter,
//!   with `σ` the largest root step of one frame and `n_e`, `L_e` edge
//!   `e`'s frames and its root's displacement.
//!   - Admissible: a frame `k` frames after a state's pose `p` lies within
//!     `k·σ` of `p`, and `p` within `r` of `c_s`, so reaching `T` takes at
//!     least `(d(c_s, T) − r)/σ ≥ h(s)` frames.
//!   - Consistent: an edge from `s` to `s'` moves the root `L_e`, so the
//!     centres are at most `L_e + 2r` apart, and `d(·, T)` is 1-Lipschitz:
//!     `h(s) ≤ n_e + h(s')` (the floor keeps it, `n_e` being whole).
//!
//! Entries are taken by `f = g + h(s)`, then `g`, then state, then the
//! most reserve (for an agent that tires) and the least pose. Every
//! arrival at a state has the same `h`, so a state's first entry taken is
//! its cheapest, and the one the full search keeps of those; for an agent
//! that tires, a later one is taken as there: if it brings a higher
//! reserve level than the state was closed with. By consistency each
//! parent of an arrival was taken before it (`f` no greater, `g` smaller),
//! with the full search's pose (by induction), so the state gets every
//! cheapest arrival that search gives it and no other: the same pose. Any
//! frame a state plays costs at least its `f`, so once the next entry's
//! `f` reaches the cell's best, nothing left can lower it: that best is
//! the map's value. States past the depth bound or out of reach of the
//! grid are dropped as that search drops them, which bounds a search for
//! an unreachable cell by the same depth; one the walls hold or close
//! off from the start ([`enclosed`](crate::costmap::enclosed)) is
//! answered unreachable without a search.
//!
//! What makes it cheap: only the target cell's marks matter, so an edge
//! whose root stays too far from that cell to mark it, where nothing can
//! stop it, goes untraced (one test for all of a state's edges where its
//! farthest-reaching passes); the queue holds groups of equal `f` and
//! `g`, each sorted only when taken, by one word a state; and closed
//! states are bits in pages, as the full search pages them, not keys in a
//! hash set, each arrival's asked for some arrivals before it is read.
//!
//! # How little the heuristic prunes
//! On the graphs we build, `κ` is set by its edge term, not by `σ`. Their
//! edges are short: the bundled soldier's walk has 566 of its 1,432 at
//! three frames or fewer. A one-frame edge can move a state's lattice
//! cell, and so its centre, by √2 lattice sides, which a consistent
//! heuristic of the state must allow. On 1 m cells that bound is about
//! 45 m/s for walk and run alike, against top speeds of 2.1 and 4.5 m/s,
//! so the search is nearly Dijkstra's within the target's cost. It is the
//! early stop and the untraced far edges that make it cheap. A tighter
//! bound needs a heuristic of the pose, with a state reopened, and every
//! mark made downstream of its old claim dropped, when a cheaper arrival
//! comes late; or longer edges.
//!
//! The search is on one thread: queries run side by side on the pool.

use std::cmp::Ordering;
use std::collections::BTreeMap;
use std::mem::size_of;
use std::time::Instant;

use super::ExactParams;
use super::index::{Key, Layout, closing};
use super::lattice::Lattice;
use super::search::{Player, Walls};
use crate::control::{Control, Interrupted};
use crate::costmap::place::{CompiledEdge, Pose};
use crate::costmap::unroll::{CostMapError, Unroll};
use crate::graph::GroundPose;

/// Expansions between checks of the control (and payments to its budget).
const CHECK_EVERY: u32 = 256;

/// The search's figures.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GoalStats {
    /// Distinct states expanded.
    pub expansions: u64,
    /// Entries queued.
    pub queued: u64,
    /// Most bytes held at once (closed states and queue).
    pub memory_bytes: u64,
    /// New states were dropped for want of memory: the cost is then an
    /// upper bound, not the map's value.
    pub truncated: bool,
    pub seconds: f64,
}

/// The cost of one cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalOutcome {
    /// Frames (fractional with `α`), infinite where no walk reaches it.
    pub frames: f64,
    pub stats: GoalStats,
}

/// An arrival waiting.
#[derive(Debug, Clone, Copy, Default)]
struct Pending {
    f: u32,
    g: u32,
    /// The state's place, its page and its bit there (see [`Closed`]).
    state: State,
    node: u32,
    reserve: f32,
    x: f64,
    y: f64,
    heading: f64,
}

impl Pending {
    /// The order of taking within a group (equal `f` and `g`): by state,
    /// then the most reserve and the least pose.
    fn within_group(&self, other: &Self) -> Ordering {
        (self.state.cmp(&other.state))
            .then(other.reserve.total_cmp(&self.reserve))
            .then(self.x.total_cmp(&other.x))
            .then(self.y.total_cmp(&other.y))
            .then(self.heading.total_cmp(&other.heading))
    }
}

/// The lower bound of frames from a state to the target (module docs).
struct Heuristic {
    /// The target cell's square, `[x0, x1, y0, y1]` local meters.
    target: [f64; 4],
    radius: f64,
    per_m: f64,
}

impl Heuristic {
    fn new(u: &Unroll, lattice: &Lattice, cell: usize) -> Self {
        let g = u.grid();
        let h = g.cell_size_m;
        let (col, row) = (cell % g.cells_x, cell / g.cells_x);
        let x0 = (col as f64 - g.origin[0] as f64 - 0.5) * h;
        let y0 = (row as f64 - g.origin[1] as f64 - 0.5) * h;
        let radius = lattice.side() * std::f64::consts::FRAC_1_SQRT_2;
        let mut per_m = 1.0 / u.max_step();
        for e in &u.edges {
            let moved = e.end[0].hypot(e.end[1]);
            per_m = per_m.min(f64::from(e.frames) / (moved + 2.0 * radius));
        }
        // A hair under the bound, for the rounding of placed points.
        Self { target: [x0, x0 + h, y0, y0 + h], radius, per_m: per_m * (1.0 - 1e-9) }
    }

    /// Meters from `p` to the target cell's square (0 inside it).
    #[inline]
    fn distance(&self, p: [f64; 2]) -> f64 {
        let [x0, x1, y0, y1] = self.target;
        let dx = (x0 - p[0]).max(p[0] - x1).max(0.0);
        let dy = (y0 - p[1]).max(p[1] - y1).max(0.0);
        // Not `hypot`: nothing here can overflow, and glibc's took 6% of
        // a walk's path cost.
        (dx * dx + dy * dy).sqrt()
    }

    #[inline]
    fn frames(&self, centre: [f64; 2]) -> u32 {
        let d = (self.distance(centre) - self.radius).max(0.0);
        // Saturating: a bound past any depth prunes as well as the exact one.
        (d * self.per_m) as u32
    }
}

/// The search's state.
struct Search<'a> {
    u: &'a Unroll,
    lattice: Lattice,
    heuristic: Heuristic,
    player: Player,
    cell: usize,
    depth: u32,
    best: f64,
    /// The entries waiting, in groups of equal `f` and `g`, taken in that
    /// order: a group is sorted only when it is taken (nothing joins it
    /// then, every edge playing a frame), which costs far less than
    /// keeping every entry in one heap.
    queue: BTreeMap<(u32, u32), Vec<Pending>>,
    /// Entries in `queue`.
    waiting: usize,
    closed: Closed,
    /// The last arrivals, on their way to the queue ([`Search::arrive`]).
    lagged: [Pending; LAG],
    /// Arrivals put in `lagged` since it was last emptied.
    pushed: usize,
    queued: u64,
    truncated: bool,
}

/// Arrivals between the request for a state's closed unit and its read.
const LAG: usize = 8;

/// A state's page and its bit there, ordered as the states are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default)]
struct State {
    page: u32,
    bit: u32,
}

impl State {
    /// One word in the states' order.
    #[inline]
    fn word(self) -> u64 {
        u64::from(self.page) << 32 | u64::from(self.bit)
    }
}

/// Each expanded state's closing level (see the index's `closing`; 0
/// while open), paged as the full search pages its states: a dense table
/// over the reachable lattice finds a page, made when the search first
/// closes one of its states. A page holds a bit a state for an agent that
/// never tires (its level is 1), a byte a state for one that does: the
/// lookups are cache misses, and smaller pages miss less.
struct Closed {
    layout: Layout,
    /// Units (bits or bytes) a state.
    tiring: bool,
    /// Page `p`'s number in `units`, plus one; 0 while it has none.
    table: Vec<u32>,
    /// Each page's states: bits in bytes, or bytes.
    units: Vec<u8>,
}

impl Closed {
    fn new(layout: Layout, tiring: bool) -> Self {
        Self { layout, tiring, table: vec![0; layout.table_len()], units: Vec::new() }
    }

    /// Bytes of one page.
    fn page_bytes(&self) -> usize {
        let states = self.layout.page_states();
        if self.tiring { states } else { states / 8 }
    }

    /// Where state `key` is, or `None` off the lattice the full search
    /// pages: it drops arrivals there.
    #[inline]
    fn place(&self, key: &Key) -> Option<State> {
        let (page, bit) = self.layout.place(key)?;
        // Fits: a page holds fewer than 2³² states (`Layout`).
        Some(State { page, bit: bit as u32 })
    }

    /// The level `state` was closed with (0 if open).
    #[inline]
    fn level(&self, State { page, bit }: State) -> u8 {
        let n = self.table[page as usize] as usize;
        if n == 0 {
            return 0;
        }
        let at = (n - 1) * self.page_bytes();
        if self.tiring {
            self.units[at + bit as usize]
        } else {
            (self.units[at + (bit / 8) as usize] >> (bit % 8)) & 1
        }
    }

    /// Asks for `state`'s unit ahead of [`level`](Self::level) (a hint:
    /// it changes no value).
    #[inline]
    fn prefetch(&self, State { page, bit }: State) {
        let n = self.table[page as usize] as usize;
        if n > 0 {
            let unit = if self.tiring { bit } else { bit / 8 };
            super::index::prefetch(&self.units, (n - 1) * self.page_bytes() + unit as usize);
        }
    }

    /// Closes `state` with `level` (at least 1; 1 for an agent that
    /// never tires).
    fn close(&mut self, State { page, bit }: State, level: u8) {
        let size = self.page_bytes();
        let slot = &mut self.table[page as usize];
        if *slot == 0 {
            self.units.resize(self.units.len() + size, 0);
            // Fits: pages number at most the table's length, a u32.
            *slot = (self.units.len() / size) as u32;
        }
        let at = (*slot as usize - 1) * size;
        if self.tiring {
            self.units[at + bit as usize] = level;
        } else {
            self.units[at + (bit / 8) as usize] |= 1 << (bit % 8);
        }
    }

    fn bytes(&self) -> usize {
        self.table.len() * size_of::<u32>() + self.units.len()
    }
}

impl Search<'_> {
    fn bytes(&self) -> usize {
        self.closed.bytes() + self.waiting * size_of::<Pending>()
    }

    fn play(
        &mut self,
        e: &CompiledEdge,
        (from, to): (u32, u32),
        pose: &Pose,
        t0: u32,
        walls: Option<&[u32]>,
    ) -> bool {
        let (cell, best) = (self.cell, &mut self.best);
        let mark = &mut |i, c: f64| {
            if i == cell && c < *best {
                *best = c;
            }
        };
        self.player.play(self.u, e, from, to, pose, t0, walls, mark)
    }

    /// Whether an edge played at `pose`, its root staying within `r` of
    /// it, can neither mark the target cell nor be stopped: it then need
    /// not be traced, as the full search leaves edges among settled cells
    /// untraced.
    #[inline]
    fn away(&self, pose: &Pose, r: f64) -> bool {
        self.heuristic.distance([pose.x, pose.y]) > r + 1e-6
            && self.u.clear_around(pose.x, pose.y, r)
    }

    /// What closing a state with `reserve` keeps of it.
    fn closing(&self, reserve: f32) -> u8 {
        closing(self.u.endurance.as_ref(), reserve)
    }

    /// Queues an arrival, unless the full search would drop it, its state
    /// is closed to it, or it cannot lower the best. Its state's closed
    /// unit is asked for now and read [`LAG`] arrivals later, so that the
    /// cache misses of several overlap (nothing closes a state meanwhile:
    /// the ring is emptied before each group is taken, and a state closed
    /// later is passed over when taken anyway).
    fn arrive(&mut self, node: u32, (pose, reserve): (Pose, f32), g: u32) {
        if g >= self.depth || self.u.out_of_reach(pose.x, pose.y, self.depth - g) {
            return;
        }
        let key = self.lattice.key(node, pose.x, pose.y, pose.heading);
        let Some(state) = self.closed.place(&key) else { return };
        let f = g.saturating_add(self.heuristic.frames(self.lattice.centre(&key)));
        if f64::from(f) >= self.best {
            return;
        }
        self.closed.prefetch(state);
        let (x, y, heading) = (pose.x, pose.y, pose.heading);
        let entry = Pending { f, g, state, node, reserve, x, y, heading };
        let oldest = std::mem::replace(&mut self.lagged[self.pushed % LAG], entry);
        if self.pushed >= LAG {
            self.queue(oldest);
        }
        self.pushed += 1;
    }

    /// Queues the arrivals still in the ring, oldest first.
    fn flush(&mut self) {
        for i in self.pushed.saturating_sub(LAG)..self.pushed {
            self.queue(self.lagged[i % LAG]);
        }
        self.pushed = 0;
    }

    fn queue(&mut self, entry: Pending) {
        if self.closed.level(entry.state) >= self.closing(entry.reserve)
            || f64::from(entry.f) >= self.best
        {
            return;
        }
        if self.bytes() + size_of::<Pending>() > self.u.memory_bytes {
            self.truncated = true;
            return;
        }
        self.queue.entry((entry.f, entry.g)).or_default().push(entry);
        self.waiting += 1;
        self.queued += 1;
    }
}

/// The value at cell `cell` of the map `exact(unroll, params, control)`
/// makes, in frames. Every state expanded is a unit of `control`'s budget.
///
/// # Errors
/// Discretization parameters out of range, a cell off the grid, or a
/// lattice too fine to page (as the full search would refuse it);
/// [`CostMapError::Interrupted`] when `control` stops the search (over
/// budget among the reasons).
pub fn exact_at(
    unroll: &Unroll,
    params: &ExactParams,
    cell: usize,
    control: &Control,
) -> Result<GoalOutcome, CostMapError> {
    params.validate()?;
    let grid = unroll.grid();
    if cell >= grid.len() {
        return Err(CostMapError::invalid("cell", "is off the grid"));
    }
    let began = Instant::now();
    let lattice = Lattice::new(unroll, params);
    // The full search refuses a lattice it cannot page; so must this one.
    let nodes = unroll.edges.iter().map(|e| e.to as usize + 1).max().unwrap_or(0);
    let Some(layout) = lattice.layout(unroll, nodes) else {
        return Err(CostMapError::invalid(
            "min_lattice_m",
            "the search lattice is too fine for this map: raise min_lattice_m or lower subdivision",
        ));
    };
    // A cell inside the walls or walled off: no search, bounded or not,
    // can reach it.
    if unroll.walled(cell) || unroll.walled_off(cell) {
        let stats = GoalStats { seconds: began.elapsed().as_secs_f64(), ..GoalStats::default() };
        return Ok(GoalOutcome { frames: f64::INFINITY, stats });
    }
    let heuristic = Heuristic::new(unroll, &lattice, cell);
    let mut s = Search {
        u: unroll,
        lattice,
        heuristic,
        player: Player::new(),
        cell,
        depth: unroll.depth_frames(),
        best: unroll.initial_map().frames[cell],
        queue: BTreeMap::new(),
        waiting: 0,
        closed: Closed::new(layout, unroll.endurance.is_some()),
        lagged: [Pending::default(); LAG],
        pushed: 0,
        queued: 0,
        truncated: false,
    };
    let interrupted = |why: Interrupted| CostMapError::Interrupted(why);
    control.check().map_err(interrupted)?;
    let starts = if s.best == 0.0 { &[][..] } else { &unroll.starts[..] };
    for start in starts {
        let e = &unroll.edges[start.edge as usize];
        let Some(reserve) = unroll.spend(unroll.reserve, &start.effort) else { continue };
        let take = (e.frames - start.frame).min(s.depth);
        if s.play(e, (start.frame, start.frame + take), &start.pose, 0, None)
            && take == e.frames - start.frame
        {
            s.arrive(e.to, (start.pose.then(e), reserve), take);
        }
    }
    let mut memory = s.bytes();
    let (mut expansions, mut since_check) = (0u64, 0u32);
    let (mut scratch, mut walls) = (Vec::new(), Walls::default());
    s.flush();
    'search: while let Some((_, mut group)) = s.queue.pop_first() {
        // By state, one word each; of a state's entries only the first by
        // the tie rule can be taken (it closes the state to the rest).
        group.sort_unstable_by_key(|p| p.state.word());
        let taken = group.len();
        let firsts = group.chunk_by(|a, b| a.state == b.state).map(|same| {
            let first = same.iter().min_by(|a, b| a.within_group(b));
            *first.expect("a chunk is never empty")
        });
        for next in firsts {
            if f64::from(next.f) >= s.best {
                break 'search;
            }
            let closing = s.closing(next.reserve);
            if s.closed.level(next.state) >= closing {
                continue;
            }
            s.closed.close(next.state, closing);
            expansions += 1;
            since_check += 1;
            if since_check == CHECK_EVERY {
                control.spend(u64::from(since_check)).map_err(interrupted)?;
                control.check().map_err(interrupted)?;
                since_check = 0;
                memory = memory.max(s.bytes());
            }
            let pose = Pose::from_ground(GroundPose::new(next.x, next.y, next.heading));
            let g = next.g;
            let edges = unroll.candidates(next.node, &pose, &mut scratch);
            // One test for all the node's edges where the farthest-reaching
            // passes (most states: far from the target and the walls).
            let reach =
                edges.iter().map(|&ei| unroll.edges[ei as usize].radius).fold(0.0, f64::max);
            let all_away = s.away(&pose, reach);
            walls.next_state();
            for &ei in edges {
                let e = &unroll.edges[ei as usize];
                let Some(reserve) = unroll.spend(next.reserve, &e.effort) else { continue };
                let take = e.frames.min(s.depth - g);
                let traced = all_away
                    || s.away(&pose, e.radius)
                    || s.play(e, (0, take), &pose, g, walls.of(unroll, &pose, reach));
                if traced && take == e.frames {
                    s.arrive(e.to, (pose.then(e), reserve), g + take);
                }
            }
        }
        s.waiting -= taken;
        s.flush();
    }
    control.spend(u64::from(since_check)).map_err(interrupted)?;
    let stats = GoalStats {
        expansions,
        queued: s.queued,
        memory_bytes: memory.max(s.bytes()) as u64,
        truncated: s.truncated,
        seconds: began.elapsed().as_secs_f64(),
    };
    Ok(GoalOutcome { frames: s.best, stats })
}
