//! Cost maps on real CMU capture: subject 16's walks and runs (labels from
//! the `.labels` sidecars), unrolled on the paper's 50 ft grid. Synthetic
//! graphs (tests/costmap.rs) prove the algorithms; these prove the claims
//! the paper makes about people: running is faster, turning around is
//! expensive, a graph that only turns left reaches the left sooner.
//!
//! Graphs and the costlier maps are built once and shared across tests
//! (`OnceLock`), so the file stays within a few seconds.

use motioncost::Control;
use std::f64::consts::{FRAC_PI_2, PI};
use std::sync::OnceLock;

use crate::support::{mean_gap, sample};
use motioncost::costmap::embed::{cell_world_center, path_cost, world_point};
use motioncost::costmap::motion::DEFAULT_SPEED_TOLERANCE_MPS;
use motioncost::costmap::reach::{
    Actor, Noisy, ReachFirst, ReachParams, Rule, Scoring, opponent_grid, reach_first,
    reach_first_noisy,
};
use motioncost::costmap::select::select_behavior;
use motioncost::costmap::{
    Algorithm, CostMap, CostMapError, Environment, ExactParams, GridSpec, MapLimits, MapRequest,
    MonteCarloParams, MotionState, Obstacle, Polygon, UnrollParams, compute_map,
};
use motioncost::graph::build::{BuildParams, build, prepare};
use motioncost::graph::{GroundPose, MotionGraph};
use motioncost::mocap::LengthUnit;

/// Straight, left (≈100°) and right (≈88°) walks.
const WALKS: [&str; 5] = ["16_15", "16_16", "16_17", "16_18", "16_29"];
/// Every bundled run: straight, veering, 90° left and right.
const RUNS: [&str; 9] =
    ["16_35", "16_36", "16_37", "16_39", "16_41", "16_43", "16_51", "16_53", "16_55"];
const STRAIGHT_RUNS: [&str; 3] = ["16_35", "16_36", "16_55"];

/// The paper's grid: 50 ft square, 10 × 10 cells of 1.524 m.
fn paper_grid() -> GridSpec {
    GridSpec::square(15.24, 10)
}

/// Same extent, cells of 0.762 m.
fn fine_grid() -> GridSpec {
    GridSpec::square(15.24, 20)
}

/// A graph of subject 16's clips, each labelled by its sidecar.
fn graph(names: &[&str], label: &str) -> MotionGraph {
    let clips: Vec<_> = names
        .iter()
        .map(|n| {
            let path = sample(&format!("cmu-16/{n}.amc"));
            let clip = crate::support::load_clip(&path, LengthUnit::Auto)
                .unwrap_or_else(|e| panic!("{n}: {e}"));
            (clip, Vec::new())
        })
        .collect();
    let params = BuildParams::default();
    let (prepared, behaviors) =
        prepare(&clips, &params.validate().expect("valid build params")).expect("clips prepare");
    let (graph, _) = build(
        &prepared,
        behaviors,
        &params.validate().expect("valid build params"),
        &Control::new(),
    )
    .expect("graph builds");
    assert_eq!(graph.behaviors, [label], "sidecar labels of {names:?}");
    graph
}

fn walker() -> &'static MotionGraph {
    static G: OnceLock<MotionGraph> = OnceLock::new();
    G.get_or_init(|| graph(&WALKS, "walk"))
}

fn runner() -> &'static MotionGraph {
    static G: OnceLock<MotionGraph> = OnceLock::new();
    G.get_or_init(|| graph(&RUNS, "run"))
}

fn request(behavior: &str, grid: GridSpec, algorithm: Algorithm) -> MapRequest {
    MapRequest {
        behavior: behavior.into(),
        grid,
        params: UnrollParams::default(),
        algorithm,
        environment: None,
        motion: None,
    }
}

fn compute(graph: &MotionGraph, request: &MapRequest) -> Result<CostMap, CostMapError> {
    let valid = request.validate(graph, graph.digest(), &MapLimits::default())?;
    compute_map(graph, &valid, &Control::new()).map(|o| o.map)
}

fn exact_map(graph: &MotionGraph, behavior: &str, grid: GridSpec) -> CostMap {
    let exact = Algorithm::Exact(ExactParams::default());
    compute(graph, &request(behavior, grid, exact)).expect("valid request")
}

fn walks(graph: &MotionGraph, behavior: &str, grid: GridSpec, n: u64, seed: u64) -> CostMap {
    let params = MonteCarloParams { seed, patience: None, max_walks: Some(n), time_limit: None };
    compute(graph, &request(behavior, grid, Algorithm::MonteCarlo(params))).expect("valid request")
}

