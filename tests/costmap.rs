//! Cost maps on hand-built motion graphs whose answers are known exactly:
//! a straight walker at 1.5 m/s (20 frames per meter at 30 fps), quarter
//! circle turns, walls, a chasm only a jump crosses.

mod support;

use std::f64::consts::{FRAC_PI_2, PI, SQRT_2};
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use motioncost::costmap::{
    CostMap, CostMapError, Environment, ExactParams, GridSpec, MonteCarloParams, Obstacle, Polygon,
    StopReason, TerrainZone, Unroll, UnrollRequest, behavior_by_name, exact, grassfire,
    monte_carlo, monte_carlo_with_progress,
};
use motioncost::graph::{ClipInfo, Edge, EdgeKind, GroundPose, MotionGraph, Node};
use support::mean_gap;

const FPS: f64 = 30.0;

/// A one-node edge (a clip looping on itself) sampled per frame from
/// `pose(u)`, `u` running 0 → 1.
fn clip(frames: u32, labels: u64, pose: impl Fn(f64) -> GroundPose) -> Edge {
    let path: Vec<GroundPose> =
        (0..=frames).map(|i| pose(f64::from(i) / f64::from(frames))).collect();
    let step =
        path.windows(2).map(|w| (w[1].x - w[0].x).hypot(w[1].y - w[0].y)).fold(0.0, f64::max);
    Edge {
        id: 0,
        from: 0,
        to: 0,
        kind: EdgeKind::Clip,
        frames,
        delta: path[frames as usize],
        path,
        max_speed: step * FPS,
        turn_rate: 0.0,
        labels,
    }
}

fn straight(frames: u32, meters: f64, labels: u64) -> Edge {
    clip(frames, labels, move |u| GroundPose::new(u * meters, 0.0, 0.0))
}

/// A turn through `angle` (counter-clockwise positive) on a circle.
fn arc(frames: u32, radius: f64, angle: f64, labels: u64) -> Edge {
    clip(frames, labels, move |u| {
        let phi = u * angle;
        GroundPose::new(radius * phi.abs().sin(), radius * (1.0 - phi.cos()) * angle.signum(), phi)
    })
}

fn graph(behaviors: &[&str], mut edges: Vec<Edge>) -> MotionGraph {
    for (i, e) in edges.iter_mut().enumerate() {
        e.id = i as u32;
    }
    MotionGraph {
        class: "test".into(),
        fps: FPS,
        window: 10,
        behaviors: behaviors.iter().map(|b| (*b).to_owned()).collect(),
        clips: vec![ClipInfo { name: "synthetic".into(), frames: 1000 }],
        nodes: vec![Node { clip: 0, frame: 0 }],
        edges,
    }
}

fn walker() -> MotionGraph {
    graph(&["walk"], vec![straight(30, 1.5, 1)])
}

fn left_walker() -> MotionGraph {
    graph(&["walk"], vec![straight(30, 1.5, 1), arc(30, 1.0, FRAC_PI_2, 1)])
}

fn turner() -> MotionGraph {
    let mut g = left_walker();
    g.edges.push(arc(30, 1.0, -FRAC_PI_2, 1));
    g.edges.push(arc(20, 0.6, PI, 1));
    g
}

fn unroll(g: &MotionGraph, grid: GridSpec) -> Unroll {
    Unroll::new(&UnrollRequest::new(g, 0, grid)).expect("valid request")
}

fn exact_map(u: &Unroll) -> CostMap {
    exact(u, &ExactParams::default(), &AtomicBool::new(false)).expect("valid").map
}

fn walks(u: &Unroll, n: u64, seed: u64) -> CostMap {
    let params = MonteCarloParams { seed, patience: None, max_walks: Some(n), time_limit: None };
    monte_carlo(u, &params, &AtomicBool::new(false)).expect("valid").map
}

fn at(map: &CostMap, col: usize, row: usize) -> f64 {
    map.frames[map.grid.index(col, row)]
}

#[test]
fn straight_walker_costs_distance_over_speed() {
    let u = unroll(&walker(), GridSpec::square(21.0, 21));
    assert_eq!(u.start_states(), 30);
    for map in [exact_map(&u), walks(&u, 2000, 1)] {
        assert_eq!(at(&map, 10, 10), 0.0);
        for d in 1..=10 {
            // Entered half a cell before its centre, at 20 frames per meter.
            let cost = at(&map, 10 + d, 10);
            let ideal = 20.0 * d as f64;
            assert!(cost <= ideal && cost >= ideal - 10.0 - 1.0, "cell {d} m ahead: {cost}");
            assert!((map.seconds(10 + d, 10).expect("reached") - cost / FPS).abs() < 1e-12);
        }
        for row in 0..21 {
            for col in 0..21 {
                if row != 10 || col < 10 {
                    assert!(at(&map, col, row).is_infinite(), "({col}, {row}) reached");
                }
            }
        }
    }
}

