//! The parallel search against the one-thread reference: the same cost in
//! every cell (to the bit), no more states, on random graphs, grids,
//! discretizations, `α`, walls and zones, on any number of threads, and
//! on the bundled capture.

use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{ExactOutcome, ExactParams, exact_at, reference, search};
use crate::control::Control;
use crate::costmap::compute::planning_graph;
use crate::costmap::grid::GridSpec;
use crate::costmap::obstacles::{Environment, Obstacle, Polygon, TerrainZone};
use crate::costmap::raster::Occupancy;
use crate::costmap::unroll::{Unroll, UnrollParams, UnrollRequest};
use crate::graph::build::{BuildParams, build, prepare};
use crate::graph::{ClipInfo, Edge, EdgeKind, Endurance, GroundPose, MotionGraph, Node};
use crate::mocap::files::{find_skeleton, sidecar_path};
use crate::mocap::{ClipFormat, ClipHeader, LengthUnit, Limits, asf, labels, read_clip};

const FPS: f64 = 30.0;

/// An edge from `from` to `to` along an arc: `frames` frames at `speed`,
/// turning `turn` radians in all.
fn arc(from: u32, to: u32, frames: u32, speed: f64, turn: f64, labels: u64) -> Edge {
    let length = speed * f64::from(frames) / FPS;
    let path: Vec<GroundPose> = (0..=frames)
        .map(|i| {
            let u = f64::from(i) / f64::from(frames);
            let phi = u * turn;
            if turn.abs() < 1e-9 {
                GroundPose::new(u * length, 0.0, 0.0)
            } else {
                let r = length / turn;
                GroundPose::new(r * phi.sin(), r * (1.0 - phi.cos()), phi)
            }
        })
        .collect();
    Edge {
        id: 0,
        from,
        to,
        kind: EdgeKind::Clip,
        frames,
        delta: path[frames as usize],
        path,
        max_speed: speed,
        turn_rate: 0.0,
        labels,
    }
}

/// A random strongly connected graph: a ring through every node, then
/// random edges; two behaviors, the second on some edges only.
fn random_graph(rng: &mut ChaCha8Rng) -> MotionGraph {
    let nodes = rng.random_range(1..10u32);
    let mut edges = Vec::new();
    let edge = |rng: &mut ChaCha8Rng, from, to| {
        let frames = rng.random_range(1..40);
        let speed = rng.random_range(0.3..4.0);
        let turn = if rng.random_bool(0.2) { 0.0 } else { rng.random_range(-PI..PI) };
        let labels = if rng.random_bool(0.3) { 0b11 } else { 0b01 };
        arc(from, to, frames, speed, turn, labels)
    };
    for n in 0..nodes {
        edges.push(edge(rng, n, (n + 1) % nodes));
    }
    for _ in 0..rng.random_range(0..3 * nodes) {
        let (from, to) = (rng.random_range(0..nodes), rng.random_range(0..nodes));
        edges.push(edge(rng, from, to));
    }
    for (i, e) in edges.iter_mut().enumerate() {
        e.id = i as u32;
    }
    MotionGraph {
        mirror: false,
        endurance: None,
        class: "random".into(),
        fps: FPS,
        window: 10,
        behaviors: vec!["walk".into(), "crawl".into()],
        clips: vec![ClipInfo { name: "synthetic".into(), frames: 1000 }],
        nodes: (0..nodes).map(|i| Node { clip: 0, frame: i }).collect(),
        edges,
    }
}

/// With chance 0.4, makes `graph`'s agent tire (a critical speed within
/// its edges' speeds, a small reserve), and returns the reserve fraction
/// it starts with (1 when it does not tire).
fn tire(rng: &mut ChaCha8Rng, graph: &mut MotionGraph) -> f64 {
    if !rng.random_bool(0.4) {
        return 1.0;
    }
    graph.endurance = Some(Endurance {
        critical_speed_mps: rng.random_range(0.5..3.0),
        reserve_m: rng.random_range(0.5..20.0),
        recovery_tau_s: rng.random_bool(0.5).then(|| rng.random_range(0.5..30.0)),
    });
    if rng.random_bool(0.5) { 1.0 } else { rng.random_range(0.0..1.0) }
}

fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Polygon {
    Polygon { vertices: vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]] }
}

/// A random heading among a wall 0.5 m thick from `x` on, across the
/// agent's way, up to five boxes strewn beyond a metre of the start, and
/// (with chance `zone`) a strip only crawling crosses; each with chance
/// 0.3, a turned raster of boxes ([`boxes_raster`]) and a few blocked
/// cells of `grid`, none within a metre of the start.
fn walled(rng: &mut ChaCha8Rng, grid: &GridSpec, x: f64, zone: f64) -> Environment {
    let start = GroundPose::new(0.0, 0.0, rng.random_range(-PI..PI));
    let strip =
        || TerrainZone { polygon: rect(-3.0, 1.0, 3.0, 2.0), behaviors: vec!["crawl".into()] };
    let mut obstacles = vec![Obstacle::Polygon(rect(x, -4.0, x + 0.5, 4.0))];
    for _ in 0..rng.random_range(0..6) {
        let (x, y) = (rng.random_range(-10.0..10.0), rng.random_range(1.0..10.0));
        let y = if rng.random_bool(0.5) { y } else { -y - 1.0 };
        obstacles.push(Obstacle::Polygon(rect(x, y, x + 1.0, y + 1.0)));
    }
    if rng.random_bool(0.3) {
        obstacles.push(Obstacle::Raster(boxes_raster(rng)));
    }
    if rng.random_bool(0.3) {
        let cells = (0..rng.random_range(1..12))
            .map(|_| [rng.random_range(0..grid.cells_x), rng.random_range(0..grid.cells_y)])
            .filter(|&[c, r]| {
                let (x, y) = grid.cell_center(c, r);
                x.hypot(y) > 1.0 + grid.cell_size_m
            })
            .collect();
        obstacles.push(Obstacle::Cells(cells));
    }
    Environment {
        start,
        obstacles,
        zones: if rng.random_bool(zone) { vec![strip()] } else { Vec::new() },
    }
}

/// A raster of 0.1 m to 0.4 m cells, turned at random, its corner up to
/// 12 m from the start (the world's origin), with a few boxes of cells
/// occupied but none within a metre of the start: a small ROS map.
fn boxes_raster(rng: &mut ChaCha8Rng) -> Occupancy {
    let resolution = rng.random_range(0.1..0.4);
    let (cols, rows) = (rng.random_range(10..80u32), rng.random_range(10..80u32));
    let corner = GroundPose::new(
        rng.random_range(-12.0..0.0),
        rng.random_range(-12.0..0.0),
        rng.random_range(-PI..PI),
    );
    let boxes: Vec<[u32; 4]> = (0..rng.random_range(1..8))
        .map(|_| {
            let (c, r) = (rng.random_range(0..cols), rng.random_range(0..rows));
            [c, r, c + rng.random_range(1..10), r + rng.random_range(1..10)]
        })
        .collect();
    let mut bits = vec![0u8; (cols * rows).div_ceil(8) as usize];
    for j in 0..rows {
        for i in 0..cols {
            let local = GroundPose::new(
                (f64::from(i) + 0.5) * resolution,
                (f64::from(j) + 0.5) * resolution,
                0.0,
            );
            let centre = corner.compose(local);
            if boxes.iter().any(|b| (b[0]..b[2]).contains(&i) && (b[1]..b[3]).contains(&j))
                && centre.x.hypot(centre.y) > 1.0 + resolution
            {
                let k = (j * cols + i) as usize;
                bits[k / 8] |= 1 << (k % 8);
            }
        }
    }
    let origin = [corner.x, corner.y];
    Occupancy::new(cols, rows, resolution, origin, corner.heading, bits).expect("a raster")
}

