//! Capture we have not seen: the same CMU takes as the public BVH
//! conversions write them (CMU units, one joint per bone) and as a
//! joint-orient exporter lays them out (bones along local x, orientation in
//! the channels). Same global motion, so the same height, speed, path,
//! facing and cost map, and AUTO finds the unit.

mod support;

use std::path::{Path, PathBuf};
use std::process::Command;

use motioncost::Control;
use motioncost::costmap::{
    Algorithm, CostMap, ExactParams, GridSpec, MapLimits, MapRequest, compute_map,
};
use motioncost::graph::MotionGraph;
use motioncost::graph::build::{BuildParams, build, prepare};
use motioncost::mocap::fk::rest_positions;
use motioncost::mocap::{Clip, LengthUnit, bvh};
use serde_json::Value;
use support::rig::{amc_as_bvh, rerig};
use support::{load_clip, sample};

/// Walks (straight, left turn, right turn) and runs (straight, left turn).
const TAKES: [&str; 5] = ["16_15", "16_17", "16_29", "16_35", "16_41"];

fn scratch() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("motioncost-rig-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch folder");
    dir
}

fn amc(take: &str) -> PathBuf {
    sample(&format!("cmu-16/{take}.amc"))
}

/// Writes the take as a CMU-unit BVH and as its re-rigged twin.
fn bvh_files(take: &str) -> (PathBuf, PathBuf) {
    let original = load_clip(&amc(take), LengthUnit::Auto).expect("sample loads");
    let converted = amc_as_bvh(&original.motion);
    let twisted = rerig(&converted, 7);
    let dir = scratch();
    let write = |name: String, motion| {
        let path = dir.join(name);
        let file = std::fs::File::create(&path).expect("create bvh");
        bvh::write(motion, std::io::BufWriter::new(file)).expect("write bvh");
        path
    };
    (write(format!("{take}.bvh"), &converted), write(format!("{take}-rerigged.bvh"), &twisted))
}

fn inspect(path: &Path) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_motioncost"))
        .args(["inspect", path.to_str().expect("utf-8 path"), "--json"])
        .output()
        .expect("motioncost runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("inspect prints JSON")
}

/// The figures `inspect` gives that must not depend on the rig.
const FIGURES: [&str; 4] = ["height_m", "root_path_m", "mean_speed_mps", "heading_change_deg"];

fn assert_same_figures(a: &Value, b: &Value, what: &str) {
    for key in FIGURES {
        let (x, y) = (a[key].as_f64().expect(key), b[key].as_f64().expect(key));
        // 1%, or half a degree of turn / a millimetre where the value is ~0.
        let tol = (0.01 * x.abs()).max(if key == "heading_change_deg" { 0.5 } else { 1e-3 });
        assert!((x - y).abs() <= tol, "{what}: {key} {x} vs {y}");
    }
    assert_eq!(a["frames"], b["frames"], "{what}");
}

#[test]
fn cmu_takes_as_public_bvh_conversions_inspect_like_their_amc() {
    for take in TAKES {
        let (converted, _) = bvh_files(take);
        let from_amc = inspect(&amc(take));
        let from_bvh = inspect(&converted);
        assert_eq!(from_bvh["unit"], "cmu", "{take}: AUTO reads CMU units");
        assert_eq!(from_bvh["unit_inferred"], true);
        assert_eq!(from_amc["unit"], "cmu", "{take}: the ASF says so");
        assert_eq!(from_amc["unit_inferred"], false);
        assert_same_figures(&from_amc, &from_bvh, take);
        let height = from_bvh["height_m"].as_f64().expect("height");
        assert!((1.5..=1.9).contains(&height), "{take} stands {height} m");
    }
}

fn heading_at_start(clip: &Clip) -> f64 {
    clip.poses.trajectory.poses[0].heading
}

#[test]
fn a_rerigged_take_inspects_and_faces_the_same() {
    for take in TAKES {
        let (converted, rerigged) = bvh_files(take);
        let a = load_clip(&converted, LengthUnit::Auto).expect("converted loads");
        let b = load_clip(&rerigged, LengthUnit::Auto).expect("re-rigged loads");
        // The re-rigged zero pose is no standing figure: the test would be
        // empty if it were.
        let rest_height = |clip: &Clip| {
            let ys = rest_positions(&clip.motion.skeleton).iter().map(|p| p.y).collect::<Vec<_>>();
            let (lo, hi) = ys.iter().fold((f64::MAX, f64::MIN), |(l, h), &y| (l.min(y), h.max(y)));
            (hi - lo) * clip.meters_per_unit
        };
        assert!((rest_height(&a) - rest_height(&b)).abs() > 0.2, "{take}: rigs differ at rest");
        assert_eq!(b.unit, LengthUnit::Cmu, "{take}");
        let turn = motioncost::mocap::wrap_angle(heading_at_start(&a) - heading_at_start(&b));
        assert!(turn.abs().to_degrees() < 0.5, "{take}: faces {} deg apart", turn.to_degrees());
        assert_same_figures(&inspect(&converted), &inspect(&rerigged), take);
    }
}

fn run_graph(paths: &[PathBuf]) -> MotionGraph {
    let clips: Vec<(Clip, Vec<String>)> = paths
        .iter()
        .map(|p| (load_clip(p, LengthUnit::Auto).expect("clip loads"), vec!["run".to_string()]))
        .collect();
    let params = BuildParams { class: "runner".into(), ..BuildParams::default() };
    let (prepared, behaviors) = prepare(&clips, &params).expect("prepare");
    build(&prepared, behaviors, &params, &Control::new()).expect("build").0
}

fn run_map(graph: &MotionGraph) -> CostMap {
    let request = MapRequest {
        behavior: "run".into(),
        grid: GridSpec::square(15.24, 10),
        params: Default::default(),
        algorithm: Algorithm::Exact(ExactParams::default()),
        environment: None,
        motion: None,
    };
    let valid = request.validate(graph, graph.digest(), &MapLimits::default()).expect("valid");
    compute_map(graph, &valid, &Control::new()).expect("map").map
}

#[test]
fn a_rerigged_library_gives_the_same_run_map() {
    let runs = ["16_35", "16_36", "16_41", "16_43", "16_55"];
    let (converted, rerigged): (Vec<_>, Vec<_>) = runs.iter().map(|t| bvh_files(t)).unzip();
    let (a, b) = (run_map(&run_graph(&converted)), run_map(&run_graph(&rerigged)));
    assert!(a.reached() > 50, "the run map covers the field: {}", a.reached());
    assert_eq!(a.reached(), b.reached());
    for (i, (x, y)) in a.frames.iter().zip(&b.frames).enumerate() {
        assert!(
            x == y || (x - y).abs() <= 0.01 * x.abs(),
            "cell {i}: {x} vs {y} frames on the re-rigged graph"
        );
    }
}
