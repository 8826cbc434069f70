//! Incremental builds (issue 23): a class that gains a few clips computes
//! only the distances between the new windows and all windows, and a class
//! that loses clips computes none, and either way makes the graph a full
//! build would make, byte for byte.
//!
//! # Why it can
//! A pair of windows is a candidate transition when its distance is under
//! its block's threshold and no lower than its eight neighbours', which
//! are windows of the same two clips ([`super::distance`]). The exact
//! distance of a pair depends on its two windows only, not on the other
//! clips of the window set, so whether a pair is a candidate depends on
//! its two clips and its block's threshold only. A block's candidates
//! after a change are then the stored ones whose clips stay, plus the
//! candidates among the pairs that touch a new window; the stored ones
//! keep their distance and alignment bits, the new ones are found by the
//! same pass a full build runs (the rectangle old × new and the triangle
//! new × new of each block) and turned to the orientation a full build
//! gives them. Each block's list is then sorted as a full build sorts it.
//!
//! # When it cannot: the cap
//! A full build keeps at most [`BuildParams::max_candidates`] per block,
//! chosen by the f32 screen's values, which do depend on the window set.
//! A block the cap cut is therefore recomputed whole (as a full build
//! runs it) whenever its clips change, and so is a block whose screened
//! pairs, old plus new, could come near the cap (over half of it: the f32
//! screens of two window sets differ only in the last bits of values near
//! the threshold, far less than that margin). Removing clips from a capped
//! block is the one case where removing computes distances.
//!
//! # Cost
//! An added block costs its new × all pairs through the same index a full
//! pass uses, plus `O(N·WS·J)` to prepare the block's windows; a removal
//! or an untouched block costs nothing but the filter, and neither does a
//! block between two groups that the distance bound rules out whole
//! ([`super::blocks`]). A block the cap cut costs its whole pass again.
//! Measured (`MOCAP_BENCH=incremental cargo bench --bench mocap`, on a
//! shared two-core machine, so the seconds are loose): five minutes added to the studio hour computed 5.5·10⁸ pairs
//! where the full build of the 65 minutes computed 1.8·10⁹ (99 s against
//! 193 s there); 4 of the 55 blocks, those the cap had cut, were recomputed
//! whole, the other 51 ran on their new × all pairs only.
//!
//! # Thresholds: reused until a full build
//! A group's percentile threshold comes from a sample of the group's own
//! window pairs, so it moves whenever the group gains or loses clips.
//! The rule: **a group the stored build knew keeps its stored threshold**
//! (the build reports [`Increment::thresholds_reused`] when some group's
//! clips changed under it); a group new to the class gets its percentile
//! from its own windows, as a full build would; an absolute threshold
//! never moves; a full build (`--full`) samples every group afresh. Why:
//! rebuilding the blocks a moved threshold touches costs all × all of
//! those groups, the very cost this avoids, for a threshold that moves by
//! the sample's noise (about ±0.1 percentage points); and it keeps "equal
//! digests" a true, testable statement: an incremental build's graph is
//! the full build's with the same thresholds pinned
//! ([`BuildParams::thresholds`] set to [`BuildCache::thresholds`]).
//!
//! # What is stored
//! [`BuildCache`], beside the built graph: the settings the candidates
//! depend on, each clip's name, group and a digest of its prepared poses
//! (how a later build knows a clip is the same one), each group's
//! threshold, and each block's candidates with their alignments, screened
//! count and whether the cap cut it. It is `O(candidates)`, never of the
//! pairs. Per-window features are not stored: they are `O(N·WS·J)` to
//! recompute from the clips (a small share of the pass) and would take
//! more room than the candidates. The bytes are versioned
//! ([`CACHE_VERSION`]); a cache of another version, of other settings, or
//! none at all (a class built before this) means one full build, which
//! stores a cache.

use std::collections::HashMap;
use std::time::Instant;

use super::blocks::{
    BlockStats, Located, Pass, block_order, block_progress, group_spans, group_windows, pass,
    ruled_out, whole_block, windows_of,
};
use super::build::{BuildError, BuildParams, BuildReport, GraphClip, Kept, ValidBuildParams};
use super::distance::{Alignment, Region, Threshold};
use super::groups::Groups;
use super::model::MotionGraph;
use super::threshold::block_threshold;
use crate::control::Control;
use crate::digest::Digest;