/// Exact walk and run maps on the paper's grid.
fn paper_maps() -> &'static (CostMap, CostMap) {
    static M: OnceLock<(CostMap, CostMap)> = OnceLock::new();
    M.get_or_init(|| {
        (exact_map(walker(), "walk", paper_grid()), exact_map(runner(), "run", paper_grid()))
    })
}

/// Exact walk and run maps on the finer grid.
fn fine_maps() -> &'static (CostMap, CostMap) {
    static M: OnceLock<(CostMap, CostMap)> = OnceLock::new();
    M.get_or_init(|| {
        (exact_map(walker(), "walk", fine_grid()), exact_map(runner(), "run", fine_grid()))
    })
}

/// 200k random runs on the paper's grid, seed 1.
fn many_runs() -> &'static CostMap {
    static M: OnceLock<CostMap> = OnceLock::new();
    M.get_or_init(|| walks(runner(), "run", paper_grid(), 200_000, 1))
}

fn frames(map: &CostMap, col: usize, row: usize) -> f64 {
    map.frames[map.grid.index(col, row)]
}

/// Frames at local point `(x, y)`; infinite if unreachable.
fn at(map: &CostMap, x: f64, y: f64) -> f64 {
    let (col, row) = map.grid.cell_of(x, y).expect("point on the grid");
    frames(map, col, row)
}

#[test]
fn running_reaches_cells_ahead_sooner_than_walking() {
    let (walk, run) = paper_maps();
    let (fine_walk, fine_run) = fine_maps();
    let mc_walk = walks(walker(), "walk", paper_grid(), 50_000, 2);
    let pairs = [(walk, run), (fine_walk, fine_run), (&mc_walk, many_runs())];
    for (walk, run) in pairs {
        let h = walk.grid.cell_size_m;
        for x in [2.0, 3.0, 4.0, 5.0, 6.0] {
            let (w, r) = (at(walk, x, 0.0), at(run, x, 0.0));
            assert!(r.is_finite() && r < w, "{x} m ahead, {h} m cells: run {r} vs walk {w}");
        }
    }
    let s = |m: &CostMap| m.seconds_at(4.0, 0.0).unwrap_or(f64::NAN);
    eprintln!(
        "4 m ahead: run {:.2} s vs walk {:.2} s (paper grid), {:.2} vs {:.2} (fine), MC {:.2} vs {:.2}",
        s(run),
        s(walk),
        s(fine_run),
        s(fine_walk),
        s(many_runs()),
        s(&mc_walk)
    );
}

#[test]
fn behind_costs_more_than_the_same_distance_ahead() {
    let (walk, run) = paper_maps();
    let (fine_walk, fine_run) = fine_maps();
    for map in [walk, run, fine_walk, fine_run] {
        let h = map.grid.cell_size_m;
        // Centres of paper cells, which are also centres of fine ones.
        for d in [1.524, 3.048, 4.572, 6.096] {
            let (ahead, behind) = (at(map, d, 0.0), at(map, -d, 0.0));
            assert!(behind.is_finite(), "{d} m behind unreachable");
            assert!(behind > ahead, "{d} m, {h} m cells: behind {behind} <= ahead {ahead}");
        }
    }
    for (name, map) in [("walk", walk), ("run", run)] {
        let sec = |x| map.seconds_at(x, 0.0).unwrap_or(f64::NAN);
        eprintln!("{name} 3 m: ahead {:.2} s, behind {:.2} s", sec(3.048), sec(-3.048));
    }
}

/// Mean seconds to the left (+y) and right (−y) cells of mirrored pairs
/// `(col, o + d)`, `(col, o − d)` both reached, and the pair count.
fn left_right(map: &CostMap) -> (f64, f64, usize) {
    let (grid, o) = (map.grid, map.grid.origin[1]);
    let (mut left, mut right, mut pairs) = (0.0, 0.0, 0);
    for d in 1..=o.min(grid.cells_y - 1 - o) {
        for col in 0..grid.cells_x {
            if let (Some(l), Some(r)) = (map.seconds(col, o + d), map.seconds(col, o - d)) {
                left += l;
                right += r;
                pairs += 1;
            }
        }
    }
    (left / pairs as f64, right / pairs as f64, pairs)
}

