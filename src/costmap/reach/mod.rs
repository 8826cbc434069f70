//! Reach first (Sukthankar et al. 2004, eq. 3): the places an agent can get
//! to and act at before any opponent can interfere, read off the cost maps
//! of everyone involved, and ranked by how good they are to act from.
//!
//! A cell of the agent's map qualifies when
//! `C_opp > C_self + T_action + ε`, with `C_opp` the time of the *fastest*
//! opponent to the cell's world centre (an opponent whose map does not
//! cover the point, or marks it unreachable, cannot get there: `+∞`).
//! Cells the agent itself cannot reach never qualify. The evaluation grid
//! is the agent's map; each opponent's time is read, without interpolation,
//! from whichever of its cells holds that world point, so opponents' maps
//! must be large enough to cover the field of play.
//!
//! [`chance`] is the probabilistic rule on the same contest: arrival times
//! with noise, and per cell the probability `p_first` of getting there
//! first; this module's [`reach_first`] is its σ = 0 case. A whole
//! situation (which maps it needs, then its answer) is a [`Situation`].

mod chance;
mod situation;

use std::cmp::Ordering;

use serde::{Deserialize, Serialize};

use super::embed::{
    Embedding, QueryError, check_anchor, check_finite, check_map, check_pose, seconds_at_local,
};
use super::grid::{CostMap, GridSpec};
use crate::graph::GroundPose;
use crate::limit::LimitExceeded;

pub use chance::{
    Arrival, ChanceMap, DEFAULT_SPREAD_S, MAX_SPREAD_S, Noisy, Rule, check_spread, p_first,
    reach_first_noisy,
};
pub use situation::{Contestant, Situation};

/// Someone on the field: their cost map and where they stand in the world.
#[derive(Debug, Clone, Copy)]
pub struct Actor<'a> {
    pub map: &'a CostMap,
    pub pose: GroundPose,
}

/// How good a qualifying cell is to act from (higher is better).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Scoring {
    /// No target: every qualifying cell scores 1, so the widest margin wins.
    #[default]
    Uniform,
    /// Success falls with distance to a world target such as the basket:
    /// `score = 1 / (1 + d)`, `d` in meters from the cell centre. The
    /// paper's choice whenever there is a target.
    NearTarget { x: f64, y: f64 },
}

impl Scoring {
    #[must_use]
    pub fn score(&self, (x, y): (f64, f64)) -> f64 {
        match *self {
            Scoring::Uniform => 1.0,
            Scoring::NearTarget { x: tx, y: ty } => 1.0 / (1.0 + (x - tx).hypot(y - ty)),
        }
    }
}

/// The query's knobs, in seconds.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ReachParams {
    /// `T_action`: time the agent needs at the cell to act (shoot, pass).
    pub action_s: f64,
    /// `ε`: safety margin the agent must beat the opponents by.
    pub margin_s: f64,
    pub scoring: Scoring,
}

/// One listed cell: a qualifying one or, under [`Rule::Probabilistic`],
/// any cell the agent reaches.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReachCell {
    /// The cell in the agent's map.
    pub col: usize,
    pub row: usize,
    /// World coordinates of the cell centre, meters.
    pub x: f64,
    pub y: f64,
    /// `C_self`: the agent's seconds to the cell.
    pub self_s: f64,
    /// `C_opp`: the fastest opponent's seconds, `None` if no opponent can
    /// get there.
    pub opponent_s: Option<f64>,
    /// `C_opp − (C_self + T_action)`: the slack left after acting (above
    /// `ε` for a qualifying cell; any value under the probabilistic rule).
    /// `f64::INFINITY` when no opponent can get there; JSON has no
    /// infinity, so it is carried as `null` there.
    #[serde(with = "infinite_as_null")]
    pub margin_s: f64,
    pub score: f64,
    /// The probability that the agent is there and has acted `ε` before
    /// every opponent arrives, with noisy arrival times (see [`chance`]);
    /// 1 for every qualifying cell when nobody's times are noisy.
    pub p_first: f64,
}

/// The listed cells, best first.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ReachFirst {
    /// Deterministic: the qualifying cells ranked by score (highest
    /// first), then margin (widest first), then position (row, then
    /// column, ascending), so the order is total and reproducible.
    /// Probabilistic: every cell the agent reaches, ranked by
    /// `p_first × score`, then `p_first`, then as above.
    pub cells: Vec<ReachCell>,
}

impl ReachFirst {
    /// The best place to act from, if there is any: a cell the agent has
    /// no chance of getting first is no place to act from.
    #[must_use]
    pub fn best(&self) -> Option<&ReachCell> {
        self.cells.first().filter(|c| c.p_first > 0.0)
    }
}

/// Who gets where first, cell by cell on the agent's grid, for pictures.
#[derive(Debug, Clone, PartialEq)]
pub struct DifferenceMap {
    pub grid: GridSpec,
    /// `C_opp − C_self` in seconds, row-major like the agent's map:
    /// positive where the agent is faster, `+∞` where only the agent gets
    /// there, `−∞` where only opponents do, `None` where nobody does.
    pub diff_s: Vec<Option<f64>>,
    /// The opponents' positions in the agent's local frame, meters.
    pub opponents: Vec<(f64, f64)>,
}

