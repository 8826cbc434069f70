//! From transitions to a compact graph, in two steps with pruning between
//! them: [`assemble`] makes the nodes (cut points) and the edges without
//! their root paths, and [`trace_paths`] gives each edge left after
//! pruning its path, in parallel.
//!
//! Why two steps: an hour of capture makes millions of transition edges
//! and pruning drops about 30% of them. The paths are most of a
//! graph's memory (a pose per frame), and pruning reads only each edge's
//! ends, frames and labels, so no path is made for an edge that goes.

use std::collections::{BTreeSet, HashMap};

use rayon::prelude::*;

use super::build::{BuildParams, GraphClip};
use super::model::{ClipInfo, Edge, EdgeKind, GroundPose, MotionGraph, Node};
use crate::mocap::wrap_angle;

/// A transition from `from` = (clip, frame) into `to`, where `align` maps
/// the target clip's ground coordinates onto the source clip's.
pub(super) struct Transition {
    pub from: (usize, usize),
    pub to: (usize, usize),
    pub align: GroundPose,
    pub distance: f64,
}

/// The graph of `clips` and `transitions`, every edge without its path
/// (empty, with no delta and no speeds yet): the clips' edges first, by
/// clip and frame, then one edge per transition in order, ids counting
/// up. [`trace_paths`] completes the edges.
pub(super) fn assemble(
    clips: &[GraphClip],
    behaviors: Vec<String>,
    params: &BuildParams,
    transitions: &[Transition],
) -> MotionGraph {
    let last_blend = params.window - 1;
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
    let mut node_of: Vec<HashMap<usize, u32>> = Vec::with_capacity(clips.len());
    for (c, set) in cuts.iter().enumerate() {
        let mut map = HashMap::with_capacity(set.len());
        for &frame in set {
            map.insert(frame, nodes.len() as u32);
            nodes.push(Node { clip: c as u32, frame: frame as u32 });
        }
        node_of.push(map);
    }
    let mut edges = Vec::new();
    for (c, set) in cuts.iter().enumerate() {
        let frames: Vec<usize> = set.iter().copied().collect();
        for w in frames.windows(2) {
            let (s, e) = (w[0], w[1]);
            let (from, to) = (node_of[c][&s], node_of[c][&e]);
            edges.push(untraced(from, to, EdgeKind::Clip, e - s, clips[c].labels[s]));
        }
    }
    for t in transitions {
        let ((ca, fa), (cb, fb)) = (t.from, t.to);
        let labels = clips[ca].labels[fa] & clips[cb].labels[fb + last_blend];
        let (from, to) = (node_of[ca][&fa], node_of[cb][&(fb + last_blend)]);
        let kind = EdgeKind::Transition { distance: t.distance };
        edges.push(untraced(from, to, kind, last_blend, labels));
    }
    for (i, e) in edges.iter_mut().enumerate() {
        e.id = i as u32;
    }
    MotionGraph {
        class: params.class.clone(),
        mirror: params.mirror,
        endurance: params.endurance,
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

/// Gives every edge of a graph [`assemble`] made (pruned or not: edges
/// keep their ids, nodes their clip and frame) its root path, delta and
/// speeds. `transitions` are the ones it was assembled from, and
/// `first_transition` the id of the first one's edge: the number of clip
/// edges before pruning.
pub(super) fn trace_paths(
    graph: &mut MotionGraph,
    clips: &[GraphClip],
    transitions: &[Transition],
    first_transition: u32,
) {
    let last_blend = graph.window as usize - 1;
    let fps = graph.fps;
    let nodes = &graph.nodes;
    graph.edges.par_iter_mut().for_each(|e| {
        let path = match e.kind {
            EdgeKind::Clip => {
                let (from, to) = (nodes[e.from as usize], nodes[e.to as usize]);
                let traj = &clips[from.clip as usize].poses.trajectory.poses;
                clip_path(traj, from.frame as usize, to.frame as usize)
            }
            EdgeKind::Transition { .. } => {
                let t = &transitions[(e.id - first_transition) as usize];
                blend_path(clips, t, last_blend)
            }
        };
        trace(e, path, fps);
    });
}

/// Frames `s..=e` of a clip's root trajectory in frame `s`'s local frame.
fn clip_path(traj: &[GroundPose], s: usize, e: usize) -> Vec<GroundPose> {
    let origin = traj[s].frame();
    traj[s..=e].iter().map(|&p| origin.relative(p)).collect()
}

/// The blended root path of a transition, in its source frame's local
/// frame: the source clip's poses easing into the aligned target's.
fn blend_path(clips: &[GraphClip], t: &Transition, last_blend: usize) -> Vec<GroundPose> {
    let ((ca, fa), (cb, fb)) = (t.from, t.to);
    let (ta, tb) = (&clips[ca].poses.trajectory.poses, &clips[cb].poses.trajectory.poses);
    let (start, align) = (ta[fa].frame(), t.align.frame());
    (0..=last_blend)
        .map(|i| {
            let alpha = ease(i as f64 / last_blend as f64);
            let a = ta[fa + i];
            let b = align.compose(tb[fb + i]);
            let blended = GroundPose::new(
                a.x + (b.x - a.x) * alpha,
                a.y + (b.y - a.y) * alpha,
                a.heading + wrap_angle(b.heading - a.heading) * alpha,
            );
            start.relative(blended)
        })
        .collect()
}

/// Ease-in/ease-out blend weight (Kovar's C¹ blend): 2t³ − 3t² + 1 falling
/// from the source, so the target's weight rises as 3t² − 2t³.
fn ease(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

/// An edge of `frames` frames whose path is still to be traced.
fn untraced(from: u32, to: u32, kind: EdgeKind, frames: usize, labels: u64) -> Edge {
    Edge {
        id: 0,
        from,
        to,
        kind,
        frames: frames as u32,
        delta: GroundPose::default(),
        path: Vec::new(),
        max_speed: 0.0,
        turn_rate: 0.0,
        labels,
    }
}

/// Gives an edge its local-frame path, with the delta and the speed and
/// turn-rate extremes that come from it.
fn trace(edge: &mut Edge, path: Vec<GroundPose>, fps: f64) {
    let (mut max_speed, mut turn_rate) = (0.0f64, 0.0f64);
    for w in path.windows(2) {
        max_speed = max_speed.max((w[1].x - w[0].x).hypot(w[1].y - w[0].y) * fps);
        turn_rate = turn_rate.max((w[1].heading - w[0].heading).abs() * fps);
    }
    debug_assert_eq!(path.len(), edge.frames as usize + 1);
    edge.delta = *path.last().unwrap_or(&GroundPose::default());
    edge.path = path;
    edge.max_speed = max_speed;
    edge.turn_rate = turn_rate;
}
