//! Placing the behavior's edges on the grid: the compiled edge and pose
//! types, which edges a walk may take next, and tracing one edge's swept
//! root path frame by frame into cells. Every algorithm's inner loop is
//! here (on open maps, with the kernels of `cells`), so it is written for
//! speed: no allocation, no trig per frame.

use super::cells::{CellGrid, Kernel, LANES, OFF_GRID, OVERRUN, Portable, mark_changes};
use super::obstacles::LocalEnvironment;
use super::unroll::Unroll;
use crate::graph::GroundPose;
use crate::graph::endurance::Effort;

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
    pub(crate) fn from_ground(p: GroundPose) -> Self {
        let (s, c) = p.heading.sin_cos();
        Self { x: p.x, y: p.y, c, s, heading: p.heading }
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
    pub(crate) fn place(&self, q: [f64; 2]) -> [f64; 2] {
        [self.x + self.c * q[0] - self.s * q[1], self.y + self.s * q[0] + self.c * q[1]]
    }
}

/// An edge the behavior may use, ready for placement.
#[derive(Debug, Clone)]
pub(crate) struct CompiledEdge {
    pub to: u32,
    pub frames: u32,
    /// Offset of `path[0]` in the compiled points.
    pub start: usize,
    pub end: [f64; 2],
    pub turn: [f64; 2],
    pub dheading: f64,
    /// The farthest its root gets from its start, meters.
    pub radius: f64,
    /// Carries the behavior itself (not only a zone's behavior).
    pub primary: bool,
    /// Zones (bits by index) this edge may enter.
    pub licensed: u64,
    /// What playing it does to the reserve of an agent that tires.
    pub effort: Effort,
}

/// Frame `frame` of edge `edge`, placed so that frame is the origin.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Start {
    pub edge: u32,
    pub frame: u32,
    pub pose: Pose,
    /// What playing the rest of the edge does to the reserve.
    pub effort: Effort,
}

impl Unroll {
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

    /// [`candidates`](Self::candidates) after playing all of edge `edge`.
    #[inline(always)]
    pub(crate) fn candidates_after<'s>(
        &'s self,
        edge: u32,
        pose: &Pose,
        scratch: &'s mut Vec<u32>,
    ) -> &'s [u32] {
        if self.env.as_ref().is_some_and(LocalEnvironment::has_zones) {
            return self.candidates(self.edges[edge as usize].to, pose, scratch);
        }
        let [first, end] = self.successors[edge as usize];
        &self.out_edges[first as usize..end as usize]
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
    #[inline(always)]
    pub(crate) fn trace<F: FnMut(usize, f64)>(
        &self,
        e: &CompiledEdge,
        from: u32,
        to: u32,
        pose: &Pose,
        t0: u32,
        mark: &mut F,
    ) -> bool {
        self.trace_with(Portable, e, from, to, pose, t0, None, mark)
    }

    /// [`trace`](Self::trace) with the cells of open maps from `kernel`
    /// (the same cells, to the bit, from any kernel), and in a world, if
    /// `walls` is given, its steps tested against those polygons only: the
    /// [`walls_near`](LocalEnvironment::walls_near) of a disc around `pose`
    /// that holds every frame played.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn trace_with<F: FnMut(usize, f64)>(
        &self,
        kernel: impl Kernel,
        e: &CompiledEdge,
        from: u32,
        to: u32,
        pose: &Pose,
        t0: u32,
        walls: Option<&[u32]>,
        mark: &mut F,
    ) -> bool {
        if self.is_open() {
            self.trace_open(kernel, e, from, to, pose, t0, mark);
            true
        } else {
            self.trace_guarded(e, from, to, pose, t0, walls, mark)
        }
    }

    /// Whether [`trace`](Self::trace) can never stop a path or add `α`
    /// terms, so that cells alone decide the marks.
    pub(crate) fn is_open(&self) -> bool {
        self.env.is_none() && self.alpha == 0.0
    }

    /// The common case, nothing to stop at: cells for up to `CHUNK`
    /// frames in one branch-free pass, then marks where the cell changed.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn trace_open<F: FnMut(usize, f64)>(
        &self,
        kernel: impl Kernel,
        e: &CompiledEdge,
        from: u32,
        to: u32,
        pose: &Pose,
        t0: u32,
        mark: &mut F,
    ) {
        const CHUNK: u32 = 16;
        let grid = CellGrid::new(&self.grid);
        let mut cells = [OFF_GRID; CHUNK as usize + OVERRUN];
        let mut first = from;
        while first < to {
            let last = to.min(first + CHUNK);
            let pts = self.frame_points(e, first, last);
            kernel.cells(&grid, pose, pts, &mut cells[..pts.len()]);
            mark_changes(kernel, &cells[..(last - first) as usize], t0 + first - from, mark);
            first = last;
        }
    }

    /// The local points of frames `from + 1 ..= to` of `e`, and as many
    /// after them as round the count up to whole kernel passes (padding
    /// past the last edge keeps that in bounds).
    #[inline(always)]
    pub(crate) fn frame_points(&self, e: &CompiledEdge, from: u32, to: u32) -> &[[f64; 2]] {
        let first = e.start + from as usize + 1;
        // Rounded up to LANES (a power of two); `to - from` is a frame count.
        let n = ((to - from) as usize + LANES - 1) & !(LANES - 1);
        &self.points[first..first + n]
    }

    /// [`trace`](Self::trace) with obstacle, zone and `α` handling.
    #[inline]
    #[allow(clippy::too_many_arguments)]
    fn trace_guarded<F: FnMut(usize, f64)>(
        &self,
        e: &CompiledEdge,
        from: u32,
        to: u32,
        pose: &Pose,
        t0: u32,
        walls: Option<&[u32]>,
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
                let blocked = match walls {
                    Some(walls) => env.blocks_among(prev, here, cell, walls),
                    None => env.blocks(prev, here, cell),
                };
                if blocked || env.zones_entered(prev, here) & !e.licensed != 0 {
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
