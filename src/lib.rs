//! motioncost: physical-capability models of humanoid agents from motion
//! capture.
//!
//! # Layout
//! - [`mocap`]: BVH and ASF/AMC in, forward kinematics, ground trajectory,
//!   resampling, behavior labels.
//! - [`graph`]: motion graphs: window distances by GEMM, transitions,
//!   compact graph, edits, serialization.
//! - [`costmap`]: unrolling graphs into cost maps, and the queries
//!   (path cost, reach first, select behavior) with PNG pictures.
//!
//! Data flows down this list, never back up.

pub mod costmap;
pub mod graph;
pub mod mocap;
