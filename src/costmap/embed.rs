//! Embedding a cost map in the world (DESIGN.md §3): an obstacle-free map is
//! invariant to position and heading, so one cached map answers a query
//! from any world pose by moving the target into the map's local frame. A
//! map computed with obstacles or terrain holds only at the pose it was
//! computed at (its anchor), and every reader here refuses it elsewhere.
//!
//! Frames: world and local are both right-handed ground frames in meters;
//! a pose's local frame has the agent at its origin facing +x with +y to its
//! left (see [`grid`](super::grid)). These are the hot path of path-cost
//! queries (millions per second): nothing here allocates.

use thiserror::Error;

use super::grid::{CostMap, GridSpec};
use crate::graph::GroundPose;

/// A pose with its heading's sine and cosine computed once, for mapping
/// many points between world and local frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Embedding {
    pub pose: GroundPose,
    sin: f64,
    cos: f64,
}

impl Embedding {
    #[must_use]
    pub fn new(pose: GroundPose) -> Self {
        let (sin, cos) = pose.heading.sin_cos();
        Self { pose, sin, cos }
    }

    /// A world point in the pose's local frame (as [`GroundPose::relative`]).
    #[inline]
    #[must_use]
    pub fn to_local(&self, (x, y): (f64, f64)) -> (f64, f64) {
        let (dx, dy) = (x - self.pose.x, y - self.pose.y);
        (self.cos * dx + self.sin * dy, -self.sin * dx + self.cos * dy)
    }

    /// A local point in the world frame (as [`GroundPose::compose`]).
    #[inline]
    #[must_use]
    pub fn to_world(&self, (x, y): (f64, f64)) -> (f64, f64) {
        (self.pose.x + self.cos * x - self.sin * y, self.pose.y + self.sin * x + self.cos * y)
    }

    /// Seconds for an agent at this pose to reach a world point on `map`:
    /// `None` if the point is off the grid or unreachable.
    ///
    /// # Errors
    /// [`QueryError::Anchored`] for a map with obstacles computed at another
    /// pose.
    #[inline]
    pub fn path_cost(&self, map: &CostMap, target: (f64, f64)) -> Result<Option<f64>, QueryError> {
        check_anchor("the map", map, self.pose)?;
        Ok(self.lookup(map, target))
    }

    /// [`path_cost`](Self::path_cost) for a map whose anchor the caller has
    /// checked once for many targets.
    #[inline]
    pub(crate) fn lookup(&self, map: &CostMap, target: (f64, f64)) -> Option<f64> {
        let (x, y) = self.to_local(target);
        seconds_at_local(map, x, y)
    }
}

/// `world` expressed in the local frame of an agent at `pose`.
#[inline]
#[must_use]
pub fn local_point(pose: GroundPose, world: (f64, f64)) -> (f64, f64) {
    Embedding::new(pose).to_local(world)
}

/// `local` (in the frame of an agent at `pose`) expressed in the world.
#[inline]
#[must_use]
pub fn world_point(pose: GroundPose, local: (f64, f64)) -> (f64, f64) {
    Embedding::new(pose).to_world(local)
}

/// World centre of cell `(col, row)` of a grid placed at `pose`.
#[inline]
#[must_use]
pub fn cell_world_center(grid: &GridSpec, pose: GroundPose, col: usize, row: usize) -> (f64, f64) {
    world_point(pose, grid.cell_center(col, row))
}

/// Seconds for an agent at world `pose` to reach world point `target` on
/// `map`: `None` if the target is off the grid, unreachable, or not a
/// number.
///
/// # Errors
/// [`QueryError::Anchored`] for a map with obstacles computed at another
/// pose.
///
/// # Complexity
/// O(1); one `sin_cos`. For many targets from one pose, use
/// [`Embedding::path_cost`].
#[inline]
pub fn path_cost(
    map: &CostMap,
    pose: GroundPose,
    target: (f64, f64),
) -> Result<Option<f64>, QueryError> {
    Embedding::new(pose).path_cost(map, target)
}

/// How far a pose may be from a map's anchor and still count as it:
/// a micrometre, a microradian.
const ANCHOR_TOLERANCE: f64 = 1e-6;

/// Refuses to read a map with obstacles from anywhere but the pose it was
/// computed at: around an obstacle the costs depend on where you stand.
///
/// # Errors
/// [`QueryError::Anchored`] naming `what`.
pub fn check_anchor(what: &str, map: &CostMap, pose: GroundPose) -> Result<(), QueryError> {
    let Some(anchor) = map.anchor else { return Ok(()) };
    let moved = (anchor.x - pose.x).abs().max((anchor.y - pose.y).abs());
    let turned = crate::mocap::wrap_angle(anchor.heading - pose.heading).abs();
    if moved <= ANCHOR_TOLERANCE && turned <= ANCHOR_TOLERANCE {
        Ok(())
    } else {
        Err(QueryError::Anchored { what: what.to_owned(), anchor, pose })
    }
}

