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
//!
//! A block between two groups that no pair can join is not run at all.
//! Most blocks of a mixed class are such (people standing against people
//! walking), and preparing one for its pass (stacking its clips, the
//! windows' figures, the index) costs the same whether or not the pass
//! then finds anything. The test is the bound the pass applies tile by
//! tile ([`Span::may_reach`]), on each group's windows a tile's side at a
//! time ([`group_spans`]), before anything is prepared. Where it rules a
//! block out, no pair of it is under the threshold, so the block has no
//! candidate, as its pass would have found; its pairs count as skipped.
//! With the index off ([`BuildParams::index`]), the reference for it,
//! every block runs. Measured (`cargo bench --bench mocap`): in the
//! studio hour 37 of the 55 blocks computed no pair, and preparing them
//! took 1.2 s (26–45 ms each); with the test, the distance phase took
//! 10.0 s instead of 11.3, and the graph is the same.

use std::time::Instant;

use super::build::{BuildParams, GraphClip};
use super::distance::{
    Alignment, CandidateParams, DistanceError, Region, Span, Threshold, Windows,
};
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
pub(super) fn windows_of(frames: usize, window: usize) -> usize {
    (frames + 1).saturating_sub(window)
}

/// Windows of each group's clips.
pub(super) fn group_windows(clips: &[GraphClip], groups: &Groups, window: usize) -> Vec<usize> {
    (0..groups.len())
        .map(|g| groups.members(g).map(|c| windows_of(clips[c].poses.frame_count(), window)))
        .map(Iterator::sum)
        .collect()
}

/// The blocks of `groups` groups, in the order a build runs them.
pub(super) fn block_order(groups: usize) -> Vec<(usize, usize)> {
    (0..groups).flat_map(|g| (g..groups).map(move |h| (g, h))).collect()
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
    let sizes = group_windows(clips, groups, params.window);
    let spans = group_spans(clips, groups, weights, params)?;
    let blocks = block_order(groups.len());
    let tiles: Vec<f64> = blocks
        .iter()
        .map(|&(g, h)| block_region(&sizes, (g, h)).tiles(params.block) as f64)
        .collect();
    let total_tiles = tiles.iter().sum::<f64>().max(1.0);
    let mut tiles_before = 0.0;
    let (mut found, mut stats) = (Vec::new(), Vec::with_capacity(blocks.len()));
    for (index, &(g, h)) in blocks.iter().enumerate() {
        control.check()?;
        let (share, before, count) = (tiles[index], tiles_before, blocks.len() as f64);
        let scoped = block_progress(control, index, count, before, share, total_tiles);
        let threshold = block_threshold(thresholds, g, h);
        let clock = Instant::now();
        let pass = if ruled_out(&spans, &sizes, (g, h), threshold) {
            Pass::ruled_out(&sizes, (g, h))
        } else {
            whole_block(clips, groups, &sizes, (g, h), threshold, weights, params, &scoped)?
        };
        stats.push(pass.stats((g, h), (sizes[g], sizes[h]), threshold));
        tracing::debug!(
            rows = %groups.names[g],
            cols = %groups.names[h],
            threshold,
            candidates = pass.found.len(),
            capped = pass.capped,
            seconds = clock.elapsed().as_secs_f64(),
            "block of the pair matrix"
        );
        found.extend(pass.found);
        tiles_before += share;
    }
    Ok((found, stats))
}

/// The spans ([`Span`]) of each group's windows, a tile's side
/// ([`BuildParams::block`]) at a time, so that the test is about as tight
/// as the pass's own tile by tile. They are taken from one window set of
/// every group's clips, so that all windows' height norms are about the
/// same centre: the bound compares norms of two windows, and holds only
/// when both are centred alike (their ground norms are each about its own
/// centroid, which no set changes). That set is the class's frames once
/// more, `O(N·J)`, and is gone before the first block runs. Empty, ruling
/// nothing out, with the index off and for a class of one group (no block
/// between two).
///
/// # Errors
/// Invalid window data ([`Windows::new`]).
pub(super) fn group_spans(
    clips: &[GraphClip],
    groups: &Groups,
    weights: &[f64],
    params: &BuildParams,
) -> Result<Vec<Vec<Span>>, DistanceError> {
    if !params.index || groups.len() < 2 {
        return Ok(Vec::new());
    }
    let (window, chunk) = (params.window, params.block.max(1));
    let stack = Stack::of(clips, (0..groups.len()).flat_map(|g| groups.members(g)));
    let windows = Windows::new(&stack.positions, weights.len(), weights, window, &stack.ranges)?;
    let mut first = 0;
    let spans = group_windows(clips, groups, window)
        .into_iter()
        .map(|size| {
            let group = first..first + size;
            first += size;
            group.step_by(chunk).map(|k| windows.span_of(k..(k + chunk).min(first))).collect()
        })
        .collect();
    Ok(spans)
}