/// The version of [`BuildCache`]'s bytes this build writes and reads.
pub const CACHE_VERSION: u32 = 1;

const MAGIC: &[u8; 8] = b"MCCACHE\0";

/// What a build keeps so that the next build of its class computes only
/// new pairs (see the module docs).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BuildCache {
    settings: Settings,
    clips: Vec<CachedClip>,
    /// Each group's threshold, m², by group name.
    thresholds: Vec<(String, f64)>,
    blocks: Vec<CachedBlock>,
}

/// The build settings a candidate depends on besides its clips.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct Settings {
    fps: f64,
    window: u64,
    /// `(true, p)` for a percentile, `(false, m²)` for an absolute one.
    percentile: (bool, f64),
    max_candidates: u64,
    mirror: bool,
    joints: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct CachedClip {
    name: String,
    /// Of the prepared poses ([`poses_digest`]).
    poses: Digest,
    group: String,
    windows: u64,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct CachedBlock {
    /// Group names, in the build's block order `(g, h)`, `g ≤ h`.
    groups: (String, String),
    /// Pairs the f32 screen passed, at most (a bound once the block has
    /// been changed incrementally).
    screened: u64,
    capped: bool,
    pairs: Vec<CachedPair>,
}

/// A candidate: `(clip, window)` into the cache's clips, both ways.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
struct CachedPair {
    from: (u32, u32),
    to: (u32, u32),
    distance: f64,
    theta: f64,
    translation: (f64, f64),
}

/// Why bytes are not a build cache.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CacheError {
    #[error("not a motioncost build cache (bad magic)")]
    BadMagic,
    #[error("build cache version {0} is not supported (this build reads {CACHE_VERSION})")]
    Version(u32),
    #[error("corrupt build cache: {0}")]
    Corrupt(String),
}

impl BuildCache {
    /// The cache's bytes: magic, version, postcard body.
    #[must_use]
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = MAGIC.to_vec();
        out.extend_from_slice(&CACHE_VERSION.to_le_bytes());
        // Plain structs of numbers, strings and vecs: cannot fail.
        out.extend(postcard::to_allocvec(self).unwrap_or_default());
        out
    }

    /// Reads a cache and checks that every pair names a window of a
    /// stored clip.
    ///
    /// # Errors
    /// [`CacheError::Version`] for another version (the class then builds
    /// fully once), else bad or inconsistent bytes.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, CacheError> {
        let rest = bytes.strip_prefix(MAGIC.as_slice()).ok_or(CacheError::BadMagic)?;
        let (version, body) = rest.split_at_checked(4).ok_or(CacheError::BadMagic)?;
        let version = u32::from_le_bytes(version.try_into().map_err(|_| CacheError::BadMagic)?);
        if version != CACHE_VERSION {
            return Err(CacheError::Version(version));
        }
        let cache: BuildCache =
            postcard::from_bytes(body).map_err(|e| CacheError::Corrupt(e.to_string()))?;
        let inside = |(clip, window): (u32, u32)| {
            cache.clips.get(clip as usize).is_some_and(|c| u64::from(window) < c.windows)
        };
        for block in &cache.blocks {
            if let Some(p) = block.pairs.iter().find(|p| !(inside(p.from) && inside(p.to))) {
                return Err(CacheError::Corrupt(format!(
                    "pair {:?} → {:?} names no window",
                    p.from, p.to
                )));
            }
        }
        Ok(cache)
    }

    /// The threshold of each group, m², by group name: what a full build
    /// pins ([`BuildParams::thresholds`]) to make this build's graph.
    #[must_use]
    pub fn thresholds(&self) -> &[(String, f64)] {
        &self.thresholds
    }

    /// Candidates stored, over all blocks.
    #[must_use]
    pub fn candidates(&self) -> usize {
        self.blocks.iter().map(|b| b.pairs.len()).sum()
    }
}

