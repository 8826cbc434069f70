//! Capability reports on real CMU capture: the library's report of a
//! mixed class (walks, runs, the sneak and a clip too short to loop), a
//! variant's, the PNG sheet, and the same report through `GetGraph` on a
//! real server.

use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;

use crate::support::server::{TestServer, build as build_class, put_class, upload_amcs, wounded};
use crate::support::{load_clip, sample};
use motioncost::Control;
use motioncost::capability::report::{CELLS_PER_RADIUS, HORIZONS_S, report};
use motioncost::capability::{GraphReport, render_sheet};
use motioncost::costmap::MapLimits;
use motioncost::graph::build::{BuildParams, build, prepare};
use motioncost::graph::edit::{Edit, derive};
use motioncost::graph::{EdgeKind, MotionGraph};
use motioncost::mocap::{Clip, LengthUnit};
use motioncost::service::pb::{self, graph_service_client::GraphServiceClient};
use tonic::Code;
use tonic_types::StatusExt;

/// Walks straight, left and right, runs straight, left and right.
const SOLDIER: [&str; 6] = ["16_15", "16_17", "16_29", "16_35", "16_41", "16_43"];

fn soldier_paths() -> Vec<PathBuf> {
    SOLDIER.iter().map(|n| sample(&format!("cmu-16/{n}.amc"))).collect()
}

fn loaded(path: &Path, extra: &[&str]) -> (Clip, Vec<String>) {
    let clip = load_clip(path, LengthUnit::Auto).unwrap_or_else(|e| panic!("{path:?}: {e}"));
    (clip, extra.iter().map(|l| l.to_string()).collect())
}

/// The first half second of the straight run 16_55, labelled `sprint`
/// and nothing else: 15 frames at 30 Hz, long enough to build with a
/// 10-frame window, too short for any transition within itself, so
/// pruning drops it whole.
fn short_sprint(dir: &Path) -> (Clip, Vec<String>) {
    std::fs::copy(sample("cmu-16/16.asf"), dir.join("16.asf")).unwrap();
    let amc = std::fs::read_to_string(sample("cmu-16/16_55.amc")).unwrap();
    let mut kept = Vec::new();
    for line in amc.lines() {
        if line.trim().parse::<u32>().is_ok_and(|frame| frame > 60) {
            break;
        }
        kept.push(line);
    }
    let path = dir.join("16_99.amc");
    std::fs::write(&path, kept.join("\n") + "\n").unwrap();
    loaded(&path, &["sprint"])
}

fn graph_of(clips: &[(Clip, Vec<String>)], class: &str) -> MotionGraph {
    let params = BuildParams { class: class.into(), ..BuildParams::default() };
    let (prepared, behaviors) =
        prepare(clips, &params.validate().expect("valid build params")).expect("prepare");
    build(&prepared, behaviors, &params.validate().expect("valid build params"), &Control::new())
        .expect("build")
        .0
}

/// The soldier's six clips, the sneak and the short sprint.
fn mixed_graph() -> MotionGraph {
    let dir = tempfile::tempdir().unwrap();
    let mut clips: Vec<_> = soldier_paths().iter().map(|p| loaded(p, &[])).collect();
    clips.push(loaded(&sample("cmu-17-sneak/17_03.amc"), &[]));
    clips.push(short_sprint(dir.path()));
    graph_of(&clips, "mixed")
}

fn full_report(graph: &MotionGraph) -> GraphReport {
    report(graph, &[], &MapLimits::default(), &Control::new()).expect("report")
}

fn behavior<'a>(r: &'a GraphReport, name: &str) -> &'a motioncost::capability::BehaviorReport {
    r.behaviors.iter().find(|b| b.behavior == name).unwrap_or_else(|| panic!("no {name}"))
}

