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

/// Cells a fitted opponent grid's sides are rounded out to.
const FIT_CELLS: i64 = 4;

/// The grid an opponent's map needs where maps are made per pose anyway
/// (in a world): the agent's cells, only as many as hold the agent's whole
/// grid as the opponent sees it, and the opponent's own cell. Each side is
/// rounded out to [`FIT_CELLS`] cells, so that an agent that moves a little
/// keeps a still opponent's map. [`opponent_grid`]'s square, centred on
/// the opponent, must hold a circle through the far corner of the agent's
/// grid: for an opponent at the edge of the agent's field, several times
/// the cells, and a search to match.
///
/// # Errors
/// The grid would pass `max_cells` a side (or the poses are not finite).
pub fn fitted_opponent_grid(
    agent_grid: &GridSpec,
    agent: GroundPose,
    opponent: GroundPose,
    max_cells: usize,
) -> Result<GridSpec, LimitExceeded> {
    let s = agent_grid.cell_size_m;
    let [col, row] = agent_grid.origin.map(|o| o as f64);
    let xs = [-col - 0.5, agent_grid.cells_x as f64 - col - 0.5].map(|c| c * s);
    let ys = [-row - 0.5, agent_grid.cells_y as f64 - row - 0.5].map(|r| r * s);
    let (me, them) = (Embedding::new(agent), Embedding::new(opponent));
    // Cells from the opponent's own, each way (the corners' cells).
    let (mut lo, mut hi) = ([0.0f64; 2], [0.0f64; 2]);
    let mut finite = true;
    for corner in xs.iter().flat_map(|&x| ys.iter().map(move |&y| (x, y))) {
        let (x, y) = them.to_local(me.to_world(corner));
        for (k, v) in [x, y].into_iter().enumerate() {
            let cell = (v / s + 0.5).floor();
            // `min` and `max` would pass a NaN by.
            finite &= cell.is_finite();
            lo[k] = lo[k].min(cell);
            hi[k] = hi[k].max(cell);
        }
    }
    let fit = FIT_CELLS as f64;
    let (lo, hi) = (lo.map(|v| (v / fit).floor() * fit), hi.map(|v| (v / fit).ceil() * fit));
    let side = if finite { (hi[0] - lo[0]).max(hi[1] - lo[1]) + 1.0 } else { f64::NAN };
    if side.is_nan() || side > max_cells as f64 {
        let what = "cells a side to cover the agent's grid";
        return Err(LimitExceeded::new("max_cells_per_side", what, side, max_cells as f64));
    }
    Ok(GridSpec {
        cell_size_m: s,
        cells_x: (hi[0] - lo[0]) as usize + 1,
        cells_y: (hi[1] - lo[1]) as usize + 1,
        origin: [-lo[0] as usize, -lo[1] as usize],
    })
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

#[cfg(test)]
mod tests {
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    #[test]
    fn a_fitted_opponent_grid_holds_the_opponent_and_every_cell_of_the_agents() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let pose = |rng: &mut ChaCha8Rng| {
            GroundPose::new(
                rng.random_range(-40.0..40.0),
                rng.random_range(-40.0..40.0),
                rng.random_range(-4.0..4.0),
            )
        };
        for case in 0..300 {
            let cells = [rng.random_range(1..40), rng.random_range(1..40)];
            let grid = GridSpec {
                cell_size_m: rng.random_range(0.25..2.0),
                cells_x: cells[0],
                cells_y: cells[1],
                origin: [rng.random_range(0..cells[0]), rng.random_range(0..cells[1])],
            };
            let (agent, opponent) = (pose(&mut rng), pose(&mut rng));
            let fitted = fitted_opponent_grid(&grid, agent, opponent, 10_000).expect("fits");
            assert_eq!(fitted.cell_size_m, grid.cell_size_m);
            assert_eq!(fitted.cell_of(0.0, 0.0), Some((fitted.origin[0], fitted.origin[1])));
            let (me, them) = (Embedding::new(agent), Embedding::new(opponent));
            let mut used = [[usize::MAX, 0], [usize::MAX, 0]];
            for row in 0..grid.cells_y {
                for col in 0..grid.cells_x {
                    let (x, y) = them.to_local(me.to_world(grid.cell_center(col, row)));
                    let at = fitted.cell_of(x, y);
                    let (c, r) = at.unwrap_or_else(|| panic!("case {case}: ({col}, {row}) off"));
                    used = [
                        [used[0][0].min(c), used[0][1].max(c)],
                        [used[1][0].min(r), used[1][1].max(r)],
                    ];
                }
            }
            // No side more than the rounding (and a cell of corners) past
            // what the agent's cells and the opponent's use.
            let slack = 2 * FIT_CELLS as usize + 2;
            let [ox, oy] = fitted.origin;
            let span = |[lo, hi]: [usize; 2], o: usize| hi.max(o) - lo.min(o) + 1;
            assert!(fitted.cells_x <= span(used[0], ox) + slack, "case {case}: {fitted:?}");
            assert!(fitted.cells_y <= span(used[1], oy) + slack, "case {case}: {fitted:?}");
        }
        let far = GroundPose::new(1e6, 0.0, 0.0);
        let grid = GridSpec::square(30.0, 30);
        assert!(fitted_opponent_grid(&grid, GroundPose::default(), far, 1000).is_err());
        let nan = GroundPose::new(f64::NAN, 0.0, 0.0);
        assert!(fitted_opponent_grid(&grid, GroundPose::default(), nan, 1000).is_err());
    }
}
