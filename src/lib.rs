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
//! - [`capability`]: what a graph can do per behavior (envelopes, clips
//!   kept and dropped, reachable area, asymmetry), from its cost maps.
//! - [`validation`]: cost maps against held-out human motion
//!   (cross-validation over a class's clips, with grassfire beside).
//! - [`world`]: named worlds (obstacles, zones, ROS occupancy maps) that
//!   maps are computed in.
//! - [`store`]: durable records of clips, classes, graphs, worlds and maps.
//! - [`dis`]: the DIS gateway: Entity State PDUs on UDP as live entities
//!   (ENU around a site origin, dead reckoning), queried by entity id.
//!
//! Data flows down this list, never back up. Beside it, shared by all:
//! - [`control`]: cancelling long work, deadlines, work budgets, progress.
//! - [`limit`]: the error every configured bound raises.
//! - [`digest`]: content names for graphs, requests and uploads.
//! - [`stats`]: the one median and quantile.
//! - [`error`]: the crate's one [`Error`] and its [`ErrorKind`].
//!
//! Module docs explain a module to the engineers who carry it on, and so
//! link the private parts they are made of: read them with
//! `cargo doc --document-private-items`, where those links resolve.

#![allow(rustdoc::private_intra_doc_links)]

pub mod capability;
pub mod control;
pub mod costmap;
pub mod digest;
pub mod dis;
pub mod error;
pub mod graph;
pub mod limit;
pub mod mocap;
pub mod service;
pub mod stats;
pub mod store;
pub mod validation;
pub mod world;

pub use control::{Control, Interrupted, Phase, Progress, WorkBudget};
pub use digest::Digest;
pub use error::{Error, ErrorKind, Result};
pub use limit::LimitExceeded;
