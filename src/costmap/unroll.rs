//! What every unrolling algorithm shares: the validated request, the
//! behavior's edges compiled for fast placement, its start states, and
//! placing one edge's swept path on the grid.
//!
//! Conventions (Sukthankar et al. 2004 §3, DESIGN.md §3): the grid lies in
//! the agent's local frame (agent at the origin cell's centre facing +x,
//! +y to its left, meters). A start state is any frame `k` of any edge
//! carrying the behavior, re-expressed so that frame's pose is the origin;
//! the walk plays the rest of that edge, then continues through the graph.
//! A cell's cost is the frame count at which a swept root path first
//! passes through it, plus `α·‖r − g‖²` (root `r`, cell centre `g`), the
//! minimum over all walks no longer than the depth bound. The origin cell
//! costs 0.

use thiserror::Error;

use super::grid::{CostMap, GridSpec};
use super::obstacles::{Environment, LocalEnvironment};
use crate::graph::{GroundPose, MotionGraph};

/// Most cells per grid side a request may ask for.
pub const MAX_CELLS_PER_SIDE: usize = 1024;
/// Longest walk or search depth, frames.
pub const MAX_DEPTH_FRAMES: u32 = 1 << 20;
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
    UnknownBehavior {
        requested: String,
        known: Vec<String>,
    },
    #[error("behavior `{0}` has no edges in this graph")]
    EmptyBehavior(String),
    #[error("invalid graph: edge {edge}: {reason}")]
    InvalidGraph { edge: usize, reason: String },
    #[error("the start pose is inside obstacle {obstacle}")]
    StartInsideObstacle { obstacle: usize },
}

impl CostMapError {
    pub(crate) fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::InvalidParameter {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

/// Index of a behavior by name, or an error listing the graph's behaviors.
pub fn behavior_by_name(graph: &MotionGraph, name: &str) -> Result<usize, CostMapError> {
    graph
        .behavior_index(name)
        .filter(|&b| b < 64)
        .ok_or_else(|| CostMapError::UnknownBehavior {
            requested: name.to_owned(),
            known: graph.behaviors.clone(),
        })
}

/// Knobs shared by every algorithm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnrollParams {
    /// Weight of the squared root-to-cell-centre distance, frames per m².
    pub alpha: f64,
    /// Most frames per walk or search path; `None` estimates it (see
    /// [`DEPTH_SAFETY`]).
    pub max_depth_frames: Option<u32>,
}

impl Default for UnrollParams {
    fn default() -> Self {
        Self {
            alpha: 0.0,
            max_depth_frames: None,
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
}

impl<'a> UnrollRequest<'a> {
    /// An obstacle-free request with default parameters.
    #[must_use]
    pub fn new(graph: &'a MotionGraph, behavior: usize, grid: GridSpec) -> Self {
        Self {
            graph,
            behavior,
            grid,
            params: UnrollParams::default(),
            environment: None,
        }
    }
}

/// A root pose in the grid's local frame, with its heading's cosine and
/// sine kept so placing a frame is two multiply-adds per axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Pose {
    pub x: f64,
    pub y: f64,
    pub c: f64,
    pub s: f64,
    pub heading: f64,
}

impl Pose {
    fn from_ground(p: GroundPose) -> Self {
        let (s, c) = p.heading.sin_cos();
        Self {
            x: p.x,
            y: p.y,
            c,
            s,
            heading: p.heading,
        }
    }

    /// Where the root is after playing all of `e` from this pose.
    #[inline]
    pub(crate) fn then(&self, e: &CompiledEdge) -> Self {
        let [ex, ey] = e.end;
        let [dc, ds] = e.turn;
        Self {
            x: self.x + self.c * ex - self.s * ey,
            y: self.y + self.s * ex + self.c * ey,
            c: self.c * dc - self.s * ds,
            s: self.s * dc + self.c * ds,
            heading: self.heading + e.dheading,
        }
    }

