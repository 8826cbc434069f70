//! What every unrolling algorithm shares: the validated request, the
//! behavior's edges compiled for fast placement, its start states, and
//! placing one edge's swept path on the grid.
//!
//! Conventions (Sukthankar et al. 2004 §3, DESIGN.md §3): the grid lies in
//! the agent's local frame (agent at the origin cell's centre facing +x,
//! +y to its left, meters). A start state is any frame `k` of any edge
//! carrying the behavior, re-expressed so that frame's pose is the origin;
//! the walk plays the rest of that edge, then continues through the graph.
//! With a current motion ([`MotionState`]), only the frames moving like it
//! are start states. A cell's cost is the frame count at which a swept root path first
//! passes through it, plus `α·‖r − g‖²` (root `r`, cell centre `g`), the
//! minimum over all walks no longer than the depth bound. The origin cell
//! costs 0.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::cells::OVERRUN;
use super::grid::{CostMap, GridSpec};
use super::limits::MapLimits;
use super::motion::MotionState;
use super::obstacles::{DEFAULT_CLEARANCE_M, Environment, LocalEnvironment};
use super::place::{CompiledEdge, Pose, Start};
use crate::graph::endurance::Effort;
use crate::graph::{Endurance, GroundPose, MotionGraph};
use crate::limit::LimitExceeded;

/// Default depth = this × frames to reach the grid's farthest corner in a
/// straight line at the behavior's top speed. Two leaves room to turn
/// around (a half turn costs about π·radius) and to curve around corners.
pub const DEPTH_SAFETY: f64 = 2.0;

/// Why a cost map could not be computed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CostMapError {
    #[error("invalid parameter `{field}`: {reason}")]
    InvalidParameter { field: String, reason: String },
    #[error("unknown behavior `{requested}`; the graph has: {}", known.join(", "))]
    UnknownBehavior { requested: String, known: Vec<String> },
    #[error("behavior `{0}` has no edges in this graph")]
    EmptyBehavior(String),
    #[error("invalid graph: edge {edge}: {reason}")]
    InvalidGraph { edge: usize, reason: String },
    #[error(
        "the start pose is inside obstacle {obstacle}, or nearer to it than the agent's clearance (clearance_m)"
    )]
    StartInsideObstacle { obstacle: usize },
    #[error(transparent)]
    Limit(#[from] crate::limit::LimitExceeded),
    #[error("cost map {0}")]
    Interrupted(#[from] crate::control::Interrupted),
}

impl CostMapError {
    pub(crate) fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::InvalidParameter { field: field.into(), reason: reason.into() }
    }
}

/// Index of a behavior by name, or an error listing the graph's behaviors.
pub fn behavior_by_name(graph: &MotionGraph, name: &str) -> Result<usize, CostMapError> {
    graph.behavior_index(name).filter(|&b| b < 64).ok_or_else(|| CostMapError::UnknownBehavior {
        requested: name.to_owned(),
        known: graph.behaviors.clone(),
    })
}

/// Knobs shared by every algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct UnrollParams {
    /// Weight of the squared root-to-cell-centre distance, frames per m².
    pub alpha: f64,
    /// Most frames per walk or search path; `None` estimates it (see
    /// [`DEPTH_SAFETY`]).
    pub max_depth_frames: Option<u32>,
    /// How close the root may come to an obstacle, meters (half the body's
    /// width; see [`obstacles`](super::obstacles)).
    pub clearance_m: f64,
    /// What is left of the agent's reserve, a fraction of its class's
    /// [`Endurance::reserve_m`] (1 is fresh); a class that does not tire
    /// ignores it. Not serialized: a map key holds it only when it is not
    /// 1, so that untiring maps keep the keys they had.
    #[serde(skip, default = "fresh")]
    pub reserve_fraction: f64,
}

/// A fresh agent's [`UnrollParams::reserve_fraction`].
const fn fresh() -> f64 {
    1.0
}

impl Default for UnrollParams {
    fn default() -> Self {
        Self {
            alpha: 0.0,
            max_depth_frames: None,
            clearance_m: DEFAULT_CLEARANCE_M,
            reserve_fraction: fresh(),
        }
    }
}

