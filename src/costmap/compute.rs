//! The one entry point that turns (graph, behavior, grid, environment,
//! algorithm) into a cost map. A [`MapRequest`] is validated once against
//! the graph and the [`MapLimits`] into a [`ValidMapRequest`] carrying the
//! key a cache files the map under; [`compute_map`] then cuts the graph
//! down to what the behavior can play forever (plus the edges terrain
//! zones license), compiles the request and runs the chosen algorithm. The
//! CLI and the service call this, so both answer the same question the
//! same way.

use serde::{Deserialize, Serialize};

use super::exact::{ExactParams, ExactStats, exact};
use super::grassfire::{grassfire, work_units};
use super::grid::{CostMap, GridSpec};
use super::limits::MapLimits;
use super::monte_carlo::{MonteCarloParams, MonteCarloStats, StopReason, monte_carlo};
use super::motion::MotionState;
use super::obstacles::{Environment, LocalEnvironment};
use super::unroll::{
    CostMapError, Unroll, UnrollParams, UnrollRequest, behavior_by_name, check_reserve,
    validate_grid,
};
use crate::control::Control;
use crate::digest::Digest;
use crate::graph::prune::{largest_scc, retain_edges};
use crate::graph::splice::splice_pass_through;
use crate::graph::{FrameMotion, MotionGraph};
use crate::limit::LimitExceeded;

/// The version of the code that turns a request into a map's numbers.
/// Every map key and every stored map carries it, so that a map computed
/// by other code is never served as this code's: bump it whenever the
/// numbers a map holds for the same graph and request may change (an
/// algorithm, a default, the lattice) or the stats stored beside them change
/// shape. Version 2 is the first bump (version 1 maps were keyed without
/// it); version 3 maps' exact stats report the search's memory; version 4
/// exact maps break ties between arrivals by pose, not by order, and stop
/// a step at any blocked cell it crosses, not only the one it lands in;
/// version 5 keeps the root its clearance (half a body) off obstacles.
pub const MAP_VERSION: u32 = 5;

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
    /// The agent's current motion; `None` for a map from any state.
    pub motion: Option<MotionState>,
}

/// What the algorithm reports besides the map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum MapStats {
    MonteCarlo(MonteCarloStats),
    Exact(ExactStats),
    Grassfire { nominal_speed_mps: f64 },
}

/// A finished map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    /// Whether the same request on the same graph always gives this map:
    /// false for a Monte Carlo run cut by its time budget, whose map
    /// depends on the machine's speed.
    pub reproducible: bool,
}

/// A [`MapRequest`] checked once, against one graph and the limits, in
/// canonical form, with the key of everything that determines its map.
#[derive(Debug, Clone)]
pub struct ValidMapRequest {
    request: MapRequest,
    behavior: usize,
    limits: MapLimits,
    key: Digest,
}

impl ValidMapRequest {
    /// What the map is computed from, canonical: `-0.0` is `0.0` and an
    /// open-ended Monte Carlo run is capped at the walk limit.
    #[must_use]
    pub fn request(&self) -> &MapRequest {
        &self.request
    }

    /// The behavior's index in the graph.
    #[must_use]
    pub fn behavior(&self) -> usize {
        self.behavior
    }

    /// The limits the request was validated within.
    #[must_use]
    pub fn limits(&self) -> MapLimits {
        self.limits
    }

    /// The request a conditioned map is clamped to (the same without its
    /// motion, for a fresh agent), if this one has a floor to respect: a
    /// map conditioned on a motion or a spent reserve, from an algorithm
    /// other than grassfire.
    #[must_use]
    pub fn unconditioned(&self) -> Option<MapRequest> {
        let r = &self.request;
        (r.conditioned() && !matches!(r.algorithm, Algorithm::Grassfire)).then(|| {
            let params = UnrollParams { reserve_fraction: 1.0, ..r.params };
            MapRequest { motion: None, params, ..r.clone() }
        })
    }

    /// The digest of the graph's digest, the canonical request, the memory
    /// budget and [`MAP_VERSION`]: equal keys, equal maps (for
    /// reproducible runs).
    #[must_use]
    pub fn key(&self) -> Digest {
        self.key
    }
}

impl MapRequest {
    /// Whether the map is of an agent in a given state (its motion, or
    /// its reserve part spent), not of one in any.
    fn conditioned(&self) -> bool {
        self.motion.is_some() || self.params.reserve_fraction < 1.0
    }

