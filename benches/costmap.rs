//! Cost-map throughput on the soldier graph built from the bundled CMU
//! subject-16 walks and runs (DESIGN.md §3-4): Monte Carlo walks/s, exact
//! and grassfire seconds, Monte Carlo's time to the exact map, reach-first
//! cells/s and path-cost lookups/s, next to the reference figures of a
//! numpy version of the paper's Monte Carlo measured on this machine.
//!
//! Run: `cargo bench --bench costmap` (release profile, the default rayon
//! pool). It takes about two minutes. `COSTMAP_BENCH=walk-rate` prints only
//! the Monte Carlo walks/s rows (a few seconds), for iterating on the walk
//! loop; `COSTMAP_BENCH=exact`, `goal` and `endurance` only those rows
//! (`endurance` with a 400 m map of 4 m cells too).

#[path = "../tests/it/support/mod.rs"]
mod support;

use std::f64::consts::PI;
use std::hint::black_box;
use std::time::{Duration, Instant};

use motioncost::Control;
use motioncost::costmap::embed::Embedding;
use motioncost::costmap::motion::MotionState;
use motioncost::costmap::reach::{
    Actor, DEFAULT_SPREAD_S, Noisy, ReachParams, Rule, Scoring, reach_first, reach_first_noisy,
};
use motioncost::costmap::{
    Algorithm, CostMap, Environment, ExactParams, GridSpec, MapLimits, MapRequest,
    MonteCarloParams, MonteCarloStats, Obstacle, Polygon, Unroll, UnrollParams, UnrollRequest,
    compute_map, compute_map_over, exact, exact_at, grassfire, monte_carlo, planning_graph,
};
use motioncost::graph::build::{BuildParams, build, prepare};
use motioncost::graph::{Endurance, GroundPose, MotionGraph};
use motioncost::mocap::LengthUnit;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// The paper's map: 50 ft on a side.
const MAP_M: f64 = 15.24;
const BEHAVIORS: [&str; 2] = ["walk", "run"];
/// A numpy version of the paper's Monte Carlo on a graph of the same
/// walking clips, 50-frame walks/s on this machine; plain Python loops.
const NUMPY_WALKS_PER_S: f64 = 200_000.0;
const PYTHON_WALKS_PER_S: f64 = 28_000.0;
const TARGET_WALKS_PER_S: f64 = 20.0 * NUMPY_WALKS_PER_S;
/// Walks in a row without improvement that count as converged.
const PATIENCE: u64 = 100_000;
/// Cap on one 100×100 Monte Carlo run (walk does not converge within
/// minutes); it keeps the whole bench under two minutes.
const MC_100_LIMIT: Duration = Duration::from_secs(15);
/// A finer discretization than the default, to show what exact needs to
/// reach Monte Carlo's converged map on the real graph. Only run: walk
/// at this setting takes minutes.
const FINE: ExactParams = ExactParams { heading_bins: 128, subdivision: 4, min_lattice_m: 0.0 };

/// The soldier graph: every `samples/cmu-16` clip, labelled by its sidecar.
fn soldier() -> MotionGraph {
    let paths = support::sample_clips("cmu-16", None);
    let clips: Vec<_> = paths
        .iter()
        .map(|p| (support::load_clip(p, LengthUnit::Auto).expect("sample loads"), Vec::new()))
        .collect();
    let (prepared, behaviors) =
        prepare(&clips, &BuildParams::default().validate().expect("valid build params"))
            .expect("prepare");
    let params = BuildParams { class: "soldier".into(), ..BuildParams::default() };
    build(&prepared, behaviors, &params.validate().expect("valid build params"), &Control::new())
        .expect("build")
        .0
}

fn unroll(graph: &MotionGraph, behavior: usize, cells: usize, depth: Option<u32>) -> Unroll {
    let planning = planning_graph(graph, behavior, None);
    let params = UnrollParams { max_depth_frames: depth, ..UnrollParams::default() };
    let grid = GridSpec::square(MAP_M, cells);
    Unroll::new(&UnrollRequest { params, ..UnrollRequest::new(&planning, behavior, grid) })
        .expect("valid request")
}

fn never() -> Control {
    Control::new()
}