/// Everything that determines a cost map except the algorithm.
#[derive(Debug, Clone, Copy)]
pub struct UnrollRequest<'a> {
    /// The behavior's subgraph (largest SCC); with terrain zones, it must
    /// also hold the edges of the zones' behaviors.
    pub graph: &'a MotionGraph,
    pub behavior: usize,
    pub grid: GridSpec,
    pub params: UnrollParams,
    /// Obstacles and terrain around a world start pose; `None` for an
    /// obstacle-free map valid at any pose.
    pub environment: Option<&'a Environment>,
    /// The agent's current motion: only frames moving like it start;
    /// `None` starts from every frame of the behavior.
    pub motion: Option<MotionState>,
    pub limits: MapLimits,
}

impl<'a> UnrollRequest<'a> {
    /// An obstacle-free request with default parameters and limits.
    #[must_use]
    pub fn new(graph: &'a MotionGraph, behavior: usize, grid: GridSpec) -> Self {
        Self {
            graph,
            behavior,
            grid,
            params: UnrollParams::default(),
            environment: None,
            motion: None,
            limits: MapLimits::default(),
        }
    }
}

/// A validated request compiled for unrolling; shareable across threads
/// and reusable for any number of runs (which is what a benchmark times).
#[derive(Debug, Clone)]
pub struct Unroll {
    pub(super) grid: GridSpec,
    fps: f64,
    pub(super) alpha: f64,
    depth: u32,
    behavior: String,
    top_speed: f64,
    nominal_speed: f64,
    max_step: f64,
    pub(crate) edges: Vec<CompiledEdge>,
    pub(super) points: Vec<[f64; 2]>,
    pub(super) out_offsets: Vec<usize>,
    pub(super) out_edges: Vec<u32>,
    /// Per edge, the range of `out_edges` leaving its end node: a walk's
    /// next edge is one small lookup away, not two.
    pub(super) successors: Vec<[u32; 2]>,
    pub(crate) starts: Vec<Start>,
    pub(crate) env: Option<LocalEnvironment>,
    /// How the agent tires (its graph's), and its reserve at the start,
    /// meters (0 when it does not tire).
    pub(crate) endurance: Option<Endurance>,
    pub(crate) reserve: f32,
    primary_labels: u64,
    /// Most bytes the exact search may hold (the request's memory budget).
    pub(crate) memory_bytes: usize,
}