/// How a build went about it, beside its [`BuildReport`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Increment {
    /// Whether the stored candidates were used (else a full build ran).
    pub incremental: bool,
    /// Why a full build ran although a cache was given (`None` when none
    /// was, or when the build was incremental).
    pub full_reason: Option<String>,
    /// Windows of clips the stored build did not have, and of stored clips
    /// that are gone.
    pub windows_added: u64,
    pub windows_removed: u64,
    /// Window pairs whose distance the passes computed (a full build's
    /// too), against `N²/2` of the class.
    pub pairs_computed: u64,
    /// Blocks recomputed whole (the cap, see the module docs), reused as
    /// stored (or ruled out whole by the distance bound, with nothing to
    /// compute either way), and run on their new pairs only.
    pub blocks_recomputed: usize,
    pub blocks_reused: usize,
    pub blocks_incremental: usize,
    /// Whether a group kept its stored threshold although its clips
    /// changed (the threshold a full build would sample has moved).
    pub thresholds_reused: bool,
}

/// A build's graph, report and what the next build can start from.
#[derive(Debug, Clone)]
pub struct Built {
    pub graph: MotionGraph,
    pub report: BuildReport,
    pub cache: BuildCache,
    pub increment: Increment,
}

/// The digest of a prepared clip's poses: its joints and every position's
/// bits, which is what its windows' distances are made of.
#[must_use]
pub fn poses_digest(clip: &GraphClip) -> Digest {
    use sha2::Digest as _;
    let mut hasher = sha2::Sha256::new();
    for name in &clip.poses.joint_names {
        hasher.update((name.len() as u64).to_le_bytes());
        hasher.update(name.as_bytes());
    }
    hasher.update((clip.poses.positions.len() as u64).to_le_bytes());
    for p in &clip.poses.positions {
        for v in [p.x, p.y, p.z] {
            hasher.update(v.to_le_bytes());
        }
    }
    Digest(hasher.finalize().into())
}

/// Builds `clips` like [`super::build::build`], starting from `cache`
/// when it is given and fits (same settings, see the module docs), and
/// returns the cache for the next build as well.
///
/// # Errors
/// As [`super::build::build`].
#[tracing::instrument(skip_all, fields(class = %params.class, clips = clips.len()))]
pub fn build_cached(
    clips: &[GraphClip],
    behaviors: Vec<String>,
    params: &ValidBuildParams,
    cache: Option<&BuildCache>,
    control: &Control,
) -> Result<Built, BuildError> {
    let settings = settings_of(clips, params);
    let digests: Vec<Digest> = clips.iter().map(poses_digest).collect();
    let plan = cache.map(|c| Plan::of(c, clips, &behaviors, &digests, &settings, params));
    let mut increment = Increment::default();
    let (graph, report, kept, screened) = match plan {
        Some(Ok(plan)) => {
            let mut out = None;
            let (graph, report, kept) = super::build::build_with(
                clips,
                behaviors,
                params,
                &plan.cache.thresholds,
                true,
                control,
                |clips, groups, thresholds, weights, params, control| {
                    let run =
                        plan.candidates(clips, groups, thresholds, weights, params, control)?;
                    out = Some((run.screened, run.increment));
                    Ok((run.candidates, run.blocks))
                },
            )?;
            let (screened, run) = out.unwrap_or_default();
            increment = run;
            increment.incremental = true;
            increment.windows_added = plan.windows_added;
            increment.windows_removed = plan.windows_removed;
            increment.thresholds_reused = plan.thresholds_moved;
            (graph, report, kept, screened)
        }
        plan => {
            increment.full_reason = match plan {
                Some(Err(reason)) => Some(reason),
                _ => None,
            };
            let (graph, report, kept) = super::build::build_with(
                clips,
                behaviors,
                params,
                &[],
                true,
                control,
                super::build::full_pass,
            )?;
            increment.pairs_computed =
                report.blocks.iter().map(|b| b.pairs - b.pairs_skipped).sum();
            increment.blocks_recomputed = report.blocks.len();
            increment.windows_added = report.windows as u64;
            let screened = report.blocks.iter().map(|b| b.screened as u64).collect();
            (graph, report, kept, screened)
        }
    };
    // Asked for above, so always there.
    let Some(kept) = kept else {
        return Err(BuildError::NoClips);
    };
    let cache = cache_of(clips, &digests, settings, kept, &report.blocks, &screened, params);
    Ok(Built { graph, report, cache, increment })
}

