//! Agents that tire (beyond the paper): maps of a class with an
//! endurance, held to the critical-speed model's closed form on a
//! straight course, monotone in the reserve the agent starts with, on
//! long horizons where the reserve runs out, and unchanged to the bit for
//! a class that does not tire.

use std::sync::OnceLock;

use motioncost::Control;
use motioncost::costmap::{
    Algorithm, CostMap, ExactParams, GridSpec, MapLimits, MapOutcome, MapRequest, MonteCarloParams,
    UnrollParams, compute_map,
};
use motioncost::digest::Digest;
use motioncost::graph::build::{BuildParams, build, prepare};
use motioncost::graph::{ClipInfo, Edge, Endurance, MotionGraph, Node};
use motioncost::mocap::LengthUnit;

use crate::support::sample;

const FPS: f64 = 30.0;

/// A straight edge at `speed` m/s for `frames` frames, labelled `run`.
fn straight(speed: f64, frames: u32) -> Edge {
    crate::costmap::straight(frames, speed * f64::from(frames) / FPS, 1)
}

/// One node, a sprint at `top` and a jog at `jog`, a third of a second
/// each, straight ahead for ever.
fn sprinter(top: f64, jog: f64, endurance: Endurance) -> MotionGraph {
    let mut edges = vec![straight(top, 10), straight(jog, 10)];
    for (i, e) in edges.iter_mut().enumerate() {
        e.id = i as u32;
    }
    MotionGraph {
        mirror: false,
        endurance: Some(endurance),
        class: "sprinter".into(),
        fps: FPS,
        window: 10,
        behaviors: vec!["run".into()],
        clips: vec![ClipInfo { name: "synthetic".into(), frames: 1000 }],
        nodes: vec![Node { clip: 0, frame: 0 }],
        edges,
    }
}

fn request(grid: GridSpec, algorithm: Algorithm, reserve_fraction: f64) -> MapRequest {
    MapRequest {
        behavior: "run".into(),
        grid,
        params: UnrollParams { reserve_fraction, ..UnrollParams::default() },
        algorithm,
        environment: None,
        motion: None,
    }
}

fn outcome(graph: &MotionGraph, request: &MapRequest) -> MapOutcome {
    let valid = request.validate(graph, graph.digest(), &MapLimits::default()).expect("valid");
    compute_map(graph, &valid, &Control::new()).expect("computes")
}

/// The exact map; for the one-node sprinter, on a lattice finer than
/// its edges are long (a quarter of a 3 m cell), since every arrival of
/// an edge shorter than a lattice cell could land in the state it left.
fn exact(graph: &MotionGraph, grid: GridSpec, reserve_fraction: f64) -> CostMap {
    let subdivision = if graph.nodes.len() == 1 { 4 } else { 1 };
    let algorithm = Algorithm::Exact(ExactParams { subdivision, ..ExactParams::default() });
    outcome(graph, &request(grid, algorithm, reserve_fraction)).map
}

/// Seconds at the cells straight ahead of the agent, with the distance at
/// which its root enters each.
fn ahead(map: &CostMap) -> Vec<(f64, f64)> {
    let g = map.grid;
    let h = g.cell_size_m;
    let row = g.origin[1];
    ((g.origin[0] + 1)..g.cells_x)
        .map(|col| {
            let entry = (col - g.origin[0]) as f64 * h - h / 2.0;
            (entry, map.frames[g.index(col, row)] / FPS)
        })
        .collect()
}

