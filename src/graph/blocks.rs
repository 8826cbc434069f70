//! The pair matrix of a class, one block per pair of behavior groups
//! `g ≤ h`, each with its own threshold and its own candidate cap, run one
//! after another.
//!
//! Why blocks: one pass over all pairs with one cap lets whichever clips
//! have the smallest distances (people standing still, whose f32 screen
//! barely rejects anything) fill the cap, and locomotion then keeps
//! nothing. Split by group, a group's pairs only ever compete with each
//! other. The block `(g, g)` runs on a window set of `g`'s clips alone
//! (same clip order, same mean height, same tiles), so its candidates are
//! bitwise those of building `g` alone; a block `(g, h)` runs on `g`'s
//! clips followed by `h`'s and covers only the rectangle between them.
//! One block at a time keeps peak memory at one block's.

use std::time::Instant;

use super::build::{BuildParams, GraphClip};
use super::distance::{Alignment, CandidateParams, DistanceError, Region, Threshold, Windows};
use super::groups::{Groups, Stack};
use super::threshold::block_threshold;
use crate::control::{Control, Phase};

/// A candidate transition between the windows starting at `from` and at
/// `to`, each `(clip, frame)` in the caller's clip order, with the motion
/// that puts `to`'s window onto `from`'s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Located {
    pub from: (usize, usize),
    pub to: (usize, usize),
    pub alignment: Alignment,
}

/// What one block of the pair matrix did.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BlockStats {
    /// The two groups, `g ≤ h`.
    pub groups: (usize, usize),
    /// Windows of each side (the same group twice for `g == h`).
    pub windows: (usize, usize),
    /// The threshold applied, m².
    pub threshold: f64,
    /// Allowed pairs of the block.
    pub pairs: u64,
    /// Of those, pairs the moment bound or the distance index ruled out
    /// without computing them.
    pub pairs_skipped: u64,
    /// Pairs the f32 screen passed on to the f64 re-check.
    pub screened: usize,
    /// Candidates found.
    pub candidates: usize,
    /// Whether the candidate cap cut anything off.
    pub capped: bool,
    /// Seconds of the f32 pass (with its preparation) and of the f64
    /// re-check.
    pub pass_s: f64,
    pub refine_s: f64,
}

/// Windows a clip of `frames` frames has.
fn windows_of(frames: usize, window: usize) -> usize {
    (frames + 1).saturating_sub(window)
}

/// The transition candidates of every block, in block order (`(0, 0)`,
/// `(0, 1)`, …, `(1, 1)`, …), each block's sorted by window pair. Reports
/// [`Phase::Distances`] as the fraction of all blocks' tiles done and
/// [`Phase::Refine`] as the fraction of blocks re-checked.
///
/// # Errors
/// Invalid window data, parameters, or [`DistanceError::Interrupted`].
pub fn block_candidates(
    clips: &[GraphClip],
    groups: &Groups,
    thresholds: &[f64],
    weights: &[f64],
    params: &BuildParams,
    control: &Control,
) -> Result<(Vec<Located>, Vec<BlockStats>), DistanceError> {
    let sizes: Vec<usize> = (0..groups.len())
        .map(|g| groups.members(g).map(|c| windows_of(clips[c].poses.frame_count(), params.window)))
        .map(Iterator::sum)
        .collect();
    let blocks: Vec<(usize, usize)> =
        (0..groups.len()).flat_map(|g| (g..groups.len()).map(move |h| (g, h))).collect();
    let region = |g: usize, h: usize| {
        if g == h {
            Region::triangle(0..sizes[g])
        } else {
            Region::rectangle(0..sizes[g], sizes[g]..sizes[g] + sizes[h])
        }
    };
    let tiles: Vec<f64> =
        blocks.iter().map(|&(g, h)| region(g, h).tiles(params.block) as f64).collect();
    let total_tiles = tiles.iter().sum::<f64>().max(1.0);
    let mut tiles_before = 0.0;
    let (mut found, mut stats) = (Vec::new(), Vec::with_capacity(blocks.len()));
    for (index, &(g, h)) in blocks.iter().enumerate() {
        control.check()?;
        let (share, before, count) = (tiles[index], tiles_before, blocks.len() as f64);
        let parent = control.clone();
        let scoped = control.clone().with_progress(move |p| match p.phase {
            Phase::Distances => {
                parent.report(Phase::Distances, (before + p.fraction * share) / total_tiles);
            }
            Phase::Refine => parent.report(Phase::Refine, (index as f64 + p.fraction) / count),
            phase => parent.report(phase, p.fraction),
        });
        let second = (g != h).then(|| groups.members(h)).into_iter().flatten();
        let stack = Stack::of(clips, groups.members(g).chain(second));
        let windows =
            Windows::new(&stack.positions, weights.len(), weights, params.window, &stack.ranges)?;
        let threshold = block_threshold(thresholds, g, h);
        let clock = Instant::now();
        let candidates = windows.candidates_in(
            &region(g, h),
            &CandidateParams {
                threshold: Threshold::Absolute(threshold),
                block: params.block,
                max_candidates: params.max_candidates,
                index: params.index,
            },
            &scoped,
        )?;
        let starts = windows.starts();
        found.extend(candidates.pairs.iter().map(|c| Located {
            from: stack.locate(starts[c.a]),
            to: stack.locate(starts[c.b]),
            alignment: c.alignment,
        }));
        let s = candidates.seconds;
        stats.push(BlockStats {
            groups: (g, h),
            windows: (sizes[g], sizes[h]),
            threshold,
            pairs: candidates.pairs_evaluated,
            pairs_skipped: candidates.pairs_skipped,
            screened: candidates.screened,
            candidates: candidates.pairs.len(),
            capped: candidates.capped,
            pass_s: s.prepare + s.pass,
            refine_s: s.refine,
        });
        tracing::debug!(
            rows = %groups.names[g],
            cols = %groups.names[h],
            threshold,
            candidates = candidates.pairs.len(),
            capped = candidates.capped,
            seconds = clock.elapsed().as_secs_f64(),
            "block of the pair matrix"
        );
        tiles_before += share;
    }
    Ok((found, stats))
}
