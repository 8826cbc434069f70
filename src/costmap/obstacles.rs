//! Obstacles and terrain zones, and the geometry that prunes walks against
//! them.
//!
//! They exist because an obstacle makes a cost map depend on where the
//! agent stands: the map is then computed for one start pose in world
//! coordinates, with the grid laid in the agent's local frame there. The
//! polygons are moved into that frame once (`LocalEnvironment::new`) so
//! the hot loops only ever test local points.
//!
//! Rules (DESIGN.md §3): a swept path that enters an obstacle stops there;
//! a path that enters a terrain zone is allowed only on an edge carrying
//! one of the zone's behaviors (a chasm only `jump` crosses). "Enters" is
//! tested per frame on the segment between consecutive root samples, so a
//! wall thinner than one frame's step still stops a walk: a polygon's, and
//! a wall of blocked cells finer than a step (each cell the segment
//! touches counts, not only the one it lands in).
//!
//! The agent is not a point: its root keeps its clearance (half its body's
//! width, [`DEFAULT_CLEARANCE_M`] unless a request says otherwise) from
//! every obstacle, so a step is stopped when its segment comes that close
//! to one, and a doorway narrower than twice the clearance is closed. A
//! step is the capsule of that radius around the segment; it meets a
//! polygon, a blocked cell or an occupied raster cell when the segment's
//! distance to it is at most the clearance (for convex shapes that
//! distance is 0 if they meet, else the least distance from a vertex of one
//! to the other, so four point-to-segment distances per pair of segments).
//! Terrain zones are ground, not walls: they take no clearance.

use super::grid::GridSpec;
use super::limits::MapLimits;
use super::nearby::Nearby;
use super::raster::{LocalRaster, Occupancy};
use super::unroll::CostMapError;
use crate::graph::{GroundPose, MotionGraph};
use serde::{Deserialize, Serialize};
use std::sync::OnceLock;

/// A simple polygon, vertices in order (either winding), meters.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Polygon {
    pub vertices: Vec<[f64; 2]>,
}

/// Something no walk may enter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Obstacle {
    /// A polygon in world coordinates, meters.
    Polygon(Polygon),
    /// Grid cells `[col, row]` of the request's grid (local frame).
    Cells(Vec<[usize; 2]>),
    /// An occupancy raster in world coordinates (a ROS map): no step may
    /// touch one of its occupied cells.
    Raster(Occupancy),
}

/// Ground that only some behaviors may cross: a polygon in world
/// coordinates and the behaviors (by name) allowed inside it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TerrainZone {
    pub polygon: Polygon,
    pub behaviors: Vec<String>,
}

/// Where the agent starts, in world coordinates, and what surrounds it.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Environment {
    pub start: GroundPose,
    pub obstacles: Vec<Obstacle>,
    pub zones: Vec<TerrainZone>,
}

/// Half the width of a person's shoulders, meters: the root of a walk keeps
/// this far from obstacles unless the request names another clearance.
/// Shoulder breadth (biacromial) is 0.36-0.41 m for adult men and 0.33-0.37
/// m for women (ANSUR II, 2012), and a moving body sways; 0.25 m closes a
/// 0.4 m gap and passes a 0.6 m one.
pub const DEFAULT_CLEARANCE_M: f64 = 0.25;
/// Largest clearance a request may ask for, meters.
pub const MAX_CLEARANCE_M: f64 = 2.0;
/// Largest clearance in cells of a raster or of the grid's blocked cells:
/// each step tests the cells of its capsule's box, so a clearance of many
/// fine cells would cost every step thousands of tests.
pub const MAX_CLEARANCE_CELLS: f64 = 32.0;

/// Most zones any request may hold: a zone is one bit of a `u64`.
const ZONE_BITS: usize = 64;

impl Environment {
    /// The environment's size within `limits`, counted before anything is
    /// built from it.
    ///
    /// # Errors
    /// The limit on obstacles, vertices, blocked cells or zones it exceeds,
    /// or a zone naming more behaviors than a graph can hold.
    pub fn check_size(&self, limits: &MapLimits) -> Result<(), CostMapError> {
        // A raster is bounded by its own cells, not as one more polygon.
        let obstacles = self.obstacles.iter().filter(|o| !matches!(o, Obstacle::Raster(_))).count();
        MapLimits::check(
            "max_obstacles",
            "environment.obstacles",
            obstacles,
            limits.max_obstacles,
        )?;
        let max_zones = limits.max_zones.min(ZONE_BITS);
        MapLimits::check("max_zones", "environment.zones", self.zones.len(), max_zones)?;
        let (mut vertices, mut cells) = (0usize, 0usize);
        for obstacle in &self.obstacles {
            match obstacle {
                Obstacle::Polygon(p) => vertices = vertices.saturating_add(p.vertices.len()),
                Obstacle::Cells(c) => cells = cells.saturating_add(c.len()),
                // Bounded when it was made (a world's `max_raster_cells`).
                Obstacle::Raster(_) => {}
            }
        }
        for (i, zone) in self.zones.iter().enumerate() {
            vertices = vertices.saturating_add(zone.polygon.vertices.len());
            if zone.behaviors.len() > ZONE_BITS {
                let field = format!("environment.zones[{i}].behaviors");
                return Err(CostMapError::invalid(field, "a zone names at most 64 behaviors"));
            }
        }
        MapLimits::check("max_vertices", "polygon vertices", vertices, limits.max_vertices)?;
        MapLimits::check("max_blocked_cells", "blocked cells", cells, limits.max_blocked_cells)?;
        Ok(())
    }
}

/// A polygon in the agent's local frame with its bounding box, for cheap
/// rejection.
#[derive(Debug, Clone)]
struct LocalPolygon {
    pts: Vec<[f64; 2]>,
    min: [f64; 2],
    max: [f64; 2],
    /// Whether it is convex ([`convex`]), so that its corners decide
    /// whether it holds a box ([`holds`](Self::holds)).
    convex: bool,
}

/// An [`Environment`] validated and moved into the grid's local frame.
#[derive(Debug, Clone)]
pub(crate) struct LocalEnvironment {
    obstacles: Vec<LocalPolygon>,
    /// The obstacles by where they are, each box widened by the clearance.
    walls: Nearby,
    /// Per grid cell; empty when no cells are blocked.
    blocked: Vec<bool>,
    /// The blocked cells counted, for [`clear`](Self::clear): made when
    /// it is first asked, since most requests never ask.
    blocked_counts: OnceLock<SquareCounts>,
    /// The grid the blocked cells are on.
    grid: GridSpec,
    /// Occupancy rasters, each with its map from local meters to cells.
    rasters: Vec<LocalRaster>,
    /// Each zone's polygon and the label bits that may enter it.
    zones: Vec<(LocalPolygon, u64)>,
    /// The zones by where they are.
    grounds: Nearby,
    /// How close the root may come to an obstacle, meters.
    clearance: f64,
}

