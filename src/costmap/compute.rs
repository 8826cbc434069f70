//! The one entry point that turns (graph, behavior, grid, environment,
//! algorithm) into a cost map: it cuts the graph down to what the behavior
//! can play forever (plus the edges terrain zones license), compiles the
//! request and runs the chosen algorithm. The CLI and the service call
//! this, so both answer the same question the same way.

use std::sync::atomic::AtomicBool;

use serde::{Deserialize, Serialize};

use super::exact::{ExactParams, ExactStats, exact};
use super::grassfire::grassfire;
use super::grid::{CostMap, GridSpec};
use super::monte_carlo::{MonteCarloParams, MonteCarloStats, monte_carlo};
use super::obstacles::Environment;
use super::unroll::{CostMapError, Unroll, UnrollParams, UnrollRequest, behavior_by_name};
use crate::graph::MotionGraph;
use crate::graph::prune::{largest_scc, retain_edges};
use crate::graph::splice::splice_pass_through;

/// How to unroll.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Algorithm {
    /// The paper's random walks.
    MonteCarlo(MonteCarloParams),
    /// Best-first search over discretized states: the minimum for its
    /// discretization, deterministic.
    Exact(ExactParams),
    /// Distance transform at the behavior's nominal speed (the baseline).
    Grassfire,
}

impl Algorithm {
    /// The algorithm's name as the CLI spells it.
    #[must_use]
    pub fn name(&self) -> &'static str {
        match self {
            Algorithm::MonteCarlo(_) => "monte-carlo",
            Algorithm::Exact(_) => "exact",
            Algorithm::Grassfire => "grassfire",
        }
    }
}

/// Everything that determines a cost map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapRequest {
    pub behavior: String,
    pub grid: GridSpec,
    pub params: UnrollParams,
    pub algorithm: Algorithm,
    /// Obstacles and terrain around a world start pose; `None` for an
    /// obstacle-free map, valid at any pose.
    pub environment: Option<Environment>,
}

/// What the algorithm reports besides the map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum MapStats {
    MonteCarlo(MonteCarloStats),
    Exact(ExactStats),
    Grassfire { nominal_speed_mps: f64 },
}

/// A finished (or, when cancelled, partial) map.
#[derive(Debug, Clone, PartialEq)]
pub struct MapOutcome {
    pub map: CostMap,
    pub stats: MapStats,
    /// Frames a walk or search path was allowed.
    pub depth_frames: u32,
    /// Highest and mean root speed of the behavior, m/s.
    pub top_speed_mps: f64,
    pub nominal_speed_mps: f64,
    /// Start states the unrolling began from.
    pub start_states: usize,
}

/// The edges a behavior's map may use: its own largest strongly connected
/// component, plus every edge of a behavior some terrain zone requires,
/// with pass-through nodes spliced out (same walks, fewer search states).
#[must_use]
pub fn planning_graph(
    graph: &MotionGraph,
    behavior: usize,
    environment: Option<&Environment>,
) -> MotionGraph {
    let zone_bits = environment.map_or(0, |env| {
        env.zones
            .iter()
            .flat_map(|z| &z.behaviors)
            .filter_map(|name| graph.behavior_index(name))
            .fold(0u64, |bits, b| bits | 1 << b)
    });
    let inside = largest_scc(graph, |e| e.has_label(behavior));
    let keep: Vec<bool> = graph
        .edges
        .iter()
        .map(|e| {
            (e.has_label(behavior) && inside[e.from as usize] && inside[e.to as usize])
                || e.labels & zone_bits != 0
        })
        .collect();
    splice_pass_through(retain_edges(graph.clone(), &keep))
}

/// Computes the cost map `request` describes on `graph`, checking `cancel`
/// as it goes (a cancelled run returns its partial map).
#[tracing::instrument(skip_all, fields(
    class = %graph.class,
    behavior = %request.behavior,
    algorithm = request.algorithm.name(),
))]
pub fn compute_map(
    graph: &MotionGraph,
    request: &MapRequest,
    cancel: &AtomicBool,
) -> Result<MapOutcome, CostMapError> {
    let behavior = behavior_by_name(graph, &request.behavior)?;
    let planning = planning_graph(graph, behavior, request.environment.as_ref());
    let unroll = Unroll::new(&UnrollRequest {
        graph: &planning,
        behavior,
        grid: request.grid,
        params: request.params,
        environment: request.environment.as_ref(),
    })?;
    let (map, stats) = match &request.algorithm {
        Algorithm::MonteCarlo(params) => {
            let outcome = monte_carlo(&unroll, params, cancel)?;
            (outcome.map, MapStats::MonteCarlo(outcome.stats))
        }
        Algorithm::Exact(params) => {
            let outcome = exact(&unroll, params, cancel)?;
            (outcome.map, MapStats::Exact(outcome.stats))
        }
        Algorithm::Grassfire => {
            (grassfire(&unroll), MapStats::Grassfire { nominal_speed_mps: unroll.nominal_speed() })
        }
    };
    tracing::debug!(cells_reached = map.reached(), ?stats, "computed cost map");
    Ok(MapOutcome {
        map,
        stats,
        depth_frames: unroll.depth_frames(),
        top_speed_mps: unroll.top_speed(),
        nominal_speed_mps: unroll.nominal_speed(),
        start_states: unroll.start_states(),
    })
}
