//! Never through walls (issue 20, item 3): a cost map with obstacles never
//! reaches a cell sooner than the shortest way around the obstacles at the
//! behavior's top speed allows, held against the independent geodesic
//! oracle of [`crate::support::geodesic`] on random worlds, a corridor, a
//! U-shaped trap, doorways (one narrower than the body, which only a point
//! passes) and a sealed room, for the exact search, Monte
//! Carlo walks and the grassfire baseline, on the bundled CMU soldier and
//! on a synthetic turner.
//!
//! # The bound, and why it is rigorous
//! A cell's cost is the frame `t` at which some walk's root sample first
//! lands in it (plus a non-negative `α` term, 0 here). The walk starts at
//! the start pose and moves by one root step per frame, each no longer
//! than `s`, the longest step between consecutive path samples of any
//! edge the map may play (the planning graph's edges; an edge's path
//! starts at its origin, so edges join without a hop). The service tests
//! every step's segment against every obstacle and stops the walk at the
//! frame before a step that touches one, so the polyline through the root
//! samples never enters an obstacle. It leaves the start's cell and meets
//! the cell's boundary at a point outside every obstacle before it lands
//! inside, so `t · s ≥ g`, `g` the oracle's shortest free distance from the
//! start to the cell's boundary. In seconds: `cost ≥ g / v` with
//! `v = s · fps`, the top speed frame by frame (the map's own
//! `top_speed_mps` must be at least that, and is checked to be).
//! Grassfire moves from cell centre to cell centre through cells no
//! obstacle touches, at the behavior's nominal speed, so it obeys the same
//! bound at that (lower) speed.
//!
//! Tolerance: the oracle leans toward shorter paths by 1 nm per predicate
//! ([`SLACK_M`](crate::support::geodesic::SLACK_M)); the service places
//! samples through a few hundred pose compositions. Both are rounding, far
//! below a micrometre, so the bound is checked as `cost ≥ (g − 1 µm) / v −
//! 1 ns`, against frame steps of centimetres.

use std::f64::consts::{PI, SQRT_2};
use std::sync::OnceLock;
use std::time::Instant;

use motioncost::Control;
use motioncost::costmap::{
    Algorithm, CostMap, Environment, ExactParams, GridSpec, MapLimits, MapOutcome, MapRequest,
    MonteCarloParams, Obstacle, Polygon, UnrollParams, compute_map, planning_graph,
};
use motioncost::graph::build::{BuildParams, build, prepare};
use motioncost::graph::{GroundPose, MotionGraph};
use motioncost::mocap::LengthUnit;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::support::geodesic::{Geodesic, Point, Walls};
use crate::support::{load_clip, sample_clips};

/// Slack of the bound: meters of path, then seconds (see the module docs).
const PATH_SLACK_M: f64 = 1e-6;
const TIME_SLACK_S: f64 = 1e-9;

/// The bundled soldier: every `samples/cmu-16` clip labelled by its
/// sidecar (walk and run), as the server's sample class is built.
fn soldier() -> &'static MotionGraph {
    static G: OnceLock<MotionGraph> = OnceLock::new();
    G.get_or_init(|| {
        let clips: Vec<_> = sample_clips("cmu-16", None)
            .iter()
            .map(|p| (load_clip(p, LengthUnit::Auto).expect("sample clip"), Vec::new()))
            .collect();
        let params = BuildParams { class: "soldier".into(), ..BuildParams::default() };
        let valid = params.validate().expect("valid build params");
        let (prepared, behaviors) = prepare(&clips, &valid).expect("clips prepare");
        let graph = build(&prepared, behaviors, &valid, &Control::new()).expect("builds").0;
        assert_eq!(graph.behaviors, ["run", "walk"]);
        graph
    })
}

/// A world: the agent's start pose and obstacle polygons, world meters.
#[derive(Debug, Clone)]
struct World {
    start: GroundPose,
    polygons: Vec<Vec<Point>>,
    /// Blocked cells of the request's grid, `[col, row]`.
    cells: Vec<[usize; 2]>,
}

impl World {
    fn new(start: GroundPose, polygons: Vec<Vec<Point>>) -> Self {
        Self { start, polygons, cells: Vec::new() }
    }

    /// A world laid out in the agent's local frame (+x ahead, +y left),
    /// moved to world coordinates at `start`.
    fn local(start: GroundPose, polygons: &[Vec<Point>]) -> Self {
        let moved = polygons.iter().map(|p| p.iter().map(|&q| to_world(start, q)).collect());
        Self::new(start, moved.collect())
    }

