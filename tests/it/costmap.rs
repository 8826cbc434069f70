//! Cost maps on hand-built motion graphs whose answers are known exactly:
//! a straight walker at 1.5 m/s (20 frames per meter at 30 fps), quarter
//! circle turns, walls, a chasm only a jump crosses.

use std::f64::consts::{FRAC_PI_2, PI, SQRT_2};
use std::time::{Duration, Instant};

use crate::support::mean_gap;
use motioncost::costmap::embed::{QueryError, path_cost};
use motioncost::costmap::grassfire::CELLS_PER_UNIT;
use motioncost::costmap::monte_carlo::FRAMES_PER_UNIT;
use motioncost::costmap::reach::{Actor, ReachParams, reach_first};
use motioncost::costmap::{
    Algorithm, CostMap, CostMapError, Environment, ExactParams, GridSpec, MapLimits, MapRequest,
    MonteCarloParams, Obstacle, Polygon, StopReason, TerrainZone, Unroll, UnrollParams,
    UnrollRequest, behavior_by_name, compute_map, exact, grassfire, monte_carlo,
    monte_carlo_with_progress,
};
use motioncost::graph::{ClipInfo, Edge, EdgeKind, GroundPose, MotionGraph, Node};
use motioncost::{Control, ErrorKind, Interrupted, WorkBudget};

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

pub(crate) fn straight(frames: u32, meters: f64, labels: u64) -> Edge {
    clip(frames, labels, move |u| GroundPose::new(u * meters, 0.0, 0.0))
}

/// A turn through `angle` (counter-clockwise positive) on a circle.
pub(crate) fn arc(frames: u32, radius: f64, angle: f64, labels: u64) -> Edge {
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
        mirror: false,
        endurance: None,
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

pub(crate) fn turner() -> MotionGraph {
    let mut g = left_walker();
    g.edges.push(arc(30, 1.0, -FRAC_PI_2, 1));
    g.edges.push(arc(20, 0.6, PI, 1));
    g
}

fn unroll(g: &MotionGraph, grid: GridSpec) -> Unroll {
    Unroll::new(&UnrollRequest::new(g, 0, grid)).expect("valid request")
}

fn exact_map(u: &Unroll) -> CostMap {
    exact(u, &ExactParams::default(), &Control::new()).expect("valid").map
}

fn walks(u: &Unroll, n: u64, seed: u64) -> CostMap {
    let params = MonteCarloParams { seed, patience: None, max_walks: Some(n), time_limit: None };
    monte_carlo(u, &params, &Control::new()).expect("valid").map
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
        pool.install(|| monte_carlo(&u, &params, &Control::new()).expect("valid"))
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
    let cancelled = Control::new();
    cancelled.cancel();
    let past = Control::new().with_deadline(Instant::now() - Duration::from_millis(1));
    for (control, why) in
        [(cancelled, Interrupted::Cancelled), (past, Interrupted::DeadlineExceeded)]
    {
        let mc = monte_carlo(&u, &MonteCarloParams::default(), &control).expect("valid");
        assert_eq!(mc.stats.walks, 0);
        assert_eq!(mc.stats.stop, Some(StopReason::Interrupted(why)));
        let ex = exact(&u, &ExactParams::default(), &control).expect("valid");
        assert_eq!(ex.stats.interrupted, Some(why));
        for map in [mc.map, ex.map] {
            assert_eq!(map.frames.len(), 100);
            assert_eq!(map.reached(), 1);
            assert_eq!(at(&map, 5, 5), 0.0);
        }
    }
}

#[test]
fn cancelling_from_another_thread_stops_long_runs_at_once() {
    // A fine map with a deep bound: minutes of walking or searching.
    let grid = GridSpec::square(1000.0, 1000);
    let u = Unroll::new(&UnrollRequest {
        params: UnrollParams { max_depth_frames: Some(100_000), ..UnrollParams::default() },
        ..UnrollRequest::new(&turner(), 0, grid)
    })
    .expect("valid request");
    let mc = MonteCarloParams { patience: None, max_walks: Some(u64::MAX), ..Default::default() };
    for algorithm in ["monte-carlo", "exact"] {
        let control = Control::new();
        let remote = control.clone();
        let began = Instant::now();
        let canceller = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(100));
            remote.cancel();
        });
        let interrupted = match algorithm {
            "exact" => {
                exact(&u, &ExactParams::default(), &control).expect("valid").stats.interrupted
            }
            _ => match monte_carlo(&u, &mc, &control).expect("valid").stats.stop {
                Some(StopReason::Interrupted(why)) => Some(why),
                _ => None,
            },
        };
        canceller.join().expect("canceller");
        assert_eq!(interrupted, Some(Interrupted::Cancelled), "{algorithm}");
        // No timing assertion (CI machines vary); a stuck run would hang the
        // suite, which is the failure this guards against.
        eprintln!("{algorithm} stopped {:?} after the start", began.elapsed());
    }
}