#[test]
fn a_mixed_cmu_class_reports_envelopes_areas_asymmetry_and_its_dropped_clip() {
    let graph = mixed_graph();
    let r = full_report(&graph);
    let names: Vec<&str> = r.behaviors.iter().map(|b| b.behavior.as_str()).collect();
    assert_eq!(names, ["run", "sneak", "sprint", "walk"]);

    // Frames kept per clip: each clip's length, and the clip edges' sum.
    assert_eq!(r.clips.len(), graph.clips.len());
    for (row, clip) in r.clips.iter().zip(&graph.clips) {
        assert_eq!((row.name.as_str(), row.frames), (clip.name.as_str(), clip.frames as u64 - 1));
        assert!(row.kept <= row.frames, "{row:?}");
    }
    let in_graph: u64 =
        graph.edges.iter().filter(|e| e.kind == EdgeKind::Clip).map(|e| u64::from(e.frames)).sum();
    assert_eq!(r.clips.iter().map(|c| c.kept).sum::<u64>(), in_graph);
    assert_eq!(r.dropped_clips, ["16_99.amc"]);

    // The sprint lost every frame: it cannot loop, and says so.
    let sprint = behavior(&r, "sprint");
    assert_eq!(sprint.frames, 0);
    assert!(sprint.envelopes.is_none() && sprint.reach.is_empty() && sprint.reach_map.is_none());
    assert_eq!((sprint.behind_s, sprint.ahead_s, sprint.asymmetry()), (None, None, None));

    for b in r.behaviors.iter().filter(|b| b.frames > 0) {
        let e = b.envelopes.unwrap_or_else(|| panic!("{} has frames", b.behavior));
        for (what, v) in [("speed", e.speed_mps), ("turn rate", e.turn_rate_rad_per_s)] {
            assert!(v.min <= v.median && v.median <= v.max, "{} {what}: {v:?}", b.behavior);
        }
        assert!(e.speed_mps.min >= 0.0 && e.speed_mps.max < 8.0, "{}: {e:?}", b.behavior);
        // Usable frames per clip never exceed the clip's frames of it.
        assert!(b.clips.iter().all(|c| c.kept <= c.frames), "{}", b.behavior);
        assert_eq!(b.reach.len(), HORIZONS_S.len());
        for pair in b.reach.windows(2) {
            assert!(pair[0].area_m2 <= pair[1].area_m2, "{}: {:?}", b.behavior, b.reach);
        }
        // The map is sized for 10 s at the top speed: nothing reaches its edge.
        assert!(b.reach.iter().all(|a| !a.clipped && a.area_m2 > 0.0), "{}", b.behavior);
        assert_eq!(b.reach_map.as_ref().unwrap().grid.cells_x, 2 * CELLS_PER_RADIUS + 1);
        assert!(!b.truncated, "{}", b.behavior);
        // An unreachable side is None, never a number, and so is the ratio.
        let both = b.behind_s.is_some() && b.ahead_s.is_some();
        assert_eq!(b.asymmetry().is_some(), both, "{}", b.behavior);
    }
    let (walk, run) = (behavior(&r, "walk"), behavior(&r, "run"));
    let median = |b: &motioncost::capability::BehaviorReport| b.envelopes.unwrap().speed_mps.median;
    assert!(median(run) > median(walk) + 0.5, "run {} walk {}", median(run), median(walk));
    assert!(median(walk) > median(behavior(&r, "sneak")));
    assert!(run.reach[2].area_m2 > walk.reach[2].area_m2);
    // Forward movers: 3 m behind takes longer than 3 m ahead.
    for b in [walk, run] {
        let a = b.asymmetry().unwrap_or_else(|| panic!("{} reaches both sides", b.behavior));
        assert!(a > 1.0, "{}: {a}", b.behavior);
    }
    // The walks turn both ways (16_17 left, 16_29 right): signed envelope.
    let turn = walk.envelopes.unwrap().turn_rate_rad_per_s;
    assert!(turn.min < -0.5 && turn.max > 0.5, "{turn:?}");
    // The sneak clip walks one way for 3.6 s: 3 m behind is out of reach.
    let sneak = behavior(&r, "sneak");
    assert!(sneak.ahead_s.is_some() && sneak.behind_s.is_none(), "{sneak:?}");

    // The sheet: three maps side by side, the charts and text below.
    let mut png = Vec::new();
    render_sheet(&r, &mut png).unwrap();
    let (width, height) = png_size(&png);
    // 31-cell maps at 11 px, 16 px apart, margins and the scale bar.
    assert_eq!(width, 12 + 3 * (31 * 11 + 16) + 16 + 64 + 12);
    assert!(height > 12 + 28 + 31 * 11 + 200, "{height}");
    assert!(png.len() < 100_000, "{} bytes", png.len());
}

fn png_size(bytes: &[u8]) -> (u32, u32) {
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let reader = decoder.read_info().expect("a PNG");
    let info = reader.info();
    (info.width, info.height)
}

#[test]
fn a_variant_without_run_reports_run_as_unable_to_loop_and_walks_within_its_limit() {
    let clips: Vec<_> = soldier_paths().iter().map(|p| loaded(p, &[])).collect();
    let graph = graph_of(&clips, "soldier");
    let edits = [Edit::DisableBehavior("run".into()), Edit::MaxSpeed(1.6)];
    let hurt = derive(&graph, "soldier/wounded", &edits).unwrap();
    let r = report(&hurt, &[], &MapLimits::default(), &Control::new()).unwrap();
    assert_eq!(r.class, "soldier/wounded");
    assert_eq!(behavior(&r, "run").frames, 0);
    assert!(behavior(&r, "run").reach.is_empty());
    let walk = behavior(&r, "walk");
    // A window's chord is never longer than its frames' steps.
    assert!(walk.envelopes.unwrap().speed_mps.max <= 1.6 + 1e-9, "{:?}", walk.envelopes);
    // Asking for one behavior reports that one; an unknown one is an error
    // naming the graph's behaviors.
    let only = report(&hurt, &["walk".into()], &MapLimits::default(), &Control::new()).unwrap();
    assert_eq!(only.behaviors.len(), 1);
    assert_eq!(only.behaviors[0].reach, walk.reach);
    let err = report(&hurt, &["fly".into()], &MapLimits::default(), &Control::new()).unwrap_err();
    assert!(err.to_string().contains("walk"), "{err}");
}