#[test]
fn left_turning_graphs_reach_the_left_half_sooner_and_right_ones_the_right() {
    // Walks: the turning clips alone are graphs enough. Runs: 16_41 + 16_51
    // alone keep one transition (6 cells reached), 16_43 + 16_53 reach a
    // third of the grid, so each gets the straight runs: the only turns
    // available are still one way.
    let left_runs = [&STRAIGHT_RUNS[..], &["16_41", "16_51"]].concat();
    let right_runs = [&STRAIGHT_RUNS[..], &["16_43", "16_53"]].concat();
    let cases = [
        ("walk", vec!["16_17", "16_18"], true),
        ("walk", vec!["16_29"], false),
        ("run", left_runs, true),
        ("run", right_runs, false),
    ];
    for (behavior, clips, turns_left) in cases {
        let map = exact_map(&graph(&clips, behavior), behavior, paper_grid());
        let (left, right, pairs) = left_right(&map);
        eprintln!("{behavior} {clips:?}: left {left:.2} s, right {right:.2} s over {pairs} pairs");
        assert!(pairs >= 20, "{clips:?}: only {pairs} mirrored pairs reached");
        let (near, far) = if turns_left { (left, right) } else { (right, left) };
        assert!(near < far, "{clips:?}: left mean {left} vs right {right}");
        // The cell beside the agent, 1.5 m to the turning side.
        let o = paper_grid().origin;
        let (l, r) = (frames(&map, o[0], o[1] + 1), frames(&map, o[0], o[1] - 1));
        assert!(if turns_left { l < r } else { r < l }, "{clips:?}: beside left {l}, right {r}");
    }
}

/// Exact's best cost over the cells within `radius` of `(col, row)`.
fn best_near(map: &CostMap, col: usize, row: usize, radius: usize) -> f64 {
    let g = map.grid;
    let rows = row.saturating_sub(radius)..=(row + radius).min(g.cells_y - 1);
    rows.flat_map(|r| {
        (col.saturating_sub(radius)..=(col + radius).min(g.cells_x - 1)).map(move |c| (c, r))
    })
    .map(|(c, r)| frames(map, c, r))
    .fold(f64::INFINITY, f64::min)
}

#[test]
fn monte_carlo_approaches_exact_from_above_on_real_data() {
    let (walk, run) = paper_maps();
    let g = paper_grid();
    let walks_of = |graph, behavior, n| walks(graph, behavior, g, n, 1);
    let few_runs = walks_of(runner(), "run", 2_000);
    assert_eq!(few_runs, walks_of(runner(), "run", 2_000), "seeded runs repeat");
    let (few_walks, many_walks) =
        (walks_of(walker(), "walk", 2_000), walks_of(walker(), "walk", 200_000));
    let cases = [("run", run, &few_runs, many_runs()), ("walk", walk, &few_walks, &many_walks)];
    for (behavior, ex, few, many) in cases {
        for mc in [few, many] {
            // exact.rs: the bound is a neighbourhood (3×3 at 1.5 m cells).
            for row in 0..g.cells_y {
                for col in 0..g.cells_x {
                    let (m, near) = (frames(mc, col, row), best_near(ex, col, row, 1));
                    assert!(
                        m >= near,
                        "{behavior} ({col}, {row}): walks {m} below exact's block {near}"
                    );
                }
            }
        }
        // The first 2k walks of a seed are the first 2k of its 200k.
        assert!(many.frames.iter().zip(&few.frames).all(|(m, f)| m <= f), "{behavior}");
        assert!(many.reached() >= few.reached());
        let below: Vec<f64> =
            many.frames.iter().zip(&ex.frames).filter(|(m, e)| m < e).map(|(m, e)| e - m).collect();
        eprintln!(
            "{behavior} MC − exact: {:.2} frames at 2k walks ({} cells), {:.2} at 200k; {} cells below exact, by up to {} frames",
            mean_gap(few, ex),
            few.reached(),
            mean_gap(many, ex),
            below.len(),
            below.iter().copied().fold(0.0, f64::max)
        );
        let (g_few, g_many) = (mean_gap(few, ex), mean_gap(many, ex));
        assert!(g_many.abs() < g_few, "{behavior}: gap at 200k walks {g_many}, at 2k {g_few}");
    }
    // Runs: exact's default lattice is fine enough that 200k walks end up
    // within a fraction of a frame of it on average. Walks are slower, so
    // the 1.5 m lattice cells merge arrivals a second apart: walks then
    // sit below exact in most cells (by up to 25 frames), yet within the
    // neighbourhood bound.
    let g_many = mean_gap(many_runs(), run);
    assert!(g_many.abs() < 2.0, "200k runs still {g_many} frames off exact");
}

