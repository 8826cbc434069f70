//! Motion graphs on real CMU capture: clip facts, transitions, pruning,
//! edits and the file format.

use std::collections::VecDeque;

use std::sync::{Arc, Mutex};

use crate::support::library::{LOCOMOTION, Spec, library};
use crate::support::{FrameLevel, sample};
use motioncost::graph::build::{BuildError, BuildParams, BuildReport, build, prepare};
use motioncost::graph::distance::{Threshold, Windows};
use motioncost::graph::edit::{Edit, derive};
use motioncost::graph::prune::restrict_to_behavior;
use motioncost::graph::{EdgeKind, MotionGraph, format};
use motioncost::mocap::resample::resample;
use motioncost::mocap::{Clip, LengthUnit};
use motioncost::{Control, Phase, Progress};

fn clip(name: &str) -> Clip {
    crate::support::load_clip(&sample(&format!("cmu-16/{name}.amc")), LengthUnit::Auto)
        .unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn speed(c: &Clip) -> f64 {
    let stride = (c.poses.fps * 0.1).round() as usize;
    c.poses.trajectory.path_length(stride) / c.poses.duration_s()
}

#[test]
fn cmu_turns_heights_and_speeds() {
    for name in ["16_17", "16_18"] {
        let turn = clip(name).poses.trajectory.heading_change().to_degrees();
        assert!((80.0..=110.0).contains(&turn), "{name} turns left: {turn}");
    }
    let turn = clip("16_29").poses.trajectory.heading_change().to_degrees();
    assert!((-110.0..=-80.0).contains(&turn), "16_29 turns right: {turn}");
    for name in ["16_41", "16_51"] {
        let turn = clip(name).poses.trajectory.heading_change().to_degrees();
        assert!((70.0..=110.0).contains(&turn), "run {name} turns left: {turn}");
    }
    for name in ["16_43", "16_53"] {
        let turn = clip(name).poses.trajectory.heading_change().to_degrees();
        assert!((-110.0..=-55.0).contains(&turn), "run {name} turns right: {turn}");
    }
    for name in ["16_12", "16_15", "16_17", "16_24", "16_29"] {
        let c = clip(name);
        assert!((1.5..=1.9).contains(&c.height_m()), "{name} height {}", c.height_m());
        let v = speed(&c);
        assert!((0.8..=1.7).contains(&v), "{name} walks at {v} m/s");
    }
    for name in ["16_35", "16_36", "16_41", "16_55"] {
        let v = speed(&clip(name));
        assert!((2.0..=5.0).contains(&v), "{name} runs at {v} m/s");
    }
}

fn soldier(names: &[(&str, &str)], params: &BuildParams) -> (MotionGraph, BuildReport) {
    let clips: Vec<(Clip, Vec<String>)> =
        names.iter().map(|(n, l)| (clip(n), vec![l.to_string()])).collect();
    let params = params.validate().expect("valid build params");
    let (prepared, behaviors) = prepare(&clips, &params).unwrap();
    build(&prepared, behaviors, &params, &Control::new()).unwrap()
}

const WALKS: [(&str, &str); 5] =
    [("16_15", "walk"), ("16_16", "walk"), ("16_17", "walk"), ("16_18", "walk"), ("16_29", "walk")];
const MIXED: [(&str, &str); 6] = [
    ("16_15", "walk"),
    ("16_17", "walk"),
    ("16_29", "walk"),
    ("16_35", "run"),
    ("16_41", "run"),
    ("16_43", "run"),
];

/// Every node reaches every other and back over `graph`'s edges (BFS both
/// ways from node 0): an independent check of strong connectivity.
fn strongly_connected(graph: &MotionGraph) -> bool {
    let n = graph.nodes.len();
    let reach = |forward: bool| {
        let mut seen = vec![false; n];
        let mut queue = VecDeque::from([0usize]);
        seen[0] = true;
        while let Some(v) = queue.pop_front() {
            for e in &graph.edges {
                let (a, b) = if forward { (e.from, e.to) } else { (e.to, e.from) };
                if a as usize == v && !seen[b as usize] {
                    seen[b as usize] = true;
                    queue.push_back(b as usize);
                }
            }
        }
        seen.into_iter().all(|s| s)
    };
    n > 0 && reach(true) && reach(false)
}

#[test]
fn transitions_are_exact_local_minima_under_threshold() {
    let params = BuildParams::default();
    let (graph, report) = soldier(&WALKS, &params);
    assert!(report.transitions_kept > 10, "{report:?}");
    // Rebuild the windows the build used, from the same clips.
    let clips: Vec<_> = WALKS
        .iter()
        .map(|(n, _)| resample(&clip(n).poses, params.fps, usize::MAX).unwrap())
        .collect();
    let joints = clips[0].joints();
    let mut positions = Vec::new();
    let mut ranges = Vec::new();
    for c in &clips {
        let start = positions.len() / joints;
        positions.extend_from_slice(&c.positions);
        ranges.push(start..start + c.frame_count());
    }
    let weights = vec![1.0; joints];
    let windows = Windows::new(&positions, joints, &weights, params.window, &ranges).unwrap();
    let index = |clip: u32, frame: u32| {
        let global = ranges[clip as usize].start + frame as usize;
        windows.starts().iter().position(|&s| s == global).unwrap()
    };
    let last = graph.window - 1;
    for e in &graph.edges {
        let EdgeKind::Transition { distance } = e.kind else { continue };
        let (from, to) = (graph.nodes[e.from as usize], graph.nodes[e.to as usize]);
        let (a, b) = (index(from.clip, from.frame), index(to.clip, to.frame - last));
        let exact = windows.pair(a, b).distance;
        assert!((exact - distance).abs() <= 1e-9 * exact.max(1e-12), "{exact} vs {distance}");
        assert!(distance <= report.threshold, "{distance} over {}", report.threshold);
        for (da, db) in [(-1i64, -1i64), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]
        {
            let (na, nb) = (a as i64 + da, b as i64 + db);
            if na < 0 || nb < 0 || na as usize >= windows.len() || nb as usize >= windows.len() {
                continue;
            }
            let (na, nb) = (na as usize, nb as usize);
            let same_clips = windows.clip_of()[na] == windows.clip_of()[a]
                && windows.clip_of()[nb] == windows.clip_of()[b];
            if same_clips && windows.allowed(na, nb) {
                assert!(
                    distance <= windows.pair(na, nb).distance + 1e-9 * distance,
                    "not a local minimum"
                );
            }
        }
        // Same-clip transitions are at least a window apart.
        if from.clip == to.clip {
            assert!((a as i64 - b as i64).unsigned_abs() >= u64::from(graph.window));
        }
    }
}

#[test]
fn pruned_graph_is_strongly_connected_per_behavior() {
    let (graph, report) = soldier(&MIXED, &BuildParams::default());
    assert!(report.scc_fraction > 0.3 && report.scc_fraction <= 1.0, "{}", report.scc_fraction);
    assert_eq!(graph.behaviors, vec!["run", "walk"]);
    for b in 0..graph.behaviors.len() {
        let sub = restrict_to_behavior(&graph, b);
        assert!(!sub.edges.is_empty(), "{} has a cycle", graph.behaviors[b]);
        assert!(sub.edges.iter().all(|e| e.has_label(b)));
        assert!(strongly_connected(&sub), "{} subgraph", graph.behaviors[b]);
    }
    // Edge paths start at the origin and end at their delta.
    for e in &graph.edges {
        assert_eq!(e.path.len(), e.frames as usize + 1);
        assert!(
            e.path[0].x.abs() < 1e-12
                && e.path[0].y.abs() < 1e-12
                && e.path[0].heading.abs() < 1e-12
        );
        assert_eq!(e.path[e.frames as usize], e.delta);
    }
}

#[test]
fn walking_edges_move_at_walking_speed_and_running_faster() {
    let (graph, _) = soldier(&MIXED, &BuildParams::default());
    let mean = |b: usize| {
        let (dist, frames) = graph
            .edges
            .iter()
            .filter(|e| e.has_label(b) && e.kind == EdgeKind::Clip)
            .fold((0.0, 0u32), |(d, f), e| (d + e.delta.x.hypot(e.delta.y), f + e.frames));
        dist * graph.fps / f64::from(frames)
    };
    let (run, walk) = (mean(0), mean(1));
    assert!((0.7..=1.8).contains(&walk), "walk {walk}");
    assert!((2.0..=5.0).contains(&run), "run {run}");
}

#[test]
fn derived_graphs_only_lose_what_was_disabled() {
    let (base, _) = soldier(&MIXED, &BuildParams::default());
    let find = |id: u32| base.edges.iter().find(|e| e.id == id).unwrap();
    let cases = [
        (Edit::DisableBehavior("run".into()), "soldier/no-run"),
        (Edit::MaxSpeed(2.0), "soldier/slow"),
        (Edit::MaxTurnRate(1.0), "soldier/steady"),
        (Edit::DisableEdges(base.edges.iter().take(5).map(|e| e.id).collect()), "soldier/minus5"),
    ];
    for (edit, class) in cases {
        let derived = derive(&base, class, std::slice::from_ref(&edit)).unwrap();
        assert_eq!(derived.class, class);
        assert!(derived.edges.len() < base.edges.len(), "{edit:?} removed something");
        for e in &derived.edges {
            let original = find(e.id);
            assert_eq!(
                (e.frames, e.delta, e.labels, e.kind),
                (original.frames, original.delta, original.labels, original.kind)
            );
            assert_eq!(derived.nodes[e.from as usize], base.nodes[original.from as usize]);
            match &edit {
                Edit::DisableBehavior(_) => assert!(!e.has_label(0)),
                Edit::MaxSpeed(v) => assert!(e.max_speed <= *v),
                Edit::MaxTurnRate(v) => assert!(e.turn_rate <= *v),
                Edit::DisableEdges(ids) => assert!(!ids.contains(&e.id)),
            }
        }
    }
    assert!(derive(&base, "x", &[Edit::DisableBehavior("crawl".into())]).is_err());
    assert!(derive(&base, "x", &[Edit::MaxSpeed(f64::NAN)]).is_err());
    assert!(derive(&base, "x", &[Edit::DisableEdges(vec![u32::MAX])]).is_err());
    let emptied = derive(&base, "soldier/frozen", &[Edit::MaxSpeed(0.01)]).unwrap_err();
    assert_eq!(
        emptied.to_string(),
        "soldier/frozen has no edges left after its edits (max speed 0.01 m/s): loosen or drop them"
    );
}

#[test]
fn format_round_trips_deterministically_and_rejects_damage() {
    let params = BuildParams { threshold: Threshold::Percentile(5.0), ..BuildParams::default() };
    let (graph, _) = soldier(&WALKS[..3], &params);
    let bytes = format::to_bytes(&graph);
    assert_eq!(format::from_bytes(&bytes).unwrap(), graph);
    let (again, _) = soldier(&WALKS[..3], &params);
    assert_eq!(format::to_bytes(&again), bytes, "same clips, same bytes");
    assert!(matches!(format::from_bytes(b"garbage!"), Err(format::FormatError::BadMagic)));
    let mut newer = bytes.clone();
    newer[8] = 99;
    assert!(matches!(format::from_bytes(&newer), Err(format::FormatError::Version(99))));
    for cut in (0..bytes.len()).step_by(bytes.len() / 97 + 1) {
        assert!(format::from_bytes(&bytes[..cut]).is_err(), "truncated at {cut}");
    }
    let mut flipped = bytes;
    for i in (12..flipped.len()).step_by(131) {
        flipped[i] ^= 0x5a;
        let _ = format::from_bytes(&flipped);
    }
}

#[test]
fn build_rejects_bad_parameters() {
    let clips = vec![(clip("16_15"), vec!["walk".to_string()])];
    let (prepared, behaviors) =
        prepare(&clips, &BuildParams::default().validate().expect("valid build params")).unwrap();
    for params in [
        BuildParams { window: 0, ..BuildParams::default() },
        BuildParams { fps: f64::NAN, ..BuildParams::default() },
        BuildParams { threshold: Threshold::Percentile(0.0), ..BuildParams::default() },
        BuildParams { threshold: Threshold::Absolute(-1.0), ..BuildParams::default() },
    ] {
        let err = params.validate().unwrap_err();
        assert!(matches!(err, BuildError::InvalidParameter { .. }), "{params:?}: {err}");
    }
    let long_window = BuildParams { window: 500, ..BuildParams::default() }.validate().unwrap();
    let err = build(&prepared, behaviors.clone(), &long_window, &Control::new()).unwrap_err();
    assert!(matches!(err, BuildError::ClipTooShort { .. }), "{err}");
    assert!(
        build(
            &[],
            vec![],
            &BuildParams::default().validate().expect("valid build params"),
            &Control::new()
        )
        .is_err()
    );
    // Another skeleton, whatever its joint count, cannot join the graph.
    let bvh = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/bvh/small.bvh");
    let other = crate::support::load_clip(&bvh, LengthUnit::Auto).unwrap();
    let mixed = vec![(clip("16_15"), vec!["walk".to_string()]), (other, vec!["walk".to_string()])];
    let (prepared, behaviors) =
        prepare(&mixed, &BuildParams::default().validate().expect("valid build params")).unwrap();
    let err = build(
        &prepared,
        behaviors,
        &BuildParams::default().validate().expect("valid build params"),
        &Control::new(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("small.bvh"), "{err}");
    // Clips whose parts disagree, or with a position that is not finite,
    // are named, not panicked over.
    let (prepared, behaviors) =
        prepare(&clips, &BuildParams::default().validate().expect("valid build params")).unwrap();
    let mut short_labels = prepared.clone();
    short_labels[0].labels.pop();
    let mut not_finite = prepared.clone();
    not_finite[0].poses.positions[40].y = f64::NAN;
    for broken in [short_labels, not_finite] {
        let err = build(
            &broken,
            behaviors.clone(),
            &BuildParams::default().validate().expect("valid build params"),
            &Control::new(),
        );
        let err = err.unwrap_err();
        assert!(
            matches!(err, BuildError::BadClip { .. }) && err.to_string().contains("16_15"),
            "{err}"
        );
    }
}

#[test]
fn a_mixed_class_models_each_behavior_as_its_own_graph_would() {
    let params = BuildParams::default();
    let (mixed, report) = soldier(&MIXED, &params);
    let (runs_only, _) = soldier(&MIXED[3..], &params);
    let names: Vec<&str> = report.thresholds.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, vec!["walk", "run"], "one threshold per behavior group");
    let (walk_t, run_t) = (report.thresholds[0].1, report.thresholds[1].1);
    assert!(run_t > walk_t, "runs vary more: {run_t} vs {walk_t}");
    let summary = |g: &MotionGraph, b: usize| {
        let sub = restrict_to_behavior(g, b);
        let mut edges: Vec<(u32, bool, i64, i64)> = sub
            .edges
            .iter()
            .map(|e| {
                let transition = matches!(e.kind, EdgeKind::Transition { .. });
                (
                    e.frames,
                    transition,
                    (e.delta.x * 1e6).round() as i64,
                    (e.delta.y * 1e6).round() as i64,
                )
            })
            .collect();
        edges.sort_unstable();
        edges
    };
    let run = mixed.behavior_index("run").unwrap();
    assert_eq!(summary(&mixed, run), summary(&runs_only, 0), "run subgraph as if built alone");
    // Walk-to-run transitions (MIXED lists 3 walks, then runs) must beat
    // the lower, walk threshold.
    for e in &mixed.edges {
        if let EdgeKind::Transition { distance } = e.kind {
            let (a, b) = (mixed.nodes[e.from as usize].clip, mixed.nodes[e.to as usize].clip);
            if (a < 3) != (b < 3) {
                assert!(distance <= walk_t, "cross-behavior transition at {distance}");
            }
        }
    }
}

/// Many near-static clips (people standing, waving: tiny distances the f32
/// screen barely rejects) beside a few walks and runs, under a small
/// candidate cap. The cap is per block of behavior groups, so the standing
/// clips fill only their own blocks and each locomotion behavior keeps
/// what it keeps alone (a one-hour library once kept no locomotion at all:
/// one cap for all pairs, filled by standing pairs).
#[test]
fn near_static_clips_cannot_starve_locomotion() {
    let lib = library(&Spec {
        windows: 6000,
        standing_share: 0.7,
        standing_seconds: 4.0,
        joints: None,
        perform: false,
        seed: 3,
    });
    let params = BuildParams { max_candidates: 2000, ..BuildParams::default() };
    let seen: Arc<Mutex<Vec<Progress>>> = Arc::default();
    let sink = Arc::clone(&seen);
    let control = Control::new().with_progress(move |p| sink.lock().expect("sink").push(p));
    let (mixed, report) = build(
        &lib.clips,
        lib.behaviors.clone(),
        &params.validate().expect("valid build params"),
        &control,
    )
    .unwrap();
    let capped: Vec<&str> = report
        .blocks
        .iter()
        .filter(|b| b.capped)
        .map(|b| report.groups[b.groups.0].as_str())
        .collect();
    assert!(!capped.is_empty(), "standing clips fill their blocks' caps");
    for (behavior, _) in LOCOMOTION {
        let (alone, _) = build(
            &lib.only(behavior),
            lib.behaviors.clone(),
            &params.validate().expect("valid build params"),
            &Control::new(),
        )
        .unwrap();
        assert!(FrameLevel::of(&mixed, behavior) == FrameLevel::of(&alone, behavior), "{behavior}");
        let kept = report.coverage.behavior(behavior).unwrap();
        let inner = lib.inner_frames(behavior);
        assert!(3 * kept.kept > 2 * inner, "{behavior} keeps {kept:?} of {inner} inner frames");
    }
    // Progress: each phase in order, the distance pass to the end.
    let seen = seen.lock().unwrap();
    let mut phases: Vec<Phase> = seen.iter().map(|p| p.phase).collect();
    phases.dedup();
    assert_eq!(phases.first(), Some(&Phase::Thresholds));
    assert_eq!(phases.last(), Some(&Phase::Assemble));
    assert!(phases.contains(&Phase::Distances) && phases.contains(&Phase::Refine));
    let distances = seen.iter().filter(|p| p.phase == Phase::Distances).map(|p| p.fraction);
    assert_eq!(distances.fold(0.0, f64::max), 1.0);
}

#[test]
fn the_report_says_what_pruning_kept_per_behavior_and_clip() {
    let (graph, report) = soldier(&MIXED, &BuildParams::default());
    let coverage = &report.coverage;
    let names: Vec<&str> = coverage.behaviors.iter().map(|b| b.name.as_str()).collect();
    assert_eq!(names, graph.behaviors.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(coverage.clips.len(), MIXED.len());
    for (c, (name, _)) in coverage.clips.iter().zip(MIXED) {
        assert_eq!(c.name, format!("{name}.amc"));
        assert!(c.kept <= c.frames && c.frames > 0, "{c:?}");
        // A clip's frames are its clip edges': one fewer than its frames.
        let frames = graph.clips.iter().find(|i| i.name == c.name).unwrap().frames;
        assert_eq!(c.frames, frames as u64 - 1);
    }
    let kept: u64 = coverage.clips.iter().map(|c| c.kept).sum();
    let in_graph: u64 =
        graph.edges.iter().filter(|e| e.kind == EdgeKind::Clip).map(|e| u64::from(e.frames)).sum();
    assert_eq!(kept, in_graph);
    for b in &coverage.behaviors {
        let i = graph.behavior_index(&b.name).unwrap();
        let clip_frames: u64 = graph
            .edges
            .iter()
            .filter(|e| e.kind == EdgeKind::Clip && e.has_label(i))
            .map(|e| u64::from(e.frames))
            .sum();
        assert_eq!(b.kept, clip_frames, "{}", b.name);
    }
    let dropped: Vec<&str> =
        coverage.clips.iter().filter(|c| c.kept == 0).map(|c| c.name.as_str()).collect();
    assert_eq!(coverage.dropped_clips, dropped);
}

/// The distance pass's index (`graph::distance::sparse`) leaves out only
/// tiles a rigorous bound rules out: the graph is the one every tile
/// gives, to the digest, on the bundled capture and on a mixed studio
/// library of newly performed copies, while the index computes fewer
/// pairs.
#[test]
fn the_distance_index_changes_no_graph() {
    let exhaustive = BuildParams { index: false, ..BuildParams::default() };
    let skipped = |r: &BuildReport| r.blocks.iter().map(|b| b.pairs_skipped).sum::<u64>();
    let (indexed, with) = soldier(&MIXED, &BuildParams::default());
    let (every, without) = soldier(&MIXED, &exhaustive);
    assert_eq!(indexed.digest(), every.digest(), "bundled capture");
    assert_eq!(with.transitions, without.transitions);
    assert!(skipped(&with) >= skipped(&without));

    let lib = library(&Spec {
        windows: 8000,
        standing_share: 0.5,
        standing_seconds: 4.0,
        joints: None,
        perform: true,
        seed: 7,
    });
    let run = |params: &BuildParams| {
        let params = params.validate().expect("valid build params");
        build(&lib.clips, lib.behaviors.clone(), &params, &Control::new()).expect("builds")
    };
    let ((indexed, with), (every, without)) = (run(&BuildParams::default()), run(&exhaustive));
    assert!(with.transitions > 1000, "{} transitions", with.transitions);
    assert_eq!(indexed.digest(), every.digest(), "mixed studio library");
    assert_eq!(with.transitions, without.transitions);
    assert!(
        skipped(&with) > skipped(&without),
        "the index skipped {} pairs, the moment bound alone {}",
        skipped(&with),
        skipped(&without)
    );
    for (a, b) in with.blocks.iter().zip(&without.blocks) {
        assert_eq!(
            (a.pairs, a.screened <= b.screened, a.candidates),
            (b.pairs, true, b.candidates)
        );
    }
}
