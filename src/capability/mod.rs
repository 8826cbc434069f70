//! Capability reports: before anyone trusts a class, is its capture
//! enough to model the agent? Per graph (a class's or a variant's) and
//! behavior: speed and turn-rate envelopes, frames kept per clip and the
//! clips dropped, reachable area within 2, 5 and 10 s, and the asymmetry
//! behind over ahead, with a PNG sheet of it all.
//!
//! After [`costmap`](crate::costmap) in the data flow: it reads a graph
//! and its cost maps. [`envelope`] (rates over the behavior's frames) →
//! [`report`](mod@report) (the figures, planned then finished with the maps) →
//! [`sheet`] (the picture).

pub mod envelope;
pub mod report;
pub mod sheet;

pub use envelope::{Envelope, MotionEnvelopes, envelopes};
pub use report::{BehaviorPlan, BehaviorReport, GraphReport, ReachArea, plan, report};
pub use sheet::render_sheet;
