//! Cost maps: a motion graph unrolled over the ground into seconds to reach
//! every cell (Sukthankar et al. 2004, §3), and the planning queries on
//! top of them.
//!
//! [`compute`] is the one entry point (request in, map out). Inside it:
//! [`grid`] (the map and its geometry) → [`obstacles`] (environment
//! in the agent's frame) → [`unroll`] (validated request, start states,
//! edge placement, start states matching a [`motion`] state) → one algorithm: [`monte_carlo`](mod@monte_carlo) (the paper's random
//! walks), [`exact`](mod@exact) (best-first search) or
//! [`grassfire`](mod@grassfire) (the baseline)
//! → queries over finished maps: [`embed`] (path cost at any pose),
//! [`reach`] (reach first), [`select`] (cheapest behavior), [`pose_cost`](mod@pose_cost)
//! (one cell's exact cost from a pose of its own, around obstacles) and [`render`]
//! (PNG heat maps).

mod cells;
pub mod compute;
mod enclosed;
pub mod exact;
pub mod grassfire;
pub mod grid;
pub mod limits;
pub mod monte_carlo;
pub mod motion;
mod nearby;
pub mod obstacles;
mod place;
pub mod pose_cost;
pub mod raster;
pub mod spec;
pub mod unroll;

pub use compute::{
    Algorithm, MAP_VERSION, MapOutcome, MapRequest, MapStats, ValidMapRequest, compute_map,
    compute_map_over, planning_graph, start_motions,
};
pub use exact::{ExactOutcome, ExactParams, ExactStats, GoalOutcome, GoalStats, exact, exact_at};
pub use grassfire::grassfire;
pub use grid::{CostMap, GridSpec};
pub use limits::MapLimits;
pub use monte_carlo::{
    MonteCarloOutcome, MonteCarloParams, MonteCarloStats, StopReason, monte_carlo,
    monte_carlo_with_progress,
};
pub use motion::MotionState;
pub use obstacles::{Environment, Obstacle, Polygon, TerrainZone};
pub use pose_cost::{PoseCostStats, pose_cost};
pub use raster::{Occupancy, RasterError};
pub use spec::{AlgorithmSpec, MapSpec};
pub use unroll::{CostMapError, Unroll, UnrollParams, UnrollRequest, behavior_by_name};

// Queries over finished maps, and their pictures.
pub mod embed;
pub mod reach;
pub mod render;
pub mod select;