#[test]
fn an_open_map_read_at_a_pose_is_the_map_computed_there() {
    let (_, open) = paper_maps();
    let grid = paper_grid();
    let poses = [
        GroundPose::new(0.0, 0.0, 0.0),
        GroundPose::new(12.5, -3.0, FRAC_PI_2),
        GroundPose::new(-4.0, 7.25, PI),
        GroundPose::new(3.0, 3.0, -2.3),
    ];
    for pose in poses {
        let env = Environment { start: pose, obstacles: vec![], zones: vec![] };
        let there = MapRequest {
            environment: Some(env),
            ..request("run", grid, Algorithm::Exact(ExactParams::default()))
        };
        let placed = compute(runner(), &there).expect("valid request");
        assert_eq!(placed.reached(), open.reached(), "{pose:?}");
        for row in 0..grid.cells_y {
            for col in 0..grid.cells_x {
                let world = cell_world_center(&grid, pose, col, row);
                let read = path_cost(open, pose, world).expect("open map");
                assert_eq!(read, placed.seconds(col, row), "{pose:?} cell ({col}, {row})");
            }
        }
    }
}

/// `local` corners in the world frame of an agent at `pose`.
fn local_rect(pose: GroundPose, x0: f64, y0: f64, x1: f64, y1: f64) -> Polygon {
    let corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)];
    let vertices = corners.iter().map(|&c| world_point(pose, c)).map(|(x, y)| [x, y]).collect();
    Polygon { vertices }
}

#[test]
fn a_wall_ahead_delays_what_lies_behind_it_and_the_start_cannot_be_inside_one() {
    let pose = GroundPose::new(20.0, -5.0, 2.0);
    let (walk, run) = paper_maps();
    let grid = paper_grid();
    // 3 m ahead, 0.3 m thick, 4.6 m wide: three cells across the +x axis.
    let wall = Obstacle::Polygon(local_rect(pose, 3.0, -2.3, 3.3, 2.3));
    let walled = |behavior: &str| {
        let env = Environment { start: pose, obstacles: vec![wall.clone()], zones: vec![] };
        let req = MapRequest {
            environment: Some(env),
            ..request(behavior, grid, Algorithm::Exact(ExactParams::default()))
        };
        compute(if behavior == "run" { runner() } else { walker() }, &req).expect("valid")
    };
    for (behavior, open) in [("walk", walk), ("run", run)] {
        let blocked = walled(behavior);
        let o = grid.origin;
        let mut around = 0;
        for col in [o[0] + 3, o[0] + 4] {
            for row in [o[1] - 1, o[1], o[1] + 1] {
                let (b, f) = (frames(&blocked, col, row), frames(open, col, row));
                assert!(b > f, "{behavior} ({col}, {row}): walled {b} vs open {f}");
                around += usize::from(b.is_finite());
            }
        }
        assert!(around > 0, "{behavior}: nothing gets around a 4.6 m wall");
        // The half behind the agent is all but untouched: a wall placed in
        // the wrong frame (mirrored, unrotated) would show there. Not quite
        // untouched: a walk the wall stops no longer claims its discretized
        // states, whose least-pose arrival may then be another's, a few
        // frames away (the search's discretization, module docs).
        let mut same = 0;
        for row in 0..grid.cells_y {
            for col in 0..o[0] {
                let (b, f) = (frames(&blocked, col, row), frames(open, col, row));
                assert!((b - f).abs() <= 0.03 * f, "{behavior} ({col}, {row}) behind: {b} vs {f}");
                same += usize::from(b == f);
            }
        }
        let behind = grid.cells_y * o[0];
        assert!(10 * same >= 9 * behind, "{behavior}: {same} of {behind} behind unchanged");
        let ahead = |m: &CostMap| m.seconds_at(4.572, 0.0).unwrap_or(f64::INFINITY);
        eprintln!(
            "{behavior} 4.6 m ahead: open {:.2} s, behind the wall {:.2} s",
            ahead(open),
            ahead(&blocked)
        );
    }
    let around_start = local_rect(pose, -0.5, -0.5, 0.5, 0.5);
    let env = Environment {
        start: pose,
        obstacles: vec![wall, Obstacle::Polygon(around_start)],
        zones: vec![],
    };
    let req = MapRequest {
        environment: Some(env),
        ..request("run", grid, Algorithm::Exact(ExactParams::default()))
    };
    assert_eq!(compute(runner(), &req), Err(CostMapError::StartInsideObstacle { obstacle: 1 }));
    let origin_cell = Obstacle::Cells(vec![grid.origin]);
    let env = Environment { start: pose, obstacles: vec![origin_cell], zones: vec![] };
    let req = MapRequest { environment: Some(env), ..req };
    assert_eq!(compute(runner(), &req), Err(CostMapError::StartInsideObstacle { obstacle: 0 }));
}