/// A control charging a budget of `limit` units.
fn budgeted(limit: u64) -> Control {
    Control::new().with_budget(WorkBudget::new(limit))
}

fn spent(control: &Control) -> u64 {
    control.budget().expect("a budget").spent()
}

/// Every algorithm charges its work in the units of `motioncost::control`,
/// deterministically: a budget of exactly what a run did is enough, and
/// one unit less stops it, wherever its periodic charges fell.
#[test]
fn a_map_costs_exactly_its_work_and_one_unit_less_stops_it() {
    let g = turner();
    let u = unroll(&g, GridSpec::square(20.0, 20));

    let free = exact(&u, &ExactParams::default(), &Control::new()).expect("valid").stats;
    assert!(free.expansions > 1024 && !free.expansions.is_multiple_of(1024), "{}", free.expansions);
    let enough = budgeted(free.expansions);
    let ex = exact(&u, &ExactParams::default(), &enough).expect("valid");
    assert_eq!((ex.stats.interrupted, spent(&enough)), (None, free.expansions));
    let short = budgeted(free.expansions - 1);
    let ex = exact(&u, &ExactParams::default(), &short).expect("valid");
    assert_eq!(ex.stats.interrupted, Some(Interrupted::OverBudget));

    let params =
        MonteCarloParams { seed: 3, patience: None, max_walks: Some(20_000), time_limit: None };
    let walked = monte_carlo(&u, &params, &Control::new()).expect("valid").stats;
    let units = walked.frames / FRAMES_PER_UNIT;
    assert!(units > 1, "{walked:?}");
    let enough = budgeted(units);
    let mc = monte_carlo(&u, &params, &enough).expect("valid");
    assert_eq!((mc.stats.stop, spent(&enough)), (Some(StopReason::WalkBudget), units));
    assert_eq!(mc.map, walks(&u, 20_000, 3), "the budget changes nothing it allows");
    let mc = monte_carlo(&u, &params, &budgeted(units - 1)).expect("valid");
    assert_eq!(mc.stats.stop, Some(StopReason::Interrupted(Interrupted::OverBudget)));

    // Through the one entry point: grassfire charges its grid up front, and
    // a run over budget is no map at all, a ResourceExhausted error.
    let fire = request(Algorithm::Grassfire).validate(&g, g.digest(), &MapLimits::default());
    let fire = fire.expect("valid request");
    let cells = 100u64.div_ceil(CELLS_PER_UNIT);
    compute_map(&g, &fire, &budgeted(cells)).expect("a grassfire within its budget");
    let over = compute_map(&g, &fire, &budgeted(cells - 1)).unwrap_err();
    assert!(matches!(over, CostMapError::Interrupted(Interrupted::OverBudget)), "{over:?}");
    assert_eq!(motioncost::Error::from(over).kind(), ErrorKind::ResourceExhausted);
    eprintln!(
        "a 20 m turner map: {} expansions, {} units of walks; a 10x10 grassfire: {cells}",
        free.expansions, units
    );
}

#[test]
fn a_memory_cap_truncates_exact_to_a_valid_upper_bound() {
    let u = unroll(&turner(), GridSpec::square(10.0, 10));
    let full = exact(&u, &ExactParams::default(), &Control::new()).expect("valid");
    assert!(!full.stats.truncated);
    let full = full.map;
    let limits = MapLimits { memory_bytes: 64 << 10, ..MapLimits::default() };
    let tight = Unroll::new(&UnrollRequest {
        limits,
        ..UnrollRequest::new(&turner(), 0, GridSpec::square(10.0, 10))
    })
    .expect("valid request");
    let capped = exact(&tight, &ExactParams::default(), &Control::new()).expect("valid");
    assert!(capped.stats.truncated);
    assert!(capped.stats.states > 0);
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
    let out = monte_carlo_with_progress(&u, &params, &Control::new(), |s, m| {
        seen.push((s.walks, m.reached()));
    })
    .expect("valid");
    assert_eq!(out.stats.stop, Some(StopReason::TimeBudget));
    assert!(!StopReason::TimeBudget.reproducible());
    assert!(out.stats.seconds >= 0.03);
    // A round the clock cuts before its first walk adds none, so counts may
    // repeat; they never fall.
    assert!(seen.windows(2).all(|w| w[0].0 <= w[1].0 && w[0].1 <= w[1].1));
    assert_eq!(seen.last().map(|s| s.0), Some(out.stats.walks));
}