    fn environment(&self) -> Environment {
        let mut obstacles: Vec<Obstacle> = (self.polygons.iter())
            .map(|p| Obstacle::Polygon(Polygon { vertices: p.clone() }))
            .collect();
        if !self.cells.is_empty() {
            obstacles.push(Obstacle::Cells(self.cells.clone()));
        }
        Environment { start: self.start, obstacles, zones: Vec::new() }
    }

    /// The oracle for this world on `grid`. Blocked cells become one
    /// rectangle per run of consecutive rows in a column: the oracle lets a
    /// path slip between obstacles that only touch, so squares side by side
    /// would leave slits (runs side by side still do, which only lowers it).
    fn oracle(&self, grid: &GridSpec) -> Geodesic {
        let mut shapes = self.polygons.clone();
        let mut cells = self.cells.clone();
        cells.sort_unstable();
        cells.dedup();
        let mut i = 0;
        while i < cells.len() {
            let [col, first] = cells[i];
            let mut last = first;
            while i + 1 < cells.len() && cells[i + 1] == [col, last + 1] {
                i += 1;
                last += 1;
            }
            let lo = cell_square(grid, self.start, col, first);
            let hi = cell_square(grid, self.start, col, last);
            shapes.push(vec![lo[0], lo[1], hi[2], hi[3]]);
            i += 1;
        }
        Geodesic::from([self.start.x, self.start.y], Walls::new(shapes))
    }
}

/// A local point (meters ahead, meters to the left) in world coordinates
/// for an agent at `start`: the convention written out here on its own,
/// not the service's transform.
fn to_world(start: GroundPose, q: Point) -> Point {
    let (s, c) = start.heading.sin_cos();
    [start.x + c * q[0] - s * q[1], start.y + s * q[0] + c * q[1]]
}

/// A grid cell's square in world coordinates, corners in order: cell
/// `(col, row)` spans `(col − origin ± ½)·h` ahead and `(row − origin ±
/// ½)·h` to the left of the agent.
fn cell_square(grid: &GridSpec, start: GroundPose, col: usize, row: usize) -> [Point; 4] {
    let h = grid.cell_size_m;
    let x = (col as f64 - grid.origin[0] as f64) * h;
    let y = (row as f64 - grid.origin[1] as f64) * h;
    let half = h / 2.0;
    [[-half, -half], [half, -half], [half, half], [-half, half]]
        .map(|[dx, dy]| to_world(start, [x + dx, y + dy]))
}

/// The longest root step between consecutive frames of any edge a map of
/// `behavior` may play (its planning graph), over the frame time: the
/// top speed the bound needs.
fn frame_top_speed(graph: &MotionGraph, behavior: &str, env: &Environment) -> f64 {
    let b = graph.behavior_index(behavior).expect("behavior");
    let planning = planning_graph(graph, b, Some(env));
    let mut step = 0.0f64;
    for e in &planning.edges {
        let first = e.path[0];
        assert!(first.x == 0.0 && first.y == 0.0, "an edge's path starts at its origin");
        for w in e.path.windows(2) {
            step = step.max((w[1].x - w[0].x).hypot(w[1].y - w[0].y));
        }
    }
    step * graph.fps
}

fn map_of(
    graph: &MotionGraph,
    behavior: &str,
    grid: GridSpec,
    env: &Environment,
    algorithm: Algorithm,
    params: UnrollParams,
) -> MapOutcome {
    let request = MapRequest {
        behavior: behavior.into(),
        grid,
        params,
        algorithm,
        environment: Some(env.clone()),
        motion: None,
    };
    let valid = request.validate(graph, graph.digest(), &MapLimits::default()).expect("valid");
    compute_map(graph, &valid, &Control::new()).expect("map")
}

/// The default parameters: a body of the default clearance.
fn body() -> UnrollParams {
    UnrollParams::default()
}

fn exact() -> Algorithm {
    Algorithm::Exact(ExactParams::default())
}

fn walks(seed: u64, n: u64) -> Algorithm {
    Algorithm::MonteCarlo(MonteCarloParams {
        seed,
        patience: None,
        max_walks: Some(n),
        time_limit: None,
    })
}