    /// Checks every parameter against `graph` (whose digest is
    /// `graph_digest`, e.g. [`MotionGraph::digest`]) and `limits`, before any
    /// work: behavior, grid, depth, α, algorithm, environment.
    ///
    /// # Errors
    /// The first parameter at fault, by field, or the limit it exceeds.
    pub fn validate(
        &self,
        graph: &MotionGraph,
        graph_digest: Digest,
        limits: &MapLimits,
    ) -> Result<ValidMapRequest, CostMapError> {
        let behavior = behavior_by_name(graph, &self.behavior)?;
        if !graph.edges.iter().any(|e| e.has_label(behavior)) {
            return Err(CostMapError::EmptyBehavior(self.behavior.clone()));
        }
        let mut request = self.clone();
        canonicalize(&mut request, limits);
        check_reserve(request.params.reserve_fraction)?;
        if graph.endurance.is_none() {
            // A class that does not tire is the same at any reserve.
            request.params.reserve_fraction = 1.0;
        }
        validate_grid(&request.grid, limits)?;
        let p = &request.params;
        if !(p.alpha.is_finite() && p.alpha >= 0.0) {
            return Err(CostMapError::invalid("alpha", "must be finite and non-negative"));
        }
        if let Some(d) = p.max_depth_frames {
            if d == 0 {
                return Err(CostMapError::invalid("max_depth_frames", "must be at least 1"));
            }
            let max = f64::from(limits.max_depth_frames);
            LimitExceeded::check("max_depth_frames", "max_depth_frames", f64::from(d), max)?;
        }
        match &request.algorithm {
            Algorithm::MonteCarlo(mc) => {
                mc.validate()?;
                if let Some(n) = mc.max_walks {
                    LimitExceeded::check(
                        "max_walks",
                        "max_walks",
                        n as f64,
                        limits.max_walks as f64,
                    )?;
                }
            }
            Algorithm::Exact(ex) => ex.validate()?,
            Algorithm::Grassfire => {}
        }
        if let Some(motion) = &request.motion {
            motion.validate()?;
        }
        if let Some(env) = &request.environment {
            // Builds the local environment once to check it, then drops it:
            // cheap next to any run, and it catches a start inside a wall.
            LocalEnvironment::new(env, request.params.clearance_m, &request.grid, graph, limits)?;
        }
        let body = postcard::to_allocvec(&request)
            .map_err(|e| CostMapError::invalid("request", e.to_string()))?;
        let budget = (limits.memory_bytes as u64).to_le_bytes();
        let version = MAP_VERSION.to_le_bytes();
        let reserve = request.params.reserve_fraction.to_le_bytes();
        let mut parts = vec![&graph_digest.0[..], &body, &budget, &version];
        if request.params.reserve_fraction < 1.0 {
            parts.push(&reserve);
        }
        let key = Digest::of_parts(&parts);
        Ok(ValidMapRequest { request, behavior, limits: *limits, key })
    }
}

/// Runs one algorithm over a compiled request: the map, its stats and
/// whether the run is reproducible. A partial map is never an answer here.
fn run(
    unroll: &Unroll,
    algorithm: &Algorithm,
    control: &Control,
) -> Result<(CostMap, MapStats, bool), CostMapError> {
    Ok(match algorithm {
        Algorithm::MonteCarlo(params) => {
            let outcome = monte_carlo(unroll, params, control)?;
            let stop = outcome.stats.stop.unwrap_or(StopReason::WalkBudget);
            if let StopReason::Interrupted(why) = stop {
                return Err(why.into());
            }
            (outcome.map, MapStats::MonteCarlo(outcome.stats), stop.reproducible())
        }
        Algorithm::Exact(params) => {
            let outcome = exact(unroll, params, control)?;
            if let Some(why) = outcome.stats.interrupted {
                return Err(why.into());
            }
            (outcome.map, MapStats::Exact(outcome.stats), true)
        }
        Algorithm::Grassfire => {
            control.spend(work_units(unroll))?;
            let speed = unroll.nominal_speed();
            (grassfire(unroll), MapStats::Grassfire { nominal_speed_mps: speed }, true)
        }
    })
}

