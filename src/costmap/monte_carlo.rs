//! Monte Carlo unrolling, exactly as the paper does it (Sukthankar et al.
//! 2004 §3): random walks from random start states through the behavior's
//! edges, each cell keeping the best cost any walk gave it. It is an
//! anytime algorithm: every partial map is a valid upper bound.
//!
//! Reproducibility: walks run in batches of [`BATCH_WALKS`]; batch `b`
//! draws from ChaCha8 seeded with the run's seed on stream `b`, and
//! batches are merged and checked for stopping strictly in index order.
//! So the map, the walk count and the stop point depend only on the seed
//! and the parameters, never on the number of threads (time budgets and
//! cancellation excepted, by nature).
//!
//! Speed: on open maps (nothing to stop a walk, see `cells`) a walk first
//! writes the cell of each frame it plays into one buffer, a vector pass
//! per edge, and then marks only the frames that changed cell. The batch
//! loop is compiled twice, for the target's baseline and for AVX2, and the
//! CPU picks once per batch. Neither changes a map: the kernels agree to
//! the bit, and a skipped mark could never have lowered its cell.
//!
//! Work: a run charges its control's budget one unit per
//! [`FRAMES_PER_UNIT`] frames its walks play, once a round, for the
//! batches merged into the map. So what a run costs follows from its seed
//! and parameters like the map does, never from the thread count (the
//! batches of a last round that ran past the stop rule are not charged:
//! at most one round, a few milliseconds).

use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

#[cfg(target_arch = "x86_64")]
use super::cells::Avx2;
use super::cells::{CellGrid, Kernel, OFF_GRID, OVERRUN, Portable, mark_changes};
use super::grid::CostMap;
use super::place::{CompiledEdge, Pose, Start};
use super::unroll::{CostMapError, Unroll};
use crate::control::{Control, Interrupted, Phase};

/// Walks per batch: the unit of parallel work, seeding and stop checks.
pub const BATCH_WALKS: u64 = 1024;

/// Frames walked per unit of work charged (see [`crate::control`]): a
/// frame costs about 10 ns of one core, an exact-search expansion about
/// 2 µs, so a unit is about the same work in both.
pub const FRAMES_PER_UNIT: u64 = 256;

/// When to stop walking; at least one of the three limits must be set.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MonteCarloParams {
    pub seed: u64,
    /// Stop once this many consecutive walks improved no cell.
    pub patience: Option<u64>,
    /// Stop after this many walks.
    pub max_walks: Option<u64>,
    /// Stop after about this long (checked between rounds of batches).
    pub time_limit: Option<Duration>,
}

impl Default for MonteCarloParams {
    fn default() -> Self {
        Self { seed: 0, patience: Some(100_000), max_walks: Some(100_000_000), time_limit: None }
    }
}

/// Why a run stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum StopReason {
    /// `patience` walks in a row improved nothing.
    Converged,
    WalkBudget,
    /// The run's own time budget: the map is valid but depends on the
    /// machine's speed, so it is not reproducible.
    TimeBudget,
    /// The caller stopped the run: the map is partial.
    Interrupted(Interrupted),
}

