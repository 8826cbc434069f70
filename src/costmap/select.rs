//! Behavior selection (the paper's framework, step 5): of the behaviors an
//! agent could use to get to a goal, pick the one that gets there soonest,
//! and say what each would cost so the caller can weigh other concerns
//! (sneaking is slower but quiet).

use serde::{Deserialize, Serialize};

use super::compute::MapRequest;
use super::embed::{Embedding, QueryError, check_finite, check_map, check_pose};
use super::grid::{CostMap, GridSpec};
use super::spec::MapSpec;
use super::unroll::CostMapError;
use crate::graph::GroundPose;
use crate::limit::LimitExceeded;

/// One behavior's answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BehaviorCost {
    pub behavior: String,
    /// Seconds to the goal, `None` if this behavior cannot get there.
    pub seconds: Option<f64>,
    pub reachable: bool,
}

/// Every behavior's cost, in the order given, and the cheapest.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Selection {
    pub costs: Vec<BehaviorCost>,
    /// Index into `costs` of the cheapest reachable behavior (the first
    /// one given on a tie), `None` if none reaches the goal.
    pub best: Option<usize>,
}

impl Selection {
    /// The cheapest reachable behavior.
    #[must_use]
    pub fn best_behavior(&self) -> Option<&BehaviorCost> {
        self.costs.get(self.best?)
    }
}

/// The grid a behavior's map needs to answer for `goal` from `start`: the
/// requested cells, grown to cover the distance between them.
///
/// # Errors
/// The grown grid would pass `max_cells` a side.
pub fn goal_grid(
    grid: &GridSpec,
    start: GroundPose,
    goal: (f64, f64),
    max_cells: usize,
) -> Result<GridSpec, LimitExceeded> {
    grid.covering((goal.0 - start.x).hypot(goal.1 - start.y), max_cells)
}

/// The maps a selection needs: one per behavior, in order, each on the
/// spec's grid grown to reach `goal` from `start` (see [`goal_grid`]).
/// The caller finds or computes them, then [`select_behavior`] finishes.
///
/// # Errors
/// No behavior; a spec with an environment (a selection reads its maps at
/// a pose of its own, so they are open ones); the spec's own error, or a
/// grid past `max_cells` a side.
pub fn plan_select(
    spec: &MapSpec,
    behaviors: &[String],
    start: GroundPose,
    goal: (f64, f64),
    max_cells: usize,
) -> Result<Vec<MapRequest>, CostMapError> {
    if behaviors.is_empty() {
        return Err(CostMapError::invalid("behaviors", "name at least one behavior"));
    }
    if spec.environment.is_some() {
        return Err(CostMapError::invalid(
            "environment",
            "select answers on open maps; compute maps with obstacles one at a time",
        ));
    }
    behaviors
        .iter()
        .map(|behavior| {
            let mut request = spec.request(behavior)?;
            request.grid = goal_grid(&request.grid, start, goal, max_cells)?;
            Ok(request)
        })
        .collect()
}

/// Costs of reaching world point `goal` from world pose `start` with each
/// behavior's map, and the cheapest.
///
/// # Errors
/// A non-finite start or goal, a malformed map, or a map with obstacles
/// computed at another pose.
///
/// # Complexity
/// O(behaviors).
pub fn select_behavior(
    behaviors: &[(&str, &CostMap)],
    start: GroundPose,
    goal: (f64, f64),
) -> Result<Selection, QueryError> {
    check_pose("start", start)?;
    check_finite("goal x", goal.0)?;
    check_finite("goal y", goal.1)?;
    let from = Embedding::new(start);
    let mut costs = Vec::with_capacity(behaviors.len());
    let mut best: Option<(usize, f64)> = None;
    for (i, &(name, map)) in behaviors.iter().enumerate() {
        check_map(name, map)?;
        let seconds = from.path_cost(map, goal)?;
        if let Some(s) = seconds
            && best.is_none_or(|(_, b)| s < b)
        {
            best = Some((i, s));
        }
        costs.push(BehaviorCost {
            behavior: name.to_owned(),
            seconds,
            reachable: seconds.is_some(),
        });
    }
    Ok(Selection { costs, best: best.map(|(i, _)| i) })
}
