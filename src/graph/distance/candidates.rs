//! The all-pairs pass: every window pair's distance is computed once (upper
//! triangle of tiles, in parallel), but only transition candidates are
//! kept: local minima of `D` over the 3×3 neighbourhood `(a ± 1, b ± 1)`,
//! at or below the threshold. Memory stays `O(N·WS·J + tiles·block² +
//! candidates)`; the N×N matrix never exists.
//!
//! The pass screens in f32 with a per-pair error bound, so that no true
//! candidate can be lost; every survivor is then recomputed, re-checked and
//! thresholded in f64 with [`Windows::pair`].

use std::time::Instant;

use rayon::prelude::*;

use super::screen::Screen;
use super::tile::{Packed, Scratch};
use super::{Alignment, DistanceError, NEIGHBOURS, Windows};

/// Largest number of pair values a percentile is estimated from.
pub const PERCENTILE_SAMPLE: u64 = 1 << 21;

/// Default tile side, in windows: its three frame products and outputs fit
/// in a core's L2.
pub const DEFAULT_BLOCK: usize = 256;

/// Which distances are low enough to be transitions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Threshold {
    /// `D ≤ value`, in m² (summed over the weighted window points).
    Absolute(f64),
    /// `D ≤` the nearest-rank `p`-th percentile (`0 ≤ p ≤ 100`) of `D` over
    /// all allowed pairs `a < b`: exact when there are at most
    /// [`PERCENTILE_SAMPLE`] pairs, else the exact percentile of a
    /// deterministic uniform sample of about that many (every `step`-th
    /// allowed pair of each row, from a hashed per-row offset).
    Percentile(f64),
}

/// What the pass keeps and how it tiles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CandidateParams {
    pub threshold: Threshold,
    /// Tile side in windows.
    pub block: usize,
    /// At most this many candidates are returned: the lowest ones. The cap
    /// is applied to the f32 screen values during the pass, so it bounds
    /// memory as well.
    pub max_candidates: usize,
}

impl CandidateParams {
    #[must_use]
    pub fn new(threshold: Threshold) -> Self {
        CandidateParams { threshold, block: DEFAULT_BLOCK, max_candidates: 1 << 20 }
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
    /// Turning the percentile sample into an exact threshold.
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
    /// Allowed pairs `a < b` whose distance the pass computed.
    pub pairs_evaluated: u64,
    /// Flops of the GEMMs the pass ran.
    pub gemm_flops: u64,
    pub seconds: PhaseSeconds,
}

/// A pair that passed the f32 screen, with lower bounds on its
/// neighbours' distances (`+∞` where there is no neighbour), in
/// [`NEIGHBOURS`] order: the f64 re-check skips every neighbour whose bound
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

impl Screened {
    fn key(&self) -> (f32, u32, u32) {
        (self.d, self.a, self.b)
    }
}

fn by_key(x: &Screened, y: &Screened) -> std::cmp::Ordering {
    x.key().partial_cmp(&y.key()).unwrap_or(std::cmp::Ordering::Equal)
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
    pub sample: Vec<Screened>,
    pub evaluated: u64,
    pub flops: u64,
    /// Once `kept` is full: pairs above this cannot make the final cut.
    pub cutoff: f32,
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
            sample: Vec::new(),
            evaluated: 0,
            flops: 0,
            cutoff: f32::INFINITY,
        }
    }

    fn bound(&mut self, cap: usize) {
        if self.kept.len() > 2 * cap.max(1) {
            shrink(&mut self.kept, cap);
            self.cutoff = self.kept.last().map_or(f32::NEG_INFINITY, |k| k.pair.d);
        }
    }

    fn merge(mut self, other: Acc, cap: usize) -> Acc {
        self.kept.extend(other.kept);
        self.sample.extend(other.sample);
        self.evaluated += other.evaluated;
        self.flops += other.flops;
        self.cutoff = self.cutoff.min(other.cutoff);
        self.bound(cap);
        self
    }
}

/// Keeps the `cap` lowest by key, sorted.
fn shrink(v: &mut Vec<Kept>, cap: usize) {
    if v.len() > cap {
        if cap > 0 {
            v.select_nth_unstable_by(cap - 1, kept_by_key);
        }
        v.truncate(cap);
    }
    v.sort_unstable_by(kept_by_key);
}