#[test]
fn select_prefers_running_six_meters_ahead_and_whatever_gets_there_otherwise() {
    let (walk, run) = paper_maps();
    let start = GroundPose::new(-2.0, 8.0, -FRAC_PI_2);
    let goal = world_point(start, (6.0, 0.0));
    let picked = select_behavior(&[("walk", walk), ("run", run)], start, goal).expect("valid");
    let best = picked.best_behavior().expect("someone gets there");
    assert_eq!(best.behavior, "run", "{picked:?}");
    let (w, r) = (picked.costs[0].seconds, picked.costs[1].seconds);
    assert!(matches!((w, r), (Some(w), Some(r)) if r < w), "walk {w:?} vs run {r:?}");
    eprintln!("6 m ahead: walk {w:?} s, run {r:?} s");
    // A runner out of breath after one second: 6 m is on its grid but
    // beyond its reach, so the walker gets the goal.
    let winded = MapRequest {
        params: UnrollParams { max_depth_frames: Some(30), ..UnrollParams::default() },
        ..request("run", paper_grid(), Algorithm::Exact(ExactParams::default()))
    };
    let winded = compute(runner(), &winded).expect("valid");
    assert!(winded.reached() > 1 && winded.reached() < run.reached(), "{}", winded.reached());
    let picked = select_behavior(&[("run", &winded), ("walk", walk)], start, goal).expect("valid");
    assert_eq!(picked.best, Some(1), "{picked:?}");
    assert!(!picked.costs[0].reachable && picked.costs[0].seconds.is_none());
    // Off both grids: nobody.
    let far = world_point(start, (20.0, 0.0));
    let picked = select_behavior(&[("run", run), ("walk", walk)], start, far).expect("valid");
    assert_eq!(picked.best, None);
}

#[test]
fn a_runner_beats_a_walker_to_cells_ahead_by_the_action_time() {
    let (walk, run) = paper_maps();
    let pose = GroundPose::new(1.0, -2.0, 0.6);
    let params = ReachParams { action_s: 0.5, margin_s: 0.25, scoring: Scoring::Uniform };
    let me = Actor { map: run, pose };
    let found = reach_first(me, &[Actor { map: walk, pose }], &params).expect("valid");
    let o = run.grid.origin;
    let ahead: Vec<usize> = (o[0] + 1..run.grid.cells_x)
        .filter(|&col| found.cells.iter().any(|c| (c.col, c.row) == (col, o[1])))
        .collect();
    assert!(!ahead.is_empty(), "no cell ahead qualifies: {found:?}");
    for c in &found.cells {
        let self_s = run.seconds(c.col, c.row).expect("the runner reaches its cells");
        let world = cell_world_center(&run.grid, pose, c.col, c.row);
        assert!((world.0 - c.x).abs() < 1e-9 && (world.1 - c.y).abs() < 1e-9);
        let opponent = path_cost(walk, pose, world).expect("open map");
        assert_eq!((c.self_s, c.opponent_s), (self_s, opponent), "({}, {})", c.col, c.row);
        let opp = opponent.unwrap_or(f64::INFINITY);
        assert!(opp > self_s + params.action_s + params.margin_s, "{c:?}");
    }
    // And no qualifying cell was left out.
    let g = run.grid;
    let qualifying = (0..g.cells_y)
        .flat_map(|row| (0..g.cells_x).map(move |col| (col, row)))
        .filter(|&(col, row)| {
            let Some(me) = run.seconds(col, row) else { return false };
            let opp =
                path_cost(walk, pose, cell_world_center(&g, pose, col, row)).expect("open map");
            opp.unwrap_or(f64::INFINITY) > me + params.action_s + params.margin_s
        })
        .count();
    assert_eq!(found.cells.len(), qualifying);
    eprintln!("reach first: {qualifying} cells, columns ahead on the axis {ahead:?}");
}

/// Every frame's speed of a behavior's edges, sorted, m/s.
fn frame_speeds(graph: &MotionGraph, behavior: &str) -> Vec<f64> {
    let b = graph.behavior_index(behavior).expect("behavior");
    let mut speeds: Vec<f64> = (graph.edges.iter().filter(|e| e.has_label(b)))
        .flat_map(|e| (0..e.frames).map(|k| e.motion_at(k, graph.fps).speed_mps))
        .collect();
    speeds.sort_by(f64::total_cmp);
    speeds
}