/// What one map showed against the oracle.
#[derive(Debug, Default, Clone, Copy)]
struct Checked {
    /// Cells reached, the start's own excepted.
    reached: usize,
    /// Reached cells whose shortest free way is at least 10% (and 0.25 m)
    /// longer than the straight line: the walls mattered there.
    detoured: usize,
    /// Cells the oracle proves walled off (all must be unreachable).
    walled_off: usize,
    /// Least `cost / bound` over reached cells with a positive bound.
    tightest: f64,
}

/// Asserts that every reached cell of `map` costs at least the oracle's
/// bound at `speed` m/s, and that cells the oracle walls off are
/// unreachable.
fn assert_never_through_walls(what: &str, map: &CostMap, oracle: &Geodesic, speed: f64) -> Checked {
    let grid = map.grid;
    let anchor = map.anchor.expect("a map with obstacles is anchored");
    let start = [anchor.x, anchor.y];
    let mut out = Checked { tightest: f64::INFINITY, ..Checked::default() };
    for row in 0..grid.cells_y {
        for col in 0..grid.cells_x {
            if [col, row] == grid.origin {
                assert_eq!(map.seconds(col, row), Some(0.0), "{what}: the start's cell");
                continue;
            }
            let square = cell_square(&grid, anchor, col, row);
            let geodesic = oracle.to_convex(&square);
            let Some(seconds) = map.seconds(col, row) else {
                out.walled_off += usize::from(geodesic.is_infinite());
                continue;
            };
            assert!(
                geodesic.is_finite(),
                "{what}: cell ({col}, {row}) reached in {seconds} s, but no free path leads there"
            );
            let bound = (geodesic - PATH_SLACK_M) / speed - TIME_SLACK_S;
            assert!(
                seconds >= bound,
                "{what}: cell ({col}, {row}) reached in {seconds} s, faster than its shortest free \
                 way ({geodesic} m at {speed} m/s = {bound} s) allows"
            );
            assert!(seconds > 0.0, "{what}: cell ({col}, {row}) reached at 0 s");
            out.reached += 1;
            let straight = Walls::default();
            let line = Geodesic::from(start, straight).to_convex(&square);
            out.detoured += usize::from(geodesic > (1.1 * line).max(line + 0.25));
            if bound > 0.0 {
                out.tightest = out.tightest.min(seconds / bound);
            }
        }
    }
    out
}

/// Every algorithm's map of `behavior` in `world` on `grid`, each held to
/// the bound; the exact map's check is returned first, with the maps.
fn check_world(
    what: &str,
    graph: &MotionGraph,
    behavior: &str,
    world: &World,
    grid: GridSpec,
    params: UnrollParams,
) -> Vec<(Checked, MapOutcome)> {
    let env = world.environment();
    let oracle = world.oracle(&grid);
    let top = frame_top_speed(graph, behavior, &env);
    let mut out = Vec::new();
    for (name, algorithm) in
        [("exact", exact()), ("walks", walks(7, 3_000)), ("grassfire", Algorithm::Grassfire)]
    {
        let began = Instant::now();
        let outcome = map_of(graph, behavior, grid, &env, algorithm, params);
        eprintln!("{what}, {behavior}, {name}: {:?}", began.elapsed());
        assert!(
            outcome.top_speed_mps >= top * (1.0 - 1e-12),
            "{what}: the map's top speed {} is below its frames' {top}",
            outcome.top_speed_mps
        );
        let speed = if name == "grassfire" { outcome.nominal_speed_mps } else { top };
        let label = format!("{what}, {behavior}, {name}");
        let checked = assert_never_through_walls(&label, &outcome.map, &oracle, speed);
        out.push((checked, outcome));
    }
    out
}

// ---------------------------------------------------------------------
// The oracle itself, on cases with known answers and against a fine grid.

fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<Point> {
    vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]]
}

/// A U open toward −x: arms along x from `x0` to `x1` (outer half-width
/// `w`, walls `t` thick), closed at `x1`. Its cavity holds `(x0..x1 − t,
/// −(w − t)..w − t)`.
fn u_shape(x0: f64, x1: f64, w: f64, t: f64) -> Vec<Point> {
    let (xi, wi) = (x1 - t, w - t);
    vec![[x0, w], [x0, wi], [xi, wi], [xi, -wi], [x0, -wi], [x0, -w], [x1, -w], [x1, w]]
}

