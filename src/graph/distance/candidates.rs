//! The all-pairs pass: every window pair of a [`Region`] that no bound
//! rules out gets its distance computed once (tiles, found through the
//! index of `sparse` and computed in parallel), but only transition
//! candidates are kept: local minima of `D` over the 3×3 neighbourhood
//! `(a ± 1, b ± 1)`, at or below the threshold. Memory stays `O(N·WS·J +
//! tiles·block² + candidates)`; the N×N matrix never exists.
//!
//! The pass screens in f32 with a per-pair error bound, so that no true
//! candidate can be lost; every survivor is then recomputed, re-checked and
//! thresholded in f64 with [`Windows::pair`].

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use rayon::prelude::*;

use super::bound::Span;
use super::region::Region;
use super::screen::Screen;
use super::sparse::Reach;
use super::tile::{Packed, Scratch};
use super::{Alignment, DistanceError, Windows};
use crate::control::{Control, Interrupted, Phase};

/// Largest number of pair values a percentile is taken from. Each is an
/// exact f64 distance (`O(WS·J)`); 2¹⁷ of them place a 10th percentile
/// within about ±0.1 percentage points (one standard error).
pub const PERCENTILE_SAMPLE: u64 = 1 << 17;

/// Default tile side, in windows: its three frame products and outputs fit
/// in a core's L2.
pub const DEFAULT_BLOCK: usize = 256;

/// Which distances are low enough to be transitions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Threshold {
    /// `D ≤ value`, in m² (summed over the weighted window points).
    Absolute(f64),
    /// `D ≤` the nearest-rank `p`-th percentile (`0 ≤ p ≤ 100`) of `D` over
    /// all allowed pairs `a < b` of the window set (not only of the region
    /// a pass covers): exact when there are at most [`PERCENTILE_SAMPLE`]
    /// pairs, else the exact percentile of a deterministic uniform sample
    /// of about that many (every `step`-th allowed pair of each row, from
    /// a hashed per-row offset). See [`Windows::percentile`], which
    /// computes it before the pass.
    Percentile(f64),
}

/// What the pass keeps and how it tiles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CandidateParams {
    pub threshold: Threshold,
    /// Tile side in windows.
    pub block: usize,
    /// At most this many candidates per pass (one [`Region`]): the
    /// lowest ones. The cap is applied to the f32 screen values during the
    /// pass, so it bounds memory as well; [`Candidates::capped`] says
    /// whether it cut anything. A motion graph runs one pass per block of
    /// behavior groups, so the cap is per block there.
    pub max_candidates: usize,
    /// Whether the pass finds the tiles worth computing through the
    /// profile index (`sparse`) instead of visiting every tile. The
    /// candidates are the same either way (the index only leaves out tiles
    /// a rigorous bound rules out); off is for measuring that.
    pub index: bool,
}

impl CandidateParams {
    #[must_use]
    pub fn new(threshold: Threshold) -> Self {
        CandidateParams { threshold, block: DEFAULT_BLOCK, max_candidates: 1 << 20, index: true }
    }
}

/// One transition candidate: windows `a < b` and how b is moved onto a.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    pub a: usize,
    pub b: usize,
    pub alignment: Alignment,
}

/// Wall-clock seconds of each phase of [`Windows::candidates`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PhaseSeconds {
    /// Building the f32 frame and window rows.
    pub prepare: f64,
    /// The tiled GEMM pass and the f32 screen.
    pub pass: f64,
    /// The percentile, from its exact sample (0 for an absolute threshold).
    pub threshold: f64,
    /// f64 recomputation and re-checks of the survivors.
    pub refine: f64,
}

