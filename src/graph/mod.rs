//! Motion graphs (Kovar et al. 2002, as used by Sukthankar et al. 2004):
//! which frames of which clips a character can move between, compacted to
//! nodes at transition points and edges that are runs of frames, each with
//! its ground displacement and swept root path.
//!
//! Flow: [`groups`] (clips by behavior) → [`threshold`] (each group's
//! own) → [`blocks`] (the pair matrix one block per pair of groups, each
//! a [`distance`] pass: all-pairs window distances by blockwise GEMM, kept
//! only where they are thresholded local minima: the transitions) →
//! [`build`] (compact graph; its `assemble` makes the edges, [`prune`]
//! keeps the largest SCCs, with [`coverage`] saying what they kept, and
//! only then are the kept edges' blended paths traced) → [`edit`] (derived graphs) →
//! [`format`](mod@format) (bytes); [`incremental`] rebuilds a class
//! that gained or lost clips from what its last build stored; [`splice`] shortens chains for
//! unrolling; [`motion`] reads speed and turn rate at any frame;
//! [`endurance`] is how far past its sustainable speed the class can push.

mod assemble;
pub mod blocks;
pub mod build;
pub mod coverage;
pub mod distance;
pub mod edit;
pub mod endurance;
pub mod format;
pub mod groups;
pub mod incremental;
mod model;
pub mod motion;
pub mod prune;
pub mod splice;
pub mod threshold;
pub mod warnings;

pub use endurance::Endurance;
pub use model::{ClipInfo, Edge, EdgeKind, GroundPose, MotionGraph, Node};
pub use motion::FrameMotion;