/// Monte Carlo with a walk budget, doubled until a run lasts at least 1 s.
fn walk_rate(u: &Unroll) -> MonteCarloStats {
    let mut walks = 1 << 16;
    loop {
        let params =
            MonteCarloParams { max_walks: Some(walks), patience: None, ..Default::default() };
        let stats = monte_carlo(u, &params, &never()).expect("monte carlo").stats;
        if stats.seconds >= 1.0 || walks >= 1 << 32 {
            return stats;
        }
        walks *= 2;
    }
}

/// A map, how long it took, and what the algorithm reports.
struct Run {
    name: String,
    map: CostMap,
    seconds: f64,
    detail: String,
}

fn exact_run(u: &Unroll, name: &str, params: &ExactParams) -> Run {
    let out = exact(u, params, &never()).expect("exact");
    let s = out.stats;
    let truncated = if s.truncated { ", TRUNCATED at the memory budget" } else { "" };
    Run {
        name: name.into(),
        map: out.map,
        seconds: s.seconds,
        detail: format!("{} states, {} expansions{truncated}", s.states, s.expansions),
    }
}

/// The exact search's figures (issue 19): the walk map on the paper's
/// grid, 100 × 100 and 40 × 40 of 0.5 m, on every thread and on one, with
/// the memory each held; then a reach-first on a 30 m field of 1 m cells
/// whose agent (running) and opponent (walking) each move their own way,
/// from nothing cached: two conditioned maps and their two floors.
fn exact_rows(graph: &MotionGraph) {
    let walk = graph.behavior_index("walk").expect("walk");
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("pool");
    for (case, side_m, cells) in [
        ("walk paper grid", MAP_M, 10),
        ("walk 100x100", MAP_M, 100),
        ("walk 40x40 0.5 m", 20.0, 40),
    ] {
        let planning = planning_graph(graph, walk, None);
        let grid = GridSpec::square(side_m, cells);
        let u = Unroll::new(&UnrollRequest::new(&planning, walk, grid)).expect("valid");
        let params = ExactParams::default();
        for threads in [rayon::current_num_threads(), 1] {
            let run = || exact(&u, &params, &never()).expect("exact");
            // The better of two runs: the first pays for the allocator's
            // first touches.
            let out = (0..2)
                .map(|_| if threads == 1 { one.install(run) } else { run() })
                .min_by(|a, b| a.stats.seconds.total_cmp(&b.stats.seconds))
                .expect("runs");
            let s = &out.stats;
            let notes = format!(
                "{threads} threads; {} states, {} expansions, {:.0} MB held{}",
                s.states,
                s.expansions,
                s.memory_bytes as f64 / 1e6,
                if s.truncated { ", TRUNCATED" } else { "" }
            );
            row("exact", case, format!("{:.3}", s.seconds), "s", &notes);
        }
    }
    let started = Instant::now();
    let field = GridSpec::square(30.0, 30);
    let mut split = Vec::new();
    let mut conditioned = |behavior: &str, speed_mps: f64| {
        let request = MapRequest {
            behavior: behavior.into(),
            grid: field,
            params: UnrollParams::default(),
            algorithm: Algorithm::Exact(ExactParams::default()),
            environment: None,
            motion: Some(MotionState::at_speed(speed_mps)),
        };
        let limits = MapLimits::default();
        let valid = request.validate(graph, graph.digest(), &limits).expect("valid");
        // As the service makes them: the floor (the map from any state, which
        // later calls find cached), then the conditioned map over it.
        let free = valid.unconditioned().expect("a conditioned exact map has a floor");
        let free = free.validate(graph, graph.digest(), &limits).expect("valid");
        let timed = Instant::now();
        let floor = compute_map(graph, &free, &never()).expect("floor");
        let floor_s = timed.elapsed().as_secs_f64();
        let timed = Instant::now();
        let map = compute_map_over(graph, &valid, Some(&floor), &never()).expect("map").map;
        let map_s = timed.elapsed().as_secs_f64();
        split.push(format!("{behavior} {map_s:.2} s over a floor of {floor_s:.2} s"));
        map
    };
    let (agent, opponent) = (conditioned("run", 3.5), conditioned("walk", 1.2));
    let params = ReachParams {
        action_s: 0.5,
        margin_s: 0.2,
        scoring: Scoring::NearTarget { x: 10.0, y: 0.0 },
    };
    let found = reach_first(
        Actor { map: &agent, pose: GroundPose::default() },
        &[Actor { map: &opponent, pose: GroundPose::new(6.0, 4.0, PI) }],
        &params,
    )
    .expect("reach");
    let notes = format!(
        "agent run at 3.5 m/s, opponent walk at 1.2 m/s; 4 exact maps: {}; {} qualifying cells",
        split.join(", "),
        found.cells.len()
    );
    let secs = format!("{:.3}", started.elapsed().as_secs_f64());
    row("reach first, first call", "30 m, 1 m cells", secs, "s", &notes);
}