#[test]
fn turning_reaches_behind_at_a_higher_cost_than_ahead() {
    let g = left_walker();
    let u = unroll(&g, GridSpec::square(21.0, 21));
    for map in [exact_map(&u), walks(&u, 20_000, 2)] {
        for d in 2..=6 {
            let (ahead, behind) = (at(&map, 10 + d, 10), at(&map, 10 - d, 10));
            assert!(behind.is_finite(), "{d} m behind unreachable");
            assert!(behind > ahead, "{d} m: behind {behind} <= ahead {ahead}");
        }
    }
}

#[test]
fn left_turns_only_reach_the_left_half_sooner() {
    let u = unroll(&left_walker(), GridSpec::square(21.0, 21));
    let map = exact_map(&u);
    let (mut left, mut right, mut pairs) = (0.0, 0.0, 0);
    for d in 1..=10 {
        for col in 0..21 {
            let (l, r) = (at(&map, col, 10 + d), at(&map, col, 10 - d));
            if l.is_finite() && r.is_finite() {
                left += l;
                right += r;
                pairs += 1;
            }
        }
    }
    assert!(pairs > 100, "only {pairs} mirrored pairs reached");
    assert!(left < right, "left mean {} vs right {}", left / pairs as f64, right / pairs as f64);
    assert!(at(&map, 10, 13) < at(&map, 10, 7));
    assert!(at(&map, 12, 12) < at(&map, 12, 8));
}

#[test]
fn monte_carlo_converges_to_exact_from_above() {
    let u = unroll(&turner(), GridSpec::square(10.0, 10));
    let ex = exact_map(&u);
    assert_eq!(ex.reached(), 100);
    let few = walks(&u, 1_000, 3);
    let many = walks(&u, 100_000, 3);
    for mc in [&few, &many] {
        // The documented bound: never below exact's best in the 3×3 block.
        for row in 0..10usize {
            for col in 0..10usize {
                let m = at(mc, col, row);
                let near = (row.saturating_sub(1)..=(row + 1).min(9))
                    .flat_map(|r| (col.saturating_sub(1)..=(col + 1).min(9)).map(move |c| (c, r)))
                    .map(|(c, r)| at(&ex, c, r))
                    .fold(f64::INFINITY, f64::min);
                assert!(m >= near, "({col}, {row}): walks {m} below exact's block {near}");
            }
        }
    }
    let (g_few, g_many) = (mean_gap(&few, &ex), mean_gap(&many, &ex));
    assert!(many.reached() >= few.reached());
    assert!(g_many < g_few, "gap at 100k walks {g_many} not below 1k {g_few}");
    assert!(g_many.abs() < 3.0, "100k walks still {g_many} frames off exact");
}

#[test]
fn same_seed_gives_the_same_map_on_any_thread_count() {
    let u = unroll(&turner(), GridSpec::square(10.0, 10));
    let run = |threads: usize, params: MonteCarloParams| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
        pool.install(|| monte_carlo(&u, &params, &AtomicBool::new(false)).expect("valid"))
    };
    let budget =
        MonteCarloParams { seed: 7, patience: None, max_walks: Some(5_000), time_limit: None };
    let converge = MonteCarloParams {
        seed: 7,
        patience: Some(3_000),
        max_walks: Some(1_000_000),
        time_limit: None,
    };
    for params in [budget, converge] {
        let (one, two) = (run(1, params), run(2, params));
        assert_eq!(one.map, two.map);
        assert_eq!(one.stats.walks, two.stats.walks);
        assert_eq!(one.stats.last_improving_walk, two.stats.last_improving_walk);
        assert_eq!(one.stats.stop, two.stats.stop);
    }
    let (one, two) = (run(1, budget), run(2, converge));
    assert_eq!(one.stats.walks, 5_000);
    assert_eq!(one.stats.stop, Some(StopReason::WalkBudget));
    assert_eq!(two.stats.stop, Some(StopReason::Converged));
}