impl StopReason {
    /// Whether the same request always gives this map.
    #[must_use]
    pub fn reproducible(self) -> bool {
        matches!(self, StopReason::Converged | StopReason::WalkBudget)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MonteCarloStats {
    /// Walks merged into the map (whole batches only).
    pub walks: u64,
    /// Frames those walks played (an edge an obstacle cut counts as none).
    pub frames: u64,
    pub cells_reached: usize,
    /// Index (from 0) of the last walk that lowered some cell.
    pub last_improving_walk: Option<u64>,
    /// `None` while running (progress reports).
    pub stop: Option<StopReason>,
    pub seconds: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct MonteCarloOutcome {
    pub map: CostMap,
    pub stats: MonteCarloStats,
}

/// Runs random walks until a stop rule fires (see [`MonteCarloParams`]) or
/// `control` stops them, reporting [`Phase::Walk`] progress to it.
///
/// # Errors
/// A zero budget, or no stop rule at all.
pub fn monte_carlo(
    unroll: &Unroll,
    params: &MonteCarloParams,
    control: &Control,
) -> Result<MonteCarloOutcome, CostMapError> {
    monte_carlo_with_progress(unroll, params, control, |_, _| {})
}

/// [`monte_carlo`], calling `progress` with the stats and partial map after
/// every round of batches.
///
/// # Errors
/// As [`monte_carlo`].
pub fn monte_carlo_with_progress(
    unroll: &Unroll,
    params: &MonteCarloParams,
    control: &Control,
    mut progress: impl FnMut(&MonteCarloStats, &CostMap),
) -> Result<MonteCarloOutcome, CostMapError> {
    params.validate()?;
    let began = Instant::now();
    let budget_end = params.time_limit.map(|t| began + t);
    // Batches stop at the earlier of the run's budget and the caller's
    // deadline; which one it was is sorted out after.
    let deadline = match (budget_end, control.deadline()) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    };
    let mut walking = control.phase(Phase::Walk);
    let mut map = unroll.initial_map();
    let mut stats = MonteCarloStats {
        walks: 0,
        frames: 0,
        cells_reached: map.reached(),
        last_improving_walk: None,
        stop: None,
        seconds: 0.0,
    };
    // Enough batches per round to keep every thread busy, few enough that
    // the per-batch maps stay small next to the grid.
    let cells = unroll.grid().len().max(1);
    let threads = rayon::current_num_threads().max(1);
    let round = (threads * 4).min((64 << 20) / (cells * 12)).max(threads);
    let mut batch = 0u64;
    let mut charged = 0u64;
    while stats.stop.is_none() {
        let first = batch;
        let jobs: Vec<(u64, u64)> = (0..round as u64)
            .map(|i| (first + i, batch_size(params.max_walks, first + i)))
            .take_while(|&(_, n)| n > 0)
            .collect();
        let results: Vec<Option<Batch>> = jobs
            .par_iter()
            .map(|&(b, n)| run_batch(unroll, params.seed, b, n, control, deadline))
            .collect();
        for (result, &(_, requested)) in results.iter().zip(&jobs) {
            let Some(result) = result else {
                stats.stop = Some(StopReason::Interrupted(Interrupted::Cancelled));
                break;
            };
            merge(&mut map, &mut stats, result);
            batch += 1;
            // A batch cut short by a deadline ends the run: walk numbers
            // past it would no longer follow from batch indices.
            if result.walks < requested {
                stats.stop = Some(time_stop(control));
                break;
            }
            stats.stop = stop_rule(params, &stats);
            if stats.stop.is_some() {
                break;
            }
        }
        stats.cells_reached = map.reached();
        stats.seconds = began.elapsed().as_secs_f64();
        let units = stats.frames / FRAMES_PER_UNIT;
        let spent = control.spend(units - charged);
        charged = units;
        if spent == Err(Interrupted::OverBudget) {
            // Even a run that has just converged: whether a request fits
            // its budget must not depend on where a round ended.
            stats.stop = Some(StopReason::Interrupted(Interrupted::OverBudget));
        }
        if stats.stop.is_none() {
            if let Err(why) = spent {
                stats.stop = Some(StopReason::Interrupted(why));
            } else if params.time_limit.is_some_and(|t| began.elapsed() >= t) {
                stats.stop = Some(StopReason::TimeBudget);
            } else if jobs.is_empty() {
                stats.stop = Some(StopReason::WalkBudget);
            }
        }
        walking.update(params.fraction_done(&stats, began.elapsed()));
        progress(&stats, &map);
    }
    Ok(MonteCarloOutcome { map, stats })
}

/// Why batches were cut short by the clock: the caller's deadline, else
/// the run's own time budget.
fn time_stop(control: &Control) -> StopReason {
    match control.check() {
        Err(why) => StopReason::Interrupted(why),
        Ok(()) => StopReason::TimeBudget,
    }
}

impl MonteCarloParams {
    /// Checks the stop rules.
    ///
    /// # Errors
    /// A zero budget or patience, or no stop rule at all.
    pub fn validate(&self) -> Result<(), CostMapError> {
        if self.patience == Some(0) {
            return Err(CostMapError::invalid("patience", "must be at least 1 walk"));
        }
        if self.max_walks == Some(0) {
            return Err(CostMapError::invalid("max_walks", "must be at least 1 walk"));
        }
        if self.time_limit == Some(Duration::ZERO) {
            return Err(CostMapError::invalid("time_limit", "must be positive"));
        }
        if self.patience.is_none() && self.max_walks.is_none() && self.time_limit.is_none() {
            return Err(CostMapError::invalid(
                "patience",
                "give patience, max_walks or time_limit",
            ));
        }
        Ok(())
    }

    /// How far a run is towards its nearest stop rule.
    fn fraction_done(&self, stats: &MonteCarloStats, elapsed: Duration) -> f64 {
        if stats.stop.is_some() {
            return 1.0;
        }
        let quiet = stats.walks.saturating_sub(stats.last_improving_walk.map_or(0, |w| w + 1));
        let by_walks =
            |limit: Option<u64>, done: u64| limit.map_or(0.0, |n| done as f64 / n as f64);
        let by_time = self.time_limit.map_or(0.0, |t| elapsed.as_secs_f64() / t.as_secs_f64());
        by_walks(self.max_walks, stats.walks).max(by_walks(self.patience, quiet)).max(by_time)
    }
}

/// Walks in batch `b`: full batches, the last one cut to the budget.
fn batch_size(budget: Option<u64>, b: u64) -> u64 {
    let start = b.saturating_mul(BATCH_WALKS);
    budget.map_or(BATCH_WALKS, |n| n.saturating_sub(start).min(BATCH_WALKS))
}

fn stop_rule(p: &MonteCarloParams, s: &MonteCarloStats) -> Option<StopReason> {
    let quiet = s.walks.saturating_sub(s.last_improving_walk.map_or(0, |w| w + 1));
    if p.patience.is_some_and(|n| quiet >= n) {
        Some(StopReason::Converged)
    } else if p.max_walks.is_some_and(|n| s.walks >= n) {
        Some(StopReason::WalkBudget)
    } else {
        None
    }
}

/// One batch's best costs, and for each cell the first walk (within the
/// batch) that reached that best: the last walk to improve that cell had
/// the whole batch run in order.
struct Batch {
    first_walk: u64,
    walks: u64,
    frames: u64,
    cost: Vec<f64>,
    walk: Vec<u32>,
}

/// Runs one batch; `None` if cancelled. Past `deadline` the batch ends
/// early with the walks done so far (time budgets are not reproducible).
fn run_batch(
    u: &Unroll,
    seed: u64,
    b: u64,
    walks: u64,
    control: &Control,
    deadline: Option<Instant>,
) -> Option<Batch> {
    #[cfg(target_arch = "x86_64")]
    if let Some(avx2) = Avx2::detect() {
        // SAFETY: `avx2` proves the CPU has AVX2, all `run_batch_avx2` is
        // compiled for.
        return unsafe { run_batch_avx2(avx2, u, seed, b, walks, control, deadline) };
    }
    run_batch_with(Portable, u, seed, b, walks, control, deadline)
}

/// [`run_batch_with`] compiled for AVX2, with its kernel.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn run_batch_avx2(
    avx2: Avx2,
    u: &Unroll,
    seed: u64,
    b: u64,
    walks: u64,
    control: &Control,
    deadline: Option<Instant>,
) -> Option<Batch> {
    run_batch_with(avx2, u, seed, b, walks, control, deadline)
}

#[inline(always)]
fn run_batch_with(
    kernel: impl Kernel,
    u: &Unroll,
    seed: u64,
    b: u64,
    walks: u64,
    control: &Control,
    deadline: Option<Instant>,
) -> Option<Batch> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(b);
    let cells = u.grid().len();
    let mut out = Batch {
        first_walk: b * BATCH_WALKS,
        walks,
        frames: 0,
        cost: vec![f64::INFINITY; cells],
        walk: vec![0; cells],
    };
    let mut scratch = [Vec::new(), Vec::new()];
    // Open maps: each walk writes its frames' cells here, then marks them
    // in one pass (room for a kernel pass past the depth bound).
    let mut cells =
        if u.is_open() { vec![OFF_GRID; u.depth_frames() as usize + OVERRUN] } else { Vec::new() };
    let grid = CellGrid::new(&u.grid());
    for w in 0..walks {
        if control.is_cancelled() {
            return None;
        }
        if w % 64 == 0 && deadline.is_some_and(|d| Instant::now() >= d) {
            out.walks = w;
            break;
        }
        let start = &u.starts[pick(&mut rng, u.starts.len())];
        let (cost, walk) = (&mut out.cost, &mut out.walk);
        let mut mark = |i: usize, c: f64| {
            if c < cost[i] {
                cost[i] = c;
                walk[i] = w as u32;
            }
        };
        let frames = if u.is_open() {
            let mut open = Cells { kernel, grid: &grid, out: &mut cells };
            let frames = random_walk(u, start, &mut rng, &mut scratch, &mut open);
            mark_changes(kernel, &cells[..frames as usize], 0, &mut mark);
            frames
        } else {
            random_walk(u, start, &mut rng, &mut scratch, &mut Marks(&mut mark))
        };
        out.frames += u64::from(frames);
    }
    Some(out)
}