/// The result of [`Windows::candidates`].
#[derive(Debug, Clone, PartialEq)]
pub struct Candidates {
    /// Sorted by `(a, b)`; always `a < b` (D is symmetric, so each is a
    /// transition both ways).
    pub pairs: Vec<Candidate>,
    /// The threshold applied, in m².
    pub threshold: f64,
    /// Allowed pairs `a < b` of the region the pass decided on.
    pub pairs_evaluated: u64,
    /// Of those, pairs in tiles where the moment bound (`bound`) or the
    /// profile index (`sparse`) ruled out every pair, so the pass did not
    /// compute them.
    pub pairs_skipped: u64,
    /// Flops of the GEMMs the pass ran.
    pub gemm_flops: u64,
    /// Pairs the f32 screen passed on to the f64 re-check (after the cap).
    pub screened: usize,
    /// Whether [`CandidateParams::max_candidates`] cut off screened pairs
    /// (some true candidates above the cut may then be missing).
    pub capped: bool,
    pub seconds: PhaseSeconds,
}

/// A pair that passed the f32 screen, with lower bounds on its
/// neighbours' distances (`+∞` where there is no neighbour), in
/// [`NEIGHBOURS`](super::NEIGHBOURS) order: the f64 re-check skips every neighbour whose bound
/// already exceeds the pair's exact distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Kept {
    pub pair: Screened,
    pub floors: [f32; 8],
}

/// A screened pair: its f32 distance and indices, ordered totally.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Screened {
    pub d: f32,
    pub a: u32,
    pub b: u32,
}

/// By distance in f32's total order (so even a NaN could not unsettle a
/// sort), then by pair.
fn by_key(x: &Screened, y: &Screened) -> std::cmp::Ordering {
    x.d.total_cmp(&y.d).then((x.a, x.b).cmp(&(y.a, y.b)))
}

fn kept_by_key(x: &Kept, y: &Kept) -> std::cmp::Ordering {
    by_key(&x.pair, &y.pair)
}

/// One worker's share of the pass.
pub(super) struct Acc {
    pub scratch: Scratch,
    /// Per tile: D₃₂ + slack of one row, the column-neighbour penalties,
    /// the column-neighbour minima of every row, one row's screen bounds.
    pub upper: Vec<f32>,
    pub left: Vec<f32>,
    pub right: Vec<f32>,
    pub across: Vec<f32>,
    pub bound: Vec<f32>,
    pub kept: Vec<Kept>,
    pub evaluated: u64,
    pub skipped: u64,
    pub flops: u64,
    /// Once `kept` is full: pairs above this cannot make the final cut.
    pub cutoff: f32,
    /// Whether the cap dropped any screened pair.
    pub capped: bool,
}

impl Acc {
    fn new() -> Acc {
        Acc {
            scratch: Scratch::default(),
            upper: Vec::new(),
            left: Vec::new(),
            right: Vec::new(),
            across: Vec::new(),
            bound: Vec::new(),
            kept: Vec::new(),
            evaluated: 0,
            skipped: 0,
            flops: 0,
            cutoff: f32::INFINITY,
            capped: false,
        }
    }

    fn bound(&mut self, cap: usize) {
        if self.kept.len() > 2 * cap.max(1) {
            self.capped |= shrink(&mut self.kept, cap);
            self.cutoff = self.kept.last().map_or(f32::NEG_INFINITY, |k| k.pair.d);
        }
    }

    fn merge(mut self, other: Acc, cap: usize) -> Acc {
        self.kept.extend(other.kept);
        self.evaluated += other.evaluated;
        self.skipped += other.skipped;
        self.flops += other.flops;
        self.cutoff = self.cutoff.min(other.cutoff);
        // A worker's cutoff drops pairs too, but only once it has cut.
        self.capped |= other.capped;
        self.bound(cap);
        self
    }
}

/// Keeps the `cap` lowest by key, sorted; returns whether it dropped any.
fn shrink(v: &mut Vec<Kept>, cap: usize) -> bool {
    let dropped = v.len() > cap;
    if dropped {
        if cap > 0 {
            v.select_nth_unstable_by(cap - 1, kept_by_key);
        }
        v.truncate(cap);
    }
    v.sort_unstable_by(kept_by_key);
    dropped
}