#[test]
fn a_straight_course_costs_the_closed_form_of_the_critical_speed_model() {
    // 6 m/s on a reserve of 30 m above a CS of 4 m/s: 15 s, 90 m, of sprint.
    let model = Endurance { critical_speed_mps: 4.0, reserve_m: 30.0, recovery_tau_s: None };
    let graph = sprinter(6.0, 4.0, model);
    let map = exact(&graph, GridSpec::square(300.0, 100), 1.0);
    let mut worst: f64 = 0.0;
    for (d, seconds) in ahead(&map) {
        let want = model.straight_seconds(d, 6.0, 30.0);
        // The root is seen in a cell on the first frame inside it (a
        // frame late at most), and the sprint ends on an edge's boundary
        // (a third of a second of it at 4 rather than 6 m/s: 1/6 s).
        assert!(seconds >= want - 1e-9, "{d} m: {seconds} s, closed form {want} s");
        assert!(seconds <= want + 1.0 / FPS + 1.0 / 6.0 + 1e-9, "{d} m: {seconds} s vs {want} s");
        worst = worst.max(seconds - want);
        if d > 120.0 {
            // Past the sprint's 90 m the untiring answer would be d / 6.
            assert!(seconds > d / 6.0 + 1.0, "{d} m: {seconds} s is a sprint");
        }
    }
    eprintln!("straight course: worst {worst:.3} s over the closed form");
    // The same without the reserve's limit: top speed all the way.
    let untiring = MotionGraph { endurance: None, ..graph.clone() };
    for (d, seconds) in ahead(&exact(&untiring, GridSpec::square(300.0, 100), 1.0)) {
        assert!((seconds - d / 6.0).abs() <= 1.0 / FPS + 1e-9, "{d} m: {seconds} s untiring");
    }
    // Monte Carlo walks follow the same rule: never under the closed form.
    let params =
        MonteCarloParams { seed: 7, patience: None, max_walks: Some(4000), time_limit: None };
    let walks =
        outcome(&graph, &request(GridSpec::square(300.0, 100), Algorithm::MonteCarlo(params), 1.0));
    for (d, seconds) in ahead(&walks.map).into_iter().filter(|(_, s)| s.is_finite()) {
        assert!(
            seconds >= model.straight_seconds(d, 6.0, 30.0) - 1e-9,
            "{d} m: {seconds} s walked"
        );
    }
    // Grassfire's CS-aware variant is the closed form at its one speed.
    let fire = outcome(&graph, &request(GridSpec::square(300.0, 100), Algorithm::Grassfire, 1.0));
    let nominal = fire.nominal_speed_mps;
    for (d, seconds) in ahead(&fire.map) {
        let centre = d + 1.5;
        let want = model.straight_seconds(centre, nominal, 30.0);
        assert!((seconds - want).abs() < 1e-6, "{d} m: grassfire {seconds} s vs {want} s");
    }
}

#[test]
fn less_reserve_is_never_faster_cell_by_cell() {
    let model = Endurance { critical_speed_mps: 4.0, reserve_m: 30.0, recovery_tau_s: Some(20.0) };
    let graph = sprinter(6.0, 3.0, model);
    let grid = GridSpec::square(180.0, 60);
    let maps: Vec<CostMap> = [0.0, 0.3, 0.7, 1.0].map(|f| exact(&graph, grid, f)).into();
    for pair in maps.windows(2) {
        let (tired, fresher) = (&pair[0], &pair[1]);
        for (i, (a, b)) in tired.frames.iter().zip(&fresher.frames).enumerate() {
            assert!(a >= b, "cell {i}: {a} frames with less reserve, {b} with more");
        }
        assert!(tired.frames.iter().zip(&fresher.frames).any(|(a, b)| a > b), "no cell differs");
    }
    // On real capture: the bundled runs, for a spent soldier (see
    // `SPENT`).
    let soldier = MotionGraph { endurance: Some(SPENT), ..runner().clone() };
    let grid = GridSpec::square(15.24, 10);
    let (spent, fresh) = (exact(&soldier, grid, 0.0), exact(&soldier, grid, 1.0));
    for (i, (a, b)) in spent.frames.iter().zip(&fresh.frames).enumerate() {
        assert!(a >= b, "cell {i}: spent {a} frames, fresh {b}");
    }
    let slower = spent.frames.iter().zip(&fresh.frames).filter(|(a, b)| a > b).count();
    assert!(slower > 20, "without reserve it cannot run over CS: only {slower} cells slower");
}

/// Every bundled run of subject 16.
fn runner() -> &'static MotionGraph {
    static G: OnceLock<MotionGraph> = OnceLock::new();
    G.get_or_init(|| {
        let runs =
            ["16_35", "16_36", "16_37", "16_39", "16_41", "16_43", "16_51", "16_53", "16_55"];
        let clips: Vec<_> = runs
            .iter()
            .map(|n| {
                let path = sample(&format!("cmu-16/{n}.amc"));
                (crate::support::load_clip(&path, LengthUnit::Auto).expect("clip"), Vec::new())
            })
            .collect();
        let params = BuildParams::default().validate().expect("valid build params");
        let (prepared, behaviors) = prepare(&clips, &params).expect("prepare");
        build(&prepared, behaviors, &params, &Control::new()).expect("build").0
    })
}

#[test]
fn a_class_that_does_not_tire_keeps_its_maps_to_the_bit_and_ignores_the_reserve() {
    let grid = GridSpec::square(15.24, 10);
    let map = exact(runner(), grid, 1.0);
    let bits: Vec<u8> = map.frames.iter().flat_map(|f| f.to_bits().to_le_bytes()).collect();
    // The map this graph had before endurance existed (map version 5):
    // pinned, since an untiring map must not move with it.
    assert_eq!(Digest::of(&bits).to_string(), PINNED_RUN_MAP);
    assert_eq!(exact(runner(), grid, 0.0), map, "a reserve means nothing to it");
    let limits = MapLimits::default();
    let key = |f| {
        let r = request(grid, Algorithm::Exact(ExactParams::default()), f);
        r.validate(runner(), runner().digest(), &limits).expect("valid").key()
    };
    assert_eq!(key(0.0), key(1.0), "one map, one key");
    let tiring = MotionGraph { endurance: Some(Endurance::SOLDIER), ..runner().clone() };
    let tiring_key = |f| {
        let r = request(grid, Algorithm::Exact(ExactParams::default()), f);
        r.validate(&tiring, tiring.digest(), &limits).expect("valid").key()
    };
    assert_ne!(tiring_key(0.5), tiring_key(1.0));
    assert_ne!(tiring_key(1.0), key(1.0), "the endurance is in the graph's digest");
    let bad = request(grid, Algorithm::Exact(ExactParams::default()), 1.5);
    let e = bad.validate(&tiring, tiring.digest(), &limits).expect_err("out of range");
    assert!(e.to_string().contains("current.reserve_fraction"), "{e}");
}