#[test]
fn oracle_answers_hand_cases_exactly() {
    let open = Geodesic::from([0.0, 0.0], Walls::default());
    assert_close!(open.to_point([3.0, 4.0]), 5.0, 1e-12);
    let cell = [[2.0, -0.5], [3.0, -0.5], [3.0, 0.5], [2.0, 0.5]];
    assert_close!(open.to_convex(&cell), 2.0, 1e-12);
    assert_eq!(open.to_convex(&[[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]), 0.0);

    // One square in the way: around a corner pair, 1 + 2√2.
    let block = Geodesic::from([0.0, 0.0], Walls::new(vec![rect(1.0, -1.0, 2.0, 1.0)]));
    assert_close!(block.to_point([3.0, 0.0]), 1.0 + 2.0 * SQRT_2, 1e-12);
    // Sliding along its face is not entering it.
    assert_close!(block.to_point([1.5, 1.0]), SQRT_2 + 0.5, 1e-12);
    // A cell the square half covers is reached at its free part.
    // A cell the square half covers is reached at its free part: its
    // corner (1.5, 0.5) is inside, so round the square's corner (1, 1).
    let half = [[1.5, 0.5], [2.5, 0.5], [2.5, 1.5], [1.5, 1.5]];
    assert_close!(block.to_convex(&half), SQRT_2 + 0.5, 1e-12);

    // A U trap: inside, facing its closed end at x = 2.5..3; out by the
    // lip at (−1, 1.5), along the outside of the arm, round to behind.
    let trap = Geodesic::from([0.0, 0.0], Walls::new(vec![u_shape(-1.0, 3.0, 2.0, 0.5)]));
    let around = 3.25f64.sqrt() + 0.5 + 4.0;
    assert_close!(trap.to_point([4.0, 0.0]), around + 5f64.sqrt(), 1e-12);
    let behind = [[3.5, -0.5], [4.5, -0.5], [4.5, 0.5], [3.5, 0.5]];
    assert_close!(trap.to_convex(&behind), around + 2.5f64.sqrt(), 1e-12);
    // The cell the closed end covers: its free face inside the U is 1.5 m
    // ahead, its outside face is the far way round.
    let wall = [[2.5, -0.25], [3.0, -0.25], [3.0, 0.25], [2.5, 0.25]];
    assert_close!(trap.to_convex(&wall), 2.5, 1e-12);
    // A cell wholly inside a wall has no free point.
    let buried = [[2.6, 1.6], [2.9, 1.6], [2.9, 1.9], [2.6, 1.9]];
    assert!(trap.to_convex(&buried).is_infinite());

    // A sealed room of four overlapping walls: nothing outside is reached,
    // everything inside is a straight line.
    let room = Walls::new(vec![
        rect(-2.0, -2.0, 2.0, -1.8),
        rect(1.8, -2.0, 2.0, 2.0),
        rect(-2.0, 1.8, 2.0, 2.0),
        rect(-2.0, -2.0, -1.8, 2.0),
    ]);
    let sealed = Geodesic::from([0.0, 0.0], room);
    assert!(sealed.to_point([3.0, 0.0]).is_infinite());
    assert!(sealed.to_convex(&[[2.5, 0.0], [3.0, 0.0], [3.0, 0.5], [2.5, 0.5]]).is_infinite());
    assert_close!(sealed.to_point([1.0, 1.0]), SQRT_2, 1e-12);
    // The walls' own faces are free: a cell in the wall whose near side is
    // the room's inner face is reached there.
    let face = [[1.8, -0.1], [2.0, -0.1], [2.0, 0.1], [1.8, 0.1]];
    assert_close!(sealed.to_convex(&face), 1.8, 1e-12);
}

/// Shortest 8-connected path lengths on a lattice of spacing `h` over
/// `[lo, hi]²`, using only nodes farther than `h` from every obstacle (so
/// every step stays clear of them): each is the length of a real free
/// path, at least the geodesic and within the lattice's 8% and a few `h`
/// of it where passages are wide.
struct FineGrid {
    lo: f64,
    h: f64,
    n: usize,
    dist: Vec<f64>,
}

impl FineGrid {
    fn new(walls: &Walls, start: Point, lo: f64, hi: f64, h: f64) -> Self {
        let n = ((hi - lo) / h).round() as usize + 1;
        let at = |i: usize, j: usize| [lo + i as f64 * h, lo + j as f64 * h];
        let clear = |p: Point| walls.clearance(p) > h;
        let free: Vec<bool> = (0..n * n).map(|k| clear(at(k % n, k / n))).collect();
        let mut dist = vec![f64::INFINITY; n * n];
        let s =
            (((start[1] - lo) / h).round() as usize) * n + ((start[0] - lo) / h).round() as usize;
        assert!(free[s], "the start is clear of the walls");
        dist[s] = 0.0;
        let mut heap = std::collections::BinaryHeap::new();
        heap.push((std::cmp::Reverse(0u64), s));
        while let Some((std::cmp::Reverse(bits), k)) = heap.pop() {
            let d = f64::from_bits(bits);
            if d > dist[k] {
                continue;
            }
            let (i, j) = ((k % n) as isize, (k / n) as isize);
            for (di, dj) in [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)] {
                let (a, b) = (i + di, j + dj);
                if a < 0 || b < 0 || a >= n as isize || b >= n as isize {
                    continue;
                }
                let m = b as usize * n + a as usize;
                let next = d + if di != 0 && dj != 0 { SQRT_2 * h } else { h };
                if free[m] && next < dist[m] {
                    dist[m] = next;
                    heap.push((std::cmp::Reverse(next.to_bits()), m));
                }
            }
        }
        Self { lo, h, n, dist }
    }

    fn at(&self, p: Point) -> f64 {
        let i = ((p[0] - self.lo) / self.h).round() as usize;
        let j = ((p[1] - self.lo) / self.h).round() as usize;
        self.dist[j * self.n + i]
    }
}