#[tokio::test(flavor = "multi_thread")]
async fn get_graph_reports_each_graph_through_the_engines_maps() {
    let server = TestServer::start().await;
    let channel = server.channel().await;
    let ids = upload_amcs(&channel, &sample("cmu-16/16.asf"), &soldier_paths()).await;
    put_class(&channel, "soldier", &ids, vec![wounded()]).await;
    build_class(&channel, "soldier").await;
    let mut graphs = GraphServiceClient::new(channel.clone());
    let ask = |capability, capability_png| pb::GetGraphRequest {
        class_name: "soldier".into(),
        capability,
        capability_png,
    };

    // Without the flag: no maps, no report.
    let plain = graphs.get_graph(ask(false, false)).await.unwrap().into_inner();
    assert!(plain.graphs.iter().all(|g| g.capability.is_none()));
    let computed = || server.engine().counts().maps_computed.load(Ordering::Relaxed);
    assert_eq!(computed(), 0);

    let answer = graphs.get_graph(ask(true, true)).await.unwrap().into_inner();
    let maps = computed();
    // Two maps per behavior that loops: run and walk, then the wounded walk.
    assert_eq!(maps, 6);
    let clips: Vec<_> = soldier_paths().iter().map(|p| loaded(p, &[])).collect();
    let library = graph_of(&clips, "soldier");
    let edits = [Edit::DisableBehavior("run".into()), Edit::MaxSpeed(1.6)];
    let hurt = derive(&library, "soldier/wounded", &edits).unwrap();
    for (summary, graph) in answer.graphs.iter().zip([&library, &hurt]) {
        let got = summary.capability.as_ref().expect("a report per graph");
        let want = full_report(graph);
        assert_eq!(got.dropped_clips, want.dropped_clips);
        let kept: Vec<u64> = got.clips.iter().map(|c| c.kept).collect();
        assert_eq!(kept, want.clips.iter().map(|c| c.kept).collect::<Vec<_>>());
        assert_eq!(got.behaviors.len(), want.behaviors.len());
        for (g, w) in got.behaviors.iter().zip(&want.behaviors) {
            assert_eq!((g.behavior.as_str(), g.frames), (w.behavior.as_str(), w.frames));
            let areas: Vec<f64> = g.reach.iter().map(|a| a.area_m2).collect();
            assert_eq!(areas, w.reach.iter().map(|a| a.area_m2).collect::<Vec<_>>());
            assert_eq!(
                (g.behind_s, g.ahead_s, g.asymmetry),
                (w.behind_s, w.ahead_s, w.asymmetry())
            );
            let speed = g.speed_mps.map(|e| (e.min, e.median, e.max));
            let e = w.envelopes.map(|e| e.speed_mps);
            assert_eq!(speed, e.map(|e| (e.min, e.median, e.max)), "{}", g.behavior);
        }
        // The sheet is the library's, drawn from the same report.
        let mut sheet = Vec::new();
        render_sheet(&want, &mut sheet).unwrap();
        assert_eq!(png_size(&got.png), png_size(&sheet));
    }
    let wounded_run = &answer.graphs[1].capability.as_ref().unwrap().behaviors[0];
    assert_eq!((wounded_run.behavior.as_str(), wounded_run.frames), ("run", 0));
    assert!(wounded_run.speed_mps.is_none() && wounded_run.asymmetry.is_none());

    // Asked again: every map comes from the cache.
    let again = graphs.get_graph(ask(true, false)).await.unwrap().into_inner();
    assert_eq!(computed(), maps);
    assert!(again.graphs.iter().all(|g| g.capability.as_ref().is_some_and(|c| c.png.is_empty())));

    // A sheet without its report is a named bad argument.
    let status = graphs.get_graph(ask(false, true)).await.unwrap_err();
    assert_eq!(status.code(), Code::InvalidArgument);
    let field = status.get_details_bad_request().and_then(|b| b.field_violations.first().cloned());
    assert_eq!(field.map(|v| v.field).as_deref(), Some("capability_png"));
    server.stop().await;
}