impl Unroll {
    /// Validates and compiles a request.
    ///
    /// # Errors
    /// Any invalid grid, parameter, behavior, graph edge or environment.
    pub fn new(req: &UnrollRequest) -> Result<Self, CostMapError> {
        let (graph, grid, params, limits) = (req.graph, req.grid, req.params, &req.limits);
        validate_grid(&grid, limits)?;
        if !(graph.fps.is_finite() && graph.fps > 0.0) {
            return Err(CostMapError::invalid("graph.fps", "must be finite and positive"));
        }
        if !(params.alpha.is_finite() && params.alpha >= 0.0) {
            return Err(CostMapError::invalid("alpha", "must be finite and non-negative"));
        }
        check_reserve(params.reserve_fraction)?;
        let Some(name) = graph.behaviors.get(req.behavior).filter(|_| req.behavior < 64) else {
            return Err(CostMapError::UnknownBehavior {
                requested: format!("#{}", req.behavior),
                known: graph.behaviors.clone(),
            });
        };
        let env = req
            .environment
            .map(|e| LocalEnvironment::new(e, params.clearance_m, &grid, graph, limits))
            .transpose()?;
        let zone_labels = env.as_ref().map_or(0, LocalEnvironment::zone_labels);
        let primary_labels = 1u64 << req.behavior;

        let mut u = Self {
            grid,
            fps: graph.fps,
            alpha: params.alpha,
            depth: 0,
            behavior: name.clone(),
            top_speed: 0.0,
            nominal_speed: 0.0,
            max_step: 0.0,
            edges: Vec::new(),
            points: Vec::new(),
            out_offsets: Vec::new(),
            out_edges: Vec::new(),
            successors: Vec::new(),
            starts: Vec::new(),
            env,
            endurance: graph.endurance,
            reserve: graph
                .endurance
                .map_or(0.0, |e| (params.reserve_fraction * e.reserve_m) as f32),
            primary_labels,
            memory_bytes: limits.memory_bytes,
        };
        let mut out: Vec<Vec<u32>> = vec![Vec::new(); graph.nodes.len()];
        let (mut length, mut frames) = (0.0, 0u64);
        // What the behavior's frames show, for the error when none matches.
        let (mut speeds, mut turns) = ([f64::INFINITY, 0.0], [f64::INFINITY, f64::NEG_INFINITY]);
        for (i, e) in graph.edges.iter().enumerate() {
            let primary = e.labels & primary_labels != 0;
            if !primary && e.labels & zone_labels == 0 {
                continue;
            }
            validate_edge(graph, i)?;
            let ce = u32::try_from(u.edges.len()).map_err(|_| CostMapError::InvalidGraph {
                edge: i,
                reason: "too many edges".into(),
            })?;
            let (mut edge_len, mut edge_step) = (0.0, 0.0f64);
            // Root path length from each frame to the edge's end.
            let mut rest = vec![0.0; e.path.len()];
            for (k, w) in e.path.windows(2).enumerate().rev() {
                let step = (w[1].x - w[0].x).hypot(w[1].y - w[0].y);
                edge_len += step;
                edge_step = edge_step.max(step);
                rest[k] = edge_len;
            }
            let effort = |from: u32| {
                let seconds = f64::from(e.frames - from) / graph.fps;
                u.endurance.map(|end| end.effort(rest[from as usize], seconds)).unwrap_or_default()
            };
            u.max_step = u.max_step.max(edge_step);
            if primary {
                length += edge_len;
                frames += u64::from(e.frames);
                // The path's own steps guard against an understated field.
                u.top_speed = u.top_speed.max(e.max_speed).max(edge_step * graph.fps);
                for k in 0..e.frames {
                    if let Some(motion) = &req.motion {
                        let m = e.motion_at(k, graph.fps);
                        speeds = [speeds[0].min(m.speed_mps), speeds[1].max(m.speed_mps)];
                        turns = [turns[0].min(m.turn_rate_rad_s), turns[1].max(m.turn_rate_rad_s)];
                        if !motion.matches(m) {
                            continue;
                        }
                    }
                    let pose =
                        Pose::from_ground(e.path[k as usize].relative(GroundPose::default()));
                    u.starts.push(Start { edge: ce, frame: k, pose, effort: effort(k) });
                }
            }
            // Placement follows the path, so the end pose comes from it too.
            let last = e.path[e.frames as usize];
            let (ds, dc) = last.heading.sin_cos();
            u.edges.push(CompiledEdge {
                to: e.to,
                frames: e.frames,
                start: u.points.len(),
                end: [last.x, last.y],
                turn: [dc, ds],
                dheading: last.heading,
                radius: e.path.iter().map(|p| p.x.hypot(p.y)).fold(0.0, f64::max),
                primary,
                licensed: u.env.as_ref().map_or(0, |z| z.licensed(e.labels)),
                effort: effort(0),
            });
            u.points.extend(e.path.iter().map(|p| [p.x, p.y]));
            out[e.from as usize].push(ce);
        }
        if frames == 0 {
            return Err(CostMapError::EmptyBehavior(name.clone()));
        }
        if let Some(motion) = req.motion.filter(|_| u.starts.is_empty()) {
            return Err(motion.unmatched(name, speeds, turns));
        }
        u.points.extend([[0.0; 2]; OVERRUN]);
        u.nominal_speed = length / frames as f64 * graph.fps;
        u.out_offsets.push(0);
        for list in out {
            u.out_edges.extend(list);
            u.out_offsets.push(u.out_edges.len());
        }
        // Fits: `out_edges` holds each compiled edge (u32-indexed) once.
        u.successors = (u.edges.iter())
            .map(|e| [e.to as usize, e.to as usize + 1].map(|n| u.out_offsets[n] as u32))
            .collect();
        u.depth = u.depth_bound(params.max_depth_frames, limits.max_depth_frames)?;
        Ok(u)
    }