fn conditioned(graph: &MotionGraph, behavior: &str, motion: MotionState) -> CostMap {
    let exact = Algorithm::Exact(ExactParams::default());
    let req = MapRequest { motion: Some(motion), ..request(behavior, paper_grid(), exact) };
    compute(graph, &req).expect("some frames match")
}

/// Seconds at every cell of `conditioned` next to `free`: never less, and
/// unreachable wherever `free` is.
fn assert_never_undercuts(conditioned: &CostMap, free: &CostMap, what: &str) {
    for (i, (&c, &f)) in conditioned.frames.iter().zip(&free.frames).enumerate() {
        assert!(c >= f, "{what}: cell {i} conditioned {c} frames < unconditioned {f}");
    }
}

#[test]
fn a_runner_at_full_speed_pays_more_to_turn_back_and_never_less_ahead() {
    let (_, free) = paper_maps();
    let speeds = frame_speeds(runner(), "run");
    // Within a tolerance of the fastest frame: the runs, not the jogs.
    let full = speeds[speeds.len() - 1] - DEFAULT_SPEED_TOLERANCE_MPS;
    let at_speed = conditioned(runner(), "run", MotionState::at_speed(full));
    assert_never_undercuts(&at_speed, free, "run at full speed");
    // Seconds more than the unconditioned map, ∞ where full speed cannot
    // get there within the search's depth.
    let gap = |x| (at(&at_speed, x, 0.0) - at(free, x, 0.0)) / free.fps;
    let distances = [1.524, 3.048, 4.572, 6.096];
    let behind: Vec<f64> = distances.iter().map(|&d| gap(-d)).collect();
    let ahead: Vec<f64> = distances.iter().map(|&d| gap(d)).collect();
    assert!(behind.iter().chain(&ahead).all(|&g| g >= 0.0), "{behind:?} {ahead:?}");
    eprintln!(
        "run at {full:.2} m/s (frames {:.2}–{:.2}); at {distances:?} m: \
         {behind:.2?} s more behind, {ahead:.2?} s more ahead",
        speeds[0],
        speeds[speeds.len() - 1],
    );
    let mean = |g: &[f64]| g.iter().sum::<f64>() / g.len() as f64;
    let (behind, ahead) = (mean(&behind), mean(&ahead));
    assert!(behind > 0.5, "turning back from full speed costs {behind} s more");
    assert!(behind > ahead, "behind {behind} s vs ahead {ahead} s");
}

#[test]
fn a_slow_walker_is_not_yet_at_full_speed() {
    let (free, _) = paper_maps();
    let speeds = frame_speeds(walker(), "walk");
    let (slow, top) = (speeds[speeds.len() / 20], speeds[speeds.len() - 1]);
    let state = MotionState { speed_tolerance_mps: 0.15, ..MotionState::at_speed(slow) };
    let starting = conditioned(walker(), "walk", state);
    assert_never_undercuts(&starting, free, "slow walk");
    let ahead = at(&starting, 6.096, 0.0) - at(free, 6.096, 0.0);
    eprintln!("walk at {slow:.2} m/s (top {top:.2}): {:.2} s more to 6 m ahead", ahead / free.fps);
    assert!(ahead >= 0.0);
    // Turning left while standing still or turning right: different frames,
    // neither below the unconditioned map.
    for turn in [-0.6, 0.6] {
        let state = MotionState { turn_rate_rad_s: Some(turn), ..MotionState::at_speed(1.2) };
        let turning = conditioned(walker(), "walk", state);
        assert_never_undercuts(&turning, free, "turning walk");
    }
}

#[test]
fn a_motion_no_frame_shows_is_refused_with_the_frames_range() {
    let exact = Algorithm::Exact(ExactParams::default());
    for motion in [
        MotionState::at_speed(12.0),
        MotionState { turn_rate_rad_s: Some(9.0), ..MotionState::at_speed(3.0) },
    ] {
        let req = MapRequest { motion: Some(motion), ..request("run", paper_grid(), exact) };
        match compute(runner(), &req) {
            Err(CostMapError::InvalidParameter { field, reason }) => {
                assert_eq!(field, "current");
                assert!(reason.contains("its frames move at"), "{reason}");
            }
            other => panic!("{motion:?}: {other:?}"),
        }
    }
    let bad = MapRequest {
        motion: Some(MotionState { speed_tolerance_mps: f64::NAN, ..MotionState::at_speed(3.0) }),
        ..request("run", paper_grid(), exact)
    };
    let err = bad.validate(runner(), runner().digest(), &MapLimits::default()).unwrap_err();
    assert!(err.to_string().contains("current.speed_tolerance_mps"), "{err}");
}

