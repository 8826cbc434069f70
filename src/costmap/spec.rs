//! A cost map as a caller describes it, before it meets a graph: the grid,
//! the algorithm and its knobs, each with its default, defined once here.
//! The CLI's flags, the service's `MapOptions` message and the client's
//! request are three spellings of a [`MapSpec`]; each fills one and asks it
//! for its [`MapRequest`], so that the same values are checked the same
//! way, and an error names the same field (`grid.size_m`,
//! `monte_carlo.time_limit_s`) however the value came in. What needs the
//! graph (the behavior, the depth, the environment's fit) is checked later,
//! once, by [`MapRequest::validate`].

use std::time::Duration;

use super::compute::{Algorithm, MapRequest};
use super::exact::ExactParams;
use super::grid::GridSpec;
use super::monte_carlo::MonteCarloParams;
use super::motion::MotionState;
use super::obstacles::{DEFAULT_CLEARANCE_M, Environment, check_clearance};
use super::unroll::{CostMapError, UnrollParams, check_reserve};

/// The paper's map: 50 ft square.
pub const DEFAULT_SIZE_M: f64 = 15.24;
/// The paper's resolution: 10 × 10 cells.
pub const DEFAULT_CELLS: usize = 10;
/// A Monte Carlo run's time budget unless told, seconds.
pub const DEFAULT_TIME_LIMIT_S: f64 = 60.0;
/// Longest time budget a Monte Carlo run may be given, seconds.
pub const MAX_TIME_LIMIT_S: f64 = 1e6;

/// Which algorithm unrolls the map, with its knobs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AlgorithmSpec {
    Exact(ExactParams),
    MonteCarlo {
        seed: u64,
        /// Stop after this many walks in a row improve nothing.
        patience: u64,
        /// Most walks.
        max_walks: u64,
        /// Stop after this many seconds (the map so far is the answer).
        time_limit_s: f64,
    },
    Grassfire,
}

impl AlgorithmSpec {
    /// Monte Carlo with every knob at its default.
    #[must_use]
    pub fn monte_carlo() -> Self {
        let defaults = MonteCarloParams::default();
        AlgorithmSpec::MonteCarlo {
            seed: defaults.seed,
            patience: defaults.patience.unwrap_or(u64::MAX),
            max_walks: defaults.max_walks.unwrap_or(u64::MAX),
            time_limit_s: DEFAULT_TIME_LIMIT_S,
        }
    }
}

impl Default for AlgorithmSpec {
    /// The exact search: deterministic, the minimum for its discretization.
    fn default() -> Self {
        AlgorithmSpec::Exact(ExactParams::default())
    }
}

/// A map as a caller describes it (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct MapSpec {
    /// Side of the square map, meters.
    pub size_m: f64,
    /// Cells per side.
    pub cells: usize,
    pub algorithm: AlgorithmSpec,
    /// Cost weight of the squared root-to-cell-centre distance, frames/m².
    pub alpha: f64,
    /// Longest walk or search path, frames; `None` from the map's size and
    /// the behavior's top speed.
    pub max_depth_frames: Option<u32>,
    /// How close the root may come to an obstacle, meters.
    pub clearance_m: f64,
    /// Obstacles and terrain around a start pose; `None` for open ground.
    pub environment: Option<Environment>,
    /// The agent's current motion; `None` for a map from any state.
    pub motion: Option<MotionState>,
    /// What is left of the agent's reserve, 0 (spent) to 1 (fresh), for a
    /// class that tires.
    pub reserve_fraction: f64,
}

impl Default for MapSpec {
    /// The paper's map, searched exactly, on open ground.
    fn default() -> Self {
        Self {
            size_m: DEFAULT_SIZE_M,
            cells: DEFAULT_CELLS,
            algorithm: AlgorithmSpec::default(),
            alpha: 0.0,
            max_depth_frames: None,
            clearance_m: DEFAULT_CLEARANCE_M,
            environment: None,
            motion: None,
            reserve_fraction: 1.0,
        }
    }
}