impl Windows<'_> {
    /// Number of allowed pairs `a < b` (all pairs minus same-clip pairs
    /// closer than one window).
    #[must_use]
    pub fn allowed_pairs(&self) -> u64 {
        let n = self.len() as u64;
        let mut total = n * n.saturating_sub(1) / 2;
        let mut k = 0;
        while k < self.len() {
            let run = self.clip_of[k..].iter().take_while(|&&c| c == self.clip_of[k]).count();
            let near = (self.window - 1).min(run.saturating_sub(1)) as u64;
            total -= (1..=near).map(|d| run as u64 - d).sum::<u64>();
            k += run;
        }
        total
    }

    /// The transition candidates of this window set: pairs `a < b` whose
    /// `D` is allowed, at or below the threshold, and `≤` every neighbour
    /// in the 3×3 neighbourhood `(a ± 1, b ± 1)` (neighbours are the
    /// adjacent windows of the same clip; a neighbour pair counts even if
    /// it is itself not allowed).
    ///
    /// [`candidates_in`](Self::candidates_in) over every pair, without a
    /// way to stop it.
    ///
    /// # Errors
    /// As [`candidates_in`](Self::candidates_in), except
    /// [`DistanceError::Interrupted`].
    pub fn candidates(&self, params: &CandidateParams) -> Result<Candidates, DistanceError> {
        self.candidates_in(&Region::triangle(0..self.len()), params, &Control::new())
    }

    /// The transition candidates among the pairs of `region` (as
    /// [`candidates`](Self::candidates) defines them; the neighbourhood of
    /// a pair may reach outside the region). Progress goes to `control` as
    /// [`Phase::Thresholds`] (a percentile), [`Phase::Distances`] (once
    /// per row of tiles, the fraction of the region's tiles done) and
    /// [`Phase::Refine`]; the pass checks `control` before every tile and
    /// every few thousand re-checks.
    ///
    /// # Complexity
    /// `O(P (WS + J))` time for the `P` pairs of the tiles no bound rules
    /// out, in parallel over tile rows, plus the index (`sparse`):
    /// `O(N·WS·J·8)` to project and box the windows, then per tile row its
    /// slice of column tiles; memory `O(N·WS·J + threads·block² +
    /// max_candidates)`, nothing of `N²`.
    ///
    /// # Errors
    /// [`DistanceError::Params`] for a zero block, a non-finite threshold,
    /// a percentile outside `0..=100` or a region that is not one (see
    /// [`Region`]); [`DistanceError::Interrupted`] when `control` says stop.
    pub fn candidates_in(
        &self,
        region: &Region,
        params: &CandidateParams,
        control: &Control,
    ) -> Result<Candidates, DistanceError> {
        let bad = |what: &str| Err(DistanceError::Params(what.to_string()));
        if params.block == 0 {
            return bad("block must be at least one window");
        }
        region.check(self.len())?;
        let mut seconds = PhaseSeconds::default();
        let clock = Instant::now();
        let threshold = match params.threshold {
            Threshold::Absolute(t) if t.is_finite() => t,
            Threshold::Percentile(p) if (0.0..=100.0).contains(&p) => {
                control.report(Phase::Thresholds, 0.0);
                let t = self.percentile(p, control)?;
                control.report(Phase::Thresholds, 1.0);
                t
            }
            _ => return bad("threshold must be finite, percentiles within 0..=100"),
        };
        seconds.threshold = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        let packed = Packed::new(self);
        seconds.prepare = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        let kept = self.screen_region(region, params, threshold, &packed, control)?;
        let Acc { mut kept, evaluated, skipped, flops, mut capped, .. } = kept;
        let cap = params.max_candidates;
        capped |= shrink(&mut kept, cap);
        seconds.pass = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        let screened = kept.len();
        // Diagonal by diagonal: the next pair's windows, and every
        // neighbour's, are this pair's shifted by a frame, so a re-check
        // finds nearly all its frames in cache. Row by row, each pair's
        // second window came from memory.
        kept.par_sort_unstable_by_key(|k| (i64::from(k.pair.b) - i64::from(k.pair.a), k.pair.a));
        let mut pairs = self.refine(&kept, &packed, threshold, control)?;
        drop(kept);
        // Every key below is a distinct pair's, so unstable sorts are
        // deterministic.
        pairs.par_sort_unstable_by(|x, y| {
            x.alignment.distance.total_cmp(&y.alignment.distance).then((x.a, x.b).cmp(&(y.a, y.b)))
        });
        capped |= pairs.len() > cap;
        pairs.truncate(cap);
        pairs.par_sort_unstable_by_key(|c| (c.a, c.b));
        seconds.refine = clock.elapsed().as_secs_f64();
        Ok(Candidates {
            pairs,
            threshold,
            pairs_evaluated: evaluated,
            pairs_skipped: skipped,
            gemm_flops: flops,
            screened,
            capped,
            seconds,
        })
    }

    /// The tiled pass over `region`: every pair that survives the f32
    /// screen against `threshold`, capped. Tiles the moment bound or the
    /// profile index (`sparse`) rules out are counted, not computed; with
    /// [`CandidateParams::index`] off, every tile is visited and only the
    /// moment bound skips.
    fn screen_region(
        &self,
        region: &Region,
        params: &CandidateParams,
        threshold: f64,
        packed: &Packed,
        control: &Control,
    ) -> Result<Acc, Interrupted> {
        let tiling = region.tiling(params.block);
        let done = AtomicU64::new(0);
        let total = tiling.len().max(1) as f64;
        let cap = params.max_candidates;
        let screen = Screen { set: self, packed, limit: threshold };
        let row_spans: Vec<Span> =
            region.row_tiles(params.block).map(|r| self.span_of(r)).collect();
        let col_spans: Vec<Span> =
            region.col_tiles(params.block).map(|c| self.span_of(c)).collect();
        let reach = params.index.then(|| Reach::new(self, region, params.block, threshold));
        // Certainly over the threshold, and so rejected by the f32 screen
        // too: see `sparse` for why twice the slack.
        let far = |a: usize, b: usize| {
            let slack = 2.0 * f64::from(packed.slack[a] + packed.slack[b]);
            !self.allowed(a, b) || self.distance(a, b) > threshold + slack
        };
        let first_col = |row: usize| if region.rows == region.cols { row } else { 0 };
        let col_tiles = region.cols.len().div_ceil(params.block.max(1));
        control.report(Phase::Distances, 0.0);
        let mut acc = (0..tiling.rows())
            .into_par_iter()
            .try_fold(
                || (Acc::new(), Vec::new()),
                |(mut acc, mut scratch), row| {
                    let cols = match &reach {
                        Some(reach) => reach.cols(row, &mut scratch, &far),
                        None => (first_col(row)..col_tiles).collect(),
                    };
                    for col in cols {
                        control.check()?;
                        if row_spans[row].may_reach(&col_spans[col], threshold) {
                            let tile = tiling.at(row, col);
                            screen.tile(tile.rows, tile.cols, &mut acc);
                            acc.bound(cap);
                        }
                    }
                    let finished =
                        done.fetch_add(tiling.in_row(row), Ordering::Relaxed) + tiling.in_row(row);
                    control.report(Phase::Distances, finished as f64 / total);
                    Ok((acc, scratch))
                },
            )
            .map(|r| r.map(|(acc, _)| acc))
            .try_reduce(Acc::new, |x, y| Ok(x.merge(y, cap)))?;
        // What the tiles computed is what they evaluated; the rest of the
        // region's allowed pairs were ruled out by a bound.
        let allowed = screen.allowed(region.rows.clone(), &region.cols);
        acc.skipped = allowed - acc.evaluated;
        acc.evaluated = allowed;
        Ok(acc)
    }
}