/// Ranks the cells of the agent's map it reaches `T + ε` before every
/// opponent (eq. 3: nobody's arrival time is noisy, so every listed cell
/// has `p_first` 1).
///
/// # Errors
/// Non-finite poses, times or target; negative times; malformed maps.
///
/// # Complexity
/// O(cells × opponents) lookups, then O(q log q) for q qualifying cells.
pub fn reach_first(
    agent: Actor<'_>,
    opponents: &[Actor<'_>],
    params: &ReachParams,
) -> Result<ReachFirst, QueryError> {
    let opponents: Vec<Noisy<'_>> =
        opponents.iter().map(|&actor| Noisy { actor, spread_s: 0.0 }).collect();
    let agent = Noisy { actor: agent, spread_s: 0.0 };
    reach_first_noisy(agent, &opponents, params, Rule::Deterministic)
}

/// The grid an opponent's map needs: the agent's cells, grown to cover
/// the agent's whole grid from where the opponent stands, so that no cell
/// counts as out of the opponent's reach merely for lying off its map.
///
/// # Errors
/// The grown grid would pass `max_cells` a side.
pub fn opponent_grid(
    agent_grid: &GridSpec,
    agent: GroundPose,
    opponent: GroundPose,
    max_cells: usize,
) -> Result<GridSpec, LimitExceeded> {
    let offset = (opponent.x - agent.x).hypot(opponent.y - agent.y);
    let half_diagonal =
        (agent_grid.cells_x as f64).hypot(agent_grid.cells_y as f64) * agent_grid.cell_size_m / 2.0;
    agent_grid.covering(offset + half_diagonal, max_cells)
}

/// `C_opp − C_self` on the agent's grid (see [`DifferenceMap`]).
///
/// # Errors
/// Non-finite poses or malformed maps.
pub fn difference_map(
    agent: Actor<'_>,
    opponents: &[Actor<'_>],
) -> Result<DifferenceMap, QueryError> {
    let mut diff_s = Vec::with_capacity(agent.map.frames.len());
    for_each_contest(agent, opponents, |_, _, _, self_s, opp_s| {
        let diff = match (self_s, fastest(opp_s)) {
            (None, None) => None,
            (Some(_), None) => Some(f64::INFINITY),
            (None, Some(_)) => Some(f64::NEG_INFINITY),
            (Some(s), Some(o)) => Some(o - s),
        };
        diff_s.push(diff);
    })?;
    let me = Embedding::new(agent.pose);
    let opponents = opponents.iter().map(|o| me.to_local((o.pose.x, o.pose.y))).collect();
    Ok(DifferenceMap { grid: agent.map.grid, diff_s, opponents })
}

/// Calls `visit(col, row, world centre, C_self, each opponent's time)`
/// for every cell of the agent's map, row-major, after checking every
/// input.
fn for_each_contest(
    agent: Actor<'_>,
    opponents: &[Actor<'_>],
    mut visit: impl FnMut(usize, usize, (f64, f64), Option<f64>, &[Option<f64>]),
) -> Result<(), QueryError> {
    check_map("agent", agent.map)?;
    check_pose("agent pose", agent.pose)?;
    check_anchor("the agent's map", agent.map, agent.pose)?;
    for (i, o) in opponents.iter().enumerate() {
        check_map(&format!("opponent {i}"), o.map)?;
        check_pose(&format!("opponent {i} pose"), o.pose)?;
        check_anchor(&format!("the map of opponent {i}"), o.map, o.pose)?;
    }
    let me = Embedding::new(agent.pose);
    let them: Vec<(Embedding, &CostMap)> =
        opponents.iter().map(|o| (Embedding::new(o.pose), o.map)).collect();
    let grid = &agent.map.grid;
    let mut opp_s = vec![None; them.len()];
    for row in 0..grid.cells_y {
        for col in 0..grid.cells_x {
            let local = grid.cell_center(col, row);
            let world = me.to_world(local);
            let self_s = seconds_at_local(agent.map, local.0, local.1);
            for (time, (pose, map)) in opp_s.iter_mut().zip(&them) {
                *time = pose.lookup(map, world);
            }
            visit(col, row, world, self_s, &opp_s);
        }
    }
    Ok(())
}

/// `C_opp`: the fastest opponent's time, `None` if none gets there.
fn fastest(opp_s: &[Option<f64>]) -> Option<f64> {
    opp_s.iter().flatten().copied().min_by(f64::total_cmp)
}

fn check_params(params: &ReachParams) -> Result<(), QueryError> {
    for (what, value) in [("action time", params.action_s), ("margin", params.margin_s)] {
        if check_finite(what, value)? < 0.0 {
            return Err(QueryError::Negative { what: what.to_owned(), value });
        }
    }
    if let Scoring::NearTarget { x, y } = params.scoring {
        check_finite("target x", x)?;
        check_finite("target y", y)?;
    }
    Ok(())
}

fn rank(a: &ReachCell, b: &ReachCell) -> Ordering {
    b.score
        .total_cmp(&a.score)
        .then(b.margin_s.total_cmp(&a.margin_s))
        .then((a.row, a.col).cmp(&(b.row, b.col)))
}

/// JSON cannot hold `inf`; an unbeatable margin travels as `null`.
mod infinite_as_null {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(value: &f64, s: S) -> Result<S::Ok, S::Error> {
        value.is_finite().then_some(*value).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::INFINITY))
    }
}