/// Both searches on one request; the parallel one on `threads` threads.
fn both(u: &Unroll, params: &ExactParams, threads: usize) -> (ExactOutcome, ExactOutcome) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
    let new = pool.install(|| search::run(u, params, &Control::new())).expect("valid");
    let old = reference::exact(u, params, &Control::new()).expect("valid");
    (new, old)
}

fn assert_same(new: &ExactOutcome, old: &ExactOutcome, what: &str) {
    assert!(!new.stats.truncated && !old.stats.truncated, "{what}");
    for (i, (a, b)) in new.map.frames.iter().zip(&old.map.frames).enumerate() {
        assert_eq!(a.to_bits(), b.to_bits(), "{what}: cell {i}: {a} vs {b}");
    }
    // The reference notices it can stop only every thousand expansions,
    // so it may reach (and count) more states after the map is final.
    assert!(new.stats.states <= old.stats.states, "{what}: states");
    assert!(new.stats.expansions <= old.stats.expansions, "{what}: expansions");
}

#[test]
fn random_requests_give_the_references_maps_on_any_number_of_threads() {
    let mut rng = ChaCha8Rng::seed_from_u64(19);
    for case in 0..120 {
        let mut graph = random_graph(&mut rng);
        let reserve_fraction = tire(&mut rng, &mut graph);
        let cells = rng.random_range(1..24);
        let grid = GridSpec::square(rng.random_range(2.0..20.0), cells);
        let params = ExactParams {
            heading_bins: [1, 7, 16, 32, 64][rng.random_range(0..5)],
            subdivision: rng.random_range(1..4),
            min_lattice_m: [0.0, 0.25, 0.5][rng.random_range(0..3)],
        };
        let alpha = if rng.random_bool(0.25) { rng.random_range(0.0..2.0) } else { 0.0 };
        let depth = rng.random_bool(0.5).then(|| rng.random_range(1..200));
        let env = rng.random_bool(0.3).then(|| walled(&mut rng, &grid, 1.0, 0.5));
        let request = UnrollRequest {
            params: UnrollParams {
                alpha,
                max_depth_frames: depth,
                reserve_fraction,
                ..UnrollParams::default()
            },
            environment: env.as_ref(),
            ..UnrollRequest::new(&graph, 0, grid)
        };
        let u = Unroll::new(&request).expect("valid request");
        let threads = rng.random_range(1..5);
        let (new, old) = both(&u, &params, threads);
        assert_same(&new, &old, &format!("case {case} ({threads} threads, {params:?})"));
    }
}

/// The goal-directed search's value at `cells` random cells (and the
/// origin's), against the full map's, to the bit.
fn assert_goal_agrees(
    u: &Unroll,
    params: &ExactParams,
    full: &ExactOutcome,
    rng: &mut ChaCha8Rng,
    cells: usize,
    what: &str,
) -> u64 {
    let n = full.map.frames.len();
    let origin = u.grid().index(u.grid().origin[0], u.grid().origin[1]);
    let mut expansions = 0;
    for cell in (0..cells).map(|_| rng.random_range(0..n)).chain([origin]) {
        let goal = exact_at(u, params, cell, &Control::new()).expect("valid");
        assert!(!goal.stats.truncated, "{what}");
        let want = full.map.frames[cell];
        assert_eq!(
            goal.frames.to_bits(),
            want.to_bits(),
            "{what}: cell {cell}: {} vs {want}",
            goal.frames
        );
        expansions += goal.stats.expansions;
    }
    expansions
}

