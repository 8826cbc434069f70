//! One reach-first situation, planned, supplied and finished. The core
//! says which maps the answer needs ([`Situation::plan`]), the caller
//! finds or computes them (the command line from graph files, the service
//! from its cache, store and pool), and the core finishes the answer
//! ([`Situation::finish`]) and its picture
//! ([`reach_picture`](crate::costmap::render::reach_picture)). Both callers
//! go through here, so a scene has one answer whoever asks.

use super::{
    Actor, Noisy, ReachFirst, ReachParams, Rule, fitted_opponent_grid, opponent_grid,
    reach_first_noisy,
};
use crate::costmap::embed::QueryError;
use crate::costmap::grid::{CostMap, GridSpec};
use crate::costmap::motion::MotionState;
use crate::costmap::spec::MapSpec;
use crate::costmap::{CostMapError, MapRequest};
use crate::graph::GroundPose;
use crate::limit::LimitExceeded;

/// Someone in the situation: which map they move by (`M` is the caller's
/// name for a graph: a file, a class), their behavior, where they stand,
/// how they move now, how tired they are and how their arrival times
/// spread.
#[derive(Debug, Clone, PartialEq)]
pub struct Contestant<M> {
    pub model: M,
    pub behavior: String,
    pub pose: GroundPose,
    /// The current motion; `None` for a map from any state.
    pub motion: Option<MotionState>,
    /// What is left of their reserve, 0 to 1; `None` for the spec's.
    pub reserve_fraction: Option<f64>,
    /// σ of the arrival times, seconds (see [`Rule`]).
    pub spread_s: f64,
}

/// The agent against its opponents, on maps the spec describes.
#[derive(Debug, Clone, PartialEq)]
pub struct Situation<M> {
    pub agent: Contestant<M>,
    /// The fastest one counts.
    pub opponents: Vec<Contestant<M>>,
    /// The agent's map; each opponent's has its cells, grown to cover the
    /// agent's whole field from where the opponent stands.
    pub spec: MapSpec,
    pub params: ReachParams,
    pub rule: Rule,
}

impl<M> Situation<M> {
    /// The maps the answer needs: the agent's first, then each opponent's
    /// in order, each with the model it is of.
    ///
    /// # Errors
    /// A spec with an environment (reach first reads maps at poses of their
    /// own, so its maps are open ones) or a motion of its own (each actor
    /// moves its own way), the spec's own error, or an opponent's grid
    /// past `max_cells` a side.
    pub fn plan(&self, max_cells: usize) -> Result<Vec<(&M, MapRequest)>, CostMapError> {
        self.plan_with(max_cells, opponent_grid)
    }

    /// [`plan`](Self::plan) for a world, where every actor's map is made at
    /// its own pose: each opponent's grid holds just the agent's
    /// ([`fitted_opponent_grid`]), not the square around the opponent
    /// that an open map, good at any pose, is cached as.
    ///
    /// # Errors
    /// As [`plan`](Self::plan).
    pub fn plan_in_world(&self, max_cells: usize) -> Result<Vec<(&M, MapRequest)>, CostMapError> {
        self.plan_with(max_cells, fitted_opponent_grid)
    }

    fn plan_with(
        &self,
        max_cells: usize,
        opponent_grid: impl Fn(
            &GridSpec,
            GroundPose,
            GroundPose,
            usize,
        ) -> Result<GridSpec, LimitExceeded>,
    ) -> Result<Vec<(&M, MapRequest)>, CostMapError> {
        if self.spec.environment.is_some() {
            return Err(CostMapError::invalid(
                "environment",
                "reach first answers on open maps; compute maps with obstacles one at a time",
            ));
        }
        if self.spec.motion.is_some() {
            return Err(CostMapError::invalid(
                "current",
                "in reach first each actor moves its own way: give each one its motion",
            ));
        }
        let own = |c: &Contestant<M>| -> Result<MapRequest, CostMapError> {
            let mut request = self.spec.request(&c.behavior)?;
            request.motion = c.motion;
            if let Some(fraction) = c.reserve_fraction {
                request.params.reserve_fraction = fraction;
            }
            Ok(request)
        };
        let mine = own(&self.agent)?;
        let mut plan = Vec::with_capacity(1 + self.opponents.len());
        for o in &self.opponents {
            let mut request = own(o)?;
            request.grid = opponent_grid(&mine.grid, self.agent.pose, o.pose, max_cells)?;
            plan.push((&o.model, request));
        }
        plan.insert(0, (&self.agent.model, mine));
        Ok(plan)
    }

    /// The answer, from the planned maps in the plan's order.
    ///
    /// # Errors
    /// Not one map per contestant, or the contest's own error (a map with
    /// obstacles, poses that are not finite).
    pub fn finish(&self, maps: &[&CostMap]) -> Result<ReachFirst, QueryError> {
        let (actors, them) = self.noisy(maps)?;
        reach_first_noisy(actors, &them, &self.params, self.rule)
    }

    /// The agent and each opponent on their maps.
    ///
    /// # Errors
    /// Not one map per contestant.
    pub fn noisy<'m>(
        &self,
        maps: &[&'m CostMap],
    ) -> Result<(Noisy<'m>, Vec<Noisy<'m>>), QueryError> {
        let [mine, theirs @ ..] = maps else {
            return Err(QueryError::Maps { expected: 1 + self.opponents.len(), got: 0 });
        };
        if theirs.len() != self.opponents.len() {
            let (expected, got) = (1 + self.opponents.len(), maps.len());
            return Err(QueryError::Maps { expected, got });
        }
        let noisy = |map: &'m CostMap, c: &Contestant<M>| Noisy {
            actor: Actor { map, pose: c.pose },
            spread_s: c.spread_s,
        };
        let them = theirs.iter().zip(&self.opponents).map(|(map, o)| noisy(map, o)).collect();
        Ok((noisy(mine, &self.agent), them))
    }
}
