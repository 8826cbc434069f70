//! A path cost from a pose of its own, around obstacles: the value, at the
//! target's cell, of the map the request would make at that pose, without
//! making the map. In a world every query starts somewhere else, and a
//! map per start costs what a map costs; the exact search's goal-directed
//! form ([`exact_at`]) gives the same number from the few states that can
//! matter to one cell.
//!
//! Other algorithms have no goal-directed form here: their whole map is
//! computed and read.

use super::compute::{Algorithm, ValidMapRequest, compute_map, planning_graph};
use super::embed::local_point;
use super::exact::exact_at;
use super::unroll::{CostMapError, Unroll, UnrollRequest};
use crate::control::Control;
use crate::graph::MotionGraph;

/// What one path cost took.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PoseCostStats {
    /// States the goal-directed searches expanded (0 for a full map).
    pub expansions: u64,
    /// Whether a memory budget cut a search short: the cost is then an
    /// upper bound.
    pub truncated: bool,
}

/// Seconds from the request's start pose (its environment's start) to the
/// world point `target`, on the map the request would make there: `None`
/// if the target is off the grid or no walk reaches its cell.
///
/// # Errors
/// As [`compute_map`]: an invalid request for this graph, a stop of
/// `control` (its budget among the reasons).
pub fn pose_cost(
    graph: &MotionGraph,
    request: &ValidMapRequest,
    target: (f64, f64),
    control: &Control,
) -> Result<(Option<f64>, PoseCostStats), CostMapError> {
    let req = request.request();
    let start = req.environment.as_ref().map(|e| e.start).unwrap_or_default();
    let (x, y) = local_point(start, target);
    let Algorithm::Exact(params) = req.algorithm else {
        let map = compute_map(graph, request, control)?.map;
        return Ok((map.seconds_at(x, y), PoseCostStats::default()));
    };
    let Some((col, row)) = req.grid.cell_of(x, y) else {
        return Ok((None, PoseCostStats::default()));
    };
    let cell = req.grid.index(col, row);
    let planning = planning_graph(graph, request.behavior(), req.environment.as_ref());
    let compiled = UnrollRequest {
        graph: &planning,
        behavior: request.behavior(),
        grid: req.grid,
        params: req.params,
        environment: req.environment.as_ref(),
        motion: req.motion,
        limits: request.limits(),
    };
    let unroll = Unroll::new(&compiled)?;
    let goal = exact_at(&unroll, &params, cell, control)?;
    let mut stats =
        PoseCostStats { expansions: goal.stats.expansions, truncated: goal.stats.truncated };
    let mut frames = goal.frames;
    // As the full map does: a conditioned cost never beats the cost from
    // any state (see `compute_map_over`).
    if req.motion.is_some() {
        let free = Unroll::new(&UnrollRequest { motion: None, ..compiled })?;
        if free.start_states() > unroll.start_states() {
            let floor = exact_at(&free, &params, cell, control)?;
            stats.expansions += floor.stats.expansions;
            stats.truncated |= floor.stats.truncated;
            frames = frames.max(floor.frames);
        }
    }
    Ok((frames.is_finite().then(|| frames / graph.fps), stats))
}