#[test]
fn grassfire_is_the_eight_connected_distance_at_nominal_speed() {
    let u = unroll(&walker(), GridSpec::square(5.0, 5));
    assert!((u.nominal_speed() - 1.5).abs() < 1e-12);
    let map = grassfire(&u);
    for row in 0..5 {
        for col in 0..5 {
            let (dx, dy) = ((col as f64 - 2.0).abs(), (row as f64 - 2.0).abs());
            let cells = dx.max(dy) - dx.min(dy) + SQRT_2 * dx.min(dy);
            assert!((at(&map, col, row) - 20.0 * cells).abs() < 1e-9, "({col}, {row})");
        }
    }
    // Nominal speed is per frame: 30 frames at 1.5 m/s and 30 at 3 m/s.
    let two = graph(&["walk"], vec![straight(30, 1.5, 1), straight(30, 3.0, 1)]);
    let u = unroll(&two, GridSpec::square(5.0, 5));
    assert!((u.nominal_speed() - 2.25).abs() < 1e-12);
    assert!((u.top_speed() - 3.0).abs() < 1e-12);
}

/// The agent at world (10, 5) facing north; local +x is world +y.
fn facing_north(obstacles: Vec<Obstacle>, zones: Vec<TerrainZone>) -> Environment {
    Environment { start: GroundPose::new(10.0, 5.0, FRAC_PI_2), obstacles, zones }
}

fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Polygon {
    Polygon { vertices: vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]] }
}

fn with_env(g: &MotionGraph, grid: GridSpec, env: &Environment) -> Result<Unroll, CostMapError> {
    Unroll::new(&UnrollRequest { environment: Some(env), ..UnrollRequest::new(g, 0, grid) })
}

#[test]
fn a_wall_makes_cells_behind_it_cost_more() {
    let g = turner();
    let grid = GridSpec::square(13.0, 13);
    let open = unroll(&g, grid);
    // 3 m ahead of the agent, 3 m wide, 0.2 m thick.
    let wall = Obstacle::Polygon(rect(8.5, 7.9, 11.5, 8.1));
    let walled = with_env(&g, grid, &facing_north(vec![wall], vec![])).expect("valid");
    // Same wall to the agent's right (world east): ahead is untouched.
    let aside = Obstacle::Polygon(rect(12.9, 3.5, 13.1, 6.5));
    let beside = with_env(&g, grid, &facing_north(vec![aside], vec![])).expect("valid");
    let (free, blocked, side) = (exact_map(&open), exact_map(&walled), exact_map(&beside));
    let behind = (6 + 5, 6);
    assert!(at(&blocked, behind.0, behind.1) > at(&free, behind.0, behind.1));
    assert_eq!(at(&side, behind.0, behind.1), at(&free, behind.0, behind.1));
    assert!(at(&side, 6, 6 - 5) > at(&free, 6, 6 - 5), "right side not blocked");
    let mc = walks(&walled, 20_000, 4);
    assert!(at(&mc, behind.0, behind.1) > at(&free, behind.0, behind.1));
    // Blocked cells and the grassfire baseline honour walls too.
    let cells = Obstacle::Cells((4..=8).map(|r| [9, r]).collect());
    let celled = with_env(&g, grid, &facing_north(vec![cells], vec![])).expect("valid");
    assert!(at(&exact_map(&celled), 11, 6) > at(&free, 11, 6));
    assert!(at(&grassfire(&walled), 11, 6) > at(&grassfire(&open), 11, 6));
}

#[test]
fn a_chasm_is_crossed_only_by_jump_edges() {
    let (run, jump) = (1, 2);
    let g = graph(
        &["run", "jump", "crawl"],
        vec![
            straight(30, 1.5, run),
            arc(30, 1.0, FRAC_PI_2, run),
            arc(30, 1.0, -FRAC_PI_2, run),
            straight(30, 3.0, jump),
        ],
    );
    let grid = GridSpec::square(16.0, 16);
    // Local x from 4.6 to 5.0 m, across the whole grid.
    let chasm = |behavior: &str| {
        let zone =
            TerrainZone { polygon: rect(-10.0, 9.6, 30.0, 10.0), behaviors: vec![behavior.into()] };
        facing_north(vec![], vec![zone])
    };
    let (before, beyond) = ((8 + 2, 8), (8 + 6, 8));
    let jumpable = with_env(&g, grid, &chasm("jump")).expect("valid");
    let crawl_only = with_env(&g, grid, &chasm("crawl")).expect("valid");
    for map in [exact_map(&jumpable), walks(&jumpable, 50_000, 5)] {
        assert!(at(&map, beyond.0, beyond.1).is_finite(), "no jump over the chasm");
        // A jump outside the chasm would reach 1.5 m in about 16 frames.
        let c = at(&map, before.0, before.1);
        assert!((29.0..=30.0).contains(&c), "jumped where no chasm is: {c}");
    }
    let map = exact_map(&crawl_only);
    assert!(at(&map, beyond.0, beyond.1).is_infinite());
    assert!(at(&map, before.0, before.1).is_finite());
}

