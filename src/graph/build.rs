//! Building a compact motion graph from clips: transitions from the window
//! distances (per block of behavior groups, [`super::blocks`]), then the
//! graph's cut points and edges (`assemble`), pruned to strongly connected
//! parts, and the kept edges' ground motion.

use std::collections::BTreeSet;
use std::time::Instant;

use super::assemble::{Transition, assemble, trace_paths};
use super::blocks::{BlockStats, Located, block_candidates};
use super::coverage::Coverage;
use super::distance::{DistanceError, Threshold};
use super::groups::Groups;
use super::model::{EdgeKind, GroundPose, MotionGraph};
use super::prune::keep_connected;
use super::threshold::group_thresholds;
use super::warnings::{BuildWarning, build_warnings};
use crate::control::{Control, Phase};
use crate::limit::LimitExceeded;
use crate::mocap::Poses;
use crate::mocap::resample::{resample, source_position};
use crate::mocap::{Clip, ClipWarning};

/// One clip prepared for graph building: poses at the graph rate and the
/// behavior bits of every frame.
#[derive(Debug, Clone)]
pub struct GraphClip {
    pub name: String,
    pub poses: Poses,
    /// Behavior bits per frame (into the graph's behavior list).
    pub labels: Vec<u64>,
    /// What the clip's figures made doubtful (see [`Clip::warnings`]).
    pub warnings: Vec<ClipWarning>,
}

/// Knobs of a graph build.
#[derive(Debug, Clone)]
pub struct BuildParams {
    pub class: String,
    /// Graph frame rate, Hz, in `1..=1000`.
    pub fps: f64,
    /// Transition window, frames at `fps`.
    pub window: usize,
    pub threshold: Threshold,
    /// Tile side of the distance pass, windows, in `1..=MAX_BLOCK`.
    pub block: usize,
    /// Upper bound on candidate transitions per block of the pair matrix
    /// (each pair of behavior groups, see [`super::blocks`]): the lowest
    /// ones are kept. Per block, so that a group whose pairs are all
    /// close (people standing still) can only fill its own blocks; the
    /// report's [`BuildReport::blocks`] says which blocks hit it.
    pub max_candidates: usize,
    /// Frames × joints over all clips once resampled to `fps`: what the
    /// build holds in memory (24 bytes each) before any distance.
    pub max_samples: usize,
    /// Whether each clip also enters the graph reflected left ↔ right
    /// ([`Clip::mirrored`]); off, the graph is what it was before mirrors
    /// existed, to the byte.
    pub mirror: bool,
    /// How the class tires; `None` never tires. It changes no edge, only
    /// what the maps let the edges do, and travels with the graph.
    pub endurance: Option<super::Endurance>,
    /// Whether the distance pass finds its tiles through the profile
    /// index ([`CandidateParams::index`](super::distance::CandidateParams::index)),
    /// and skips the blocks a bound rules out whole ([`super::blocks`]):
    /// the same graph either way, off only to measure that.
    pub index: bool,
    /// Thresholds pinned per group, by group name (m²): those groups keep
    /// these instead of their percentile. Empty for an ordinary build; an
    /// incremental build pins the thresholds it reuses
    /// ([`super::incremental`]), and a full build given the same ones
    /// makes the same graph, byte for byte.
    pub thresholds: Vec<(String, f64)>,
}

impl Default for BuildParams {
    fn default() -> Self {
        Self {
            class: "default".into(),
            fps: crate::mocap::resample::GRAPH_FPS,
            window: 10,
            threshold: Threshold::Percentile(DEFAULT_PERCENTILE),
            block: 256,
            max_candidates: 1 << 20,
            // Ten hours of a 31-joint rig at 30 Hz.
            max_samples: 1 << 25,
            mirror: false,
            endurance: None,
            index: true,
            thresholds: Vec::new(),
        }
    }
}

/// Graph frame rates a build accepts, Hz.
pub const FPS_RANGE: std::ops::RangeInclusive<f64> = 1.0..=1000.0;

/// Largest tile side: three tiles of this side in f32 are 200 MB a worker.
pub const MAX_BLOCK: usize = 4096;

/// Most candidates a build may keep: each costs about 50 bytes twice over
/// while the pass runs.
pub const MAX_CANDIDATES: usize = 1 << 26;

/// [`BuildParams`] checked once, before any clip is touched: what
/// [`prepare`] and [`build`] take, so neither checks again.
#[derive(Debug, Clone)]
pub struct ValidBuildParams(BuildParams);