/// The field an error names, or `limit NAME` for a limit.
fn field_of(r: Result<impl Sized, CostMapError>) -> String {
    match r {
        Err(CostMapError::InvalidParameter { field, .. }) => field,
        Err(CostMapError::Limit(l)) => format!("limit {}", l.limit),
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
    assert_eq!(grid(|s| s.cells_y = 5000), "limit max_cells_per_side");
    assert_eq!(grid(|s| s.cell_size_m = 0.001), "limit min_cell_m");
    assert_eq!(grid(|s| s.cell_size_m = 200.0), "limit max_side_m");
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
    assert_eq!(params(0.0, Some(u32::MAX)), "limit max_depth_frames");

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
    let mc = |p: MonteCarloParams| field_of(monte_carlo(&u, &p, &Control::new()));
    let none = MonteCarloParams { patience: None, max_walks: None, time_limit: None, seed: 0 };
    assert_eq!(mc(MonteCarloParams { max_walks: Some(0), ..none }), "max_walks");
    assert_eq!(mc(MonteCarloParams { patience: Some(0), ..none }), "patience");
    assert_eq!(mc(MonteCarloParams { time_limit: Some(Duration::ZERO), ..none }), "time_limit");
    assert_eq!(mc(none), "patience");
    let ex = |p: ExactParams| field_of(exact(&u, &p, &Control::new()));
    let default = ExactParams::default();
    assert_eq!(ex(ExactParams { heading_bins: 0, ..default }), "heading_bins");
    assert_eq!(ex(ExactParams { subdivision: 0, ..default }), "subdivision");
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

fn request(algorithm: Algorithm) -> MapRequest {
    MapRequest {
        behavior: "walk".into(),
        grid: GridSpec::square(10.0, 10),
        params: UnrollParams::default(),
        algorithm,
        environment: None,
        motion: None,
    }
}

#[test]
fn a_validated_request_keys_everything_that_determines_its_map() {
    let g = turner();
    let limits = MapLimits::default();
    let key = |r: &MapRequest| r.validate(&g, g.digest(), &limits).expect("valid").key();
    let exact = request(Algorithm::Exact(ExactParams::default()));
    let mc = MonteCarloParams { seed: 3, ..MonteCarloParams::default() };
    let walks = request(Algorithm::MonteCarlo(mc));
    assert_eq!(key(&exact), key(&exact.clone()), "equal requests, equal keys");
    let mut negative_zero = exact.clone();
    negative_zero.params.alpha = -0.0;
    assert_eq!(key(&negative_zero), key(&exact), "-0 is 0");
    let open_ended = request(Algorithm::MonteCarlo(MonteCarloParams { max_walks: None, ..mc }));
    let capped = MonteCarloParams { max_walks: Some(limits.max_walks), ..mc };
    assert_eq!(key(&open_ended), key(&request(Algorithm::MonteCarlo(capped))));
    // Each of these changes the map, so each changes the key.
    let mut changed: Vec<MapRequest> = Vec::new();
    let mut with = |f: &dyn Fn(&mut MapRequest)| {
        let mut r = exact.clone();
        f(&mut r);
        changed.push(r);
    };
    with(&|r| r.grid.cells_x = 11);
    with(&|r| r.grid.cell_size_m = 1.5);
    with(&|r| r.grid.origin = [0, 0]);
    with(&|r| r.params.alpha = 0.5);
    with(&|r| r.params.max_depth_frames = Some(90));
    with(&|r| r.algorithm = Algorithm::Grassfire);
    with(&|r| {
        r.algorithm = Algorithm::Exact(ExactParams { heading_bins: 64, ..Default::default() })
    });
    with(&|r| r.environment = Some(facing_north(vec![Obstacle::Cells(vec![[0, 0]])], vec![])));
    changed.push(walks.clone());
    let other_seed = MonteCarloParams { seed: 4, ..mc };
    changed.push(request(Algorithm::MonteCarlo(other_seed)));
    let mut keys: Vec<_> = changed.iter().map(&key).collect();
    keys.push(key(&exact));
    let distinct: std::collections::HashSet<_> = keys.iter().collect();
    assert_eq!(distinct.len(), keys.len(), "every change gives its own key");
    // The graph and the memory budget determine the map too.
    let mut other = g.clone();
    other.edges.pop();
    assert_ne!(exact.validate(&other, other.digest(), &limits).expect("valid").key(), key(&exact));
    let small = MapLimits { memory_bytes: 1 << 20, ..limits };
    assert_ne!(exact.validate(&g, g.digest(), &small).expect("valid").key(), key(&exact));
}

#[test]
fn validation_refuses_what_a_run_would_refuse_and_names_limits() {
    let g = turner();
    let limits = MapLimits::default();
    let check = |r: &MapRequest| field_of(r.validate(&g, g.digest(), &limits));
    let mut bad = request(Algorithm::Exact(ExactParams { subdivision: 9, ..Default::default() }));
    assert_eq!(check(&bad), "subdivision");
    bad.algorithm =
        Algorithm::MonteCarlo(MonteCarloParams { max_walks: Some(u64::MAX), ..Default::default() });
    assert_eq!(check(&bad), "limit max_walks");
    bad.algorithm = Algorithm::Grassfire;
    bad.grid.cells_x = 100_000;
    assert_eq!(check(&bad), "limit max_cells_per_side");
    let mut sprint = request(Algorithm::Grassfire);
    sprint.behavior = "sprint".into();
    assert!(matches!(
        sprint.validate(&g, g.digest(), &limits),
        Err(CostMapError::UnknownBehavior { .. })
    ));
    let env = |e: Environment| {
        let mut r = request(Algorithm::Grassfire);
        r.environment = Some(e);
        check(&r)
    };
    let far = Obstacle::Polygon(rect(100.0, 100.0, 101.0, 101.0));
    assert_eq!(env(facing_north(vec![far.clone(); 1025], vec![])), "limit max_obstacles");
    let many = Polygon { vertices: (0..70_000).map(|i| [100.0 + i as f64, 100.0]).collect() };
    assert_eq!(env(facing_north(vec![Obstacle::Polygon(many)], vec![])), "limit max_vertices");
    let zone =
        TerrainZone { polygon: rect(100.0, 100.0, 101.0, 101.0), behaviors: vec!["walk".into()] };
    assert_eq!(env(facing_north(vec![], vec![zone; 65])), "limit max_zones");
    let cells = Obstacle::Cells(vec![[0, 0]; 2_000_000]);
    assert_eq!(env(facing_north(vec![cells], vec![])), "limit max_blocked_cells");
    let around = Obstacle::Polygon(rect(9.0, 4.0, 11.0, 6.0));
    let mut inside = request(Algorithm::Grassfire);
    inside.environment = Some(facing_north(vec![around], vec![]));
    assert!(matches!(
        inside.validate(&g, g.digest(), &limits),
        Err(CostMapError::StartInsideObstacle { obstacle: 0 })
    ));
}

#[test]
fn a_map_with_obstacles_is_read_only_where_it_was_computed() {
    let g = turner();
    let env = facing_north(vec![Obstacle::Polygon(rect(8.0, 7.0, 12.0, 7.5))], vec![]);
    let mut walled = request(Algorithm::Exact(ExactParams::default()));
    walled.environment = Some(env.clone());
    let valid = walled.validate(&g, g.digest(), &MapLimits::default()).expect("valid");
    let map = compute_map(&g, &valid, &Control::new()).expect("map").map;
    assert_eq!(map.anchor, Some(env.start));
    let ahead = (10.0, 9.0);
    assert!(path_cost(&map, env.start, ahead).expect("at its anchor").is_some());
    let elsewhere = GroundPose::new(0.0, 0.0, 0.0);
    assert!(matches!(path_cost(&map, elsewhere, ahead), Err(QueryError::Anchored { .. })));
    let me = Actor { map: &map, pose: elsewhere };
    let err = reach_first(me, &[], &ReachParams::default()).expect_err("moved map");
    assert!(err.to_string().contains("holds only there"), "{err}");
    // An environment with nothing in it leaves the map open.
    let mut empty = request(Algorithm::Grassfire);
    empty.environment = Some(facing_north(vec![], vec![]));
    let valid = empty.validate(&g, g.digest(), &MapLimits::default()).expect("valid");
    assert_eq!(compute_map(&g, &valid, &Control::new()).expect("map").map.anchor, None);
}

#[test]
fn compute_map_answers_an_interrupted_run_with_an_error_not_a_partial_map() {
    let g = turner();
    let valid = request(Algorithm::Exact(ExactParams::default()))
        .validate(&g, g.digest(), &MapLimits::default())
        .expect("valid");
    let control = Control::new();
    control.cancel();
    let err = compute_map(&g, &valid, &control).expect_err("cancelled");
    assert!(matches!(err, CostMapError::Interrupted(Interrupted::Cancelled)));
    assert_eq!(motioncost::Error::from(err).kind(), motioncost::ErrorKind::Cancelled);
    let late = Control::new().with_deadline(Instant::now());
    let err = compute_map(&g, &valid, &late).expect_err("late");
    assert_eq!(motioncost::Error::from(err).kind(), motioncost::ErrorKind::DeadlineExceeded);
}