/// A random world's obstacles around the origin, clear of it: axis-aligned
/// and rotated rectangles and triangles, 0.2 to 3 m across.
fn random_shapes(rng: &mut ChaCha8Rng, count: usize, reach: f64) -> Vec<Vec<Point>> {
    let mut shapes = Vec::new();
    while shapes.len() < count {
        let centre = [rng.random_range(-reach..reach), rng.random_range(-reach..reach)];
        let (a, b) = (rng.random_range(0.1..1.5), rng.random_range(0.1..1.5));
        let local: Vec<Point> = match rng.random_range(0..3) {
            0 => rect(-a, -b, a, b),
            1 => {
                let turn = rng.random_range(-PI..PI);
                let (s, c) = turn.sin_cos();
                rect(-a, -b, a, b).iter().map(|&[x, y]| [c * x - s * y, s * x + c * y]).collect()
            }
            _ => (0..3)
                .map(|k| {
                    let angle = f64::from(k) * 2.0 * PI / 3.0 + rng.random_range(-0.6..0.6);
                    let r = rng.random_range(0.3..1.5);
                    [r * angle.cos(), r * angle.sin()]
                })
                .collect(),
        };
        let shape: Vec<Point> =
            local.iter().map(|&[x, y]| [x + centre[0], y + centre[1]]).collect();
        if Walls::new(vec![shape.clone()]).clearance([0.0, 0.0]) > 0.4 {
            shapes.push(shape);
        }
    }
    shapes
}

#[test]
fn oracle_never_exceeds_a_fine_grid_path_and_nearly_meets_it() {
    let mut rng = ChaCha8Rng::seed_from_u64(20);
    let h = 0.02;
    let (mut compared, mut close) = (0, 0);
    for _ in 0..4 {
        let walls = Walls::new(random_shapes(&mut rng, 6, 3.5));
        let oracle = Geodesic::from([0.0, 0.0], walls.clone());
        let grid = FineGrid::new(&walls, [0.0, 0.0], -5.0, 5.0, h);
        for _ in 0..200 {
            let p = [rng.random_range(-4.5..4.5), rng.random_range(-4.5..4.5)];
            let p = [(p[0] / h).round() * h, (p[1] / h).round() * h];
            let (exact, lattice) = (oracle.to_point(p), grid.at(p));
            if lattice.is_finite() {
                // The lattice's path is a real free path: never shorter.
                assert!(exact <= lattice + 1e-9, "{p:?}: oracle {exact} > lattice path {lattice}");
                compared += 1;
                close += usize::from(lattice <= 1.0824 * exact + 10.0 * h);
            }
            // A cell around the point: the lattice's best node in it is a
            // free path to it too.
            let cell = [
                [p[0] - 0.25, p[1] - 0.25],
                [p[0] + 0.25, p[1] - 0.25],
                [p[0] + 0.25, p[1] + 0.25],
                [p[0] - 0.25, p[1] + 0.25],
            ];
            let to_cell = oracle.to_convex(&cell);
            let mut best = f64::INFINITY;
            for di in -12..=12 {
                for dj in -12..=12 {
                    best = best.min(grid.at([p[0] + f64::from(di) * h, p[1] + f64::from(dj) * h]));
                }
            }
            assert!(to_cell <= best + 1e-9, "{p:?}: oracle to its cell {to_cell} > lattice {best}");
            assert!(to_cell <= exact + 1e-9, "{p:?}: a cell is no farther than its centre");
        }
    }
    assert!(compared > 600, "only {compared} points reachable on the lattice");
    assert!(
        close * 10 >= compared * 9,
        "oracle well below the lattice at {} of {compared} points",
        compared - close
    );
}