fn settings_of(clips: &[GraphClip], params: &BuildParams) -> Settings {
    Settings {
        fps: params.fps,
        window: params.window as u64,
        percentile: match params.threshold {
            Threshold::Percentile(p) => (true, p),
            Threshold::Absolute(t) => (false, t),
        },
        max_candidates: params.max_candidates as u64,
        mirror: params.mirror,
        joints: clips.first().map(|c| c.poses.joint_names.clone()).unwrap_or_default(),
    }
}

/// The cache of a finished build: its clips, thresholds and every block's
/// candidates, split by the blocks' candidate counts.
fn cache_of(
    clips: &[GraphClip],
    digests: &[Digest],
    settings: Settings,
    kept: Kept,
    blocks: &[BlockStats],
    screened: &[u64],
    params: &BuildParams,
) -> BuildCache {
    let Kept { groups, thresholds, candidates } = kept;
    let cached_clips = clips
        .iter()
        .zip(digests)
        .enumerate()
        .map(|(c, (clip, &poses))| CachedClip {
            name: clip.name.clone(),
            poses,
            group: groups.names[groups.of_clip[c]].clone(),
            windows: windows_of(clip.poses.frame_count(), params.window) as u64,
        })
        .collect();
    let mut rest = candidates.as_slice();
    let cached_blocks = blocks
        .iter()
        .zip(screened)
        .map(|(b, &screened)| {
            let (mine, others) = rest.split_at(b.candidates.min(rest.len()));
            rest = others;
            CachedBlock {
                groups: (groups.names[b.groups.0].clone(), groups.names[b.groups.1].clone()),
                screened,
                capped: b.capped,
                pairs: mine.iter().map(cached).collect(),
            }
        })
        .collect();
    let thresholds = groups.names.iter().cloned().zip(thresholds).collect();
    BuildCache { settings, clips: cached_clips, thresholds, blocks: cached_blocks }
}

fn cached(l: &Located) -> CachedPair {
    // Clip and window numbers fit u32: the window set checked the clips.
    let at = |(c, f): (usize, usize)| (c as u32, f as u32);
    CachedPair {
        from: at(l.from),
        to: at(l.to),
        distance: l.alignment.distance,
        theta: l.alignment.theta,
        translation: l.alignment.translation,
    }
}

/// How a cache maps onto a new set of clips.
struct Plan<'a> {
    cache: &'a BuildCache,
    /// The new index of each cached clip that stays.
    new_of_old: Vec<Option<usize>>,
    /// Whether each new clip is one the cache has.
    old: Vec<bool>,
    windows_added: u64,
    windows_removed: u64,
    /// Whether some stored group gained or lost clips.
    thresholds_moved: bool,
}

/// What the incremental distance stage did.
struct Run {
    candidates: Vec<Located>,
    blocks: Vec<BlockStats>,
    /// Per block, a bound on the pairs its screens passed.
    screened: Vec<u64>,
    increment: Increment,
}