/// One spelling for equal requests: `-0.0` as `0.0` (they would hash
/// apart), and a Monte Carlo run with no walk cap capped at the limit.
fn canonicalize(request: &mut MapRequest, limits: &MapLimits) {
    let zero = |v: &mut f64| *v += 0.0;
    zero(&mut request.grid.cell_size_m);
    zero(&mut request.params.alpha);
    zero(&mut request.params.reserve_fraction);
    match &mut request.algorithm {
        Algorithm::MonteCarlo(mc) => {
            mc.max_walks.get_or_insert(limits.max_walks);
        }
        Algorithm::Exact(ex) => zero(&mut ex.min_lattice_m),
        Algorithm::Grassfire => {}
    }
    if let Some(motion) = &mut request.motion {
        zero(&mut motion.speed_mps);
        zero(&mut motion.speed_tolerance_mps);
        motion.turn_rate_rad_s.iter_mut().for_each(zero);
        zero(&mut motion.turn_tolerance_rad_s);
    }
    if let Some(env) = &mut request.environment {
        zero(&mut env.start.x);
        zero(&mut env.start.y);
        zero(&mut env.start.heading);
        let polygons = env.obstacles.iter_mut().filter_map(|o| match o {
            super::obstacles::Obstacle::Polygon(p) => Some(p),
            super::obstacles::Obstacle::Cells(_) | super::obstacles::Obstacle::Raster(_) => None,
        });
        for polygon in polygons.chain(env.zones.iter_mut().map(|z| &mut z.polygon)) {
            polygon.vertices.iter_mut().flatten().for_each(zero);
        }
    }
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

/// How each start frame of `behavior`'s open-ground map moves: the frames
/// a [`MotionState`] chooses among (see [`MotionState::or_nearest`]).
///
/// # Complexity
/// O(graph) for the planning graph, then O(frames × window).
#[must_use]
pub fn start_motions(graph: &MotionGraph, behavior: usize) -> Vec<FrameMotion> {
    let planning = planning_graph(graph, behavior, None);
    planning
        .edges
        .iter()
        .filter(|e| e.has_label(behavior))
        .flat_map(|e| (0..e.frames).map(|k| e.motion_at(k, planning.fps)))
        .collect()
}

/// Computes the map of a request validated against `graph`, checking
/// `control` as it goes and charging its budget the work done (both runs
/// of a map conditioned on motion that needs its floor; see
/// [`crate::control`] for the units). A map with obstacles or zones records its start pose,
/// and can only be read from there.
///
/// # Errors
/// [`CostMapError::Interrupted`] when `control` stops the run (a partial
/// map is never an answer here), over budget among the reasons; a graph
/// other than the one the request was validated against; a behavior with
/// no cycle.
#[tracing::instrument(skip_all, fields(
    class = %graph.class,
    behavior = %request.request.behavior,
    algorithm = request.request.algorithm.name(),
))]
pub fn compute_map(
    graph: &MotionGraph,
    request: &ValidMapRequest,
    control: &Control,
) -> Result<MapOutcome, CostMapError> {
    compute_map_over(graph, request, None, control)
}

/// [`compute_map`], given the floor of a conditioned request if the
/// caller has it: the map of the same request without its motion
/// ([`ValidMapRequest::unconditioned`]), which it would otherwise compute.
///
/// # Errors
/// As [`compute_map`]; a floor on another grid.
pub fn compute_map_over(
    graph: &MotionGraph,
    request: &ValidMapRequest,
    floor: Option<&MapOutcome>,
    control: &Control,
) -> Result<MapOutcome, CostMapError> {
    let (behavior, req) = (request.behavior, &request.request);
    if floor.is_some_and(|f| f.map.grid != req.grid || f.map.frames.len() != req.grid.len()) {
        return Err(CostMapError::invalid("floor", "the floor map is on another grid"));
    }
    if graph.behaviors.get(behavior) != Some(&req.behavior) {
        return Err(CostMapError::invalid(
            "behavior",
            "the request was validated on another graph",
        ));
    }
    let planning = planning_graph(graph, behavior, req.environment.as_ref());
    let compiled = UnrollRequest {
        graph: &planning,
        behavior,
        grid: req.grid,
        params: req.params,
        environment: req.environment.as_ref(),
        motion: req.motion,
        limits: request.limits,
    };
    let unroll = Unroll::new(&compiled)?;
    let (mut map, stats, mut reproducible) = run(&unroll, &req.algorithm, control)?;
    if req.conditioned() && !matches!(req.algorithm, Algorithm::Grassfire) {
        // Fewer start states can only raise the true minimum, but a search
        // is minimal only for its discretization (which pose first claims a
        // discretized state depends on the starts), so a conditioned run can
        // land a few frames under the unconditioned one. The map from any
        // state is a floor the answer must respect: clamp to it, unless the
        // motion kept every start and the run was that map already.
        let params = UnrollParams { reserve_fraction: 1.0, ..req.params };
        let free = Unroll::new(&UnrollRequest { motion: None, params, ..compiled })?;
        if free.start_states() > unroll.start_states() || free.reserve > unroll.reserve {
            let computed;
            let floor = match floor {
                Some(floor) => {
                    reproducible &= floor.reproducible;
                    &floor.map
                }
                None => {
                    let (map, _, also) = run(&free, &req.algorithm, control)?;
                    reproducible &= also;
                    computed = map;
                    &computed
                }
            };
            for (cost, &low) in map.frames.iter_mut().zip(&floor.frames) {
                *cost = cost.max(low);
            }
        }
    }
    let surrounded = |env: &&Environment| !(env.obstacles.is_empty() && env.zones.is_empty());
    map.anchor = req.environment.as_ref().filter(surrounded).map(|env| env.start);
    tracing::debug!(cells_reached = map.reached(), ?stats, "computed cost map");
    Ok(MapOutcome {
        map,
        stats,
        depth_frames: unroll.depth_frames(),
        top_speed_mps: unroll.top_speed(),
        nominal_speed_mps: unroll.nominal_speed(),
        start_states: unroll.start_states(),
        reproducible,
    })
}
