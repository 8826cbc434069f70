//! Cells walled off from the start: no walk can ever be in them, though
//! no single wall holds them (a gap between two boxes narrower than the
//! agent, a pocket closed on every side, a cell under two overlapping
//! boxes). A search cannot tell them from cells it has not reached yet,
//! so without this a full map in a world searched to its depth bound
//! and a path cost to such a cell searched everything within it.
//!
//! # The proof
//! A walk's root never comes within the clearance of an obstacle: every
//! step is a segment tested against them ([`LocalEnvironment::blocks`]),
//! an untraced one lies in a disc clear of them, and the start is refused
//! inside one. So the root moves along one continuous path through the
//! free set `F` (points farther than the clearance `c` from every
//! polygon, blocked cell and occupied raster cell) from the start.
//!
//! Split the plane into squares of side `δ`, aligned with the grid's
//! cells. A square is *closed* when an obstacle lies within
//! `c − δ/√2 − ε` of its centre: every point of it is then within `c − ε`
//! of that obstacle (distance is 1-Lipschitz), so no point of `F` is in
//! it. It is *surely open* when none lies within `c + δ/√2`; in between
//! it is closed if its four quarters are, asked the same way, down to
//! [`REFINE`] halvings (else it counts as open, which is always safe). A
//! continuous path goes from square to square through a shared side or
//! corner, so the root stays among open squares that touch each other by
//! a side or a corner. If all the open squares reachable so from the
//! cell's own are found and none holds the start, no frame of any walk
//! lands in that cell.
//!
//! A frame's cell is worked out in floating point, so a root `10⁻¹²` m
//! outside the cell may count as in it. The `ε` of a micrometre covers
//! that: such a root lies next to one of the cell's squares, which it
//! would not be were that square closed, and so is found from it.
//!
//! The search for them is depth-first and bounded: it gives up (proving
//! nothing) once it leaves a window round the cell, meets the start or
//! has made [`MAX_TESTS`] obstacle tests, so an open cell costs a few
//! dozen squares and a pocket its own. Zones
//! are ground, not walls, and are ignored; ignoring anything only makes
//! the free set larger, so the proof stays sound.

use std::f64::consts::SQRT_2;

use super::grid::GridSpec;
use super::obstacles::LocalEnvironment;

/// Squares per cell side at most: a proof looks at no more than
/// `(MAX_SPLIT + 2·MARGIN)²` squares (and their quarters).
const MAX_SPLIT: usize = 32;

/// Squares of margin round the cell that a pocket may fill before the
/// search gives up.
const MARGIN: usize = 32;

/// The squares' side is about this fraction of the clearance.
const SIDE_PER_CLEARANCE: f64 = 0.5;

/// Times a square that is neither surely closed nor surely open is split
/// in quarters to tell: a gap narrower than the agent reads as closed
/// unless it is within `δ/2^REFINE·√2` of the agent's width.
const REFINE: u32 = 3;

/// Most obstacle tests one proof makes before it gives up: a window
/// crowded with walls (a dense ROS map) costs at most this, some
/// milliseconds.
const MAX_TESTS: u32 = 1 << 12;

/// Meters kept off the clearance, for the rounding of placed frames.
const ROUNDING_M: f64 = 1e-6;