// ---------------------------------------------------------------------
// The service's maps against the oracle.

/// A start pose anywhere in a 40 m square, facing any way.
fn random_start(rng: &mut ChaCha8Rng) -> GroundPose {
    GroundPose::new(
        rng.random_range(-20.0..20.0),
        rng.random_range(-20.0..20.0),
        rng.random_range(-PI..PI),
    )
}

/// `worlds` random worlds of 3 to 6 obstacles for `behavior`, each map
/// held to the bound; returns the totals over all maps.
fn random_worlds(
    graph: &MotionGraph,
    behavior: &str,
    grid: GridSpec,
    worlds: usize,
    seed: u64,
) -> Checked {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let reach = grid.cell_size_m * grid.cells_x as f64 / 2.0;
    let mut total = Checked { tightest: f64::INFINITY, ..Checked::default() };
    for w in 0..worlds {
        let start = random_start(&mut rng);
        let count = rng.random_range(4..=8);
        let world = World::local(start, &random_shapes(&mut rng, count, reach));
        let began = Instant::now();
        for (c, _) in check_world(&format!("world {w}"), graph, behavior, &world, grid, body()) {
            total.reached += c.reached;
            total.detoured += c.detoured;
            total.walled_off += c.walled_off;
            total.tightest = total.tightest.min(c.tightest);
        }
        eprintln!("{behavior} world {w}: {count} obstacles, {:?}", began.elapsed());
    }
    total
}

#[test]
fn random_worlds_never_beat_the_geodesic_on_the_cmu_soldier() {
    let graph = soldier();
    let grid = GridSpec::square(8.0, 16);
    for (behavior, seed) in [("walk", 1), ("run", 2)] {
        let total = random_worlds(graph, behavior, grid, 4, seed);
        eprintln!("{behavior}: {total:?}");
        // Not vacuous: many cells reached, many of them behind obstacles.
        assert!(total.reached > 4 * 3 * 120, "{behavior}: {total:?}");
        assert!(total.detoured > 15, "{behavior}: {total:?}");
    }
}

#[test]
fn random_worlds_never_beat_the_geodesic_on_a_synthetic_turner() {
    let graph = crate::costmap::turner();
    let total = random_worlds(&graph, "walk", GridSpec::square(10.0, 20), 8, 3);
    eprintln!("turner: {total:?}");
    assert!(total.reached > 8 * 3 * 300, "{total:?}");
    assert!(total.detoured > 100, "{total:?}");
}

/// Cells of `grid` whose square lies wholly in the local region `x0..x1`
/// ahead, `y0..y1` to the left.
fn cells_within(grid: &GridSpec, x: [f64; 2], y: [f64; 2]) -> Vec<(usize, usize)> {
    let h = grid.cell_size_m;
    let mut out = Vec::new();
    for row in 0..grid.cells_y {
        for col in 0..grid.cells_x {
            let cx = (col as f64 - grid.origin[0] as f64) * h;
            let cy = (row as f64 - grid.origin[1] as f64) * h;
            if cx - h / 2.0 >= x[0]
                && cx + h / 2.0 <= x[1]
                && cy - h / 2.0 >= y[0]
                && cy + h / 2.0 <= y[1]
            {
                out.push((col, row));
            }
        }
    }
    out
}