fn merge(map: &mut CostMap, stats: &mut MonteCarloStats, batch: &Batch) {
    for (i, (&c, &w)) in batch.cost.iter().zip(&batch.walk).enumerate() {
        if map.improve(i, c) {
            let walk = batch.first_walk + u64::from(w);
            stats.last_improving_walk =
                Some(stats.last_improving_walk.map_or(walk, |l| l.max(walk)));
        }
    }
    stats.walks += batch.walks;
    stats.frames += batch.frames;
}

/// Uniform in `0..n` by multiply-shift; bias below `n / 2^64`.
fn pick(rng: &mut ChaCha8Rng, n: usize) -> usize {
    ((u128::from(rng.next_u64()) * n as u128) >> 64) as usize
}

/// What a walk does with each stretch of an edge it plays.
trait Place {
    /// Plays frames `from + 1 ..= to` of `e` at `pose`, `t0` frames into
    /// the walk; false if an obstacle cut the edge.
    fn place(
        &mut self,
        u: &Unroll,
        e: &CompiledEdge,
        from: u32,
        to: u32,
        pose: &Pose,
        t0: u32,
    ) -> bool;
}

/// Open maps: the frames' cells, indexed by frame, marked after the walk.
struct Cells<'a, K> {
    kernel: K,
    grid: &'a CellGrid,
    out: &'a mut [u32],
}