#[test]
fn the_goal_directed_search_gives_the_full_maps_value_in_every_cell_it_is_asked() {
    let mut rng = ChaCha8Rng::seed_from_u64(20);
    for case in 0..80 {
        let mut graph = random_graph(&mut rng);
        let reserve_fraction = tire(&mut rng, &mut graph);
        let cells = rng.random_range(1..16);
        let grid = GridSpec::square(rng.random_range(2.0..16.0), cells);
        let params = ExactParams {
            heading_bins: [1, 7, 16, 32][rng.random_range(0..4)],
            subdivision: rng.random_range(1..3),
            min_lattice_m: [0.0, 0.25, 0.5][rng.random_range(0..3)],
        };
        let alpha = if rng.random_bool(0.2) { rng.random_range(0.0..2.0) } else { 0.0 };
        let depth = rng.random_bool(0.5).then(|| rng.random_range(1..150));
        let x = rng.random_range(0.5..2.5);
        let env = rng.random_bool(0.5).then(|| walled(&mut rng, &grid, x, 0.4));
        let request = UnrollRequest {
            params: UnrollParams {
                alpha,
                max_depth_frames: depth,
                reserve_fraction,
                ..UnrollParams::default()
            },
            environment: env.as_ref(),
            ..UnrollRequest::new(&graph, 0, grid)
        };
        let u = Unroll::new(&request).expect("valid request");
        let full = reference::exact(&u, &params, &Control::new()).expect("valid");
        assert_goal_agrees(&u, &params, &full, &mut rng, 6, &format!("case {case} ({params:?})"));
    }
}

/// A world of pockets, none within a metre and a half of the start: a
/// room of random size and place whose doorway may be too narrow for the
/// agent (or missing), two boxes that overlap, and a few boxes strewn.
fn pockets(rng: &mut ChaCha8Rng) -> Environment {
    let far = |rng: &mut ChaCha8Rng| {
        let (d, a) = (rng.random_range(2.0..7.0), rng.random_range(-PI..PI));
        (d * a.cos(), d * a.sin())
    };
    let (x, y) = far(rng);
    let (w, h, t) = (rng.random_range(0.5..3.0), rng.random_range(0.5..3.0), 0.3);
    let door = [0.0, 0.3, 0.45, 0.8][rng.random_range(0..4)];
    let (x, y) = (x - w / 2.0, y - h / 2.0);
    let mut walls = vec![
        rect(x - t, y + h, x + w + t, y + h + t),
        rect(x - t, y - t, x + w + t, y),
        rect(x + w, y, x + w + t, y + h),
        rect(x - t, y, x, y + (h - door) / 2.0),
        rect(x - t, y + (h + door) / 2.0, x, y + h),
    ];
    let (bx, by) = far(rng);
    walls.push(rect(bx, by, bx + 1.1, by + 2.0));
    walls.push(rect(bx + 0.9, by, bx + 2.0, by + 2.0));
    for _ in 0..rng.random_range(0..4) {
        let (x, y) = far(rng);
        walls.push(rect(x, y, x + rng.random_range(0.3..2.0), y + rng.random_range(0.3..2.0)));
    }
    // A jamb may be drawn upside down (a door wider than the room).
    let clear_of_start = |p: &Polygon| {
        let [a, b] = [p.vertices[0], p.vertices[2]];
        (0..2).any(|k| a[k].max(b[k]) < -1.5 || a[k].min(b[k]) > 1.5)
    };
    Environment {
        start: GroundPose::new(0.0, 0.0, rng.random_range(-PI..PI)),
        obstacles: walls.into_iter().filter(clear_of_start).map(Obstacle::Polygon).collect(),
        zones: Vec::new(),
    }
}