    fn depth_bound(&self, requested: Option<u32>, max: u32) -> Result<u32, CostMapError> {
        if let Some(d) = requested {
            if d == 0 {
                return Err(CostMapError::invalid("max_depth_frames", "must be at least 1"));
            }
            let what = "max_depth_frames";
            LimitExceeded::check("max_depth_frames", what, f64::from(d), f64::from(max))?;
            return Ok(d);
        }
        if self.top_speed <= 0.0 || !self.top_speed.is_finite() {
            return Err(CostMapError::invalid(
                "max_depth_frames",
                format!("behavior `{}` does not move: give a depth", self.behavior),
            ));
        }
        let [x0, x1, y0, y1] = self.extent();
        let corner = x0.abs().max(x1.abs()).hypot(y0.abs().max(y1.abs()));
        let frames = (DEPTH_SAFETY * corner / self.top_speed * self.fps).ceil();
        Ok(frames.clamp(1.0, f64::from(max)) as u32)
    }

    #[must_use]
    pub fn grid(&self) -> GridSpec {
        self.grid
    }

    #[must_use]
    pub fn fps(&self) -> f64 {
        self.fps
    }

    #[must_use]
    pub fn behavior(&self) -> &str {
        &self.behavior
    }

    /// Most frames any walk or search path plays.
    #[must_use]
    pub fn depth_frames(&self) -> u32 {
        self.depth
    }

    /// Highest root ground speed over the behavior's edges, m/s.
    #[must_use]
    pub fn top_speed(&self) -> f64 {
        self.top_speed
    }

    /// Mean root ground speed over the behavior's frames, m/s.
    #[must_use]
    pub fn nominal_speed(&self) -> f64 {
        self.nominal_speed
    }

    /// The reserve after `effort` from `reserve`, or `None` where the agent
    /// cannot afford it (see [`Endurance::after`]); an agent that does not
    /// tire affords everything, its reserve staying what it was.
    #[inline]
    pub(crate) fn spend(&self, reserve: f32, effort: &Effort) -> Option<f32> {
        match &self.endurance {
            None => Some(reserve),
            Some(e) => e.after(reserve, effort),
        }
    }

    /// Number of start states (frames of the behavior's edges).
    #[must_use]
    pub fn start_states(&self) -> usize {
        self.starts.len()
    }

    /// Longest root step between two frames of any usable edge, meters.
    pub(crate) fn primary_labels(&self) -> u64 {
        self.primary_labels
    }

    /// The grid's covered area in the local frame: `[x_min, x_max, y_min,
    /// y_max]`, meters.
    pub(crate) fn extent(&self) -> [f64; 4] {
        let g = &self.grid;
        let h = g.cell_size_m;
        let (ox, oy) = (g.origin[0] as f64 + 0.5, g.origin[1] as f64 + 0.5);
        [-ox * h, (g.cells_x as f64 - ox) * h, -oy * h, (g.cells_y as f64 - oy) * h]
    }

    /// Where a root can be and still come back onto the grid within the
    /// depth bound: the grid's extent widened by the depth at the largest
    /// per-frame step. [`out_of_reach`](Self::out_of_reach) excludes the rest.
    pub(crate) fn reach_extent(&self) -> [f64; 4] {
        let margin = f64::from(self.depth) * self.max_step;
        let [x0, x1, y0, y1] = self.extent();
        [x0 - margin, x1 + margin, y0 - margin, y1 + margin]
    }

    /// The largest root step of one frame over the edges a walk may take,
    /// meters.
    pub(crate) fn max_step(&self) -> f64 {
        self.max_step
    }

    /// Whether a root at local `(x, y)` is too far off the grid to come back
    /// onto it within `frames_left` frames at the largest per-frame step.
    #[inline]
    pub(crate) fn out_of_reach(&self, x: f64, y: f64, frames_left: u32) -> bool {
        let [x0, x1, y0, y1] = self.extent();
        let (dx, dy) = ((x0 - x).max(x - x1).max(0.0), (y0 - y).max(y - y1).max(0.0));
        // On the grid (the common case in a walk) the gap is 0: skip `hypot`,
        // a libm call, for the same answer.
        if dx == 0.0 && dy == 0.0 {
            return false;
        }
        let gap = dx.hypot(dy);
        gap > 0.0 && f64::from(frames_left) * self.max_step < gap
    }

    /// Whether no walk can ever mark grid cell `i`: the walls hold its
    /// whole square ([`LocalEnvironment::walls_hold`]), so it is
    /// unreachable whatever the search does.
    pub(crate) fn walled(&self, i: usize) -> bool {
        let Some(env) = &self.env else { return false };
        let (x, y) = self.grid.cell_center(i % self.grid.cells_x, i / self.grid.cells_x);
        let h = self.grid.cell_size_m / 2.0;
        env.walls_hold([x - h, y - h], [x + h, y + h], Some(i))
    }