impl MapSpec {
    /// Checks what can be checked without a graph.
    ///
    /// # Errors
    /// [`CostMapError::InvalidParameter`] naming the field: `grid.size_m`,
    /// `grid.cells`, `monte_carlo.time_limit_s`, or the motion's own
    /// (`current.speed_mps`, ...).
    pub fn check(&self) -> Result<(), CostMapError> {
        if !(self.size_m.is_finite() && self.size_m > 0.0) {
            let reason = format!("{} is not a positive size in meters", self.size_m);
            return Err(CostMapError::invalid("grid.size_m", reason));
        }
        if self.cells == 0 {
            return Err(CostMapError::invalid("grid.cells", "the map needs at least one cell"));
        }
        if !(self.alpha.is_finite() && self.alpha >= 0.0) {
            return Err(CostMapError::invalid("alpha", "must be finite and non-negative"));
        }
        check_clearance(self.clearance_m)?;
        if self.max_depth_frames == Some(0) {
            return Err(CostMapError::invalid("max_depth_frames", "must be at least 1"));
        }
        match self.algorithm {
            AlgorithmSpec::Exact(params) => params.validate().map_err(|e| within("exact", e))?,
            AlgorithmSpec::MonteCarlo { time_limit_s: s, .. } => {
                if !(s.is_finite() && s > 0.0 && s <= MAX_TIME_LIMIT_S) {
                    let reason =
                        format!("{s} is not a number of seconds in (0, {MAX_TIME_LIMIT_S}]");
                    return Err(CostMapError::invalid("monte_carlo.time_limit_s", reason));
                }
                if let Algorithm::MonteCarlo(params) = self.algorithm() {
                    params.validate().map_err(|e| within("monte_carlo", e))?;
                }
            }
            AlgorithmSpec::Grassfire => {}
        }
        if let Some(motion) = &self.motion {
            motion.validate()?;
        }
        check_reserve(self.reserve_fraction)
    }

    /// The algorithm as the library runs it.
    fn algorithm(&self) -> Algorithm {
        match self.algorithm {
            AlgorithmSpec::Exact(params) => Algorithm::Exact(params),
            AlgorithmSpec::MonteCarlo { seed, patience, max_walks, time_limit_s } => {
                Algorithm::MonteCarlo(MonteCarloParams {
                    seed,
                    patience: Some(patience),
                    max_walks: Some(max_walks),
                    time_limit: Some(Duration::from_secs_f64(time_limit_s.clamp(0.0, 1e9))),
                })
            }
            AlgorithmSpec::Grassfire => Algorithm::Grassfire,
        }
    }

    /// The request for `behavior`'s map, checked as [`check`](Self::check)
    /// checks it.
    ///
    /// # Errors
    /// As [`check`](Self::check).
    pub fn request(&self, behavior: &str) -> Result<MapRequest, CostMapError> {
        self.check()?;
        Ok(MapRequest {
            behavior: behavior.to_string(),
            grid: GridSpec::square(self.size_m, self.cells),
            params: UnrollParams {
                alpha: self.alpha,
                max_depth_frames: self.max_depth_frames,
                clearance_m: self.clearance_m,
                reserve_fraction: self.reserve_fraction,
            },
            algorithm: self.algorithm(),
            environment: self.environment.clone(),
            motion: self.motion,
        })
    }
}

/// `e` with its field named within `message` (`heading_bins` in
/// `exact`).
fn within(message: &str, e: CostMapError) -> CostMapError {
    match e {
        CostMapError::InvalidParameter { field, reason } => {
            CostMapError::InvalidParameter { field: format!("{message}.{field}"), reason }
        }
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(spec: &MapSpec) -> String {
        match spec.request("walk") {
            Err(CostMapError::InvalidParameter { field, .. }) => field,
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn defaults_are_the_papers_exact_map() {
        let request = MapSpec::default().request("walk").unwrap();
        assert_eq!(request.grid, GridSpec::square(15.24, 10));
        assert_eq!(request.algorithm, Algorithm::Exact(ExactParams::default()));
        assert_eq!((request.params.alpha, request.environment, request.motion), (0.0, None, None));
    }

    #[test]
    fn each_bad_value_names_its_field() {
        let bad = |f: fn(&mut MapSpec)| {
            let mut spec = MapSpec::default();
            f(&mut spec);
            field(&spec)
        };
        assert_eq!(bad(|s| s.size_m = -1.0), "grid.size_m");
        assert_eq!(bad(|s| s.size_m = f64::NAN), "grid.size_m");
        assert_eq!(bad(|s| s.cells = 0), "grid.cells");
        assert_eq!(bad(|s| s.alpha = -1.0), "alpha");
        assert_eq!(bad(|s| s.max_depth_frames = Some(0)), "max_depth_frames");
        let coarse = |s: &mut MapSpec| {
            s.algorithm =
                AlgorithmSpec::Exact(ExactParams { heading_bins: 0, ..ExactParams::default() });
        };
        assert_eq!(bad(coarse), "exact.heading_bins");
        let slow = |s: &mut MapSpec| {
            s.algorithm = AlgorithmSpec::MonteCarlo {
                seed: 1,
                patience: 10,
                max_walks: 10,
                time_limit_s: 0.0,
            };
        };
        assert_eq!(bad(slow), "monte_carlo.time_limit_s");
        let impatient = |s: &mut MapSpec| {
            s.algorithm = AlgorithmSpec::MonteCarlo {
                seed: 1,
                patience: 0,
                max_walks: 10,
                time_limit_s: 1.0,
            };
        };
        assert_eq!(bad(impatient), "monte_carlo.patience");
        let moving = |s: &mut MapSpec| {
            s.motion = Some(MotionState::at_speed(-1.0));
        };
        assert!(bad(moving).starts_with("current."), "{}", bad(moving));
    }
}