    #[inline]
    fn place(&self, q: [f64; 2]) -> [f64; 2] {
        [
            self.x + self.c * q[0] - self.s * q[1],
            self.y + self.s * q[0] + self.c * q[1],
        ]
    }
}

/// An edge the behavior may use, ready for placement.
#[derive(Debug, Clone)]
pub(crate) struct CompiledEdge {
    pub to: u32,
    pub frames: u32,
    /// Offset of `path[0]` in [`Unroll::points`].
    start: usize,
    end: [f64; 2],
    turn: [f64; 2],
    dheading: f64,
    /// Carries the behavior itself (not only a zone's behavior).
    primary: bool,
    /// Zones (bits by index) this edge may enter.
    licensed: u64,
}

/// Frame `frame` of edge `edge`, placed so that frame is the origin.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Start {
    pub edge: u32,
    pub frame: u32,
    pub pose: Pose,
}

/// A validated request compiled for unrolling; shareable across threads
/// and reusable for any number of runs (which is what a benchmark times).
#[derive(Debug, Clone)]
pub struct Unroll {
    grid: GridSpec,
    fps: f64,
    alpha: f64,
    depth: u32,
    behavior: String,
    top_speed: f64,
    nominal_speed: f64,
    max_step: f64,
    pub(crate) edges: Vec<CompiledEdge>,
    points: Vec<[f64; 2]>,
    out_offsets: Vec<usize>,
    out_edges: Vec<u32>,
    pub(crate) starts: Vec<Start>,
    pub(crate) env: Option<LocalEnvironment>,
    primary_labels: u64,
}

impl Unroll {
    /// Validates and compiles a request.
    ///
    /// # Errors
    /// Any invalid grid, parameter, behavior, graph edge or environment.
    pub fn new(req: &UnrollRequest) -> Result<Self, CostMapError> {
        let (graph, grid, params) = (req.graph, req.grid, req.params);
        validate_grid(&grid)?;
        if !(graph.fps.is_finite() && graph.fps > 0.0) {
            return Err(CostMapError::invalid(
                "graph.fps",
                "must be finite and positive",
            ));
        }
        if !(params.alpha.is_finite() && params.alpha >= 0.0) {
            return Err(CostMapError::invalid(
                "alpha",
                "must be finite and non-negative",
            ));
        }
        let Some(name) = graph
            .behaviors
            .get(req.behavior)
            .filter(|_| req.behavior < 64)
        else {
            return Err(CostMapError::UnknownBehavior {
                requested: format!("#{}", req.behavior),
                known: graph.behaviors.clone(),
            });
        };
        let env = req
            .environment
            .map(|e| LocalEnvironment::new(e, &grid, graph))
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
            starts: Vec::new(),
            env,
            primary_labels,
        };
        let mut out: Vec<Vec<u32>> = vec![Vec::new(); graph.nodes.len()];
        let (mut length, mut frames) = (0.0, 0u64);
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
            for w in e.path.windows(2) {
                let step = (w[1].x - w[0].x).hypot(w[1].y - w[0].y);
                edge_len += step;
                edge_step = edge_step.max(step);
            }
            u.max_step = u.max_step.max(edge_step);
            if primary {
                length += edge_len;
                frames += u64::from(e.frames);
                // The path's own steps guard against an understated field.
                u.top_speed = u.top_speed.max(e.max_speed).max(edge_step * graph.fps);
                for k in 0..e.frames {
                    let pose =
                        Pose::from_ground(e.path[k as usize].relative(GroundPose::default()));
                    u.starts.push(Start {
                        edge: ce,
                        frame: k,
                        pose,
                    });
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
                primary,
                licensed: u.env.as_ref().map_or(0, |z| z.licensed(e.labels)),
            });
            u.points.extend(e.path.iter().map(|p| [p.x, p.y]));
            out[e.from as usize].push(ce);
        }
        if frames == 0 {
            return Err(CostMapError::EmptyBehavior(name.clone()));
        }
        u.nominal_speed = length / frames as f64 * graph.fps;
        u.out_offsets.push(0);
        for list in out {
            u.out_edges.extend(list);
            u.out_offsets.push(u.out_edges.len());
        }
        u.depth = u.depth_bound(params.max_depth_frames)?;
        Ok(u)
    }

    fn depth_bound(&self, requested: Option<u32>) -> Result<u32, CostMapError> {
        if let Some(d) = requested {
            return if (1..=MAX_DEPTH_FRAMES).contains(&d) {
                Ok(d)
            } else {
                Err(CostMapError::invalid(
                    "max_depth_frames",
                    format!("must be 1..={MAX_DEPTH_FRAMES}"),
                ))
            };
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
        Ok(frames.clamp(1.0, f64::from(MAX_DEPTH_FRAMES)) as u32)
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

    /// Number of start states (frames of the behavior's edges).
    #[must_use]
    pub fn start_states(&self) -> usize {
        self.starts.len()
    }

    /// Longest root step between two frames of any usable edge, meters.
    pub(crate) fn max_step(&self) -> f64 {
        self.max_step
    }

    pub(crate) fn primary_labels(&self) -> u64 {
        self.primary_labels
    }

    /// The grid's covered area in the local frame: `[x_min, x_max, y_min,
    /// y_max]`, meters.
    pub(crate) fn extent(&self) -> [f64; 4] {
        let g = &self.grid;
        let h = g.cell_size_m;
        let (ox, oy) = (g.origin[0] as f64 + 0.5, g.origin[1] as f64 + 0.5);
        [
            -ox * h,
            (g.cells_x as f64 - ox) * h,
            -oy * h,
            (g.cells_y as f64 - oy) * h,
        ]
    }

    /// The map before any walk: only the origin cell, at cost 0.
    pub(crate) fn initial_map(&self) -> CostMap {
        let mut map = CostMap::unreachable(self.grid, self.fps);
        map.frames[self.grid.index(self.grid.origin[0], self.grid.origin[1])] = 0.0;
        map
    }

    /// The edges a walk at `node` with root `pose` may take next. Without
    /// zones that is every usable out-edge; with zones, an edge lacking
    /// the behavior itself qualifies only where its path enters a zone
    /// that admits it.
    pub(crate) fn candidates<'s>(
        &'s self,
        node: u32,
        pose: &Pose,
        scratch: &'s mut Vec<u32>,
    ) -> &'s [u32] {
        let n = node as usize;
        let all = &self.out_edges[self.out_offsets[n]..self.out_offsets[n + 1]];
        let Some(env) = self.env.as_ref().filter(|e| e.has_zones()) else {
            return all;
        };
        scratch.clear();
        for &i in all {
            let e = &self.edges[i as usize];
            if e.primary || self.enters_licensed_zone(env, e, pose) {
                scratch.push(i);
            }
        }
        scratch
    }

    fn enters_licensed_zone(&self, env: &LocalEnvironment, e: &CompiledEdge, pose: &Pose) -> bool {
        let pts = &self.points[e.start..=e.start + e.frames as usize];
        pts.windows(2)
            .any(|w| env.zones_entered(pose.place(w[0]), pose.place(w[1])) & e.licensed != 0)
    }

    /// Places frames `from + 1 ..= to` of edge `e` at `pose`, frame `i`
    /// timed `t0 + i − from`, and calls `mark(cell, cost)` for each frame
    /// on the grid. Returns false if the path entered an obstacle or a zone
    /// the edge may not enter: the frames before that still count.
    #[inline]
    pub(crate) fn trace<F: FnMut(usize, f64)>(
        &self,
        e: &CompiledEdge,
        from: u32,
        to: u32,
        pose: &Pose,
        t0: u32,
        mark: &mut F,
    ) -> bool {
        let g = &self.grid;
        let h = g.cell_size_m;
        let inv = 1.0 / h;
        // Cell coordinates are meters / h shifted so truncation is floor.
        let (ox, oy) = (g.origin[0] as f64 + 0.5, g.origin[1] as f64 + 0.5);
        let (bx, by) = (pose.x * inv + ox, pose.y * inv + oy);
        let (c, s) = (pose.c * inv, pose.s * inv);
        let (nx, ny) = (g.cells_x as f64, g.cells_y as f64);
        let pts = &self.points[e.start + from as usize..=e.start + to as usize];
        let mut prev = pose.place(pts[0]);
        let mut t = t0;
        for q in &pts[1..] {
            t += 1;
            let gx = bx + c * q[0] - s * q[1];
            let gy = by + s * q[0] + c * q[1];
            let on_grid = gx >= 0.0 && gx < nx && gy >= 0.0 && gy < ny;
            let cell = on_grid.then(|| gy as usize * g.cells_x + gx as usize);
            if let Some(env) = &self.env {
                let here = pose.place(*q);
                if env.blocks(prev, here, cell) || env.zones_entered(prev, here) & !e.licensed != 0
                {
                    return false;
                }
                prev = here;
            }
            if let Some(i) = cell {
                let mut cost = f64::from(t);
                if self.alpha > 0.0 {
                    let dx = (gx - (gx as usize) as f64 - 0.5) * h;
                    let dy = (gy - (gy as usize) as f64 - 0.5) * h;
                    cost += self.alpha * (dx * dx + dy * dy);
                }
                mark(i, cost);
            }
        }
        true
    }
}

fn validate_grid(g: &GridSpec) -> Result<(), CostMapError> {
    if !(g.cell_size_m.is_finite() && g.cell_size_m > 0.0) {
        return Err(CostMapError::invalid(
            "grid.cell_size_m",
            "must be finite and positive",
        ));
    }
    for (field, n) in [("grid.cells_x", g.cells_x), ("grid.cells_y", g.cells_y)] {
        if !(1..=MAX_CELLS_PER_SIDE).contains(&n) {
            return Err(CostMapError::invalid(
                field,
                format!("must be 1..={MAX_CELLS_PER_SIDE}"),
            ));
        }
    }
    if g.origin[0] >= g.cells_x || g.origin[1] >= g.cells_y {
        return Err(CostMapError::invalid(
            "grid.origin",
            "must be a cell of the grid",
        ));
    }
    Ok(())
}

fn validate_edge(graph: &MotionGraph, i: usize) -> Result<(), CostMapError> {
    let e = &graph.edges[i];
    let bad = |reason: &str| {
        Err(CostMapError::InvalidGraph {
            edge: i,
            reason: reason.into(),
        })
    };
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