    /// Whether no walk can ever mark grid cell `i` though no one wall
    /// holds it: the free space round it is closed off from the start
    /// ([`enclosed`](super::enclosed)). Dearer than [`walled`](Self::walled)
    /// (up to some thousands of obstacle tests), so asked only of cells a
    /// search is still waiting for.
    pub(crate) fn walled_off(&self, i: usize) -> bool {
        self.env.as_ref().is_some_and(|env| super::enclosed::walled_off(env, &self.grid, i))
    }

    /// Whether nothing within `r` of local `(x, y)` can stop a walk (a
    /// micrometre more, for the rounding of placed frames): tracing an
    /// edge that stays there then does nothing but offer marks.
    #[inline]
    pub(crate) fn clear_around(&self, x: f64, y: f64, r: f64) -> bool {
        self.env.as_ref().is_none_or(|env| env.clear([x, y], r + 1e-6))
    }

    /// The map before any walk: only the origin cell, at cost 0.
    pub(crate) fn initial_map(&self) -> CostMap {
        let mut map = CostMap::unreachable(self.grid, self.fps);
        map.frames[self.grid.index(self.grid.origin[0], self.grid.origin[1])] = 0.0;
        map
    }
}

/// A reserve fraction in `[0, 1]`.
pub(crate) fn check_reserve(fraction: f64) -> Result<(), CostMapError> {
    if (0.0..=1.0).contains(&fraction) {
        return Ok(());
    }
    Err(CostMapError::invalid("current.reserve_fraction", format!("{fraction} is not in [0, 1]")))
}

/// A grid within the limits: 1 to `max_cells_per_side` cells a side, cells
/// of at least `min_cell_m`, at most `max_side_m` across, the agent on it.
pub(crate) fn validate_grid(g: &GridSpec, limits: &MapLimits) -> Result<(), CostMapError> {
    for (field, n) in [("grid.cells_x", g.cells_x), ("grid.cells_y", g.cells_y)] {
        if n == 0 {
            return Err(CostMapError::invalid(field, "must be at least 1"));
        }
        MapLimits::check("max_cells_per_side", field, n, limits.max_cells_per_side)?;
    }
    if !(g.cell_size_m.is_finite() && g.cell_size_m > 0.0) {
        return Err(CostMapError::invalid("grid.cell_size_m", "must be finite and positive"));
    }
    LimitExceeded::check_min("min_cell_m", "grid.cell_size_m", g.cell_size_m, limits.min_cell_m)?;
    let side = g.cell_size_m * g.cells_x.max(g.cells_y) as f64;
    LimitExceeded::check("max_side_m", "the grid's side (m)", side, limits.max_side_m)?;
    if g.origin[0] >= g.cells_x || g.origin[1] >= g.cells_y {
        return Err(CostMapError::invalid("grid.origin", "must be a cell of the grid"));
    }
    let bytes = g.cells_x.saturating_mul(g.cells_y).saturating_mul(CELL_BYTES);
    MapLimits::check("memory_bytes", "the map's memory (bytes)", bytes, limits.memory_bytes)?;
    Ok(())
}

/// Memory a map takes per cell, bytes, as the service holds it: the map,
/// the answer's copy and its reachable bits, a Monte Carlo worker's grid
/// per thread (of two), and a PNG's pixels, rounded up.
const CELL_BYTES: usize = 32;

fn validate_edge(graph: &MotionGraph, i: usize) -> Result<(), CostMapError> {
    let e = &graph.edges[i];
    let bad = |reason: &str| Err(CostMapError::InvalidGraph { edge: i, reason: reason.into() });
    if e.from as usize >= graph.nodes.len() || e.to as usize >= graph.nodes.len() {
        return bad("node index out of range");
    }
    if e.frames == 0 {
        return bad("an edge must play at least one frame");
    }
    if e.path.len() != e.frames as usize + 1 {
        return bad("path must hold frames + 1 poses");
    }
    let finite = |p: &GroundPose| p.x.is_finite() && p.y.is_finite() && p.heading.is_finite();
    if !e.path.iter().all(finite) || !finite(&e.delta) || !e.max_speed.is_finite() {
        return bad("path, delta and max_speed must be finite");
    }
    Ok(())
}