/// Whether no walk's root can ever be in cell `i` of `grid`, for an agent
/// starting at the local origin of `env` (see the module docs). False
/// says nothing.
pub(crate) fn walled_off(env: &LocalEnvironment, grid: &GridSpec, i: usize) -> bool {
    let c = env.clearance();
    // A clearance is checked finite when the environment is made.
    if c <= 0.0 || i >= grid.len() {
        return false;
    }
    let side = grid.cell_size_m;
    let split = ((side / (c * SIDE_PER_CLEARANCE)).ceil()).clamp(1.0, MAX_SPLIT as f64) as usize;
    let (col, row) = (i % grid.cells_x, i / grid.cells_x);
    // Window squares `(a, b)`, the cell's own being `MARGIN..MARGIN + split`
    // each way. In grid units (cell `(col, row)` spans `[col, col + 1]`),
    // square `a` spans `col + (a − MARGIN)/split` on.
    let width = split + 2 * MARGIN;
    let units =
        |a: usize, cell: usize| cell as f64 + (a as f64 - MARGIN as f64 + 0.5) / split as f64;
    let centre = |a: usize, b: usize| {
        let to_m = |u: f64, origin: usize| (u - origin as f64 - 0.5) * side;
        [to_m(units(a, col), grid.origin[0]), to_m(units(b, row), grid.origin[1])]
    };
    let half = side / split as f64 / 2.0;
    // The start, at the local origin, in window squares: both sides of an
    // edge it lies on (outside the window, it matches none).
    let start = |cell: usize, origin: usize| {
        let s = (origin as f64 - cell as f64 + 0.5) * split as f64 + MARGIN as f64;
        (s - 1e-9).floor() as i64..=(s + 1e-9).floor() as i64
    };
    let (start_a, start_b) = (start(col, grid.origin[0]), start(row, grid.origin[1]));
    let holds_start =
        |a: usize, b: usize| start_a.contains(&(a as i64)) && start_b.contains(&(b as i64));

    const UNSEEN: u8 = 0;
    const OPEN: u8 = 1;
    const CLOSED: u8 = 2;
    let mut seen = vec![UNSEEN; width * width];
    // The cell's own squares.
    let own = MARGIN..MARGIN + split;
    let mut stack: Vec<(usize, usize)> =
        own.clone().flat_map(|b| own.clone().map(move |a| (a, b))).collect();
    let mut tests = MAX_TESTS;
    while let Some((a, b)) = stack.pop() {
        let at = b * width + a;
        if seen[at] != UNSEEN {
            continue;
        }
        if closed(env, centre(a, b), half, REFINE, &mut tests) {
            seen[at] = CLOSED;
            continue;
        }
        if tests == 0 {
            return false;
        }
        if holds_start(a, b) || a == 0 || b == 0 || a == width - 1 || b == width - 1 {
            return false;
        }
        seen[at] = OPEN;
        for (da, db) in [(1, 0), (0, 1), (-1, 0), (0, -1), (1, 1), (-1, 1), (1, -1), (-1, -1)] {
            let (na, nb) = (a.wrapping_add_signed(da), b.wrapping_add_signed(db));
            if seen[nb * width + na] == UNSEEN {
                stack.push((na, nb));
            }
        }
    }
    true
}