/// A fixed pseudo-random hash of a pair, for the uniform sample.
pub(super) fn pair_hash(a: usize, b: usize) -> u64 {
    let mut z = ((a as u64) << 32 ^ b as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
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
    /// # Complexity
    /// `O(N² (WS + J) )` time, in parallel over tiles; memory
    /// `O(N·WS·J + threads·block² + max_candidates)`.
    ///
    /// # Errors
    /// [`DistanceError::Params`] for a zero block, a non-finite threshold
    /// or a percentile outside `0..=100`.
    pub fn candidates(&self, params: &CandidateParams) -> Result<Candidates, DistanceError> {
        let bad = |what: &str| Err(DistanceError::Params(what.to_string()));
        if params.block == 0 {
            return bad("block must be at least one window");
        }
        let (absolute, percentile) = match params.threshold {
            Threshold::Absolute(t) if t.is_finite() => (Some(t), None),
            Threshold::Percentile(p) if (0.0..=100.0).contains(&p) => (None, Some(p)),
            _ => return bad("threshold must be finite, percentiles within 0..=100"),
        };
        let mut seconds = PhaseSeconds::default();
        let clock = Instant::now();
        let packed = Packed::new(self);
        seconds.prepare = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        let total = self.allowed_pairs();
        // Every step-th allowed pair of each row: about PERCENTILE_SAMPLE.
        let sample_step = percentile.map(|_| total.div_ceil(PERCENTILE_SAMPLE).max(1) as usize);
        let tiles = self.len().div_ceil(params.block);
        let jobs: Vec<(usize, usize)> =
            (0..tiles).flat_map(|i| (i..tiles).map(move |j| (i, j))).collect();
        let cap = params.max_candidates;
        let screen = Screen {
            set: self,
            packed: &packed,
            limit: absolute.unwrap_or(f64::INFINITY),
            sample_step,
        };
        let acc = jobs
            .par_iter()
            .fold(Acc::new, |mut acc, &(i, j)| {
                let block = params.block;
                let rows = i * block..((i + 1) * block).min(self.len());
                let cols = j * block..((j + 1) * block).min(self.len());
                screen.tile(rows, cols, &mut acc);
                acc.bound(cap);
                acc
            })
            .reduce(Acc::new, |x, y| x.merge(y, cap));
        let Acc { mut kept, sample, evaluated, flops, .. } = acc;
        shrink(&mut kept, cap);
        seconds.pass = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        let threshold = match (absolute, percentile) {
            (Some(t), _) => t,
            (None, Some(p)) => self.percentile(&packed, sample, p),
            (None, None) => f64::INFINITY,
        };
        seconds.threshold = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        let slack = |s: &Screened| packed.slack[s.a as usize] + packed.slack[s.b as usize];
        let mut pairs: Vec<Candidate> = kept
            .par_iter()
            .filter(|k| f64::from(k.pair.d - slack(&k.pair)) <= threshold)
            .filter_map(|k| self.confirm(k, threshold))
            .collect();
        pairs.sort_by(|x, y| {
            x.alignment.distance.total_cmp(&y.alignment.distance).then((x.a, x.b).cmp(&(y.a, y.b)))
        });
        pairs.truncate(cap);
        pairs.sort_by_key(|c| (c.a, c.b));
        seconds.refine = clock.elapsed().as_secs_f64();
        Ok(Candidates { pairs, threshold, pairs_evaluated: evaluated, gemm_flops: flops, seconds })
    }

    /// The f64 verdict on a screened pair: within the threshold and a
    /// local minimum among its exact neighbours.
    fn confirm(&self, kept: &Kept, threshold: f64) -> Option<Candidate> {
        let (a, b) = (kept.pair.a as usize, kept.pair.b as usize);
        let alignment = self.pair(a, b);
        let d = alignment.distance;
        let lower = |(&step, &floor): (&(i8, i8), &f32)| {
            f64::from(floor) < d
                && self
                    .neighbour(a, b, step)
                    .is_some_and(|(x, y)| self.pair(x.min(y), x.max(y)).distance < d)
        };
        let minimum = !NEIGHBOURS.iter().zip(&kept.floors).any(lower);
        (d <= threshold && minimum).then_some(Candidate { a, b, alignment })
    }

    /// The exact nearest-rank percentile of the sampled pairs' f64
    /// distances. Each true value is within `spread` (the largest pair
    /// slack) of its f32 value, and so is the rank's order statistic; only
    /// the items whose f32 value lies within `2·spread` of the rank's f32
    /// value can be it, and only those are recomputed in f64.
    fn percentile(&self, packed: &Packed, mut sample: Vec<Screened>, p: f64) -> f64 {
        let n = sample.len();
        if n == 0 {
            return 0.0;
        }
        let rank = ((p / 100.0 * n as f64).ceil() as usize).clamp(1, n);
        let spread = 2.0 * f64::from(packed.slack.iter().fold(0.0f32, |m, &s| m.max(s)));
        let at_rank = f64::from(sample.select_nth_unstable_by(rank - 1, by_key).1.d);
        let (lo, hi) = (at_rank - 2.0 * spread, at_rank + 2.0 * spread);
        let below = sample.iter().filter(|s| f64::from(s.d) < lo).count();
        let exact = |s: &Screened| self.pair(s.a as usize, s.b as usize).distance;
        let mut band: Vec<f64> =
            sample.par_iter().filter(|s| (lo..=hi).contains(&f64::from(s.d))).map(exact).collect();
        band.sort_by(f64::total_cmp);
        match rank.checked_sub(below + 1).and_then(|k| band.get(k)) {
            Some(&d) => d,
            // Only if the f32 bound failed: fall back to every value.
            None => {
                let mut all: Vec<f64> = sample.par_iter().map(exact).collect();
                *all.select_nth_unstable_by(rank - 1, f64::total_cmp).1
            }
        }
    }
}