#[test]
fn a_conditioned_map_has_its_own_key() {
    let exact = Algorithm::Exact(ExactParams::default());
    let free = request("run", paper_grid(), exact);
    let moving = MapRequest { motion: Some(MotionState::at_speed(4.0)), ..free.clone() };
    let key = |r: &MapRequest| {
        r.validate(runner(), runner().digest(), &MapLimits::default()).expect("valid").key()
    };
    assert_ne!(key(&free), key(&moving));
    let negative_zero = MapRequest {
        motion: Some(MotionState { turn_rate_rad_s: Some(-0.0), ..MotionState::at_speed(4.0) }),
        ..free.clone()
    };
    let zero = MapRequest {
        motion: Some(MotionState { turn_rate_rad_s: Some(0.0), ..MotionState::at_speed(4.0) }),
        ..free
    };
    assert_eq!(key(&negative_zero), key(&zero));
}

/// Subject 6 dribbling (labels from the sidecar: dribble, dribble_cycle).
fn dribbler() -> &'static MotionGraph {
    static G: OnceLock<MotionGraph> = OnceLock::new();
    G.get_or_init(|| {
        let clips: Vec<_> = crate::support::sample_clips("cmu-06-dribble", Some("dribble"))
            .iter()
            .map(|p| {
                (crate::support::load_clip(p, LengthUnit::Auto).expect("dribble loads"), Vec::new())
            })
            .collect();
        let params = BuildParams::default();
        let (prepared, behaviors) =
            prepare(&clips, &params.validate().expect("valid build params"))
                .expect("clips prepare");
        build(
            &prepared,
            behaviors,
            &params.validate().expect("valid build params"),
            &Control::new(),
        )
        .expect("graph builds")
        .0
    })
}

/// Logistic arrival noise sampled: the share of `samples` draws in which
/// the agent is ready before the opponent.
fn sampled_first(me: (f64, f64), them: (f64, f64), lead_s: f64, samples: usize) -> f64 {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
    let mut draw = |(at_s, spread_s): (f64, f64)| {
        let u: f64 = rng.random_range(f64::EPSILON..1.0);
        at_s + spread_s * 3f64.sqrt() / PI * (u / (1.0 - u)).ln()
    };
    let wins = (0..samples).filter(|_| draw(me) + lead_s < draw(them)).count();
    wins as f64 / samples as f64
}

#[test]
fn a_dribbler_against_a_runner_has_chances_where_eq_3_has_none() {
    // The README's play: a dribbler at the origin, a runner by the basket
    // 8 m ahead facing him.
    let dribble = exact_map(dribbler(), "dribble", paper_grid());
    let (me, them) = (GroundPose::new(0.0, 0.0, 0.0), GroundPose::new(8.0, 1.5, PI));
    let max_cells = MapLimits::default().max_cells_per_side;
    let run =
        exact_map(runner(), "run", opponent_grid(&dribble.grid, me, them, max_cells).unwrap());
    let basket = Scoring::NearTarget { x: 8.0, y: 0.0 };
    let params = ReachParams { action_s: 0.5, margin_s: 0.2, scoring: basket };
    let answer = |spread_s: f64, margin_s: f64, rule: Rule| -> ReachFirst {
        let noisy = |map, pose| Noisy { actor: Actor { map, pose }, spread_s };
        let params = ReachParams { margin_s, ..params };
        reach_first_noisy(noisy(&dribble, me), &[noisy(&run, them)], &params, rule).expect("valid")
    };
    let plain =
        reach_first(Actor { map: &dribble, pose: me }, &[Actor { map: &run, pose: them }], &params)
            .expect("valid");
    let found = answer(0.45, 0.2, Rule::Probabilistic);
    let reached = dribble.frames.iter().filter(|f| f.is_finite()).count();
    assert_eq!(found.cells.len(), reached, "every cell the dribbler reaches is listed");
    let qualifies = |col, row| plain.cells.iter().any(|q| (q.col, q.row) == (col, row));
    for c in &found.cells {
        // One opponent with the same spread: their difference is symmetric,
        // so eq. 3's cells are the ones better than a coin flip.
        if qualifies(c.col, c.row) {
            assert!(c.p_first > 0.5 - 1e-4, "{c:?}");
        } else {
            assert!(c.p_first < 0.5 + 1e-4, "{c:?}");
        }
    }
    let chances = found.cells.iter().filter(|c| c.p_first > 0.05).count();
    eprintln!(
        "dribbler vs runner: {} of {reached} cells qualify by eq. 3, {chances} have p_first > 0.05; best {:?}",
        plain.cells.len(),
        found.best().map(|c| (c.col, c.row, c.p_first, c.score)),
    );
    assert!(chances > plain.cells.len(), "noise opens cells eq. 3 closes");

    // σ → 0 is eq. 3 again; more margin never helps.
    let faint = answer(1e-9, 0.2, Rule::Probabilistic);
    let mut sure: Vec<(usize, usize)> =
        faint.cells.iter().filter(|c| c.p_first > 0.5).map(|c| (c.col, c.row)).collect();
    let mut eq3: Vec<(usize, usize)> = plain.cells.iter().map(|c| (c.col, c.row)).collect();
    sure.sort_unstable();
    eq3.sort_unstable();
    assert_eq!(sure, eq3);
    let (loose, tight) =
        (answer(0.45, 0.0, Rule::Probabilistic), answer(0.45, 0.6, Rule::Probabilistic));
    for c in &loose.cells {
        let t = tight.cells.iter().find(|t| (t.col, t.row) == (c.col, c.row)).expect("same cells");
        assert!(t.p_first <= c.p_first + 1e-9, "{c:?} vs {t:?}");
    }

    // The integral against sampled noise, on the contested cells.
    let contested = found.cells.iter().filter(|c| c.p_first > 0.05 && c.p_first < 0.95);
    let mut checked = 0;
    for c in contested.take(4) {
        let opponent_s = c.opponent_s.expect("contested cells are the runner's too");
        let mc = sampled_first((c.self_s, 0.45), (opponent_s, 0.45), 0.7, 200_000);
        assert!((c.p_first - mc).abs() < 0.01, "{c:?}: sampled {mc}");
        checked += 1;
    }
    assert!(checked > 0, "some cells are contested");
}