/// What endurance costs the exact search (issue 22): the run map on the
/// paper's grid without it, and with it for a fresh and a spent soldier
/// (the preset, which subject 16's jogs rarely exceed, and a soldier
/// long past fresh, CS 2.5 m/s and 40 m of reserve, which they often
/// do); with `long`, also a 400 m map of 4 m cells, where the reserve
/// runs out.
fn endurance_rows(graph: &MotionGraph, long: bool) {
    let run = graph.behavior_index("run").expect("run");
    let spent = Endurance { critical_speed_mps: 2.5, reserve_m: 40.0, recovery_tau_s: None };
    let mut cases = vec![(MAP_M, 10)];
    if long {
        cases.push((400.0, 100));
    }
    for (side_m, cells) in cases {
        let grid = GridSpec::square(side_m, cells);
        let mut untiring = None;
        for (name, endurance, reserve_fraction) in [
            ("none", None, 1.0),
            ("soldier, fresh", Some(Endurance::SOLDIER), 1.0),
            ("soldier, spent", Some(Endurance::SOLDIER), 0.0),
            ("CS 2.5 D' 40, fresh", Some(spent), 1.0),
            ("CS 2.5 D' 40, spent", Some(spent), 0.0),
        ] {
            let tiring = MotionGraph { endurance, ..graph.clone() };
            let planning = planning_graph(&tiring, run, None);
            let params = UnrollParams { reserve_fraction, ..UnrollParams::default() };
            let request = UnrollRequest { params, ..UnrollRequest::new(&planning, run, grid) };
            let u = Unroll::new(&request).expect("valid");
            let out = (0..2)
                .map(|_| exact(&u, &ExactParams::default(), &never()).expect("exact"))
                .min_by(|a, b| a.stats.seconds.total_cmp(&b.stats.seconds))
                .expect("runs");
            let s = &out.stats;
            let base = *untiring.get_or_insert(s.seconds);
            let notes = format!(
                "{name}: {:.2}x untiring; {} states, {} expansions, {:.0} MB held, mean {:.2} s{}",
                s.seconds / base,
                s.states,
                s.expansions,
                s.memory_bytes as f64 / 1e6,
                out.map.frames.iter().sum::<f64>() / out.map.frames.len() as f64 / graph.fps,
                if s.truncated { ", TRUNCATED" } else { "" }
            );
            let case = format!("run {side_m} m/{cells}");
            row("exact, endurance", &case, format!("{:.3}", s.seconds), "s", &notes);
        }
    }
}