#[test]
fn no_walk_reaches_a_cell_walled_off_and_the_search_stops_without_waiting_for_it() {
    let mut rng = ChaCha8Rng::seed_from_u64(24);
    let (mut proven, mut stopped_early) = (0, 0);
    for case in 0..60 {
        let graph = random_graph(&mut rng);
        let cells = rng.random_range(6..24);
        let grid = GridSpec::square(rng.random_range(8.0..20.0), cells);
        let params = ExactParams {
            heading_bins: [7, 16, 32][rng.random_range(0..3)],
            ..ExactParams::default()
        };
        let env = pockets(&mut rng);
        let request =
            UnrollRequest { environment: Some(&env), ..UnrollRequest::new(&graph, 0, grid) };
        let u = Unroll::new(&request).expect("valid request");
        let what = format!("case {case} ({params:?})");
        let (new, old) = both(&u, &params, 2);
        assert_same(&new, &old, &what);
        let walled_off: Vec<usize> = (0..grid.len()).filter(|&i| u.walled_off(i)).collect();
        for &i in &walled_off {
            // The reference searches to its depth bound, knowing nothing of this.
            assert_eq!(old.map.frames[i], f64::INFINITY, "{what}: cell {i} was reached");
            let goal = exact_at(&u, &params, i, &Control::new()).expect("valid");
            assert_eq!((goal.frames, goal.stats.expansions), (f64::INFINITY, 0), "{what}: {i}");
        }
        proven += walled_off.len();
        // The reference notices it may stop only every 1024 expansions.
        stopped_early += usize::from(new.stats.expansions + 1024 < old.stats.expansions);
        assert_goal_agrees(&u, &params, &new, &mut rng, 4, &what);
    }
    assert!(proven >= 100, "only {proven} cells walled off");
    assert!(stopped_early >= 5, "only {stopped_early} searches stopped early");
}

/// The bundled soldier: every `samples/cmu-16` clip, labelled by its
/// sidecar.
fn soldier() -> MotionGraph {
    let limits = Limits::default();
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("samples/cmu-16");
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("samples")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "amc"))
        .collect();
    paths.sort();
    let read = |p: &Path| std::fs::read(p).expect("sample file");
    let skeleton = asf::parse(read(&find_skeleton(&paths[0]).expect("asf")).as_slice(), &limits)
        .expect("skeleton");
    let clips: Vec<_> = paths
        .iter()
        .map(|p| {
            let name = p.file_name().expect("name").to_string_lossy().into_owned();
            let header = ClipHeader {
                name,
                unit: LengthUnit::Auto,
                skeleton: Some(&skeleton),
                ..ClipHeader::default()
            };
            let mut clip =
                read_clip(read(p).as_slice(), ClipFormat::Amc, header, &limits).expect("clip");
            let found = labels::parse(
                read(&sidecar_path(p)).as_slice(),
                clip.motion.frame_count(),
                &limits,
            )
            .expect("labels");
            clip.add_labels(found, &limits).expect("labels fit");
            (clip, Vec::new())
        })
        .collect();
    let params = BuildParams { class: "soldier".into(), ..BuildParams::default() };
    let valid = params.validate().expect("valid build params");
    let (prepared, behaviors) = prepare(&clips, &valid).expect("prepare");
    build(&prepared, behaviors, &valid, &Control::new()).expect("build").0
}

#[test]
fn the_bundled_soldiers_maps_are_the_references() {
    let mut graph = soldier();
    // A tiring soldier's reserve matters on the paper's grid only if it is
    // small: a tenth of the preset's, half spent.
    let tired = Endurance { reserve_m: 15.0, ..Endurance::SOLDIER };
    for (behavior, cells, params, endurance) in [
        ("walk", 10, ExactParams::default(), None),
        ("run", 10, ExactParams::default(), None),
        ("run", 10, ExactParams { heading_bins: 64, subdivision: 2, min_lattice_m: 0.0 }, None),
        ("run", 41, ExactParams::default(), None),
        ("run", 10, ExactParams::default(), Some(tired)),
    ] {
        graph.endurance = endurance;
        let b = graph.behavior_index(behavior).expect("behavior");
        let planning = planning_graph(&graph, b, None);
        let grid = GridSpec::square(15.24, cells);
        let reserve_fraction = if endurance.is_some() { 0.5 } else { 1.0 };
        let request = UnrollRequest {
            params: UnrollParams { reserve_fraction, ..UnrollParams::default() },
            ..UnrollRequest::new(&planning, b, grid)
        };
        let u = Unroll::new(&request).expect("valid");
        let (new, old) = both(&u, &params, 2);
        let what = format!("{behavior} {cells}x{cells} {params:?} {endurance:?}");
        assert_same(&new, &old, &what);
        assert_eq!(new.map.reached(), cells * cells, "{behavior}");
        if cells == 10 {
            let mut rng = ChaCha8Rng::seed_from_u64(cells as u64);
            let goal = assert_goal_agrees(&u, &params, &new, &mut rng, 8, &what);
            // Toward one cell, it expands far fewer states than the map.
            assert!(goal < 9 * new.stats.expansions / 2, "{what}: {goal} expansions for 9 cells");
        }
    }
}

