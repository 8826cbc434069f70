//! The compact motion graph every later stage reads: nodes at transition
//! points, edges that are runs of frames with their ground motion.

use serde::{Deserialize, Serialize};

pub use crate::mocap::GroundPose;

/// One source clip of a graph.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClipInfo {
    pub name: String,
    /// Frames at the graph rate.
    pub frames: usize,
}

/// A graph node: a cut point in one clip.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Node {
    pub clip: u32,
    /// Frame index in the clip, at the graph rate.
    pub frame: u32,
}

/// How an edge was made.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum EdgeKind {
    /// Frames played as captured.
    Clip,
    /// A blend from one clip into another, with its window distance.
    Transition { distance: f64 },
}

/// A run of frames from one node to another.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Edge {
    /// Stable id: survives edits, so derived graphs can name edges.
    pub id: u32,
    pub from: u32,
    pub to: u32,
    pub kind: EdgeKind,
    /// Frames this edge takes to play, at the graph rate (its cost).
    pub frames: u32,
    /// Root displacement in the local frame at the edge's start: meters
    /// ahead (+x) and to the left (+y), and the heading change (radians,
    /// counter-clockwise positive).
    pub delta: GroundPose,
    /// The swept root path in the same local frame, one pose per frame:
    /// `path[0]` is the origin and `path[frames]` equals `delta`.
    pub path: Vec<GroundPose>,
    /// Highest root ground speed along the edge, m/s.
    pub max_speed: f64,
    /// Highest absolute heading rate along the edge, rad/s.
    pub turn_rate: f64,
    /// Behaviors this edge shows, as bits into [`MotionGraph::behaviors`].
    pub labels: u64,
}

impl Edge {
    #[must_use]
    pub fn has_label(&self, behavior: usize) -> bool {
        behavior < 64 && self.labels & (1 << behavior) != 0
    }
}

/// A compact motion graph for one agent class.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MotionGraph {
    /// Agent class, e.g. `soldier` or `soldier/wounded`.
    pub class: String,
    /// Graph frame rate, frames per second.
    pub fps: f64,
    /// Transition window, frames.
    pub window: u32,
    /// Behavior names; edge label bit `i` means `behaviors[i]`.
    pub behaviors: Vec<String>,
    pub clips: Vec<ClipInfo>,
    pub nodes: Vec<Node>,
    pub edges: Vec<Edge>,
    /// Whether the clips came with their mirrors (the build's
    /// [`mirror`](crate::graph::build::BuildParams::mirror)). Not in the
    /// postcard body: [`format`](super::format) writes it after, and only
    /// when set, so a graph without mirrors has the bytes it always had.
    #[serde(skip)]
    pub mirror: bool,
    /// How the class tires (the build's
    /// [`endurance`](crate::graph::build::BuildParams::endurance)); `None`
    /// never tires. Written after the body, as `mirror` is.
    #[serde(skip)]
    pub endurance: Option<super::Endurance>,
}

impl MotionGraph {
    /// Index of a behavior by name.
    #[must_use]
    pub fn behavior_index(&self, name: &str) -> Option<usize> {
        self.behaviors.iter().position(|b| b == name)
    }

    /// Edge indices leaving each node, in edge order.
    #[must_use]
    pub fn out_edges(&self) -> Vec<Vec<usize>> {
        let mut out = vec![Vec::new(); self.nodes.len()];
        for (i, e) in self.edges.iter().enumerate() {
            out[e.from as usize].push(i);
        }
        out
    }

    /// Frames a behavior's edges hold, and their total.
    #[must_use]
    pub fn frames_with(&self, behavior: usize) -> u64 {
        self.edges.iter().filter(|e| e.has_label(behavior)).map(|e| u64::from(e.frames)).sum()
    }
}