impl<'a> Plan<'a> {
    /// Matches the cache's clips to `clips` (by name, group and poses);
    /// the reason for a full build when the cache cannot serve.
    fn of(
        cache: &'a BuildCache,
        clips: &[GraphClip],
        behaviors: &[String],
        digests: &[Digest],
        settings: &Settings,
        params: &BuildParams,
    ) -> Result<Plan<'a>, String> {
        if cache.settings != *settings {
            return Err("the build settings changed".into());
        }
        if !params.thresholds.is_empty() {
            return Err("thresholds are pinned".into());
        }
        let groups = Groups::of(clips, behaviors);
        let unique = |names: &mut Vec<&String>| {
            names.sort();
            names.windows(2).all(|w| w[0] != w[1])
        };
        if !unique(&mut groups.names.iter().collect()) {
            return Err("two groups share a name".into());
        }
        let mut by_key: HashMap<(&str, &Digest, &str), Vec<usize>> = HashMap::new();
        for (k, c) in cache.clips.iter().enumerate() {
            by_key.entry((&c.name, &c.poses, &c.group)).or_default().push(k);
        }
        // Each key's stored clips in order, taken in order: clips that are
        // equal in every respect map first to first.
        by_key.values_mut().for_each(|v| v.reverse());
        let mut new_of_old = vec![None; cache.clips.len()];
        let mut old = vec![false; clips.len()];
        for (c, clip) in clips.iter().enumerate() {
            let group = &groups.names[groups.of_clip[c]];
            let Some(k) = by_key.get_mut(&(&clip.name, &digests[c], group)).and_then(Vec::pop)
            else {
                continue;
            };
            // Equal poses have equal windows; a cache that says otherwise
            // is not this clip's.
            if cache.clips[k].windows != windows_of(clip.poses.frame_count(), params.window) as u64
            {
                return Err(format!("the stored clip {:?} does not match its poses", clip.name));
            }
            new_of_old[k] = Some(c);
            old[c] = true;
        }
        let kept: Vec<usize> = new_of_old.iter().flatten().copied().collect();
        if kept.windows(2).any(|w| w[0] > w[1]) {
            // The stored pairs' orientation follows the clip order.
            return Err("the stored clips changed order".into());
        }
        if kept.is_empty() {
            return Err("no stored clip is left".into());
        }
        let windows = |c: &GraphClip| windows_of(c.poses.frame_count(), params.window) as u64;
        let windows_added =
            clips.iter().zip(&old).filter(|(_, o)| !**o).map(|(c, _)| windows(c)).sum();
        let windows_removed = cache
            .clips
            .iter()
            .zip(&new_of_old)
            .filter(|(_, n)| n.is_none())
            .map(|(c, _)| c.windows)
            .sum();
        let changed = |name: &String| {
            let added = clips
                .iter()
                .enumerate()
                .any(|(c, _)| !old[c] && groups.names[groups.of_clip[c]] == *name);
            let removed =
                cache.clips.iter().zip(&new_of_old).any(|(c, n)| n.is_none() && c.group == *name);
            added || removed
        };
        let thresholds_moved =
            settings.percentile.0 && cache.thresholds.iter().any(|(name, _)| changed(name));
        Ok(Plan { cache, new_of_old, old, windows_added, windows_removed, thresholds_moved })
    }

    /// Every block's candidates: reused, filtered, extended by the new
    /// pairs or recomputed whole (see the module docs).
    fn candidates(
        &self,
        clips: &[GraphClip],
        groups: &Groups,
        thresholds: &[f64],
        weights: &[f64],
        params: &BuildParams,
        control: &Control,
    ) -> Result<Run, BuildError> {
        let sizes = group_windows(clips, groups, params.window);
        // Only a block that gains windows can be spared a pass by them.
        let spans = if self.windows_added > 0 {
            group_spans(clips, groups, weights, params)?
        } else {
            Vec::new()
        };
        let order = block_order(groups.len());
        let mut run = Run {
            candidates: Vec::new(),
            blocks: Vec::with_capacity(order.len()),
            screened: Vec::with_capacity(order.len()),
            increment: Increment::default(),
        };
        let group_of = |c: usize| groups.of_clip[c];
        for (index, &(g, h)) in order.iter().enumerate() {
            control.check()?;
            let scoped = block_progress(
                control,
                index,
                order.len() as f64,
                index as f64,
                1.0,
                order.len() as f64,
            );
            let names = (groups.names[g].clone(), groups.names[h].clone());
            let threshold = block_threshold(thresholds, g, h);
            let in_block = |c: usize| group_of(c) == g || group_of(c) == h;
            // A block the stored build numbered the other way round: its
            // pairs point from h to g, and are turned round below.
            let reversed =
                |b: &&CachedBlock| g != h && b.groups == (names.1.clone(), names.0.clone());
            let stored = self.cache.blocks.iter().find(|b| b.groups == names || reversed(b));
            let turn = stored.is_some_and(|b| reversed(&b));
            let added: Vec<usize> =
                (0..clips.len()).filter(|&c| in_block(c) && !self.old[c]).collect();
            let removed = self
                .cache
                .clips
                .iter()
                .zip(&self.new_of_old)
                .any(|(c, n)| n.is_none() && (c.group == names.0 || c.group == names.1));
            let clock = Instant::now();
            // The stored pairs whose clips stay, in the new numbering.
            let kept = |b: &CachedBlock| -> Result<Vec<Located>, BuildError> {
                let kept: Vec<Located> = b.pairs.iter().filter_map(|p| self.located(p)).collect();
                if !turn {
                    return Ok(kept);
                }
                let mut turned = realign(clips, groups, (g, h), params.window, weights, kept)?;
                turned.sort_unstable_by_key(|l| (l.from, l.to));
                Ok(turned)
            };
            let flip = |p: (usize, usize), q: (usize, usize)| {
                if g == h { p > q } else { group_of(p.0) != g }
            };
            let whole = |run: &mut Run| {
                let block = (g, h);
                Self::whole(clips, groups, &sizes, block, threshold, weights, params, &scoped, run)
            };
            let (found, stats, screened) = match stored {
                Some(b) if added.is_empty() && !(removed && b.capped) => {
                    run.increment.blocks_reused += 1;
                    let found = kept(b)?;
                    let stats = BlockStats {
                        groups: (g, h),
                        windows: (sizes[g], sizes[h]),
                        threshold,
                        pairs: 0,
                        pairs_skipped: 0,
                        screened: 0,
                        candidates: found.len(),
                        capped: b.capped,
                        pass_s: 0.0,
                        refine_s: 0.0,
                    };
                    (found, stats, b.screened)
                }
                // No pair of the block is under its threshold, stored or
                // new: nothing to compute, nothing to keep.
                _ if ruled_out(&spans, &sizes, (g, h), threshold) => {
                    run.increment.blocks_reused += 1;
                    let none = Pass::ruled_out(&sizes, (g, h));
                    (Vec::new(), none.stats((g, h), (sizes[g], sizes[h]), threshold), 0)
                }
                // A block whose stored pairs alone are over half the cap
                // is recomputed whole whatever its new pairs hold (the
                // rule below), so they are not computed first.
                Some(b) if !b.capped && b.screened <= params.max_candidates as u64 / 2 => {
                    let stack = self.incremental_stack(clips, groups, (g, h), params.window);
                    let new = pass(
                        clips,
                        &stack.members,
                        &stack.regions,
                        threshold,
                        weights,
                        params,
                        &scoped,
                        flip,
                    )?;
                    let screened = b.screened + new.screened as u64;
                    if new.capped || screened > params.max_candidates as u64 / 2 {
                        run.increment.pairs_computed += new.computed();
                        whole(&mut run)?
                    } else {
                        run.increment.blocks_incremental += 1;
                        run.increment.pairs_computed += new.computed();
                        let mut found = kept(b)?;
                        found.extend(new.found.iter().copied());
                        found.sort_unstable_by_key(|l| (l.from, l.to));
                        let mut stats = new.stats((g, h), (sizes[g], sizes[h]), threshold);
                        stats.candidates = found.len();
                        (found, stats, screened)
                    }
                }
                _ => whole(&mut run)?,
            };
            if stats.candidates > params.max_candidates {
                // Cannot be: a block over the cap is recomputed whole.
                return Err(BuildError::Distance(super::distance::DistanceError::Params(
                    "incremental block over the candidate cap".into(),
                )));
            }
            tracing::debug!(
                rows = %names.0,
                cols = %names.1,
                candidates = found.len(),
                pairs = stats.pairs - stats.pairs_skipped,
                seconds = clock.elapsed().as_secs_f64(),
                "incremental block"
            );
            run.candidates.extend(found);
            run.blocks.push(stats);
            run.screened.push(screened);
        }
        Ok(run)
    }

    /// Block `(g, h)` as a full build runs it, counted in `run`.
    #[allow(clippy::too_many_arguments)]
    fn whole(
        clips: &[GraphClip],
        groups: &Groups,
        sizes: &[usize],
        (g, h): (usize, usize),
        threshold: f64,
        weights: &[f64],
        params: &BuildParams,
        control: &Control,
        run: &mut Run,
    ) -> Result<(Vec<Located>, BlockStats, u64), BuildError> {
        let whole = whole_block(clips, groups, sizes, (g, h), threshold, weights, params, control)?;
        run.increment.blocks_recomputed += 1;
        run.increment.pairs_computed += whole.computed();
        let stats = whole.stats((g, h), (sizes[g], sizes[h]), threshold);
        let screened = whole.screened as u64;
        Ok((whole.found, stats, screened))
    }

    /// The window set and regions that cover exactly the pairs of block
    /// `(g, h)` that touch a new window: `old_g, new_g` (old × new, then
    /// new × new) within a group; `old_g, new_g, new_h, old_h` (old_g ×
    /// new_h, then new_g × all of h) between two.
    fn incremental_stack(
        &self,
        clips: &[GraphClip],
        groups: &Groups,
        (g, h): (usize, usize),
        window: usize,
    ) -> IncrementalStack {
        let part = |group: usize, old: bool| -> Vec<usize> {
            groups.members(group).filter(|&c| self.old[c] == old).collect()
        };
        let size = |members: &[usize]| -> usize {
            members.iter().map(|&c| windows_of(clips[c].poses.frame_count(), window)).sum()
        };
        let (old_g, new_g) = (part(g, true), part(g, false));
        let (o, n) = (size(&old_g), size(&new_g));
        let mut regions = Vec::new();
        let members = if g == h {
            regions.push(Region::rectangle(0..o, o..o + n));
            regions.push(Region::triangle(o..o + n));
            [old_g, new_g].concat()
        } else {
            let (new_h, old_h) = (part(h, false), part(h, true));
            let (nh, oh) = (size(&new_h), size(&old_h));
            regions.push(Region::rectangle(0..o, o + n..o + n + nh));
            regions.push(Region::rectangle(o..o + n, o + n..o + n + nh + oh));
            [old_g, new_g, new_h, old_h].concat()
        };
        regions.retain(|r| !r.rows.is_empty() && !r.cols.is_empty());
        IncrementalStack { members, regions }
    }

    /// A stored pair in the new clip numbering, if both its clips stay.
    fn located(&self, p: &CachedPair) -> Option<Located> {
        let at = |(c, f): (u32, u32)| Some((self.new_of_old[c as usize]?, f as usize));
        Some(Located {
            from: at(p.from)?,
            to: at(p.to)?,
            alignment: Alignment {
                distance: p.distance,
                theta: p.theta,
                translation: p.translation,
            },
        })
    }
}

