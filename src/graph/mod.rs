//! Motion graphs (Kovar et al. 2002, as used by Sukthankar et al. 2004):
//! which frames of which clips a character can move between, compacted to
//! nodes at transition points and edges that are runs of frames, each with
//! its ground displacement and swept root path.
//!
//! Flow: [`distance`] (all-pairs window distances by blockwise GEMM) →
//! [`transitions`] (thresholded local minima) → [`build`] (compact graph,
//! blends, largest SCC) → [`edit`] (derived graphs) → [`format`] (bytes).

pub mod build;
pub mod distance;
pub mod edit;
pub mod format;
mod model;
pub mod prune;
pub mod splice;
pub mod transitions;

pub use model::{ClipInfo, Edge, EdgeKind, GroundPose, MotionGraph, Node};
