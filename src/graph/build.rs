//! Building a compact motion graph from clips: transitions from the window
//! distances, cut points, clip and blended transition edges with their
//! ground motion, then pruning to strongly connected parts.

use std::collections::BTreeSet;
use std::time::Instant;

use glam::DVec3;

use super::distance::{CandidateParams, DistanceError, Threshold, Windows};
use super::model::{ClipInfo, Edge, EdgeKind, GroundPose, MotionGraph, Node};
use super::prune::keep_connected;
use super::threshold::group_thresholds;
use crate::limit::LimitExceeded;
use crate::mocap::Clip;
use crate::mocap::resample::{resample, source_position};
use crate::mocap::{Poses, wrap_angle};

/// One clip prepared for graph building: poses at the graph rate and the
/// behavior bits of every frame.
#[derive(Debug, Clone)]
pub struct GraphClip {
    pub name: String,
    pub poses: Poses,
    /// Behavior bits per frame (into the graph's behavior list).
    pub labels: Vec<u64>,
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
    /// Upper bound on candidate transitions kept in memory.
    pub max_candidates: usize,
    /// Frames × joints over all clips once resampled to `fps`: what the
    /// build holds in memory (24 bytes each) before any distance.
    pub max_samples: usize,
}

impl Default for BuildParams {
    fn default() -> Self {
        Self {
            class: "default".into(),
            fps: crate::mocap::resample::GRAPH_FPS,
            window: 10,
            threshold: Threshold::Percentile(DEFAULT_PERCENTILE),
            block: 256,
            max_candidates: 1 << 22,
            // Ten hours of a 31-joint rig at 30 Hz.
            max_samples: 1 << 25,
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

impl BuildParams {
    /// Checks every parameter, before any clip is touched.
    ///
    /// # Errors
    /// [`BuildError::InvalidParameter`] naming the field.
    pub fn validate(&self) -> Result<(), BuildError> {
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

/// What a build did, for people and benchmarks.
#[derive(Debug, Clone, Default, PartialEq)]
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
    /// (stage, seconds) in order.
    pub seconds: Vec<(&'static str, f64)>,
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
    #[error("more than {MAX_BEHAVIORS} behaviors")]
    TooManyBehaviors,
    #[error("invalid parameter {field}: {reason}")]
    InvalidParameter { field: &'static str, reason: String },
    #[error("the graph has no strongly connected part: no transitions under the threshold")]
    Empty,
    #[error(transparent)]
    Distance(#[from] DistanceError),
    #[error(transparent)]
    Limit(#[from] crate::limit::LimitExceeded),
    #[error("graph build {0}")]
    Interrupted(#[from] crate::control::Interrupted),
}

/// Prepares loaded clips for a build with `params`: checks the parameters,
/// resamples the clips to `params.fps` (within `params.max_samples` over
/// all clips) and turns their labels (plus `extra[i]` for clip `i`) into
/// bits. Returns the clips and the behavior names the bits refer to.
///
/// # Errors
/// An invalid parameter, too many behaviors, or the resampled clips over
/// `max_samples`.
pub fn prepare(
    clips: &[(Clip, Vec<String>)],
    params: &BuildParams,
) -> Result<(Vec<GraphClip>, Vec<String>), BuildError> {
    params.validate()?;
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
        prepared.push(GraphClip { name: clip.name.clone(), poses, labels });
    }
    Ok((prepared, behaviors))
}

/// Builds the compact graph of `clips`, pruned to its strongly connected
/// parts (see [`keep_connected`]).
#[tracing::instrument(skip_all, fields(class = %params.class, clips = clips.len()))]
pub fn build(
    clips: &[GraphClip],
    behaviors: Vec<String>,
    params: &BuildParams,
) -> Result<(MotionGraph, BuildReport), BuildError> {
    validate(clips, params)?;
    let mut report = BuildReport::default();
    let mut clock = Instant::now();
    let mut lap = |report: &mut BuildReport, stage: &'static str| {
        report.seconds.push((stage, clock.elapsed().as_secs_f64()));
        clock = Instant::now();
    };

    let joints = clips[0].poses.joints();
    let mut positions: Vec<DVec3> = Vec::new();
    let mut ranges = Vec::with_capacity(clips.len());
    for clip in clips {
        let start = positions.len() / joints;
        positions.extend_from_slice(&clip.poses.positions);
        ranges.push(start..start + clip.poses.frame_count());
    }
    report.frames = positions.len() / joints;
    let weights = vec![1.0; joints];
    let windows = Windows::new(&positions, joints, &weights, params.window, &ranges)?;
    report.windows = windows.len();
    let groups = match params.threshold {
        Threshold::Percentile(p) => {
            group_thresholds(clips, &weights, params.window, p, params.block)?
        }
        Threshold::Absolute(_) => None,
    };
    let threshold = groups.as_ref().map_or(params.threshold, |g| Threshold::Absolute(g.max()));
    let candidates = windows.candidates(&CandidateParams {
        threshold,
        block: params.block,
        max_candidates: params.max_candidates,
    })?;
    report.threshold = candidates.threshold;
    report.thresholds = match &groups {
        Some(g) => g.groups.iter().map(|&(bits, t)| (label_names(&behaviors, bits), t)).collect(),
        None => vec![(String::new(), candidates.threshold)],
    };
    lap(&mut report, "distance");

    // Global frame → (clip, local frame).
    let locate = |global: usize| {
        let c = ranges.partition_point(|r| r.end <= global);
        (c, global - ranges[c].start)
    };
    let last_blend = params.window - 1;
    let mut transitions = Vec::with_capacity(candidates.pairs.len() * 2);
    for candidate in &candidates.pairs {
        let (ca, fa) = locate(windows.starts()[candidate.a]);
        let (cb, fb) = locate(windows.starts()[candidate.b]);
        if groups.as_ref().is_some_and(|g| candidate.alignment.distance > g.pair(ca, cb)) {
            continue;
        }
        let (alignment, t_ab) = (&candidate.alignment, candidate.alignment.ground_pose());
        transitions.push(Transition {
            from: (ca, fa),
            to: (cb, fb),
            align: t_ab,
            distance: alignment.distance,
        });
        let t_ba = t_ab.relative(GroundPose::default());
        transitions.push(Transition {
            from: (cb, fb),
            to: (ca, fa),
            align: t_ba,
            distance: alignment.distance,
        });
    }
    report.transitions = transitions.len();

    let graph = assemble(clips, behaviors, params, &transitions, last_blend);
    lap(&mut report, "assemble");
    let total_frames: u64 =
        graph.edges.iter().filter(|e| e.kind == EdgeKind::Clip).map(|e| u64::from(e.frames)).sum();
    let graph = keep_connected(graph);
    lap(&mut report, "prune");
    if graph.edges.is_empty() {
        return Err(BuildError::Empty);
    }
    let kept_frames: u64 =
        graph.edges.iter().filter(|e| e.kind == EdgeKind::Clip).map(|e| u64::from(e.frames)).sum();
    report.scc_fraction =
        if total_frames == 0 { 0.0 } else { kept_frames as f64 / total_frames as f64 };
    report.transitions_kept =
        graph.edges.iter().filter(|e| matches!(e.kind, EdgeKind::Transition { .. })).count();
    tracing::debug!(
        nodes = graph.nodes.len(),
        edges = graph.edges.len(),
        transitions = report.transitions_kept,
        scc_fraction = report.scc_fraction,
        seconds = ?report.seconds,
        "built motion graph"
    );
    Ok((graph, report))
}

fn validate(clips: &[GraphClip], params: &BuildParams) -> Result<(), BuildError> {
    params.validate()?;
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
        if clip.labels.len() != clip.poses.frame_count() {
            return Err(BuildError::InvalidParameter {
                field: "clips",
                reason: format!("clip {:?} has labels for other frames than it holds", clip.name),
            });
        }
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

/// A transition from `from` = (clip, frame) into `to`, where `align` maps
/// the target clip's ground coordinates onto the source clip's.
struct Transition {
    from: (usize, usize),
    to: (usize, usize),
    align: GroundPose,
    distance: f64,
}

fn assemble(
    clips: &[GraphClip],
    behaviors: Vec<String>,
    params: &BuildParams,
    transitions: &[Transition],
    last_blend: usize,
) -> MotionGraph {
    // Cut points: clip ends, departures, arrivals and label changes.
    let mut cuts: Vec<BTreeSet<usize>> = clips
        .iter()
        .map(|c| {
            let n = c.poses.frame_count();
            let mut set = BTreeSet::from([0, n - 1]);
            set.extend((1..n).filter(|&k| c.labels[k] != c.labels[k - 1]));
            set
        })
        .collect();
    for t in transitions {
        cuts[t.from.0].insert(t.from.1);
        cuts[t.to.0].insert(t.to.1 + last_blend);
    }
    let mut nodes = Vec::new();
    let mut node_of: Vec<std::collections::HashMap<usize, u32>> = Vec::with_capacity(clips.len());
    for (c, set) in cuts.iter().enumerate() {
        let mut map = std::collections::HashMap::with_capacity(set.len());
        for &frame in set {
            map.insert(frame, nodes.len() as u32);
            nodes.push(Node { clip: c as u32, frame: frame as u32 });
        }
        node_of.push(map);
    }
    let mut edges = Vec::new();
    for (c, set) in cuts.iter().enumerate() {
        let traj = &clips[c].poses.trajectory.poses;
        let frames: Vec<usize> = set.iter().copied().collect();
        for w in frames.windows(2) {
            let (s, e) = (w[0], w[1]);
            let path: Vec<GroundPose> = (s..=e).map(|k| traj[s].relative(traj[k])).collect();
            edges.push(edge(
                node_of[c][&s],
                node_of[c][&e],
                EdgeKind::Clip,
                path,
                clips[c].labels[s],
                params.fps,
            ));
        }
    }
    for t in transitions {
        let (ca, fa) = t.from;
        let (cb, fb) = t.to;
        let (ta, tb) = (&clips[ca].poses.trajectory.poses, &clips[cb].poses.trajectory.poses);
        let start = ta[fa];
        let path: Vec<GroundPose> = (0..=last_blend)
            .map(|i| {
                let alpha = ease(i as f64 / last_blend as f64);
                let a = ta[fa + i];
                let b = t.align.compose(tb[fb + i]);
                let blended = GroundPose::new(
                    a.x + (b.x - a.x) * alpha,
                    a.y + (b.y - a.y) * alpha,
                    a.heading + wrap_angle(b.heading - a.heading) * alpha,
                );
                start.relative(blended)
            })
            .collect();
        let labels = clips[ca].labels[fa] & clips[cb].labels[fb + last_blend];
        let kind = EdgeKind::Transition { distance: t.distance };
        edges.push(edge(
            node_of[ca][&fa],
            node_of[cb][&(fb + last_blend)],
            kind,
            path,
            labels,
            params.fps,
        ));
    }
    for (i, e) in edges.iter_mut().enumerate() {
        e.id = i as u32;
    }
    MotionGraph {
        class: params.class.clone(),
        fps: params.fps,
        window: params.window as u32,
        behaviors,
        clips: clips
            .iter()
            .map(|c| ClipInfo { name: c.name.clone(), frames: c.poses.frame_count() })
            .collect(),
        nodes,
        edges,
    }
}

/// `a+b` names of the behaviors in `bits`.
fn label_names(behaviors: &[String], bits: u64) -> String {
    let names: Vec<&str> = behaviors
        .iter()
        .enumerate()
        .filter(|(i, _)| bits >> i & 1 == 1)
        .map(|(_, b)| b.as_str())
        .collect();
    if names.is_empty() { "unlabelled".into() } else { names.join("+") }
}

/// Ease-in/ease-out blend weight (Kovar's C¹ blend): 2t³ − 3t² + 1 falling
/// from the source, so the target's weight rises as 3t² − 2t³.
fn ease(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

/// An edge over a local-frame path, with its speed and turn-rate extremes.
fn edge(from: u32, to: u32, kind: EdgeKind, path: Vec<GroundPose>, labels: u64, fps: f64) -> Edge {
    let (mut max_speed, mut turn_rate) = (0.0f64, 0.0f64);
    for w in path.windows(2) {
        max_speed = max_speed.max((w[1].x - w[0].x).hypot(w[1].y - w[0].y) * fps);
        turn_rate = turn_rate.max((w[1].heading - w[0].heading).abs() * fps);
    }
    Edge {
        id: 0,
        from,
        to,
        kind,
        frames: (path.len() - 1) as u32,
        delta: *path.last().unwrap_or(&GroundPose::default()),
        path,
        max_speed,
        turn_rate,
        labels,
    }
}