#[test]
fn a_u_trap_makes_the_cells_behind_its_closed_end_wait_for_the_way_round() {
    let grid = GridSpec::square(8.0, 16);
    // Inside a U open behind the agent, facing its closed end 1.5 m ahead:
    // cavity x −3..1.5, y −2..2 (room to turn round); the end wall x
    // 1.5..1.8.
    let start = GroundPose::new(3.0, -7.0, 0.7);
    let world = World::local(start, &[u_shape(-3.0, 1.8, 2.3, 0.3)]);
    let open = World::new(start, Vec::new());
    let behind = cells_within(&grid, [2.0, 3.5], [-0.75, 0.75]);
    assert!(behind.len() >= 4, "{behind:?}");
    let oracle = world.oracle(&grid);
    for &(col, row) in &behind {
        let square = cell_square(&grid, start, col, row);
        let line = Geodesic::from([start.x, start.y], Walls::default()).to_convex(&square);
        assert!(oracle.to_convex(&square) > line + 4.0, "the way round is long");
    }
    let turner = crate::costmap::turner();
    // The soldier's walk and run cannot come round at the default depth
    // (the walk can at 420 frames, but that search takes 8 s): their cells
    // behind stay unreachable, later still. The turner comes round.
    let cases = [
        (soldier(), "walk", None, false),
        (soldier(), "run", None, false),
        (&turner, "walk", Some(420), true),
    ];
    for (graph, behavior, depth, comes_round) in cases {
        let deep = UnrollParams { max_depth_frames: depth, ..body() };
        let maps = check_world("U trap", graph, behavior, &world, grid, deep);
        // Open ground at the default depth reaches them straight ahead.
        let free = map_of(graph, behavior, grid, &open.environment(), exact(), body()).map;
        let trapped = &maps[0].1.map;
        let mut reached = 0;
        for &(col, row) in &behind {
            let straight = free.seconds(col, row).expect("open ground reaches it");
            let around = trapped.seconds(col, row).unwrap_or(f64::INFINITY);
            // Leaving by the open side and coming round takes seconds more.
            assert!(
                around > straight + 2.0,
                "{behavior} ({col}, {row}): {around} s vs {straight} s"
            );
            reached += usize::from(around.is_finite());
        }
        let class = &graph.class;
        let n = behind.len();
        eprintln!("U trap {class} {behavior}: {reached} of {n} behind reached, {:?}", maps[0].0);
        if comes_round {
            assert!(reached > 0, "{class} {behavior}: nothing behind the U in {depth:?} frames");
        }
    }
}

#[test]
fn a_corridor_reaches_the_cells_beside_it_only_by_its_ends() {
    let graph = soldier();
    let grid = GridSpec::square(8.0, 16);
    // Walls 0.2 m thick 0.6 m either side, from 1 m behind to 3 m ahead.
    let start = GroundPose::new(-4.0, 2.0, -2.0);
    let walls = [rect(-1.0, 0.6, 3.0, 0.8), rect(-1.0, -0.8, 3.0, -0.6)];
    let world = World::local(start, &walls);
    for behavior in ["walk", "run"] {
        let maps = check_world("corridor", graph, behavior, &world, grid, body());
        let (exact_check, _) = maps[0];
        eprintln!("corridor {behavior}: {exact_check:?}");
        assert!(exact_check.detoured > 10, "{behavior}: {exact_check:?}");
    }
}

/// A wall 0.2 m thick across the agent's way 2 m ahead, 80 m long (no way
/// round within a map's depth), with a door `width` wide 1.5 m to the
/// left of the agent's line (none if 0).
fn doorway(start: GroundPose, width: f64) -> World {
    let mut walls = vec![rect(2.0, 1.5 + width / 2.0, 2.2, 40.0)];
    if width > 0.0 {
        walls.push(rect(2.0, -40.0, 2.2, 1.5 - width / 2.0));
    } else {
        walls[0] = rect(2.0, -40.0, 2.2, 40.0);
    }
    World::local(start, &walls)
}