/// In a world of walls, one query's cost from its own pose is the value at
/// the target's cell of the map computed at that pose: the goal-directed
/// search against the full map, to the bit, on random poses and targets,
/// for walk and run, with and without the agent's current motion.
#[test]
fn a_path_cost_from_any_pose_among_walls_is_the_full_maps_value_there() {
    use motioncost::costmap::pose_cost;
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(20);
    let walls: Vec<Obstacle> = (0..12)
        .map(|_| {
            let (x, y) = (rng.random_range(-12.0..12.0), rng.random_range(-12.0..12.0));
            let (w, h) = (rng.random_range(0.2..4.0), rng.random_range(0.2..4.0));
            Obstacle::Polygon(Polygon {
                vertices: vec![[x, y], [x + w, y], [x + w, y + h], [x, y + h]],
            })
        })
        .collect();
    let grid = GridSpec::square(12.0, 12);
    let (mut asked, mut unreachable, mut expansions) = (0, 0, 0u64);
    for case in 0..6 {
        let (behavior, graph) = if case % 2 == 0 { ("walk", walker()) } else { ("run", runner()) };
        let start = GroundPose::new(
            rng.random_range(-10.0..10.0),
            rng.random_range(-10.0..10.0),
            rng.random_range(-PI..PI),
        );
        let motion = (case % 3 == 1).then(|| MotionState::at_speed(3.5));
        let req = MapRequest {
            environment: Some(Environment { start, obstacles: walls.clone(), zones: vec![] }),
            motion,
            ..request(behavior, grid, Algorithm::Exact(ExactParams::default()))
        };
        let Ok(valid) = req.validate(graph, graph.digest(), &MapLimits::default()) else {
            continue;
        };
        let Ok(full) = compute_map(graph, &valid, &Control::new()) else {
            continue; // a start inside a wall: refused alike below
        };
        let full = full.map;
        for _ in 0..6 {
            let (d, a) = (rng.random_range(0.0..6.0), rng.random_range(-PI..PI));
            let target = (start.x + d * a.cos(), start.y + d * a.sin());
            let (seconds, stats) =
                pose_cost(graph, &valid, target, &Control::new()).expect("valid");
            let want = path_cost(&full, start, target).expect("at its anchor");
            assert_eq!(
                seconds.map(f64::to_bits),
                want.map(f64::to_bits),
                "case {case} {behavior} from {start:?} to {target:?}"
            );
            assert!(!stats.truncated);
            asked += 1;
            unreachable += usize::from(seconds.is_none());
            expansions += stats.expansions;
        }
    }
    eprintln!("{asked} path costs, {unreachable} unreachable, {expansions} expansions");
    assert!(asked >= 18 && unreachable < asked, "{asked} asked, {unreachable} unreachable");
}