/// The goal-directed search (issue 20): one cell's exact cost from a pose
/// of its own, for targets 2–12 m away on a 30 m map of 1 m cells, on
/// open ground and among 100 random boxes; one query per thread at a
/// time, as a stream's queries run.
fn goal_rows(graph: &MotionGraph) {
    let mut rng = ChaCha8Rng::seed_from_u64(20);
    let boxes: Vec<Obstacle> = (0..100)
        .map(|_| {
            let (x, y) = (rng.random_range(-25.0..25.0), rng.random_range(-25.0..25.0));
            let (w, h) = (rng.random_range(0.3..3.0), rng.random_range(0.3..3.0));
            Obstacle::Polygon(Polygon {
                vertices: vec![[x, y], [x + w, y], [x + w, y + h], [x, y + h]],
            })
        })
        .collect();
    let grid = GridSpec::square(30.0, 30);
    for behavior in BEHAVIORS {
        let b = graph.behavior_index(behavior).expect("behavior");
        for walls in [false, true] {
            let planning = planning_graph(graph, b, None);
            let queries: Vec<(GroundPose, [f64; 2])> = (0..40)
                .map(|_| {
                    let start = GroundPose::new(
                        rng.random_range(-20.0..20.0),
                        rng.random_range(-20.0..20.0),
                        rng.random_range(-PI..PI),
                    );
                    let (d, a) = (rng.random_range(2.0..12.0), rng.random_range(-PI..PI));
                    (start, [d * a.cos(), d * a.sin()])
                })
                .collect();
            let started = Instant::now();
            let mut runs: Vec<(f64, u64, bool)> = queries
                .par_iter()
                .map(|(start, [dx, dy])| {
                    let env = Environment {
                        start: *start,
                        obstacles: if walls { boxes.clone() } else { Vec::new() },
                        zones: Vec::new(),
                    };
                    let began = Instant::now();
                    let request = UnrollRequest {
                        environment: walls.then_some(&env),
                        ..UnrollRequest::new(&planning, b, grid)
                    };
                    let Ok(u) = Unroll::new(&request) else {
                        return (0.0, 0, false); // a start inside a box
                    };
                    // The target in the map's frame: the start's heading is +x.
                    let (s, c) = start.heading.sin_cos();
                    let (lx, ly) = (c * dx + s * dy, -s * dx + c * dy);
                    let Some((col, row)) = grid.cell_of(lx, ly) else {
                        return (0.0, 0, false);
                    };
                    let cell = grid.index(col, row);
                    let out = exact_at(&u, &ExactParams::default(), cell, &never()).expect("goal");
                    (began.elapsed().as_secs_f64(), out.stats.expansions, out.frames.is_finite())
                })
                .filter(|r| r.0 > 0.0)
                .collect();
            let wall = started.elapsed().as_secs_f64();
            runs.sort_by(|a, b| a.0.total_cmp(&b.0));
            let pct = |p: f64| runs[((runs.len() - 1) as f64 * p) as usize].0 * 1e3;
            let expansions: u64 = runs.iter().map(|r| r.1).sum();
            let notes = format!(
                "{} queries, {:.0} answers/s on {} threads, p90 {:.1} ms, {} expansions/query, {} unreachable",
                runs.len(),
                runs.len() as f64 / wall,
                rayon::current_num_threads(),
                pct(0.9),
                expansions / runs.len().max(1) as u64,
                runs.iter().filter(|r| !r.2).count()
            );
            let case = format!("{behavior}, {}", if walls { "100 boxes" } else { "open" });
            row("path cost p50, 2-12 m", &case, format!("{:.2}", pct(0.5)), "ms", &notes);
        }
    }
}

/// Monte Carlo until `PATIENCE` walks improve nothing (or `limit` passes).
fn converged_run(u: &Unroll, limit: Option<Duration>) -> Run {
    let params = MonteCarloParams {
        patience: Some(PATIENCE),
        max_walks: None,
        time_limit: limit,
        ..Default::default()
    };
    let out = monte_carlo(u, &params, &never()).expect("monte carlo");
    let s = out.stats;
    let stop = s.stop.map_or_else(|| "?".to_owned(), |r| format!("{r:?}"));
    Run {
        name: "monte carlo".into(),
        map: out.map,
        seconds: s.seconds,
        detail: format!("{stop} after {} walks", s.walks),
    }
}

/// `map` against `reference` over the reference's reached cells: cells
/// within one frame, mean gap `map − reference` in frames over cells both
/// reached, and reference cells `map` never reached.
fn agreement(map: &CostMap, reference: &CostMap) -> String {
    let (mut within, mut gap, mut both, mut missed, mut total) = (0, 0.0, 0, 0, 0);
    for (&m, &r) in map.frames.iter().zip(&reference.frames).filter(|(_, r)| r.is_finite()) {
        total += 1;
        if m.is_finite() {
            both += 1;
            gap += m - r;
            within += usize::from((m - r).abs() <= 1.0);
        } else {
            missed += 1;
        }
    }
    let missed = if missed > 0 { format!(", {missed} missed") } else { String::new() };
    format!("{within}/{total} <=1 fr, gap {:+.2} fr{missed}", gap / both.max(1) as f64)
}