impl<K: Kernel> Place for Cells<'_, K> {
    #[inline(always)]
    fn place(
        &mut self,
        u: &Unroll,
        e: &CompiledEdge,
        from: u32,
        to: u32,
        pose: &Pose,
        t0: u32,
    ) -> bool {
        let pts = u.frame_points(e, from, to);
        // In bounds: the walk ends by the depth bound, `out` has room for
        // a pass past it.
        let out = &mut self.out[t0 as usize..t0 as usize + pts.len()];
        self.kernel.cells(self.grid, pose, pts, out);
        true
    }
}

/// Any map: [`Unroll::trace`] marks as it goes.
struct Marks<'a, F>(&'a mut F);

impl<F: FnMut(usize, f64)> Place for Marks<'_, F> {
    #[inline(always)]
    fn place(
        &mut self,
        u: &Unroll,
        e: &CompiledEdge,
        from: u32,
        to: u32,
        pose: &Pose,
        t0: u32,
    ) -> bool {
        u.trace(e, from, to, pose, t0, self.0)
    }
}

/// One walk from `start`: the rest of its edge, then random usable
/// out-edges until the depth bound, a dead end or an obstacle. Returns the
/// frames played. An agent that tires picks among the edges its reserve
/// affords, as the exact search allows them (and a start it cannot
/// afford plays nothing).
#[inline(always)]
fn random_walk(
    u: &Unroll,
    start: &Start,
    rng: &mut ChaCha8Rng,
    [scratch, affordable]: &mut [Vec<u32>; 2],
    place: &mut impl Place,
) -> u32 {
    let depth = u.depth_frames();
    let mut index = start.edge;
    let mut edge = &u.edges[index as usize];
    let mut from = start.frame;
    let mut pose = start.pose;
    let mut t = 0;
    let Some(mut reserve) = u.spend(u.reserve, &start.effort) else { return 0 };
    loop {
        let take = (edge.frames - from).min(depth - t);
        if !place.place(u, edge, from, from + take, &pose, t) {
            return t;
        }
        t += take;
        if t >= depth {
            return t;
        }
        pose = pose.then(edge);
        // A walk that cannot get back onto the grid has nothing left to mark.
        if u.out_of_reach(pose.x, pose.y, depth - t) {
            return t;
        }
        let mut next = u.candidates_after(index, &pose, scratch);
        if u.endurance.is_some() {
            affordable.clear();
            let afford = |&&i: &&u32| u.spend(reserve, &u.edges[i as usize].effort).is_some();
            affordable.extend(next.iter().filter(afford));
            next = affordable;
        }
        if next.is_empty() {
            return t;
        }
        index = next[pick(rng, next.len())];
        edge = &u.edges[index as usize];
        // Some: it was affordable (and an untiring agent's stays 0).
        reserve = u.spend(reserve, &edge.effort).unwrap_or(reserve);
        from = 0;
    }
}