#[test]
fn the_bundled_soldiers_maps_among_boxes_are_the_references() {
    // Edges among settled cells go untraced away from the boxes, and are
    // traced near them: the maps must not tell, whether the boxes are
    // polygons or a ROS map's cells.
    let graph = soldier();
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let start = GroundPose::new(0.3, -0.2, 0.7);
    let boxes: Vec<[f64; 4]> = (0..30)
        .map(|_| {
            let (x, y) = (rng.random_range(-12.0..12.0), rng.random_range(-12.0..12.0));
            [x, y, x + rng.random_range(0.3..3.0), y + rng.random_range(0.3..3.0)]
        })
        // None within a metre of the start.
        .filter(|&[x0, y0, x1, y1]| {
            x1 < start.x - 1.0 || x0 > start.x + 1.0 || y1 < start.y - 1.0 || y0 > start.y + 1.0
        })
        .collect();
    let polygons = boxes.iter().map(|&[x0, y0, x1, y1]| Obstacle::Polygon(rect(x0, y0, x1, y1)));
    // The cells of 0.1 m, slightly turned, whose centres lie in a box.
    let corner = GroundPose::new(-13.0, -13.0, 0.05);
    let (side, resolution) = (300u32, 0.1);
    let mut bits = vec![0u8; (side * side).div_ceil(8) as usize];
    for j in 0..side {
        for i in 0..side {
            let (u, v) = ((f64::from(i) + 0.5) * resolution, (f64::from(j) + 0.5) * resolution);
            let c = corner.compose(GroundPose::new(u, v, 0.0));
            if boxes.iter().any(|b| (b[0]..=b[2]).contains(&c.x) && (b[1]..=b[3]).contains(&c.y)) {
                let k = (j * side + i) as usize;
                bits[k / 8] |= 1 << (k % 8);
            }
        }
    }
    let raster = Occupancy::new(side, side, resolution, [corner.x, corner.y], corner.heading, bits)
        .expect("a raster");
    let worlds = [("polygons", polygons.collect()), ("raster", vec![Obstacle::Raster(raster)])];
    // The walk among the raster is left out: its one-thread reference,
    // tracing every step against the cells, takes a minute.
    let cases = [(&worlds[0], "run"), (&worlds[0], "walk"), (&worlds[1], "run")];
    for ((kind, obstacles), behavior) in cases {
        let env = Environment { start, obstacles: obstacles.clone(), zones: Vec::new() };
        let what = format!("{behavior} among {kind}");
        let b = graph.behavior_index(behavior).expect("behavior");
        let planning = planning_graph(&graph, b, Some(&env));
        let request = UnrollRequest {
            environment: Some(&env),
            ..UnrollRequest::new(&planning, b, GridSpec::square(15.24, 15))
        };
        let u = Unroll::new(&request).expect("valid");
        let (new, old) = both(&u, &ExactParams::default(), 2);
        assert_same(&new, &old, &what);
        assert!(new.map.reached() > 15 * 15 / 2, "{what}: {} cells reached", new.map.reached());
    }
}