/// Stored pairs of block `(g, h)` that point from `h` to `g` (the stored
/// build numbered the groups the other way), turned round as a full build
/// orients them: each alignment recomputed as the pair `(to, from)` over
/// the block's window set, which gives the bits a full build's pass does.
///
/// # Complexity
/// `O(N·WS·J)` for the block's windows, `O(WS·J)` per pair.
fn realign(
    clips: &[GraphClip],
    groups: &Groups,
    (g, h): (usize, usize),
    window: usize,
    weights: &[f64],
    pairs: Vec<Located>,
) -> Result<Vec<Located>, BuildError> {
    let members: Vec<usize> = groups.members(g).chain(groups.members(h)).collect();
    let stack = super::groups::Stack::of(clips, members.iter().copied());
    let windows = super::distance::Windows::new(
        &stack.positions,
        weights.len(),
        weights,
        window,
        &stack.ranges,
    )?;
    // The first window of each clip in the set.
    let mut first = vec![0; clips.len()];
    let mut next = 0;
    for &c in &members {
        first[c] = next;
        next += windows_of(clips[c].poses.frame_count(), window);
    }
    let index = |(c, f): (usize, usize)| first[c] + f;
    Ok(pairs
        .into_iter()
        .map(|l| {
            if groups.of_clip[l.from.0] == g {
                return l;
            }
            let alignment = windows.pair(index(l.to), index(l.from));
            Located { from: l.to, to: l.from, alignment }
        })
        .collect())
}

/// Clips stacked for an incremental block and the regions to pass over.
struct IncrementalStack {
    members: Vec<usize>,
    regions: Vec<Region>,
}