#[test]
fn alpha_charges_the_distance_from_the_cell_centre() {
    let g = left_walker();
    let grid = GridSpec::square(9.0, 9);
    let plain = exact_map(&unroll(&g, grid));
    let mut req = UnrollRequest::new(&g, 0, grid);
    req.params.alpha = 4.0;
    let weighted = exact_map(&Unroll::new(&req).expect("valid"));
    assert_eq!(at(&weighted, 4, 4), 0.0);
    let mut raised = 0;
    for (p, w) in plain.frames.iter().zip(&weighted.frames) {
        let both_unreached = w.is_infinite() && p.is_infinite();
        assert!((w >= p && w - p <= 4.0 * 0.5 + 1e-9) || both_unreached, "{p} -> {w}");
        raised += usize::from(w > p);
    }
    assert!(raised > 10, "alpha raised only {raised} cells");
}

#[test]
fn cancelling_before_the_start_returns_an_empty_valid_map() {
    let u = unroll(&turner(), GridSpec::square(10.0, 10));
    let cancel = AtomicBool::new(true);
    let mc = monte_carlo(&u, &MonteCarloParams::default(), &cancel).expect("valid");
    assert_eq!(mc.stats.walks, 0);
    assert_eq!(mc.stats.stop, Some(StopReason::Cancelled));
    let ex = exact(&u, &ExactParams::default(), &cancel).expect("valid");
    assert!(ex.stats.cancelled);
    for map in [mc.map, ex.map] {
        assert_eq!(map.frames.len(), 100);
        assert_eq!(map.reached(), 1);
        assert_eq!(at(&map, 5, 5), 0.0);
    }
}

#[test]
fn a_state_cap_truncates_exact_to_a_valid_upper_bound() {
    let u = unroll(&turner(), GridSpec::square(10.0, 10));
    let full = exact_map(&u);
    let params = ExactParams { max_states: 50, ..ExactParams::default() };
    let capped = exact(&u, &params, &AtomicBool::new(false)).expect("valid");
    assert!(capped.stats.truncated);
    assert_eq!(capped.stats.states, 50);
    assert!(capped.map.reached() < full.reached());
    // Every value is a real walk's: no faster than top speed allows.
    let step = u.top_speed() / FPS;
    for map in [&capped.map, &full] {
        for row in 0..10 {
            for col in 0..10 {
                let (x, y) = map.grid.cell_center(col, row);
                let near = (x.abs() - 0.5).max(0.0).hypot((y.abs() - 0.5).max(0.0));
                assert!(at(map, col, row) >= near / step - 1e-9, "({col}, {row})");
            }
        }
    }
}

#[test]
fn time_budget_and_progress_stop_and_report() {
    let u = unroll(&turner(), GridSpec::square(10.0, 10));
    let params = MonteCarloParams {
        patience: None,
        max_walks: None,
        time_limit: Some(Duration::from_millis(30)),
        ..MonteCarloParams::default()
    };
    let mut seen = Vec::new();
    let out = monte_carlo_with_progress(&u, &params, &AtomicBool::new(false), |s, m| {
        seen.push((s.walks, m.reached()));
    })
    .expect("valid");
    assert_eq!(out.stats.stop, Some(StopReason::TimeBudget));
    assert!(out.stats.seconds >= 0.03);
    assert!(seen.windows(2).all(|w| w[0].0 < w[1].0 && w[0].1 <= w[1].1));
    assert_eq!(seen.last().map(|s| s.0), Some(out.stats.walks));
}

fn field_of(r: Result<impl Sized, CostMapError>) -> String {
    match r {
        Err(CostMapError::InvalidParameter { field, .. }) => field,
        Err(e) => format!("other error: {e}"),
        Ok(_) => "accepted".into(),
    }
}