const PINNED_RUN_MAP: &str = "ed08f1c5ed75603d79f5509506ee3bb2e3c4cc762a44930a67473bf825b60989";

/// A soldier long past fresh. Subject 16's runs are jogs (2.6 m/s on
/// average, 4.4 at most), which the soldier preset's 3.5 m/s sustains;
/// this one sustains 2.5 m/s and has 40 m of reserve over it.
const SPENT: Endurance =
    Endurance { critical_speed_mps: 2.5, reserve_m: 40.0, recovery_tau_s: None };

/// The model's bound on any path from the origin into the cell `i`: its
/// nearest point is `d` away, so at best the top speed while the reserve
/// lasts and CS after. With the default recovery (Skiba's), no mix of
/// sprints and rests beats it: the reserve refills at most as fast as the
/// agent falls behind CS, so `d ≤ CS·t + D′` as well as `d ≤ v·t`.
fn model_bound(map: &CostMap, i: usize, model: &Endurance, top: f64, reserve: f64) -> f64 {
    let g = map.grid;
    let (col, row) = (i % g.cells_x, i / g.cells_x);
    let (x, y) = g.cell_center(col, row);
    let half = g.cell_size_m / 2.0;
    let d = (x.abs() - half).max(0.0).hypot((y.abs() - half).max(0.0));
    model.straight_seconds(d, top, reserve)
}

#[test]
fn a_long_sprint_runs_out_of_reserve() {
    // 300 m ahead on a map of 4 m cells (600 m across), as a simulator
    // asks of a long horizon, for a runner that sprints at 6 m/s, jogs
    // at its CS of 4 m/s and turns at 3 m/s, 1.5 s an edge, with 60 m of
    // reserve.
    let model = Endurance { critical_speed_mps: 4.0, reserve_m: 60.0, recovery_tau_s: None };
    let mut graph = sprinter(6.0, 4.0, model);
    graph.edges = vec![straight(6.0, 45), straight(4.0, 45)];
    // Turns of 0.5 rad either way on a circle of 9 m: 4.5 m in 1.5 s.
    graph.edges.extend([-0.5, 0.5].map(|turn| crate::costmap::arc(45, 9.0, turn, 1)));
    for (i, e) in graph.edges.iter_mut().enumerate() {
        e.id = i as u32;
    }
    let grid = GridSpec::square(600.0, 150);
    let params = ExactParams { heading_bins: 8, ..ExactParams::default() };
    let tiring = outcome(&graph, &request(grid, Algorithm::Exact(params), 1.0));
    assert!(
        !matches!(&tiring.stats, motioncost::costmap::MapStats::Exact(s) if s.truncated),
        "within the memory budget"
    );
    let map = &tiring.map;
    assert_eq!(map.reached(), grid.len(), "every cell, around the whole field");
    for i in 0..grid.len() {
        let bound = model_bound(map, i, &model, 6.0, 60.0);
        assert!(
            map.frames[i] / FPS >= bound - 1e-9,
            "cell {i}: {} s under the model's {bound} s",
            map.frames[i] / FPS
        );
    }
    let cell = grid.index(grid.origin[0] + 75, grid.origin[1]);
    let untiring = MotionGraph { endurance: None, ..graph.clone() };
    let free = outcome(&untiring, &request(grid, Algorithm::Exact(params), 1.0)).map;
    let (t, u, d) = (map.frames[cell] / FPS, free.frames[cell] / FPS, 298.0);
    let closed = model.straight_seconds(d, 6.0, 60.0);
    eprintln!(
        "{d} m: {t:.1} s tiring, {u:.1} s untiring, {:.1} s at top speed, {closed:.1} s by the closed form",
        d / 6.0
    );
    assert!(t > u + 5.0, "the reserve ran out: {t} s against {u} s untiring");
    // The lattice's own looseness here (4 m cells, 8 headings) is what the
    // untiring map shows over d / 6; the reserve's levels add little to it.
    assert!(t - closed <= 1.5 * (u - d / 6.0) + 1.0, "{t} s against {closed} s");
}