/// Whether block `(g, h)`, of two groups, can have no candidate under
/// `threshold`: the bound rules out every pair of its windows, a chunk of
/// each group against a chunk of the other at a time.
pub(super) fn ruled_out(
    spans: &[Vec<Span>],
    sizes: &[usize],
    (g, h): (usize, usize),
    threshold: f64,
) -> bool {
    g != h
        && sizes[g] > 0
        && sizes[h] > 0
        && spans.get(g).zip(spans.get(h)).is_some_and(|(rows, cols)| {
            rows.iter().all(|a| cols.iter().all(|b| !a.may_reach(b, threshold)))
        })
}

/// The part of the block's window set (`g`'s clips, then `h`'s) its pass
/// covers: a triangle within one group, the rectangle between two.
fn block_region(sizes: &[usize], (g, h): (usize, usize)) -> Region {
    if g == h {
        Region::triangle(0..sizes[g])
    } else {
        Region::rectangle(0..sizes[g], sizes[g]..sizes[g] + sizes[h])
    }
}

/// Block `(g, h)` as a full build runs it: one pass over its window set
/// (`sizes` are each group's windows).
///
/// # Errors
/// As [`pass`].
#[allow(clippy::too_many_arguments)]
pub(super) fn whole_block(
    clips: &[GraphClip],
    groups: &Groups,
    sizes: &[usize],
    (g, h): (usize, usize),
    threshold: f64,
    weights: &[f64],
    params: &BuildParams,
    control: &Control,
) -> Result<Pass, DistanceError> {
    let second = (g != h).then(|| groups.members(h)).into_iter().flatten();
    let members: Vec<usize> = groups.members(g).chain(second).collect();
    let region = block_region(sizes, (g, h));
    pass(clips, &members, &[region], threshold, weights, params, control, |_, _| false)
}

/// A control that reports block `index` of `count`'s progress as a share
/// of all blocks': distances by tiles (`before` of `total` done, the block
/// has `share`), the re-check by blocks.
pub(super) fn block_progress(
    control: &Control,
    index: usize,
    count: f64,
    before: f64,
    share: f64,
    total: f64,
) -> Control {
    let parent = control.clone();
    control.clone().with_progress(move |p| match p.phase {
        Phase::Distances => parent.report(Phase::Distances, (before + p.fraction * share) / total),
        Phase::Refine => parent.report(Phase::Refine, (index as f64 + p.fraction) / count),
        phase => parent.report(phase, p.fraction),
    })
}

/// What one distance pass over some regions of a window set found.
pub(super) struct Pass {
    /// In region order, each region's sorted by window pair.
    pub found: Vec<Located>,
    /// Allowed pairs of the regions, and those a bound ruled out.
    pub pairs: u64,
    pub skipped: u64,
    pub screened: usize,
    pub capped: bool,
    pub pass_s: f64,
    pub refine_s: f64,
}

impl Pass {
    /// What the pass over block `(g, h)`, of two groups, finds when the
    /// bound rules out all its pairs ([`ruled_out`]): nothing, every pair
    /// skipped, as the pass would have counted them.
    pub fn ruled_out(sizes: &[usize], (g, h): (usize, usize)) -> Pass {
        let pairs = sizes[g] as u64 * sizes[h] as u64;
        Pass {
            found: Vec::new(),
            pairs,
            skipped: pairs,
            screened: 0,
            capped: false,
            pass_s: 0.0,
            refine_s: 0.0,
        }
    }

    /// Pairs whose distance the pass computed.
    pub fn computed(&self) -> u64 {
        self.pairs - self.skipped
    }

    pub fn stats(
        &self,
        groups: (usize, usize),
        windows: (usize, usize),
        threshold: f64,
    ) -> BlockStats {
        BlockStats {
            groups,
            windows,
            threshold,
            pairs: self.pairs,
            pairs_skipped: self.skipped,
            screened: self.screened,
            candidates: self.found.len(),
            capped: self.capped,
            pass_s: self.pass_s,
            refine_s: self.refine_s,
        }
    }
}