impl LocalEnvironment {
    /// The environment seen by an agent `clearance` meters wide each side
    /// of its root, starting at `env.start`.
    ///
    /// # Errors
    /// A start that is not finite, inside an obstacle or closer to one
    /// than `clearance`; an environment over `limits`; a bad polygon or
    /// zone.
    pub(crate) fn new(
        env: &Environment,
        clearance: f64,
        grid: &GridSpec,
        graph: &MotionGraph,
        limits: &MapLimits,
    ) -> Result<Self, CostMapError> {
        let s = env.start;
        if !(s.x.is_finite() && s.y.is_finite() && s.heading.is_finite()) {
            return Err(CostMapError::invalid("environment.start", "must be finite"));
        }
        check_clearance(clearance)?;
        env.check_size(limits)?;
        let (origin, r2) = ([0.0, 0.0], clearance * clearance);
        let mut obstacles = Vec::new();
        let mut blocked = Vec::new();
        let mut rasters = Vec::new();
        for (i, obstacle) in env.obstacles.iter().enumerate() {
            let field = format!("environment.obstacles[{i}]");
            match obstacle {
                Obstacle::Polygon(p) => {
                    let local = LocalPolygon::new(p, s, &field)?;
                    if local.hit_by(origin, origin, r2) {
                        return Err(CostMapError::StartInsideObstacle { obstacle: i });
                    }
                    obstacles.push(local);
                }
                Obstacle::Cells(cells) => {
                    blocked.resize(grid.len(), false);
                    for &[col, row] in cells {
                        if col >= grid.cells_x || row >= grid.cells_y {
                            return Err(CostMapError::invalid(field, "cell outside the grid"));
                        }
                        blocked[grid.index(col, row)] = true;
                    }
                    // This obstacle's cells alone, to name it.
                    let mine = |c: i64, r: i64| {
                        c >= 0 && r >= 0 && cells.contains(&[c as usize, r as usize])
                    };
                    let (start, k) = (grid_units(grid, origin), clearance / grid.cell_size_m);
                    check_clearance_cells(k, &field)?;
                    let size = [grid.cells_x as i64, grid.cells_y as i64];
                    if squares_near(start, start, k, size, mine) {
                        return Err(CostMapError::StartInsideObstacle { obstacle: i });
                    }
                }
                Obstacle::Raster(raster) => {
                    let local = LocalRaster::new(raster, s);
                    check_clearance_cells(clearance / raster.resolution_m(), &field)?;
                    if local.hit_by(origin, origin, clearance) {
                        return Err(CostMapError::StartInsideObstacle { obstacle: i });
                    }
                    rasters.push(local);
                }
            }
        }
        let mut zones = Vec::new();
        for (i, zone) in env.zones.iter().enumerate() {
            let field = format!("environment.zones[{i}]");
            if zone.behaviors.is_empty() {
                return Err(CostMapError::invalid(field, "a zone needs at least one behavior"));
            }
            let mut mask = 0u64;
            for name in &zone.behaviors {
                let b = super::unroll::behavior_by_name(graph, name)?;
                mask |= 1 << b;
            }
            zones.push((LocalPolygon::new(&zone.polygon, s, &field)?, mask));
        }
        let walls = Nearby::new(&obstacles.iter().map(|p| p.bounds(r2)).collect::<Vec<_>>());
        let grounds = Nearby::new(&zones.iter().map(|z| z.0.bounds(0.0)).collect::<Vec<_>>());
        Ok(Self {
            obstacles,
            walls,
            blocked,
            blocked_counts: OnceLock::new(),
            grid: *grid,
            rasters,
            zones,
            grounds,
            clearance,
        })
    }

    pub(crate) fn has_zones(&self) -> bool {
        !self.zones.is_empty()
    }

    /// Label bits of every behavior some zone admits.
    pub(crate) fn zone_labels(&self) -> u64 {
        self.zones.iter().fold(0, |m, z| m | z.1)
    }

    /// Zones (as bits by index) that an edge with these labels may enter.
    pub(crate) fn licensed(&self, labels: u64) -> u64 {
        self.zones
            .iter()
            .enumerate()
            .filter(|(_, z)| z.1 & labels != 0)
            .fold(0, |m, (i, _)| m | 1 << i)
    }

    /// Whether the step from `a` to `b` (local meters; `b` in grid cell
    /// `cell`, if on the grid) enters an obstacle.
    pub(crate) fn blocks(&self, a: [f64; 2], b: [f64; 2], cell: Option<usize>) -> bool {
        let r2 = self.clearance * self.clearance;
        let (lo, hi) = step_box(a, b);
        self.stops(a, b, cell, || self.walls.any(lo, hi, |i| self.obstacles[i].hit_by(a, b, r2)))
    }

    /// [`blocks`](Self::blocks), of the polygons `walls` only: the same
    /// answer when both ends lie within `reach` of a `centre` whose
    /// [`walls_near`](Self::walls_near) `walls` are.
    pub(crate) fn blocks_among(
        &self,
        a: [f64; 2],
        b: [f64; 2],
        cell: Option<usize>,
        walls: &[u32],
    ) -> bool {
        let r2 = self.clearance * self.clearance;
        let hit = |&i: &u32| self.obstacles[i as usize].hit_by(a, b, r2);
        self.stops(a, b, cell, || walls.iter().any(hit))
    }

    /// Whether a blocked cell, a polygon (`walls_hit`, asked only if no
    /// blocked cell stops it) or a raster stops the step from `a` to `b`.
    #[inline]
    fn stops(
        &self,
        a: [f64; 2],
        b: [f64; 2],
        cell: Option<usize>,
        walls_hit: impl FnOnce() -> bool,
    ) -> bool {
        if let Some(i) = cell
            && self.blocked.get(i).copied().unwrap_or(false)
        {
            return true;
        }
        let r = self.clearance;
        self.crosses_blocked(a, b)
            || walls_hit()
            || self.rasters.iter().any(|raster| raster.hit_by(a, b, r))
    }

    /// The polygons that can stop a step whose ends both lie within
    /// `reach` of `centre` (the rest lie farther than the clearance from
    /// all of that disc, as for [`clear`](Self::clear)), into `walls`.
    pub(crate) fn walls_near(&self, centre: [f64; 2], reach: f64, walls: &mut Vec<u32>) {
        walls.clear();
        let ((lo, hi), gap) = self.disc(centre, reach);
        self.walls.any(lo, hi, |i| {
            let i = i as u32;
            if !walls.contains(&i) && !self.obstacles[i as usize].far_from(centre, gap) {
                walls.push(i);
            }
            false
        });
    }

    /// Whether nothing can stop a step whose ends both lie within `reach`
    /// of `centre` (no [`blocks`](Self::blocks), no zone entered): every
    /// polygon listed near the disc's box ([`Nearby`]) lies farther than
    /// the clearance from the whole disc ([`LocalPolygon::far_from`]), no
    /// zone is listed near it, and no blocked cell or occupied raster cell
    /// lies within the clearance and a cell of its box ([`SquareCounts`],
    /// O(1) a kind). False says nothing.
    ///
    /// A polygon is judged by its distance, not only by its box: a step
    /// near a polygon's box but not near the polygon (beside a rotated
    /// wall, or in the corner of an L) is clear too.
    pub(crate) fn clear(&self, centre: [f64; 2], reach: f64) -> bool {
        let ((lo, hi), gap) = self.disc(centre, reach);
        // A polygon is listed in every square it meets: the first few
        // judged far are not judged again.
        let (mut far, mut judged) = ([usize::MAX; 8], 0);
        let near = |i: usize| {
            if far[..judged].contains(&i) {
                return false;
            }
            let near = !self.obstacles[i].far_from(centre, gap);
            if !near && judged < far.len() {
                far[judged] = i;
                judged += 1;
            }
            near
        };
        !self.grounds.any(lo, hi, |_| true)
            && self.no_blocked_near(lo, hi)
            && self.rasters.iter().all(|raster| raster.clear(lo, hi, self.clearance))
            && !self.walls.any(lo, hi, near)
    }