impl std::ops::Deref for ValidBuildParams {
    type Target = BuildParams;

    fn deref(&self) -> &BuildParams {
        &self.0
    }
}

impl BuildParams {
    /// These parameters, checked.
    ///
    /// # Errors
    /// [`BuildError::InvalidParameter`] naming the field.
    pub fn validate(&self) -> Result<ValidBuildParams, BuildError> {
        self.check()?;
        Ok(ValidBuildParams(self.clone()))
    }

    fn check(&self) -> Result<(), BuildError> {
        let invalid = |field: &'static str, reason: String| {
            Err(BuildError::InvalidParameter { field, reason })
        };
        if !FPS_RANGE.contains(&self.fps) {
            return invalid("fps", format!("{} Hz is not in 1..=1000 Hz", self.fps));
        }
        if !(2..=1000).contains(&self.window) {
            return invalid("window", format!("{} is not in [2, 1000] frames", self.window));
        }
        if !(1..=MAX_BLOCK).contains(&self.block) {
            return invalid("block", format!("{} is not in 1..={MAX_BLOCK} windows", self.block));
        }
        if !(1..=MAX_CANDIDATES).contains(&self.max_candidates) {
            let reason = format!("{} is not in 1..={MAX_CANDIDATES}", self.max_candidates);
            return invalid("max_candidates", reason);
        }
        if let Some((group, t)) =
            self.thresholds.iter().find(|(_, t)| !(t.is_finite() && *t >= 0.0))
        {
            return invalid(
                "thresholds",
                format!("{t} for {group:?} is not a finite distance ≥ 0"),
            );
        }
        if let Some(Err(bad)) = self.endurance.as_ref().map(super::Endurance::validate) {
            return invalid(bad.field, "must be finite and positive".into());
        }
        match self.threshold {
            Threshold::Absolute(d) if !(d.is_finite() && d >= 0.0) => {
                invalid("threshold", format!("{d} is not a finite distance ≥ 0"))
            }
            Threshold::Percentile(p) if !(p.is_finite() && p > 0.0 && p <= 100.0) => {
                invalid("threshold_percentile", format!("{p} is not in (0, 100]"))
            }
            _ => Ok(()),
        }
    }
}

/// Default transition threshold: this percentile of the window distances
/// (of each behavior's own clips, in a mixed class: see [`super::threshold`]).
pub const DEFAULT_PERCENTILE: f64 = 10.0;

/// At most this many behaviors fit the edge label bits.
pub const MAX_BEHAVIORS: usize = 64;

/// What a build did, for people and benchmarks; stored with the graph.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BuildReport {
    /// Frames at the graph rate over all clips.
    pub frames: usize,
    pub windows: usize,
    /// The largest threshold applied, in squared meters (summed over the
    /// window).
    pub threshold: f64,
    /// Threshold of each group of clips, named by its behaviors (one
    /// unnamed entry when all clips share one threshold).
    pub thresholds: Vec<(String, f64)>,
    /// Transitions (both directions) found before pruning.
    pub transitions: usize,
    /// Transition edges left after pruning.
    pub transitions_kept: usize,
    /// Fraction of clip frames that survive pruning.
    pub scc_fraction: f64,
    /// Frames kept per behavior and per clip, and the clips pruning
    /// dropped.
    pub coverage: Coverage,
    /// One entry per block of the pair matrix, in the order run.
    pub blocks: Vec<BlockStats>,
    /// Group names, as [`BlockStats::groups`] numbers them.
    pub groups: Vec<String>,
    /// (stage, seconds) in order: `thresholds`, `distances` (the f32
    /// passes), `refine` (their f64 re-checks), `assemble`, `prune`.
    pub seconds: Vec<(String, f64)>,
    /// What the build did to the capture that its user should know.
    pub warnings: Vec<BuildWarning>,
}