/// Whether every point of the square of half-side `half` round `p` lies
/// within the clearance `c` of an obstacle. True if one lies within
/// `c − half·√2` of `p`; false if none lies within `c + half·√2` (the
/// square is surely open); in between, whether all four quarters are,
/// down to `depth` more halvings (false past them). Each obstacle test
/// is paid from `tests`; with none left, false.
fn closed(env: &LocalEnvironment, p: [f64; 2], half: f64, depth: u32, tests: &mut u32) -> bool {
    let (c, spread) = (env.clearance(), half * SQRT_2);
    let mut near = |r: f64| {
        *tests = tests.saturating_sub(1);
        *tests > 0 && env.near_wall(p, r)
    };
    let reach = c - spread - ROUNDING_M;
    if reach > 0.0 && near(reach) {
        return true;
    }
    if depth == 0 || !near(c + spread) {
        return false;
    }
    let q = half / 2.0;
    let quarters = [[-q, -q], [q, -q], [-q, q], [q, q]];
    quarters.iter().all(|d| closed(env, [p[0] + d[0], p[1] + d[1]], q, depth - 1, tests))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::costmap::limits::MapLimits;
    use crate::costmap::obstacles::tests::no_graph;
    use crate::costmap::obstacles::{Environment, Obstacle, Polygon};
    use crate::costmap::raster::Occupancy;
    use crate::graph::GroundPose;

    fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Obstacle {
        Obstacle::Polygon(Polygon { vertices: vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]] })
    }

    /// A square room of 3 m inside, walls 0.3 m thick, from x = 4 m, with
    /// a doorway `door` meters wide in its near wall (none if 0).
    fn room(door: f64) -> Vec<Obstacle> {
        let (x0, x1, y0, y1, t) = (4.0, 7.3, -1.65, 1.65, 0.3);
        let mut walls =
            vec![rect(x0, y1 - t, x1, y1), rect(x0, y0, x1, y0 + t), rect(x1 - t, y0, x1, y1)];
        if door > 0.0 {
            walls.push(rect(x0, y0, x0 + t, -door / 2.0));
            walls.push(rect(x0, door / 2.0, x0 + t, y1));
        } else {
            walls.push(rect(x0, y0, x0 + t, y1));
        }
        walls
    }

    fn seen(obstacles: Vec<Obstacle>, grid: &GridSpec) -> LocalEnvironment {
        let env = Environment { obstacles, ..Environment::default() };
        LocalEnvironment::new(&env, 0.25, grid, &no_graph(), &MapLimits::default())
            .expect("a valid world")
    }

    /// Cell of local `(x, y)`.
    fn at(grid: &GridSpec, x: f64, y: f64) -> usize {
        let (c, r) = grid.cell_of(x, y).expect("on the grid");
        grid.index(c, r)
    }

    #[test]
    fn a_room_is_walled_off_unless_its_door_lets_the_agent_through() {
        let grid = GridSpec::square(16.0, 16);
        let (inside, beside, start) =
            (at(&grid, 5.6, 0.0), at(&grid, 2.5, 3.5), at(&grid, 0.0, 0.0));
        // No door, and a door narrower than the agent (0.5 m): closed.
        for door in [0.0, 0.3, 0.45] {
            let env = seen(room(door), &grid);
            assert!(walled_off(&env, &grid, inside), "door {door} m: the room");
            assert!(!walled_off(&env, &grid, beside), "door {door} m: outside");
            assert!(!walled_off(&env, &grid, start), "door {door} m: the start");
        }
        let env = seen(room(0.7), &grid);
        assert!(!walled_off(&env, &grid, inside), "a door 0.7 m wide is open");
    }

    #[test]
    fn a_room_drawn_in_a_ros_map_is_walled_off_too() {
        // The closed room's walls as 0.1 m raster cells, the raster turned.
        let grid = GridSpec::square(16.0, 16);
        let walls: Vec<[f64; 4]> = room(0.0)
            .iter()
            .map(|o| match o {
                Obstacle::Polygon(p) => {
                    let (lo, hi) = (p.vertices[0], p.vertices[2]);
                    [lo[0], lo[1], hi[0], hi[1]]
                }
                _ => unreachable!("the room is polygons"),
            })
            .collect();
        let (side, resolution, corner) = (60u32, 0.1, GroundPose::new(3.0, -3.0, 0.02));
        let mut bits = vec![0u8; (side * side).div_ceil(8) as usize];
        for j in 0..side {
            for i in 0..side {
                let (u, v) = ((f64::from(i) + 0.5) * resolution, (f64::from(j) + 0.5) * resolution);
                let c = corner.compose(GroundPose::new(u, v, 0.0));
                let hit =
                    |w: &[f64; 4]| (w[0]..=w[2]).contains(&c.x) && (w[1]..=w[3]).contains(&c.y);
                if walls.iter().any(hit) {
                    let k = (j * side + i) as usize;
                    bits[k / 8] |= 1 << (k % 8);
                }
            }
        }
        let origin = [corner.x, corner.y];
        let raster =
            Occupancy::new(side, side, resolution, origin, corner.heading, bits).expect("a raster");
        let env = seen(vec![Obstacle::Raster(raster)], &grid);
        assert!(walled_off(&env, &grid, at(&grid, 5.6, 0.0)), "the room");
        assert!(!walled_off(&env, &grid, at(&grid, 2.5, 3.5)), "outside");
    }

    #[test]
    fn a_cell_under_two_overlapping_boxes_is_walled_off_though_neither_holds_it() {
        let grid = GridSpec::square(16.0, 16);
        // Cell (11, 8) spans x 2.5..3.5, y -0.5..0.5; each box covers part.
        let env = seen(vec![rect(2.0, -1.0, 3.1, 1.0), rect(2.9, -1.0, 4.0, 1.0)], &grid);
        let cell = at(&grid, 3.0, 0.0);
        assert!(!env.walls_hold([2.5, -0.5], [3.5, 0.5], Some(cell)), "one box holds it");
        assert!(walled_off(&env, &grid, cell));
        // A cell only half under them is open.
        assert!(!walled_off(&env, &grid, at(&grid, 4.0, 0.0)));
    }
}