#[test]
fn each_bad_parameter_names_its_field() {
    let g = turner();
    let good = GridSpec::square(10.0, 10);
    let grid = |f: fn(&mut GridSpec)| {
        let mut s = good;
        f(&mut s);
        field_of(Unroll::new(&UnrollRequest::new(&g, 0, s)))
    };
    assert_eq!(grid(|s| s.cell_size_m = 0.0), "grid.cell_size_m");
    assert_eq!(grid(|s| s.cell_size_m = -1.0), "grid.cell_size_m");
    assert_eq!(grid(|s| s.cell_size_m = f64::NAN), "grid.cell_size_m");
    assert_eq!(grid(|s| s.cells_x = 0), "grid.cells_x");
    assert_eq!(grid(|s| s.cells_y = 5000), "grid.cells_y");
    assert_eq!(grid(|s| s.origin = [10, 0]), "grid.origin");
    let params = |alpha: f64, depth: Option<u32>| {
        let mut req = UnrollRequest::new(&g, 0, good);
        req.params.alpha = alpha;
        req.params.max_depth_frames = depth;
        field_of(Unroll::new(&req))
    };
    assert_eq!(params(f64::NAN, None), "alpha");
    assert_eq!(params(-1.0, None), "alpha");
    assert_eq!(params(0.0, Some(0)), "max_depth_frames");

    let unknown = Unroll::new(&UnrollRequest::new(&g, 3, good)).map(|_| ());
    assert!(
        matches!(&unknown, Err(CostMapError::UnknownBehavior { known, .. }) if known == &["walk"])
    );
    let by_name = behavior_by_name(&g, "sprint");
    assert!(matches!(&by_name, Err(e) if e.to_string().contains("walk")));

    let env = |e: Environment| field_of(with_env(&g, good, &e));
    let nan = Environment { start: GroundPose::new(f64::NAN, 0.0, 0.0), ..Environment::default() };
    assert_eq!(env(nan), "environment.start");
    let thin = Obstacle::Polygon(Polygon { vertices: vec![[0.0, 0.0], [1.0, 1.0]] });
    assert_eq!(
        env(Environment { obstacles: vec![thin], ..Environment::default() }),
        "environment.obstacles[0]"
    );
    let off = Obstacle::Cells(vec![[10, 0]]);
    assert_eq!(
        env(Environment { obstacles: vec![off], ..Environment::default() }),
        "environment.obstacles[0]"
    );
    let around = Obstacle::Polygon(rect(9.0, 4.0, 11.0, 6.0));
    let inside = with_env(&g, good, &facing_north(vec![Obstacle::Cells(vec![]), around], vec![]));
    assert!(matches!(inside, Err(CostMapError::StartInsideObstacle { obstacle: 1 })));
    let zone = TerrainZone { polygon: rect(0.0, 0.0, 1.0, 1.0), behaviors: vec!["fly".into()] };
    let bad_zone = with_env(&g, good, &facing_north(vec![], vec![zone]));
    assert!(matches!(bad_zone, Err(CostMapError::UnknownBehavior { .. })));

    let u = unroll(&g, good);
    let mc = |p: MonteCarloParams| field_of(monte_carlo(&u, &p, &AtomicBool::new(false)));
    let none = MonteCarloParams { patience: None, max_walks: None, time_limit: None, seed: 0 };
    assert_eq!(mc(MonteCarloParams { max_walks: Some(0), ..none }), "max_walks");
    assert_eq!(mc(MonteCarloParams { patience: Some(0), ..none }), "patience");
    assert_eq!(mc(MonteCarloParams { time_limit: Some(Duration::ZERO), ..none }), "time_limit");
    assert_eq!(mc(none), "patience");
    let ex = |p: ExactParams| field_of(exact(&u, &p, &AtomicBool::new(false)));
    let default = ExactParams::default();
    assert_eq!(ex(ExactParams { heading_bins: 0, ..default }), "heading_bins");
    assert_eq!(ex(ExactParams { subdivision: 0, ..default }), "subdivision");
    assert_eq!(ex(ExactParams { max_states: 0, ..default }), "max_states");
    assert_eq!(ex(ExactParams { min_lattice_m: f64::NAN, ..default }), "min_lattice_m");

    let mut broken = g.clone();
    broken.edges[1].path.pop();
    let r = Unroll::new(&UnrollRequest::new(&broken, 0, good)).map(|_| ());
    assert!(matches!(r, Err(CostMapError::InvalidGraph { edge: 1, .. })));
    let mut still = g.clone();
    still.edges.iter_mut().for_each(|e| e.labels = 0);
    let r = Unroll::new(&UnrollRequest::new(&still, 0, good)).map(|_| ());
    assert!(matches!(r, Err(CostMapError::EmptyBehavior(b)) if b == "walk"));
}