/// Seconds to reach local point `(x, y)`, like [`CostMap::seconds_at`] but
/// total: a map whose cost vector is shorter than its grid (the fields are
/// public) reads as unreachable instead of panicking.
#[inline]
#[must_use]
pub fn seconds_at_local(map: &CostMap, x: f64, y: f64) -> Option<f64> {
    let (col, row) = map.grid.cell_of(x, y)?;
    let index = row.checked_mul(map.grid.cells_x)?.checked_add(col)?;
    let frames = *map.frames.get(index)?;
    frames.is_finite().then(|| frames / map.fps)
}

/// Why a query's inputs were refused. Checked once per query, so the
/// per-cell loops can trust their inputs.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum QueryError {
    #[error("{what} must be finite, got {value}")]
    NonFinite { what: String, value: f64 },
    #[error("{what} must be at least 0 s, got {value}")]
    Negative { what: String, value: f64 },
    #[error("{what} must be at most {max} s, got {value}")]
    TooLong { what: String, value: f64, max: f64 },
    #[error("map of {what}: grid has {cells:?} cells but {costs} costs")]
    MapShape { what: String, cells: Option<usize>, costs: usize },
    #[error("map of {what}: fps must be positive and finite, got {fps}")]
    BadFps { what: String, fps: f64 },
    #[error("map of {what}: cell size must be positive and finite, got {size} m")]
    BadCellSize { what: String, size: f64 },
    #[error(
        "{what} was computed with obstacles at ({}, {}, {:.4} rad) and holds only there, \
         not at ({}, {}, {:.4} rad)",
        anchor.x, anchor.y, anchor.heading, pose.x, pose.y, pose.heading
    )]
    Anchored { what: String, anchor: GroundPose, pose: GroundPose },
    #[error("{got} maps given for a situation of {expected} actors")]
    Maps { expected: usize, got: usize },
}

/// Refuses a non-finite number.
pub fn check_finite(what: &str, value: f64) -> Result<f64, QueryError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(QueryError::NonFinite { what: what.to_owned(), value })
    }
}

/// Refuses a pose with a non-finite coordinate: a NaN pose would read as
/// "off every grid" and silently change answers.
pub fn check_pose(what: &str, pose: GroundPose) -> Result<GroundPose, QueryError> {
    for (part, value) in [("x", pose.x), ("y", pose.y), ("heading", pose.heading)] {
        if !value.is_finite() {
            return Err(QueryError::NonFinite { what: format!("{what} {part}"), value });
        }
    }
    Ok(pose)
}

/// Refuses a map whose costs do not fill its grid or whose rate or cell
/// size cannot turn frames and meters into seconds and cells.
pub fn check_map(what: &str, map: &CostMap) -> Result<(), QueryError> {
    let cells = map.grid.cells_x.checked_mul(map.grid.cells_y);
    if cells != Some(map.frames.len()) {
        return Err(QueryError::MapShape { what: what.to_owned(), cells, costs: map.frames.len() });
    }
    if !(map.fps.is_finite() && map.fps > 0.0) {
        return Err(QueryError::BadFps { what: what.to_owned(), fps: map.fps });
    }
    let size = map.grid.cell_size_m;
    if !(size.is_finite() && size > 0.0) {
        return Err(QueryError::BadCellSize { what: what.to_owned(), size });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_cost_vector_reads_unreachable() {
        let mut map = CostMap::unreachable(GridSpec::square(3.0, 3), 30.0);
        map.frames.truncate(2);
        assert_eq!(seconds_at_local(&map, 1.0, 1.0), None);
        assert!(matches!(check_map("m", &map), Err(QueryError::MapShape { costs: 2, .. })));
    }

    #[test]
    fn nan_target_is_off_grid() {
        let map = CostMap {
            frames: vec![0.0; 9],
            ..CostMap::unreachable(GridSpec::square(3.0, 3), 30.0)
        };
        assert_eq!(path_cost(&map, GroundPose::default(), (f64::NAN, 0.0)), Ok(None));
        assert_eq!(path_cost(&map, GroundPose::default(), (0.0, 0.0)), Ok(Some(0.0)));
    }

    #[test]
    fn an_anchored_map_reads_only_at_its_anchor() {
        let at = GroundPose::new(2.0, -1.0, 0.5);
        let map = CostMap {
            frames: vec![0.0; 9],
            anchor: Some(at),
            ..CostMap::unreachable(GridSpec::square(3.0, 3), 30.0)
        };
        assert_eq!(path_cost(&map, at, (2.0, -1.0)), Ok(Some(0.0)));
        let turned = GroundPose { heading: 0.5 + std::f64::consts::TAU, ..at };
        assert_eq!(path_cost(&map, turned, (2.0, -1.0)), Ok(Some(0.0)));
        let moved = GroundPose { x: 2.1, ..at };
        assert!(matches!(path_cost(&map, moved, (2.0, -1.0)), Err(QueryError::Anchored { .. })));
        let other = GroundPose { heading: 0.6, ..at };
        assert!(path_cost(&map, other, (2.0, -1.0)).is_err());
    }
}