/// Why a build failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BuildError {
    #[error("no clips given")]
    NoClips,
    #[error("clip {clip:?} has {frames} frames at {fps} Hz; a graph needs at least {needed}")]
    ClipTooShort { clip: String, frames: usize, fps: f64, needed: usize },
    #[error("clip {clip:?} has other joints than {first:?}: one graph needs one skeleton")]
    SkeletonMismatch { clip: String, first: String },
    #[error("clip {clip:?}: {reason}")]
    BadClip { clip: String, reason: String },
    #[error("more than {MAX_BEHAVIORS} behaviors")]
    TooManyBehaviors,
    #[error("invalid parameter {field}: {reason}")]
    InvalidParameter { field: &'static str, reason: String },
    #[error("the graph has no strongly connected part: no transitions under the threshold")]
    Empty,
    #[error("clip {clip:?}: {error}")]
    Mirror { clip: String, error: crate::mocap::MirrorError },
    #[error(transparent)]
    Distance(DistanceError),
    #[error(transparent)]
    Limit(#[from] crate::limit::LimitExceeded),
    #[error("graph build {0}")]
    Interrupted(#[from] crate::control::Interrupted),
}

impl From<DistanceError> for BuildError {
    /// A distance pass that was stopped is a build that was stopped.
    fn from(e: DistanceError) -> Self {
        match e {
            DistanceError::Interrupted(i) => BuildError::Interrupted(i),
            e => BuildError::Distance(e),
        }
    }
}

/// Prepares loaded clips for a build with `params`: resamples the clips to `params.fps` (within `params.max_samples` over
/// all clips) and turns their labels (plus `extra[i]` for clip `i`) into
/// bits. Returns the clips and the behavior names the bits refer to.
///
/// With [`BuildParams::mirror`], the `n` clips are followed by their
/// mirrors, in the same order: clip `n + i` is clip `i` reflected, with
/// its labels (see [`source_clip`]).
///
/// # Errors
/// An invalid parameter, too many behaviors, a rig that cannot be
/// mirrored, or the resampled clips over `max_samples`.
pub fn prepare(
    clips: &[(Clip, Vec<String>)],
    params: &ValidBuildParams,
) -> Result<(Vec<GraphClip>, Vec<String>), BuildError> {
    if !params.mirror {
        return prepare_clips(clips, params);
    }
    let mut all = clips.to_vec();
    for (clip, extra) in clips {
        let mirrored = clip
            .mirrored()
            .map_err(|error| BuildError::Mirror { clip: clip.name.clone(), error })?;
        all.push((mirrored, extra.clone()));
    }
    prepare_clips(&all, params)
}

/// The input clip that prepared clip `k` of `n` inputs came from: itself,
/// or with [`BuildParams::mirror`] the clip it is the mirror of.
#[must_use]
pub fn source_clip(k: usize, n: usize) -> usize {
    k.checked_rem(n).unwrap_or(k)
}

fn prepare_clips(
    clips: &[(Clip, Vec<String>)],
    params: &ValidBuildParams,
) -> Result<(Vec<GraphClip>, Vec<String>), BuildError> {
    let mut behaviors: BTreeSet<String> = BTreeSet::new();
    for (clip, extra) in clips {
        behaviors.extend(clip.labels.names().into_iter().map(str::to_string));
        behaviors.extend(extra.iter().cloned());
    }
    if behaviors.len() > MAX_BEHAVIORS {
        return Err(BuildError::TooManyBehaviors);
    }
    let behaviors: Vec<String> = behaviors.into_iter().collect();
    let bit = |name: &str| behaviors.iter().position(|b| b == name).map_or(0, |i| 1u64 << i);
    let mut budget = params.max_samples;
    let mut prepared = Vec::with_capacity(clips.len());
    for (clip, extra) in clips {
        let poses = resample(&clip.poses, params.fps, budget)?;
        budget -= poses.positions.len();
        let source = clip.labels.frame_bits(clip.poses.frame_count(), bit);
        let clip_bits = extra.iter().fold(0, |acc, l| acc | bit(l));
        let last = source.len().saturating_sub(1);
        let labels = (0..poses.frame_count())
            .map(|k| {
                let at = source_position(k, clip.poses.fps, params.fps).round() as usize;
                clip_bits | source.get(at.min(last)).copied().unwrap_or(0)
            })
            .collect();
        let warnings = clip.warnings();
        prepared.push(GraphClip { name: clip.name.clone(), poses, labels, warnings });
    }
    Ok((prepared, behaviors))
}

/// Builds the compact graph of `clips`, pruned to its strongly connected
/// parts (see [`keep_connected`]). Clips are grouped by behavior
/// ([`Groups`]); each group gets its own threshold and each pair of groups
/// its own block of the pair matrix, so a behavior's subgraph is the one
/// it would get built alone.
///
/// `control` is checked throughout (inside the distance passes, between
/// tiles) and hears [`Phase::Thresholds`], [`Phase::Distances`],
/// [`Phase::Refine`] and [`Phase::Assemble`].
///
/// # Errors
/// Invalid clips or parameters (see [`BuildError`]), no strongly
/// connected part, or [`BuildError::Interrupted`].
#[tracing::instrument(skip_all, fields(class = %params.class, clips = clips.len()))]
pub fn build(
    clips: &[GraphClip],
    behaviors: Vec<String>,
    params: &ValidBuildParams,
    control: &Control,
) -> Result<(MotionGraph, BuildReport), BuildError> {
    let (graph, report, _) = build_with(clips, behaviors, params, &[], false, control, full_pass)?;
    Ok((graph, report))
}

/// What a build's distance stage hands on: every block's candidates, in
/// block order and each block's sorted by window pair, and the blocks'
/// stats.
pub(super) type Found = (Vec<Located>, Vec<BlockStats>);

/// The distance stage of a full build: every block's pass.
pub(super) fn full_pass(
    clips: &[GraphClip],
    groups: &Groups,
    thresholds: &[f64],
    weights: &[f64],
    params: &BuildParams,
    control: &Control,
) -> Result<Found, BuildError> {
    Ok(block_candidates(clips, groups, thresholds, weights, params, control)?)
}

/// What a build can keep of its inputs to the graph for the next one
/// ([`super::incremental`]): the groups, their thresholds and every
/// block's candidates (in block order; [`BlockStats::candidates`] of each).
pub(super) struct Kept {
    pub groups: Groups,
    pub thresholds: Vec<f64>,
    pub candidates: Vec<Located>,
}

/// [`build`] with its distance stage given: `find` returns the candidates
/// of every block, in block order and each block's sorted by window pair,
/// and the blocks' stats. The groups `pinned` names (and those
/// [`BuildParams::thresholds`] names) keep the threshold given. With
/// `keep`, the groups, thresholds and candidates come back too.
pub(super) fn build_with(
    clips: &[GraphClip],
    behaviors: Vec<String>,
    params: &ValidBuildParams,
    pinned: &[(String, f64)],
    keep: bool,
    control: &Control,
    find: impl FnOnce(
        &[GraphClip],
        &Groups,
        &[f64],
        &[f64],
        &BuildParams,
        &Control,
    ) -> Result<Found, BuildError>,
) -> Result<(MotionGraph, BuildReport, Option<Kept>), BuildError> {
    validate(clips, params)?;
    control.check()?;
    let mut report = BuildReport::default();
    let mut clock = Instant::now();
    let mut lap = |report: &mut BuildReport, stage: &'static str| {
        report.seconds.push((stage.to_string(), clock.elapsed().as_secs_f64()));
        clock = Instant::now();
    };

    let joints = clips[0].poses.joints();
    report.frames = clips.iter().map(|c| c.poses.frame_count()).sum();
    report.windows = clips.iter().map(|c| c.poses.frame_count() + 1 - params.window).sum();
    let weights = vec![1.0; joints];
    let groups = Groups::of(clips, &behaviors);
    let pinned: Vec<(String, f64)> = params.thresholds.iter().chain(pinned).cloned().collect();
    let thresholds = group_thresholds(
        clips,
        &groups,
        &weights,
        params.window,
        params.threshold,
        &pinned,
        control,
    )?;
    report.threshold = thresholds.iter().copied().fold(0.0, f64::max);
    report.thresholds = match params.threshold {
        Threshold::Percentile(_) if groups.len() > 1 => {
            groups.names.iter().cloned().zip(thresholds.iter().copied()).collect()
        }
        _ => vec![(String::new(), report.threshold)],
    };
    lap(&mut report, "thresholds");

    let (candidates, blocks) = find(clips, &groups, &thresholds, &weights, params, control)?;
    lap(&mut report, "distances");
    // The re-checks ran inside the blocks: report them as their own stage.
    let refine_s: f64 = blocks.iter().map(|b| b.refine_s).sum();
    if let Some((_, distances)) = report.seconds.last_mut() {
        *distances = (*distances - refine_s).max(0.0);
    }
    report.seconds.push(("refine".into(), refine_s));
    report.blocks = blocks;
    report.groups = groups.names.clone();

    let mut transitions = Vec::with_capacity(candidates.len() * 2);
    for candidate in &candidates {
        let (alignment, t_ab) = (&candidate.alignment, candidate.alignment.ground_pose());
        transitions.push(Transition {
            from: candidate.from,
            to: candidate.to,
            align: t_ab,
            distance: alignment.distance,
        });
        let t_ba = t_ab.relative(GroundPose::default());
        transitions.push(Transition {
            from: candidate.to,
            to: candidate.from,
            align: t_ba,
            distance: alignment.distance,
        });
    }
    let kept = keep.then_some(Kept { groups, thresholds, candidates });
    report.transitions = transitions.len();

    control.check()?;
    control.report(Phase::Assemble, 0.0);
    let graph = assemble(clips, behaviors, params, &transitions);
    let first_transition = (graph.edges.len() - transitions.len()) as u32;
    let assembled = clock.elapsed().as_secs_f64();
    clock = Instant::now();
    control.check()?;
    control.report(Phase::Assemble, 0.5);
    let coverage = Coverage::of(&graph);
    let mut graph = keep_connected(graph);
    let pruned = clock.elapsed().as_secs_f64();
    clock = Instant::now();
    // Paths only for the edges pruning kept (see `assemble`).
    trace_paths(&mut graph, clips, &transitions, first_transition);
    drop(transitions);
    let traced = clock.elapsed().as_secs_f64();
    report.seconds.push(("assemble".into(), assembled + traced));
    report.seconds.push(("prune".into(), pruned));
    report.coverage = coverage.kept_in(&graph);
    let clip_warnings = clips.iter().map(|c| (c.name.as_str(), c.warnings.as_slice()));
    report.warnings = build_warnings(clip_warnings, &report.coverage);
    if graph.edges.is_empty() {
        return Err(BuildError::Empty);
    }
    let (total_frames, kept_frames) = report.coverage.total();
    report.scc_fraction =
        if total_frames == 0 { 0.0 } else { kept_frames as f64 / total_frames as f64 };
    report.transitions_kept =
        graph.edges.iter().filter(|e| matches!(e.kind, EdgeKind::Transition { .. })).count();
    control.report(Phase::Assemble, 1.0);
    tracing::debug!(
        nodes = graph.nodes.len(),
        edges = graph.edges.len(),
        transitions = report.transitions_kept,
        scc_fraction = report.scc_fraction,
        seconds = ?report.seconds,
        "built motion graph"
    );
    Ok((graph, report, kept))
}

fn validate(clips: &[GraphClip], params: &BuildParams) -> Result<(), BuildError> {
    let Some(first) = clips.first() else {
        return Err(BuildError::NoClips);
    };
    for clip in clips {
        // Window distances compare joint j with joint j: the joints must be
        // the same ones, not merely as many.
        if clip.poses.joint_names != first.poses.joint_names {
            return Err(BuildError::SkeletonMismatch {
                clip: clip.name.clone(),
                first: first.name.clone(),
            });
        }
        if clip.poses.frame_count() < params.window + 1 {
            return Err(BuildError::ClipTooShort {
                clip: clip.name.clone(),
                frames: clip.poses.frame_count(),
                fps: params.fps,
                needed: params.window + 1,
            });
        }
        check_clip(clip)?;
    }
    let samples: usize = clips.iter().map(|c| c.poses.positions.len()).sum();
    LimitExceeded::check(
        "max_samples",
        "frames × joints",
        samples as f64,
        params.max_samples as f64,
    )?;
    Ok(())
}

/// Farthest a joint may be from the origin, meters: far enough for any
/// capture volume, near enough that the distance pass's f32 products stay
/// finite and precise.
pub const MAX_COORDINATE_M: f64 = 1e5;

/// A clip's parts agree (positions and labels for every frame) and its
/// positions are finite and within [`MAX_COORDINATE_M`], so errors name the
/// clip, frame and joint.
fn check_clip(clip: &GraphClip) -> Result<(), BuildError> {
    let bad = |reason: String| Err(BuildError::BadClip { clip: clip.name.clone(), reason });
    let (poses, frames) = (&clip.poses, clip.poses.frame_count());
    if poses.positions.len() != frames * poses.joints() {
        let (positions, joints) = (poses.positions.len(), poses.joints());
        return bad(format!("{positions} positions for {frames} frames of {joints} joints"));
    }
    if clip.labels.len() != frames {
        return bad(format!("{} label sets for {frames} frames", clip.labels.len()));
    }
    let far = |p: &glam::DVec3| !p.is_finite() || p.abs().max_element() > MAX_COORDINATE_M;
    if let Some(k) = poses.positions.iter().position(far) {
        let (frame, joint) = (k / poses.joints(), &poses.joint_names[k % poses.joints()]);
        return bad(format!(
            "joint {joint} in frame {frame} is not a finite point within {MAX_COORDINATE_M} m"
        ));
    }
    Ok(())
}