/// Every map value is the cost of a real walk, so the cell-wise minimum
/// over all runs is the best map known.
fn best_known(runs: &[Run]) -> CostMap {
    let mut best = runs[0].map.clone();
    for run in &runs[1..] {
        for (b, &f) in best.frames.iter_mut().zip(&run.map.frames) {
            *b = b.min(f);
        }
    }
    best
}

/// Runs `f` until at least `min_s` seconds have passed; returns (runs, s).
fn repeat(min_s: f64, mut f: impl FnMut()) -> (u64, f64) {
    let started = Instant::now();
    let mut runs = 0u64;
    while started.elapsed().as_secs_f64() < min_s {
        f();
        runs += 1;
    }
    (runs, started.elapsed().as_secs_f64())
}

fn row(what: &str, case: &str, value: String, unit: &str, notes: &str) {
    println!("{what:<22} {case:<14} {value:>13} {unit:<9} {notes}");
}

fn main() {
    let started = Instant::now();
    let graph = soldier();
    let index = |name: &str| graph.behavior_index(name).expect("behavior in graph");
    println!(
        "soldier graph (samples/cmu-16, default BuildParams): {} nodes, {} edges, behaviors \
         {:?}; rayon {} threads; map side {MAP_M} m",
        graph.nodes.len(),
        graph.edges.len(),
        graph.behaviors,
        rayon::current_num_threads(),
    );
    println!(
        "reference: numpy Monte Carlo {NUMPY_WALKS_PER_S:.0} 50-frame walks/s, plain Python \
         {PYTHON_WALKS_PER_S:.0}; target >= 20x numpy = {TARGET_WALKS_PER_S:.0} walks/s\n"
    );
    row("what", "case", "value".into(), "unit", "notes");
    println!("{}", "-".repeat(110));

    for name in BEHAVIORS {
        for depth in [Some(50), None] {
            let u = unroll(&graph, index(name), 10, depth);
            let s = walk_rate(&u);
            let rate = s.walks as f64 / s.seconds;
            let what = if depth.is_some() { "MC walks, 50 frames" } else { "MC walks, fill map" };
            let notes = format!(
                "depth {}, {:.1}M frames/s, {:.1}x numpy, {} walks",
                u.depth_frames(),
                s.frames as f64 / s.seconds / 1e6,
                rate / NUMPY_WALKS_PER_S,
                s.walks
            );
            row(what, &format!("{name} 10x10"), format!("{rate:.0}"), "walks/s", &notes);
        }
    }
    if std::env::var("COSTMAP_BENCH").is_ok_and(|v| v == "walk-rate") {
        return;
    }
    if std::env::var("COSTMAP_BENCH").is_ok_and(|v| v == "endurance") {
        endurance_rows(&graph, true);
        return;
    }
    if std::env::var("COSTMAP_BENCH").is_ok_and(|v| v == "goal") {
        goal_rows(&graph);
        return;
    }
    exact_rows(&graph);
    if std::env::var("COSTMAP_BENCH").is_ok_and(|v| v == "exact") {
        return;
    }
    endurance_rows(&graph, false);
    goal_rows(&graph);

    let mut maps100 = Vec::new();
    for name in BEHAVIORS {
        for cells in [10, 100] {
            let u = unroll(&graph, index(name), cells, None);
            let case = format!("{name} {cells}x{cells}");
            let mut runs = vec![exact_run(&u, "exact 32 bins x1", &ExactParams::default())];
            if name == "run" && cells == 10 {
                runs.push(exact_run(&u, "exact 128 bins x4", &FINE));
            }
            runs.push(converged_run(&u, (cells > 10).then_some(MC_100_LIMIT)));
            let best = best_known(&runs);
            for run in &runs {
                let notes = format!(
                    "{}; {} cells; vs exact: {}; vs best known: {}",
                    run.detail,
                    run.map.reached(),
                    agreement(&run.map, &runs[0].map),
                    agreement(&run.map, &best)
                );
                row(&run.name, &case, format!("{:.3}", run.seconds), "s", &notes);
            }
            let (n, secs) = repeat(0.3, || {
                black_box(grassfire(&u));
            });
            row("grassfire", &case, format!("{:.6}", secs / n as f64), "s", "");
            if cells == 100 {
                maps100.push(runs.swap_remove(0).map);
            }
        }
    }

    let [walk_map, run_map] = &maps100[..] else { unreachable!("two behaviors") };
    let agent = Actor { map: run_map, pose: GroundPose::default() };
    let poses = [
        GroundPose::new(4.0, 1.0, PI),
        GroundPose::new(-3.0, 3.0, -1.0),
        GroundPose::new(2.0, -5.0, 2.0),
    ];
    let opponents: Vec<Actor> = poses.iter().map(|&pose| Actor { map: walk_map, pose }).collect();
    let params = ReachParams {
        action_s: 0.5,
        margin_s: 0.2,
        scoring: Scoring::NearTarget { x: 5.0, y: 0.0 },
    };
    for n in [1, 3] {
        let mut qualifying = 0;
        let (runs, secs) = repeat(1.0, || {
            qualifying = reach_first(agent, &opponents[..n], &params).expect("reach").cells.len();
        });
        let cells = (runs as usize * run_map.frames.len()) as f64;
        let notes = format!("run 100x100 exact map vs walk maps; {qualifying} qualifying cells");
        let what = format!("reach first, {n} opp");
        row(&what, "run 100x100", format!("{:.0}", cells / secs), "cells/s", &notes);
    }
    // Noisy arrivals: every reached cell gets its integral (at most 128
    // points per noisy opponent), Spearman's σ for everyone.
    let noisy = |actor| Noisy { actor, spread_s: DEFAULT_SPREAD_S };
    let noisy_opponents: Vec<Noisy> = opponents.iter().copied().map(noisy).collect();
    for n in [1, 3] {
        let mut listed = 0;
        let (runs, secs) = repeat(1.0, || {
            let found = reach_first_noisy(
                noisy(agent),
                &noisy_opponents[..n],
                &params,
                Rule::Probabilistic,
            );
            listed = found.expect("reach").cells.len();
        });
        let cells = (runs as usize * run_map.frames.len()) as f64;
        let notes = format!("as above, sigma {DEFAULT_SPREAD_S} s; {listed} cells listed");
        let what = format!("p_first, {n} opp");
        row(&what, "run 100x100", format!("{:.0}", cells / secs), "cells/s", &notes);
    }

    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let targets: Vec<(f64, f64)> = (0..1 << 20)
        .map(|_| (rng.random_range(-10.0..10.0), rng.random_range(-10.0..10.0)))
        .collect();
    let embeddings: Vec<Embedding> =
        poses.iter().chain([&GroundPose::default()]).map(|&p| Embedding::new(p)).collect();
    let lookups = (embeddings.len() * targets.len()) as f64;
    let sweep = |targets: &[(f64, f64)]| -> usize {
        let reached = |e: &Embedding| {
            targets.iter().filter(|&&t| e.path_cost(run_map, t).is_ok_and(|s| s.is_some())).count()
        };
        embeddings.iter().map(reached).sum()
    };
    let mut reached = 0;
    let (runs, secs) = repeat(1.0, || reached = black_box(sweep(&targets)));
    let notes = format!(
        "Embedding::path_cost, 4 poses x 2^20 targets in +-10 m, {:.0}% reachable",
        reached as f64 / lookups * 100.0
    );
    let rate = format!("{:.0}", runs as f64 * lookups / secs);
    row("path cost, 1 thread", "run 100x100", rate, "lookups/s", &notes);
    let (runs, secs) = repeat(1.0, || {
        black_box(targets.par_chunks(1 << 14).map(sweep).sum::<usize>());
    });
    let what = format!("path cost, {} threads", rayon::current_num_threads());
    let rate = format!("{:.0}", runs as f64 * lookups / secs);
    row(&what, "run 100x100", rate, "lookups/s", "rayon par_chunks of 16384 targets");

    println!(
        "\nMC: seed 0, patience {PATIENCE} walks, 100x100 capped at {} s (TimeBudget = hit the \
         cap). exact: default ExactParams (32 heading bins, subdivision 1, 2 GiB) unless \
         named. <=1 fr: cells within one frame of the reference; gap: mean (map - reference), \
         frames; best known: cell-wise minimum of the maps in the block.\ntotal {:.1} s",
        MC_100_LIMIT.as_secs(),
        started.elapsed().as_secs_f64()
    );
}