#[test]
fn doorways_are_the_only_way_through_and_one_narrower_than_the_body_is_none() {
    let graph = soldier();
    let grid = GridSpec::square(8.0, 16);
    let start = GroundPose::new(12.0, 1.0, 2.5);
    let beyond = cells_within(&grid, [2.2, 4.0], [-4.0, 4.0]);
    let reached_beyond = |outcome: &MapOutcome| {
        beyond.iter().filter(|&&(c, r)| outcome.map.seconds(c, r).is_some()).count()
    };
    let body_m = 2.0 * body().clearance_m;
    let narrow = 0.4;
    assert!(narrow < body_m, "the narrow door is narrower than the body");
    for behavior in ["walk", "run"] {
        let mut through = Vec::new();
        for width in [1.2, narrow, 0.0] {
            let world = doorway(start, width);
            let maps =
                check_world(&format!("door {width} m"), graph, behavior, &world, grid, body());
            for (checked, outcome) in &maps {
                let reached = reached_beyond(outcome);
                if width < body_m {
                    assert_eq!(reached, 0, "{behavior}: through a {width} m door ({checked:?})");
                }
                through.push((width, reached));
            }
        }
        eprintln!("doors, {behavior}: (width, cells beyond reached) per algorithm {through:?}");
        // The wide door lets the exact search through.
        assert!(through[0].1 > 0, "{behavior}: nothing through the door");
    }
    // The narrow door closes for the body, not for a point: a point's walk
    // goes through it.
    let world = doorway(start, narrow);
    let point = UnrollParams { clearance_m: 0.0, ..body() };
    let maps = check_world("door for a point", graph, "walk", &world, grid, point);
    assert!(reached_beyond(&maps[0].1) > 0, "a point's walk does not pass the narrow door");
}

#[test]
fn a_sealed_room_keeps_every_cell_outside_unreachable_never_zero() {
    let graph = soldier();
    let grid = GridSpec::square(8.0, 16);
    let start = GroundPose::new(-3.0, -3.0, 1.0);
    // Four overlapping walls round a room 5 m across.
    let room = [
        rect(-2.7, -2.7, 2.7, -2.5),
        rect(2.5, -2.7, 2.7, 2.7),
        rect(-2.7, 2.5, 2.7, 2.7),
        rect(-2.7, -2.7, -2.5, 2.7),
    ];
    let world = World::local(start, &room);
    let inside = cells_within(&grid, [-2.5, 2.5], [-2.5, 2.5]);
    let h = grid.cell_size_m / 2.0;
    let outside: Vec<(usize, usize)> = (0..grid.cells_y)
        .flat_map(|row| (0..grid.cells_x).map(move |col| (col, row)))
        .filter(|&(col, row)| {
            let (x, y) = grid.cell_center(col, row);
            x.abs() - h > 2.7 || y.abs() - h > 2.7
        })
        .collect();
    assert!(outside.len() > 50 && inside.len() > 50);
    for behavior in ["walk", "run"] {
        for (checked, outcome) in check_world("room", graph, behavior, &world, grid, body()) {
            let map = &outcome.map;
            let reached_inside =
                inside.iter().filter(|&&(c, r)| map.seconds(c, r).is_some()).count();
            assert!(reached_inside > inside.len() / 3, "{behavior}: {checked:?}");
            for &(col, row) in &outside {
                assert_eq!(map.seconds(col, row), None, "{behavior}: ({col}, {row}) outside");
            }
            // The oracle agrees: all those are walled off.
            assert!(checked.walled_off >= outside.len(), "{behavior}: {checked:?}");
        }
    }
}

#[test]
fn walls_thinner_than_a_frame_step_still_stop_a_run() {
    let graph = soldier();
    let env = World::new(GroundPose::default(), Vec::new()).environment();
    let step = frame_top_speed(graph, "run", &env) / graph.fps;
    eprintln!("the run's longest frame step: {step} m");
    // A grid of cells finer than a step, and a wall one cell thick across
    // it 0.6 m ahead: as a polygon, then as blocked cells.
    let grid = GridSpec::square(2.4, 48);
    assert!(grid.cell_size_m < step / 2.0, "cells of {} m, steps of {step} m", grid.cell_size_m);
    let start = GroundPose::new(5.0, 5.0, -1.0);
    let h = grid.cell_size_m;
    let x0 = 12.0 * h - h / 2.0;
    let thin = World::local(start, &[rect(x0, -1.2, x0 + 0.01, 1.2)]);
    let mut cells = World::new(start, Vec::new());
    cells.cells = (0..grid.cells_y).map(|row| [grid.origin[0] + 12, row]).collect();
    let beyond = cells_within(&grid, [x0 + 0.01, 1.2], [-1.2, 1.2]);
    for (what, world) in [("thin polygon wall", thin), ("wall of blocked cells", cells)] {
        for (checked, outcome) in check_world(what, graph, "run", &world, grid, body()) {
            let map = &outcome.map;
            let reached = beyond.iter().filter(|&&(c, r)| map.seconds(c, r).is_some()).count();
            // Too shallow a map to go round the wall's ends off the grid.
            assert_eq!(reached, 0, "{what}: {reached} cells beyond the wall reached, {checked:?}");
        }
    }
}