    /// The box of the disc of `reach` around `centre`, and how far from
    /// `centre` a polygon must lie to be [`far_from`](LocalPolygon::far_from)
    /// every step in the disc.
    fn disc(&self, centre: [f64; 2], reach: f64) -> (([f64; 2], [f64; 2]), f64) {
        let lo = [centre[0] - reach, centre[1] - reach];
        let hi = [centre[0] + reach, centre[1] + reach];
        ((lo, hi), reach + self.clearance + HOLD_MARGIN)
    }

    /// Whether no blocked cell lies within the clearance and a cell (see
    /// [`clear_reach`]) of the box `lo`–`hi`, so that neither the cell a
    /// step lands in nor [`crosses_blocked`](Self::crosses_blocked) can
    /// stop a step in it.
    fn no_blocked_near(&self, lo: [f64; 2], hi: [f64; 2]) -> bool {
        if self.blocked.is_empty() {
            return true;
        }
        let g = &self.grid;
        let counts = self.blocked_counts.get_or_init(|| {
            SquareCounts::new([g.cells_x, g.cells_y], |c, r| self.blocked[r * g.cells_x + c])
        });
        let reach = clear_reach(self.clearance, g.cell_size_m);
        counts.none_near(grid_units(g, lo), grid_units(g, hi), reach)
    }

    /// Whether no root can ever be in the closed box `lo`–`hi`: every step
    /// that ends there is stopped (see [`blocks`](Self::blocks)), because
    /// the box is a blocked cell of the grid (`cell`), or lies within the
    /// clearance of one convex polygon (or inside it), with a micrometre
    /// to spare for rounding, or inside one raster's occupied cells. So a
    /// cell it holds is unreachable whatever the walks. Unions of polygons
    /// (and of polygons and rasters) are not judged: false there says
    /// nothing.
    pub(crate) fn walls_hold(&self, lo: [f64; 2], hi: [f64; 2], cell: Option<usize>) -> bool {
        if cell.is_some_and(|i| self.blocked.get(i).copied().unwrap_or(false)) {
            return true;
        }
        let r = self.clearance;
        self.walls.any(lo, hi, |i| self.obstacles[i].holds(lo, hi, r))
            || self.rasters.iter().any(|raster| raster.holds(lo, hi))
    }

    /// How close the root may come to an obstacle, meters.
    pub(crate) fn clearance(&self) -> f64 {
        self.clearance
    }

    /// Whether an obstacle (a polygon, a blocked cell or an occupied
    /// raster cell, its inside among its points) lies within `r` of `p`.
    /// Zones are not walls. A raster's cells within `r` are each tested,
    /// so `r` should stay near the clearance.
    pub(crate) fn near_wall(&self, p: [f64; 2], r: f64) -> bool {
        let (lo, hi, r2) = ([p[0] - r, p[1] - r], [p[0] + r, p[1] + r], r * r);
        self.walls.any(lo, hi, |i| self.obstacles[i].hit_by(p, p, r2))
            || (!self.blocked.is_empty() && self.blocked_within(p, p, r))
            || self.rasters.iter().any(|raster| raster.hit_by(p, p, r))
    }

    /// Whether the segment `ab` comes within `r` meters of a blocked cell
    /// (there are some).
    fn blocked_within(&self, a: [f64; 2], b: [f64; 2], r: f64) -> bool {
        let g = &self.grid;
        let set = |c: i64, r: i64| self.blocked[r as usize * g.cells_x + c as usize];
        let (k, size) = (r / g.cell_size_m, [g.cells_x as i64, g.cells_y as i64]);
        squares_near(grid_units(g, a), grid_units(g, b), k, size, set)
    }

    /// Whether the step from `a` to `b` meets a blocked cell anywhere
    /// along it, not only where it lands: on cells finer than a frame's
    /// step, a root would otherwise hop over a wall of blocked cells.
    /// Cells count as closed squares (touching one counts, as for
    /// polygons), found column by column over the step's span.
    fn crosses_blocked(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        if self.blocked.is_empty() {
            return false;
        }
        if self.clearance > 0.0 {
            return self.blocked_within(a, b, self.clearance);
        }
        let g = &self.grid;
        let inv = 1.0 / g.cell_size_m;
        // Cell coordinates: cell (c, r) spans [c, c + 1) × [r, r + 1).
        let (ox, oy) = (g.origin[0] as f64 + 0.5, g.origin[1] as f64 + 0.5);
        let (ax, ay) = (a[0] * inv + ox, a[1] * inv + oy);
        let (bx, by) = (b[0] * inv + ox, b[1] * inv + oy);
        let (nx, ny) = (g.cells_x as f64, g.cells_y as f64);
        let (x0, x1) = (ax.min(bx), ax.max(bx));
        // Closed cells: a step ending on a column's edge touches the
        // column on either side, so start one back when x0 is whole.
        let mut col = (x0.ceil() - 1.0).max(0.0);
        let last = x1.floor().min(nx - 1.0);
        while col <= last {
            // The step's y over this column's closed slab [col, col + 1].
            let (ya, yb) = if bx == ax {
                (ay, by)
            } else {
                let y_at = |x: f64| ay + (by - ay) * (x - ax) / (bx - ax);
                (y_at(col.max(x0)), y_at((col + 1.0).min(x1)))
            };
            let mut row = (ya.min(yb).ceil() - 1.0).max(0.0);
            let top = ya.max(yb).floor().min(ny - 1.0);
            while row <= top {
                if self.blocked[row as usize * g.cells_x + col as usize] {
                    return true;
                }
                row += 1.0;
            }
            col += 1.0;
        }
        false
    }

    /// The zones (bits by index) the step from `a` to `b` enters.
    pub(crate) fn zones_entered(&self, a: [f64; 2], b: [f64; 2]) -> u64 {
        let (lo, hi) = step_box(a, b);
        let mut entered = 0;
        self.grounds.any(lo, hi, |i| {
            if self.zones[i].0.hit_by(a, b, 0.0) {
                entered |= 1 << i;
            }
            false
        });
        entered
    }