/// The candidates under `threshold` in `regions` of the window set of the
/// clips `members` (indices into `clips`) stacked in that order, each as
/// `(clip, frame)` of `clips`. A candidate found as `(p, q)` for which
/// `flip(p, q)` holds is turned round (`q` moved onto `p`'s inverse: its
/// alignment recomputed as the pair `(q, p)`), so that a caller whose
/// stack is in another order can still give each pair the orientation a
/// full build's would.
///
/// # Errors
/// Invalid window data, parameters, or [`DistanceError::Interrupted`].
#[allow(clippy::too_many_arguments)]
pub(super) fn pass(
    clips: &[GraphClip],
    members: &[usize],
    regions: &[Region],
    threshold: f64,
    weights: &[f64],
    params: &BuildParams,
    control: &Control,
    flip: impl Fn((usize, usize), (usize, usize)) -> bool,
) -> Result<Pass, DistanceError> {
    let stack = Stack::of(clips, members.iter().copied());
    let windows =
        Windows::new(&stack.positions, weights.len(), weights, params.window, &stack.ranges)?;
    let starts = windows.starts();
    let mut out = Pass {
        found: Vec::new(),
        pairs: 0,
        skipped: 0,
        screened: 0,
        capped: false,
        pass_s: 0.0,
        refine_s: 0.0,
    };
    for region in regions {
        let candidates = windows.candidates_in(
            region,
            &CandidateParams {
                threshold: Threshold::Absolute(threshold),
                block: params.block,
                max_candidates: params.max_candidates,
                index: params.index,
            },
            control,
        )?;
        out.found.extend(candidates.pairs.iter().map(|c| {
            let (p, q) = (stack.locate(starts[c.a]), stack.locate(starts[c.b]));
            if flip(p, q) {
                Located { from: q, to: p, alignment: windows.pair(c.b, c.a) }
            } else {
                Located { from: p, to: q, alignment: c.alignment }
            }
        }));
        out.pairs += candidates.pairs_evaluated;
        out.skipped += candidates.pairs_skipped;
        out.screened += candidates.screened;
        out.capped |= candidates.capped;
        out.pass_s += candidates.seconds.prepare + candidates.seconds.pass;
        out.refine_s += candidates.seconds.refine;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use glam::DVec3;

    use super::*;
    use crate::graph::GroundPose;
    use crate::mocap::fk::{Poses, Trajectory};

    /// A three-joint figure of `frames` frames at 30 Hz, walking along x
    /// at `speed` m/s with a bob of the gait, or standing (`speed` 0) and
    /// swaying by millimetres.
    fn clip(behavior: usize, speed: f64, phase: f64, frames: usize) -> GraphClip {
        let positions = (0..frames)
            .flat_map(|f| {
                let t = f as f64 / 30.0;
                let swing = (std::f64::consts::TAU * 2.0 * t + phase).sin();
                let bob = if speed > 0.0 { 0.05 * swing } else { 0.002 * swing };
                let x = speed * t + phase;
                [
                    DVec3::new(x + 2.0 * bob, 0.1 + bob, phase),
                    DVec3::new(x, 0.9 + bob, phase),
                    DVec3::new(x + bob, 1.6 + bob, phase + 0.1),
                ]
            })
            .collect();
        let poses = Poses {
            joint_names: ["foot", "hip", "head"].map(String::from).to_vec(),
            parents: vec![None; 3],
            fps: 30.0,
            positions,
            // Only its length counts here: the pass reads the joints.
            trajectory: Trajectory { poses: vec![GroundPose::default(); frames], pelvis: 1 },
        };
        let name = format!("{behavior}/{phase}");
        GraphClip { name, poses, labels: vec![1 << behavior; frames], warnings: Vec::new() }
    }

    /// The bound's promise, checked by running every block it rules out:
    /// no pair of it is a candidate, at thresholds from far below the
    /// walks' distances to far above.
    #[test]
    fn a_block_the_bound_rules_out_has_no_candidate() {
        let clips: Vec<GraphClip> = (0..3)
            .flat_map(|k| {
                let phase = f64::from(k) * 0.7;
                [clip(0, 0.0, phase, 60), clip(1, 1.2, phase, 60), clip(2, 1.4, phase, 60)]
            })
            .collect();
        let behaviors = ["stand", "walk", "stride"].map(String::from).to_vec();
        let groups = Groups::of(&clips, &behaviors);
        assert_eq!(groups.len(), 3);
        let params = BuildParams::default();
        let weights = [1.0; 3];
        let sizes = group_windows(&clips, &groups, params.window);
        let chunks = BuildParams { block: 16, ..BuildParams::default() };
        let spans = group_spans(&clips, &groups, &weights, &chunks).expect("spans");
        let (mut ruled, mut joined) = (0, 0);
        for threshold in [1e-4, 1e-2, 0.1, 1.0, 100.0] {
            for (g, h) in block_order(groups.len()).into_iter().filter(|(g, h)| g != h) {
                let run = whole_block(
                    &clips,
                    &groups,
                    &sizes,
                    (g, h),
                    threshold,
                    &weights,
                    &params,
                    &Control::new(),
                )
                .expect("pass");
                if ruled_out(&spans, &sizes, (g, h), threshold) {
                    ruled += 1;
                    assert!(run.found.is_empty(), "block {g}×{h} ruled out at {threshold}");
                    let none = Pass::ruled_out(&sizes, (g, h));
                    assert_eq!((none.pairs, none.skipped), (run.pairs, run.pairs));
                } else if !run.found.is_empty() {
                    joined += 1;
                }
            }
        }
        // The test bites: some blocks are ruled out, and some that are not
        // have candidates.
        assert!(ruled > 0 && joined > 0, "{ruled} ruled out, {joined} with candidates");
    }
}