    /// Cells a grid-walking baseline may not use: blocked cells, cells an
    /// obstacle polygon overlaps, and cells overlapping a zone that
    /// `labels` may not enter.
    pub(crate) fn blocked_cells(&self, grid: &GridSpec, labels: u64) -> Vec<bool> {
        let half = grid.cell_size_m / 2.0;
        let r = self.clearance;
        let forbidden = self.zones.iter().filter(|z| z.1 & labels == 0).map(|z| &z.0);
        let mut out = vec![false; grid.len()];
        for row in 0..grid.cells_y {
            for col in 0..grid.cells_x {
                let i = grid.index(col, row);
                let (x, y) = grid.cell_center(col, row);
                let (lo, hi) = ([x - half, y - half], [x + half, y + half]);
                // The cell with the agent's clearance round it, for walls;
                // zones are ground and take none.
                let (wlo, whi) = ([lo[0] - r, lo[1] - r], [hi[0] + r, hi[1] + r]);
                out[i] = self.blocked.get(i).copied().unwrap_or(false)
                    || self.obstacles.iter().any(|p| p.overlaps_rect(wlo, whi))
                    || forbidden.clone().any(|p| p.overlaps_rect(lo, hi))
                    || self.rasters.iter().any(|raster| raster.overlaps_rect(wlo, whi));
            }
        }
        out
    }
}

impl LocalPolygon {
    fn new(p: &Polygon, start: GroundPose, field: &str) -> Result<Self, CostMapError> {
        if p.vertices.len() < 3 {
            return Err(CostMapError::invalid(field, "a polygon needs at least 3 vertices"));
        }
        if p.vertices.iter().flatten().any(|v| !v.is_finite()) {
            return Err(CostMapError::invalid(field, "vertices must be finite"));
        }
        let pts: Vec<[f64; 2]> = p
            .vertices
            .iter()
            .map(|&[x, y]| {
                let l = start.relative(GroundPose::new(x, y, 0.0));
                [l.x, l.y]
            })
            .collect();
        let mut min = [f64::INFINITY; 2];
        let mut max = [f64::NEG_INFINITY; 2];
        for q in &pts {
            for k in 0..2 {
                min[k] = min[k].min(q[k]);
                max[k] = max[k].max(q[k]);
            }
        }
        Ok(Self { convex: convex(&pts), pts, min, max })
    }

    /// Whether every point of the closed box `lo`–`hi` is within `r` of
    /// this polygon (inside it among them), with [`HOLD_MARGIN`] to spare,
    /// judged at its corners: enough for a convex polygon, whose distance
    /// is convex (and whose depth inside is concave), so never true of
    /// another.
    fn holds(&self, lo: [f64; 2], hi: [f64; 2], r: f64) -> bool {
        let corners = [lo, [hi[0], lo[1]], hi, [lo[0], hi[1]]];
        self.convex
            && corners.iter().all(|&c| {
                let edge = self.edges().map(|(p, q)| point_segment_d2(c, p, q));
                let d = edge.fold(f64::INFINITY, f64::min).sqrt();
                // Near enough, or inside: with no clearance to spare, deep
                // enough inside that rounding cannot put it out.
                d <= r - HOLD_MARGIN || (self.contains(c) && (r >= HOLD_MARGIN || d >= HOLD_MARGIN))
            })
    }

    /// Whether every point within `gap` of `c` lies outside the polygon
    /// and off its boundary: then no step with both ends within
    /// `gap − r` of `c` comes within `r` of it ([`hit_by`](Self::hit_by)),
    /// the disc being convex and the distance 1-Lipschitz.
    fn far_from(&self, c: [f64; 2], gap: f64) -> bool {
        if (0..2).any(|k| c[k] < self.min[k] - gap || c[k] > self.max[k] + gap) {
            return true;
        }
        let gap2 = gap * gap;
        !self.contains(c) && self.edges().all(|(p, q)| point_segment_d2(c, p, q) > gap2)
    }

    /// The bounding box, widened by `√r2` as [`hit_by`](Self::hit_by)'s
    /// first test widens it: no step outside it comes within `√r2`.
    fn bounds(&self, r2: f64) -> [[f64; 2]; 2] {
        let r = r2.sqrt();
        [[self.min[0] - r, self.min[1] - r], [self.max[0] + r, self.max[1] + r]]
    }

    fn edges(&self) -> impl Iterator<Item = ([f64; 2], [f64; 2])> + '_ {
        let n = self.pts.len();
        (0..n).map(move |i| (self.pts[i], self.pts[(i + 1) % n]))
    }

    /// Even-odd rule.
    fn contains(&self, p: [f64; 2]) -> bool {
        let mut inside = false;
        for (a, b) in self.edges() {
            if (a[1] > p[1]) != (b[1] > p[1]) {
                let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
                if p[0] < x {
                    inside = !inside;
                }
            }
        }
        inside
    }

    /// Whether a step ending at `b` lands inside, or comes within `√r2`
    /// of the boundary (crossing it among the ways).
    fn hit_by(&self, a: [f64; 2], b: [f64; 2], r2: f64) -> bool {
        let r = r2.sqrt();
        let outside =
            (0..2).any(|k| a[k].max(b[k]) < self.min[k] - r || a[k].min(b[k]) > self.max[k] + r);
        !outside && (self.contains(b) || self.edges().any(|(p, q)| segments_within(a, b, p, q, r2)))
    }

    fn overlaps_rect(&self, lo: [f64; 2], hi: [f64; 2]) -> bool {
        if (0..2).any(|k| hi[k] < self.min[k] || lo[k] > self.max[k]) {
            return false;
        }
        let corners = [lo, [hi[0], lo[1]], hi, [lo[0], hi[1]]];
        let inside_rect = |p: &[f64; 2]| (0..2).all(|k| p[k] >= lo[k] && p[k] <= hi[k]);
        corners.iter().any(|&c| self.contains(c))
            || self.pts.iter().any(inside_rect)
            || self
                .edges()
                .any(|(p, q)| (0..4).any(|i| segments_meet(p, q, corners[i], corners[(i + 1) % 4])))
    }
}

/// Meters a box must lie within a wall's reach (or inside it) to be held
/// by it ([`LocalPolygon::holds`]): far above the rounding of any
/// distance here, far below any clearance that matters.
const HOLD_MARGIN: f64 = 1e-6;

/// The box a step from `a` to `b` spans.
#[inline]
fn step_box(a: [f64; 2], b: [f64; 2]) -> ([f64; 2], [f64; 2]) {
    ([a[0].min(b[0]), a[1].min(b[1])], [a[0].max(b[0]), a[1].max(b[1])])
}

/// Whether the polygon is convex: every turn goes the same way (collinear
/// vertices allowed) and they add up to one round, not two (a star drawn
/// in one stroke turns one way too).
fn convex(pts: &[[f64; 2]]) -> bool {
    let n = pts.len();
    let (mut left, mut right, mut turned) = (false, false, 0.0f64);
    for i in 0..n {
        let (a, b, c) = (pts[i], pts[(i + 1) % n], pts[(i + 2) % n]);
        let (u, v) = ([b[0] - a[0], b[1] - a[1]], [c[0] - b[0], c[1] - b[1]]);
        let (x, dot) = (u[0] * v[1] - u[1] * v[0], u[0] * v[0] + u[1] * v[1]);
        left |= x > 0.0;
        right |= x < 0.0;
        turned += x.atan2(dot);
    }
    !(left && right) && turned.abs() < 3.0 * std::f64::consts::PI
}

fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// `q`'s squared distance to the closed segment `ab`.
fn point_segment_d2(q: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((q[0] - a[0]) * dx + (q[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (ex, ey) = (a[0] + t * dx - q[0], a[1] + t * dy - q[1]);
    ex * ex + ey * ey
}

/// Closed segments `ab` and `pq` come within `√r2` of each other: they
/// meet, or an end of one is that close to the other.
fn segments_within(a: [f64; 2], b: [f64; 2], p: [f64; 2], q: [f64; 2], r2: f64) -> bool {
    segments_meet(a, b, p, q)
        || (r2 > 0.0
            && (point_segment_d2(a, p, q) <= r2
                || point_segment_d2(b, p, q) <= r2
                || point_segment_d2(p, a, b) <= r2
                || point_segment_d2(q, a, b) <= r2))
}

/// Whether the segment `ab`, in units where squares are whole cells
/// (`(c, r)` spans `[c, c + 1] × [r, r + 1]`), comes within `k` of a
/// square that `set` holds, of the `size[0] × size[1]` squares from
/// `(0, 0)`: every one in the capsule's box is tested, so a step costs at
/// most `(step + 2k + 2)²` tests ([`MAX_CLEARANCE_CELLS`] bounds `k`).
pub(crate) fn squares_near(
    a: [f64; 2],
    b: [f64; 2],
    k: f64,
    size: [i64; 2],
    set: impl Fn(i64, i64) -> bool,
) -> bool {
    if !(a.iter().chain(&b).all(|v| v.is_finite())) {
        return false;
    }
    // Saturating casts, then clamped: no square outside is ever visited.
    let span = |k0: usize| {
        let lo = ((a[k0].min(b[k0]) - k).floor() as i64).max(0);
        let hi = ((a[k0].max(b[k0]) + k).floor() as i64).min(size[k0] - 1);
        (lo, hi)
    };
    let ((c0, c1), (r0, r1)) = (span(0), span(1));
    let k2 = k * k;
    (r0..=r1).any(|r| {
        (c0..=c1).any(|c| {
            set(c, r) && {
                let (lo, hi) = ([c as f64, r as f64], [c as f64 + 1.0, r as f64 + 1.0]);
                segment_square_d2(a, b, lo, hi) <= k2
            }
        })
    })
}

/// Meters a box is widened by, beyond the clearance and a whole square,
/// before [`SquareCounts`] judges it clear: far above the rounding of
/// placed frames and of the maps into square units.
const CLEAR_MARGIN_M: f64 = 1e-6;

/// How far, in squares of `side` meters, a box is widened each way before
/// [`SquareCounts::none_near`] judges it: the clearance, a micrometre, and
/// a whole square, so that an end rounded across a square's edge (the
/// kernels' cell of a step, the traversal's last cell) is still counted.
pub(crate) fn clear_reach(clearance: f64, side: f64) -> f64 {
    (clearance + CLEAR_MARGIN_M) / side + 1.0
}

/// The set squares of a `cols × rows` array, summed from `(0, 0)` (an
/// integral image), so that whether a rectangle holds one is four reads:
/// it lets [`LocalEnvironment::clear`] answer for blocked cells and
/// rasters in O(1), as the search asks it for every edge it may skip.
/// Counts are `u32`, 4 bytes a square (32 times a raster's bits); an
/// array of `u32::MAX` squares or more is not counted, and never judged
/// clear.
#[derive(Clone)]
pub(crate) struct SquareCounts {
    cols: usize,
    rows: usize,
    /// `(cols + 1) × (rows + 1)`, row-major: entry `(c, r)` counts the set
    /// squares `(i, j)` with `i < c` and `j < r`. Empty when too many
    /// squares for `u32`.
    sums: Box<[u32]>,
}

impl SquareCounts {
    /// The counts of the squares `set` holds, `(col, row)` from `(0, 0)`.
    pub(crate) fn new(size: [usize; 2], set: impl Fn(usize, usize) -> bool) -> Self {
        let [cols, rows] = size;
        if cols.saturating_mul(rows) >= u32::MAX as usize {
            return Self { cols, rows, sums: Box::new([]) };
        }
        let width = cols + 1;
        let mut sums = vec![0u32; width * (rows + 1)];
        for r in 0..rows {
            let mut row = 0u32;
            for c in 0..cols {
                row += u32::from(set(c, r));
                sums[(r + 1) * width + c + 1] = sums[r * width + c + 1] + row;
            }
        }
        Self { cols, rows, sums: sums.into() }
    }

    /// Whether no set square lies in the box `lo`–`hi` (square units:
    /// `(c, r)` spans `[c, c + 1] × [r, r + 1]`) widened by `reach` each
    /// way, counting every square the widened box's ends fall in (floor),
    /// so every square a segment in the box comes within `reach - 1` of.
    /// Squares off the array count as free. False for a non-finite box or
    /// reach, and for an array too large to count.
    pub(crate) fn none_near(&self, lo: [f64; 2], hi: [f64; 2], reach: f64) -> bool {
        if !lo.iter().chain(&hi).chain([&reach]).all(|v| v.is_finite()) || self.sums.is_empty() {
            return false;
        }
        // Ends at or past 0 truncate to their floor, saturating, so a huge
        // box casts to no wrong square (and no libm `floor` is called).
        let span = |k: usize, n: usize| {
            let (first, last) = (lo[k].min(hi[k]) - reach, lo[k].max(hi[k]) + reach);
            if last < 0.0 || n == 0 {
                return None;
            }
            let (first, last) = (first.max(0.0) as usize, (last as usize).min(n - 1));
            (first <= last).then_some((first, last + 1))
        };
        let (Some((c0, c1)), Some((r0, r1))) = (span(0, self.cols), span(1, self.rows)) else {
            // The widened box misses the array: nothing there is set.
            return true;
        };
        let at = |c: usize, r: usize| self.sums[r * (self.cols + 1) + c];
        // The sum over the rectangle, whose terms may wrap on the way.
        at(c1, r1).wrapping_sub(at(c0, r1)).wrapping_sub(at(c1, r0)).wrapping_add(at(c0, r0)) == 0
    }
}

impl std::fmt::Debug for SquareCounts {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let set = self.sums.last().copied().unwrap_or(0);
        f.debug_struct("SquareCounts")
            .field("size", &[self.cols, self.rows])
            .field("set", &set)
            .finish()
    }
}

/// The squared distance from segment `ab` to the closed square `lo`–`hi`.
fn segment_square_d2(a: [f64; 2], b: [f64; 2], lo: [f64; 2], hi: [f64; 2]) -> f64 {
    let inside = |p: [f64; 2]| (0..2).all(|k| p[k] >= lo[k] && p[k] <= hi[k]);
    let corners = [lo, [hi[0], lo[1]], hi, [lo[0], hi[1]]];
    let sides = (0..4).map(|i| (corners[i], corners[(i + 1) % 4]));
    if inside(a) || inside(b) || sides.clone().any(|(p, q)| segments_meet(a, b, p, q)) {
        return 0.0;
    }
    // Apart, two convex shapes are nearest at a vertex of one of them.
    sides
        .map(|(p, q)| point_segment_d2(a, p, q).min(point_segment_d2(b, p, q)))
        .chain(corners.iter().map(|&c| point_segment_d2(c, a, b)))
        .fold(f64::INFINITY, f64::min)
}

/// Local meters to grid-cell units (cell `(c, r)` spans `[c, c + 1]`).
fn grid_units(g: &GridSpec, p: [f64; 2]) -> [f64; 2] {
    let inv = 1.0 / g.cell_size_m;
    [p[0] * inv + g.origin[0] as f64 + 0.5, p[1] * inv + g.origin[1] as f64 + 0.5]
}

/// A clearance a request may ask for.
///
/// # Errors
/// Not a number of meters in `[0, MAX_CLEARANCE_M]`.
pub fn check_clearance(clearance: f64) -> Result<(), CostMapError> {
    if (0.0..=MAX_CLEARANCE_M).contains(&clearance) {
        Ok(())
    } else {
        let reason = format!("{clearance} is not a number of meters in [0, {MAX_CLEARANCE_M}]");
        Err(CostMapError::invalid("clearance_m", reason))
    }
}

/// A clearance of `cells` cells of an obstacle's squares is within
/// [`MAX_CLEARANCE_CELLS`].
fn check_clearance_cells(cells: f64, obstacle: &str) -> Result<(), CostMapError> {
    if cells <= MAX_CLEARANCE_CELLS {
        return Ok(());
    }
    let reason = format!(
        "is {cells:.0} cells of {obstacle}, more than {MAX_CLEARANCE_CELLS}: coarsen its cells \
         or lower the clearance"
    );
    Err(CostMapError::invalid("clearance_m", reason))
}

/// Closed segments `ab` and `pq` share a point (touching counts).
fn segments_meet(a: [f64; 2], b: [f64; 2], p: [f64; 2], q: [f64; 2]) -> bool {
    let (d1, d2) = (cross(p, q, a), cross(p, q, b));
    let (d3, d4) = (cross(a, b, p), cross(a, b, q));
    let on = |o: [f64; 2], e: [f64; 2], x: [f64; 2]| {
        (0..2).all(|k| x[k] >= o[k].min(e[k]) && x[k] <= o[k].max(e[k]))
    };
    if d1 * d2 < 0.0 && d3 * d4 < 0.0 {
        return true;
    }
    (d1 == 0.0 && on(p, q, a))
        || (d2 == 0.0 && on(p, q, b))
        || (d3 == 0.0 && on(a, b, p))
        || (d4 == 0.0 && on(a, b, q))
}

#[cfg(test)]
pub(crate) mod tests {
    use std::f64::consts::{FRAC_1_SQRT_2, SQRT_2};

    use super::*;
    use crate::costmap::raster::tests::in_box;

    pub(crate) fn no_graph() -> MotionGraph {
        MotionGraph {
            mirror: false,
            endurance: None,
            class: "none".into(),
            fps: 30.0,
            window: 10,
            behaviors: Vec::new(),
            clips: Vec::new(),
            nodes: Vec::new(),
            edges: Vec::new(),
        }
    }

    #[test]
    fn the_clearance_keeps_the_root_off_every_kind_of_obstacle() {
        // A wall from x = 0.75 m (a polygon, a column of the grid's 0.5 m
        // cells, or raster cells), and steps along it 0.2 m and 0.4 m off.
        let grid = GridSpec::square(5.0, 10);
        let corners = vec![[0.75, -2.0], [1.25, -2.0], [1.25, 2.0], [0.75, 2.0]];
        let polygon = Obstacle::Polygon(Polygon { vertices: corners });
        let cells = Obstacle::Cells((0..10).map(|r| [7, r]).collect());
        // Two columns of 0.5 m, the first occupied.
        let column = vec![0b0101_0101, 0b0101_0101];
        let raster = Occupancy::new(2, 8, 0.5, [0.75, -2.0], 0.0, column).expect("a raster");
        let limits = MapLimits::default();
        for obstacle in [polygon, cells, Obstacle::Raster(raster)] {
            let env = Environment { obstacles: vec![obstacle.clone()], ..Environment::default() };
            let seen = |env: &Environment, clearance| {
                LocalEnvironment::new(env, clearance, &grid, &no_graph(), &limits)
            };
            let (point, body) = (seen(&env, 0.0).expect("valid"), seen(&env, 0.25).expect("valid"));
            let cell = |p: [f64; 2]| grid.cell_of(p[0], p[1]).map(|(c, r)| grid.index(c, r));
            let near = ([0.55, -0.5], [0.55, 0.5]);
            let far = ([0.35, -0.5], [0.35, 0.5]);
            for (a, b) in [near, far] {
                assert!(!point.blocks(a, b, cell(b)), "{obstacle:?}: a point stopped off it");
            }
            assert!(body.blocks(near.0, near.1, cell(near.1)), "{obstacle:?}: 0.2 m off it");
            assert!(!body.blocks(far.0, far.1, cell(far.1)), "{obstacle:?}: 0.4 m off it");
            // A start 0.2 m off the wall: a point may stand there, a body
            // may not (blocked cells are the grid's own, round any start).
            if !matches!(obstacle, Obstacle::Cells(_)) {
                let start = Environment { start: GroundPose::new(0.55, 0.0, 0.0), ..env.clone() };
                assert!(seen(&start, 0.0).is_ok());
                assert!(matches!(
                    seen(&start, 0.25),
                    Err(CostMapError::StartInsideObstacle { obstacle: 0 })
                ));
            }
        }
    }

    #[test]
    fn a_clearance_of_too_many_fine_cells_is_refused_by_name() {
        // 1 mm raster cells: 0.25 m is 250 of them, each step's box 500².
        let fine = Occupancy::new(8, 8, 0.001, [1.0, 1.0], 0.0, vec![0; 8]).expect("a raster");
        let env = Environment { obstacles: vec![Obstacle::Raster(fine)], ..Environment::default() };
        let grid = GridSpec::square(5.0, 10);
        let seen = |c| LocalEnvironment::new(&env, c, &grid, &no_graph(), &MapLimits::default());
        let refused = seen(0.25).expect_err("250 cells of clearance");
        assert!(
            matches!(&refused, CostMapError::InvalidParameter { field, .. } if field == "clearance_m")
        );
        assert!(refused.to_string().contains("environment.obstacles[0]"), "{refused}");
        assert!(seen(0.02).is_ok());
    }

    #[test]
    fn segment_distances_are_the_nearest_points() {
        assert_eq!(point_segment_d2([0.0, 1.0], [-1.0, 0.0], [1.0, 0.0]), 1.0);
        assert_eq!(point_segment_d2([3.0, 0.0], [-1.0, 0.0], [1.0, 0.0]), 4.0);
        assert_eq!(segment_square_d2([0.0, 2.0], [3.0, 2.0], [1.0, 0.0], [2.0, 1.0]), 1.0);
        assert_eq!(segment_square_d2([0.0, 0.5], [3.0, 0.5], [1.0, 0.0], [2.0, 1.0]), 0.0);
        // Slanting past a corner: the corner is nearest.
        let d2 = segment_square_d2([0.0, 2.0], [2.0, 0.0], [1.5, 1.5], [2.5, 2.5]);
        assert!((d2 - 0.5).abs() < 1e-12, "{d2}");
        assert!(check_clearance(-0.1).is_err() && check_clearance(f64::NAN).is_err());
        assert!(check_clearance(MAX_CLEARANCE_M + 0.1).is_err() && check_clearance(0.0).is_ok());
    }

    fn square(lo: f64, hi: f64) -> LocalPolygon {
        let p = Polygon { vertices: vec![[lo, lo], [hi, lo], [hi, hi], [lo, hi]] };
        LocalPolygon::new(&p, GroundPose::default(), "p").expect("valid square")
    }

    #[test]
    fn thin_wall_is_hit_by_a_step_over_it() {
        let wall = LocalPolygon::new(
            &Polygon { vertices: vec![[1.0, -1.0], [1.01, -1.0], [1.01, 1.0], [1.0, 1.0]] },
            GroundPose::default(),
            "w",
        )
        .expect("valid wall");
        assert!(wall.hit_by([0.9, 0.0], [1.1, 0.0], 0.0));
        assert!(!wall.hit_by([0.5, 0.0], [0.9, 0.0], 0.0));
        assert!(!wall.hit_by([0.9, 1.5], [1.1, 1.5], 0.0));
    }

    #[test]
    fn a_step_over_a_blocked_cell_finer_than_it_is_blocked() {
        // Cells of 0.05 m, a wall of them 0.6 m ahead; steps of 0.15 m.
        let grid = GridSpec::square(2.4, 48);
        let wall = (0..48).map(|r| [24 + 12, r]).collect();
        let env = Environment { obstacles: vec![Obstacle::Cells(wall)], ..Environment::default() };
        let local = LocalEnvironment::new(&env, 0.0, &grid, &no_graph(), &MapLimits::default())
            .expect("valid environment");
        let cell = |p: [f64; 2]| grid.cell_of(p[0], p[1]).map(|(c, r)| grid.index(c, r));
        let step = |a: [f64; 2], b: [f64; 2]| local.blocks(a, b, cell(b));
        assert!(step([0.52, 0.1], [0.67, 0.1]), "hopped over the wall");
        assert!(step([0.67, 0.1], [0.52, 0.1]), "hopped back over it");
        assert!(step([0.52, -0.3], [0.66, 0.2]), "hopped over it slanting");
        assert!(!step([0.40, 0.1], [0.55, 0.1]), "stopped short of the wall");
        assert!(!step([0.70, -0.2], [0.70, 0.3]), "beside the wall, along it");
        // Off the grid there are no cells to block.
        assert!(!step([0.52, 1.3], [0.67, 1.3]));
    }

    #[test]
    fn polygons_move_into_the_agent_frame() {
        // Agent at (10, 5) facing +y: a world point 3 m north is 3 m ahead.
        let start = GroundPose::new(10.0, 5.0, std::f64::consts::FRAC_PI_2);
        let p = Polygon { vertices: vec![[9.0, 7.5], [11.0, 7.5], [11.0, 8.5], [9.0, 8.5]] };
        let local = LocalPolygon::new(&p, start, "p").expect("valid");
        assert!(local.contains([3.0, 0.0]));
        assert!(!local.contains([0.0, 3.0]));
        assert!(!local.contains([0.0, -3.0]));
        // West of an agent facing north is on its left (+y).
        let west = Polygon { vertices: vec![[6.5, 4.5], [7.5, 4.5], [7.5, 5.5], [6.5, 5.5]] };
        let local = LocalPolygon::new(&west, start, "p").expect("valid");
        assert!(local.contains([0.0, 3.0]));
        assert!(!local.contains([0.0, -3.0]));
    }

    #[test]
    fn rect_overlap_sees_containment_both_ways() {
        let big = square(-5.0, 5.0);
        assert!(big.overlaps_rect([0.0, 0.0], [1.0, 1.0]));
        let small = square(0.4, 0.6);
        assert!(small.overlaps_rect([0.0, 0.0], [1.0, 1.0]));
        assert!(!small.overlaps_rect([2.0, 2.0], [3.0, 3.0]));
    }

    #[test]
    fn steps_are_tested_against_the_polygons_near_them_as_against_all() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(41);
        let graph = MotionGraph { behaviors: vec!["walk".into(), "crawl".into()], ..no_graph() };
        let grid = GridSpec::square(40.0, 40);
        let polygon = |rng: &mut rand_chacha::ChaCha8Rng, spread: f64| {
            let (x, y) = (rng.random_range(-spread..spread), rng.random_range(-spread..spread));
            let corners = rng.random_range(3..7);
            let vertices = (0..corners)
                .map(|k| {
                    let angle = std::f64::consts::TAU * f64::from(k) / f64::from(corners);
                    let r = rng.random_range(0.1..4.0);
                    [x + r * angle.cos(), y + r * angle.sin()]
                })
                .collect();
            Polygon { vertices }
        };
        for case in 0..40 {
            let obstacles = (0..rng.random_range(0..60))
                .map(|_| Obstacle::Polygon(polygon(&mut rng, 25.0)))
                .collect();
            let zones = (0..rng.random_range(0..5))
                .map(|_| TerrainZone {
                    polygon: polygon(&mut rng, 25.0),
                    behaviors: vec!["crawl".into()],
                })
                .collect();
            let start =
                GroundPose::new(rng.random_range(-30.0..30.0), 40.0, rng.random_range(-3.0..3.0));
            let env = Environment { start, obstacles, zones };
            let clearance = [0.0, 0.25, 0.6][case % 3];
            let Ok(local) =
                LocalEnvironment::new(&env, clearance, &grid, &graph, &MapLimits::default())
            else {
                continue;
            };
            let r2 = clearance * clearance;
            let mut near = Vec::new();
            for _ in 0..2000 {
                let a = [rng.random_range(-80.0..80.0), rng.random_range(-80.0..80.0)];
                let len = if rng.random_bool(0.9) { 0.3 } else { 8.0 };
                let b = [a[0] + rng.random_range(-len..len), a[1] + rng.random_range(-len..len)];
                let all = local.obstacles.iter().any(|p| p.hit_by(a, b, r2));
                assert_eq!(local.blocks(a, b, None), all, "case {case}: {a:?} to {b:?}");
                // Against the polygons near a disc that holds the step.
                let reach = (b[0] - a[0]).hypot(b[1] - a[1]) * rng.random_range(1.0..3.0);
                local.walls_near(a, reach, &mut near);
                let among = local.blocks_among(a, b, None, &near);
                assert_eq!(among, all, "case {case}: {a:?} to {b:?} among {near:?}");
                let zones = (local.zones.iter().enumerate())
                    .filter(|(_, z)| z.0.hit_by(a, b, 0.0))
                    .fold(0, |m, (i, _)| m | 1 << i);
                assert_eq!(local.zones_entered(a, b), zones, "case {case}: {a:?} to {b:?}");
                let mid = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
                if local.clear(mid, (b[0] - a[0]).hypot(b[1] - a[1]) / 2.0) {
                    assert!(
                        !all && zones == 0,
                        "case {case}: clear, but {a:?} to {b:?} is stopped"
                    );
                }
            }
            // A square the walls hold has no point a root may stand on.
            let mut held = 0;
            for _ in 0..2000 {
                let lo = [rng.random_range(-35.0..35.0), rng.random_range(-35.0..35.0)];
                let side = rng.random_range(0.05..1.5);
                let hi = [lo[0] + side, lo[1] + side];
                if !local.walls_hold(lo, hi, None) {
                    continue;
                }
                held += 1;
                for _ in 0..50 {
                    let q = [rng.random_range(lo[0]..=hi[0]), rng.random_range(lo[1]..=hi[1])];
                    assert!(local.blocks(q, q, None), "case {case}: {q:?} stands in {lo:?}-{hi:?}");
                }
            }
            assert!(local.obstacles.len() < 20 || held > 0, "case {case}: no square held");
        }
    }

    #[test]
    fn a_disc_beside_a_slanted_wall_is_clear_though_within_its_box() {
        // A thin wall along y = x from (0, 0) to (10, 10), world meters;
        // the start at (8, -2), heading +x, so local = world - (8, -2).
        let wall = Polygon { vertices: vec![[0.0, 0.0], [10.0, 10.0], [10.0, 10.3], [0.0, 0.3]] };
        let env = Environment {
            start: GroundPose::new(8.0, -2.0, 0.0),
            obstacles: vec![Obstacle::Polygon(wall)],
            zones: Vec::new(),
        };
        let grid = GridSpec::square(40.0, 40);
        let local = LocalEnvironment::new(&env, 0.25, &grid, &no_graph(), &MapLimits::default())
            .expect("valid");
        // World (8, 2), local (0, 4): inside the wall's box, 6/√2 = 4.243 m
        // from the wall, so clear for reaches under 4.243 - 0.25.
        let centre = [0.0, 4.0];
        assert!(local.clear(centre, 3.9));
        assert!(!local.clear(centre, 4.1));
        for k in 0..64 {
            let angle = std::f64::consts::TAU * f64::from(k) / 64.0;
            let b = [centre[0] + 3.9 * angle.cos(), centre[1] + 3.9 * angle.sin()];
            assert!(!local.blocks(centre, b, None), "{b:?}");
        }
        // Toward the wall, 4.1 m is within the clearance of it.
        let toward = [centre[0] - 4.1 * FRAC_1_SQRT_2, centre[1] + 4.1 * FRAC_1_SQRT_2];
        assert!(local.blocks(centre, toward, None));
    }

    #[test]
    fn only_convex_polygons_count_as_convex() {
        let star: Vec<[f64; 2]> = (0..5)
            .map(|k| {
                let angle = std::f64::consts::TAU * f64::from(k * 2 % 5) / 5.0;
                [angle.cos(), angle.sin()]
            })
            .collect();
        assert!(!convex(&star), "a star drawn in one stroke turns one way, twice round");
        assert!(convex(&[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.5, 1.0], [0.0, 1.0]]));
        assert!(!convex(&[[0.0, 0.0], [2.0, 0.0], [1.0, 0.5], [2.0, 2.0], [0.0, 2.0]]));
    }

    #[test]
    fn no_step_in_a_box_clear_of_blocked_cells_is_stopped() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(43);
        let limits = MapLimits::default();
        let mut judged = 0;
        for case in 0..60 {
            let cells = rng.random_range(4..50);
            let grid =
                GridSpec::square(f64::from(cells as u32) * rng.random_range(0.05..0.5), cells);
            let side = grid.cell_size_m;
            // Discs of blocked cells, none within reach of the start.
            let blobs: Vec<[f64; 3]> = (0..rng.random_range(0..5))
                .map(|_| {
                    let half = side * cells as f64 / 2.0;
                    let r = rng.random_range(0.5..6.0) * side;
                    [rng.random_range(-half..half), rng.random_range(-half..half), r]
                })
                .collect();
            let mut blocked = Vec::new();
            for row in 0..cells {
                for col in 0..cells {
                    let (x, y) = grid.cell_center(col, row);
                    if x.hypot(y) > 0.3 + side
                        && blobs.iter().any(|b| (x - b[0]).hypot(y - b[1]) < b[2])
                    {
                        blocked.push([col, row]);
                    }
                }
            }
            let centres: Vec<[f64; 2]> = (blocked.iter())
                .map(|&[c, r]| {
                    let (x, y) = grid.cell_center(c, r);
                    [x, y]
                })
                .collect();
            let env =
                Environment { obstacles: vec![Obstacle::Cells(blocked)], ..Environment::default() };
            let reach = side * cells as f64;
            for clearance in [0.0, 0.25] {
                let Ok(local) = LocalEnvironment::new(&env, clearance, &grid, &no_graph(), &limits)
                else {
                    // A clearance of more than 32 cells.
                    assert!(clearance / side > MAX_CLEARANCE_CELLS, "case {case}");
                    continue;
                };
                judged += 1;
                let cell = |p: [f64; 2]| grid.cell_of(p[0], p[1]).map(|(c, r)| grid.index(c, r));
                let (mut clear, mut far, mut far_clear) = (0, 0, 0);
                for _ in 0..1500 {
                    let scale = [0.3, 2.0, 8.0, 40.0][rng.random_range(0..4)] * side;
                    let lo = [rng.random_range(-reach..reach), rng.random_range(-reach..reach)];
                    let hi = [
                        lo[0] + rng.random_range(0.0..scale),
                        lo[1] + rng.random_range(0.0..scale),
                    ];
                    // The disc around the box, whose square `clear` widens.
                    let centre = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
                    let half = (hi[0] - lo[0]).hypot(hi[1] - lo[1]) / 2.0;
                    let yes = local.clear(centre, half);
                    // Far: no blocked cell's centre near enough for that
                    // square widened by the clearance and a cell to reach
                    // its cell.
                    let gap = SQRT_2 * half + 1.5 * clearance + 2.5 * side + 1e-3;
                    if centres.iter().all(|c| (c[0] - centre[0]).hypot(c[1] - centre[1]) > gap) {
                        far += 1;
                        far_clear += usize::from(yes);
                    }
                    if !yes {
                        continue;
                    }
                    clear += 1;
                    for _ in 0..30 {
                        let (a, b) = (in_box(&mut rng, lo, hi), in_box(&mut rng, lo, hi));
                        assert!(
                            !local.blocks(a, b, cell(b)),
                            "case {case}, clearance {clearance}: {a:?} to {b:?} stopped in \
                             {lo:?}-{hi:?}, which is clear"
                        );
                    }
                }
                assert_eq!(
                    far_clear, far,
                    "case {case}, clearance {clearance}: far boxes not clear"
                );
                assert!(far > 50, "case {case}: only {far} boxes far from the blocked cells");
                assert!(centres.is_empty() || clear < 1500, "case {case}: every box clear");
            }
        }
        assert!(judged > 100, "{judged} environments judged");
        let env = Environment {
            obstacles: vec![Obstacle::Cells(vec![[0, 0]])],
            ..Environment::default()
        };
        let grid = GridSpec::square(5.0, 10);
        let local = LocalEnvironment::new(&env, 0.25, &grid, &no_graph(), &limits).expect("valid");
        assert!(!local.clear([f64::NAN, 0.0], 1.0) && !local.clear([0.0, 0.0], f64::MAX));
        assert!(local.clear([0.5, 0.5], 0.5) && !local.clear([-1.5, -1.5], 0.6));
    }
}
