//! Capture we have not seen: the same CMU takes as the public BVH
//! conversions write them (CMU units, one joint per bone), as a
//! joint-orient exporter lays them out (bones along local x, orientation in
//! the channels), and as a studio pipeline writes them (that, with each
//! joint's whole local translation in 6 channels and zero-length end
//! sites). Same global motion, so the same height, speed, path, facing and
//! cost map, and AUTO finds the unit. Rigs that cannot show their facing
//! say so; capture no person could have made is refused.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::support::rig::{Export, amc_as_bvh, cut_below, export, rerig};
use crate::support::{load_clip, sample, sample_clips};
use motioncost::Control;
use motioncost::costmap::{
    Algorithm, CostMap, ExactParams, GridSpec, MapLimits, MapRequest, compute_map,
};
use motioncost::graph::MotionGraph;
use motioncost::graph::build::{BuildParams, build, prepare};
use motioncost::mocap::fk::{forward_kinematics, rest_positions};
use motioncost::mocap::{Clip, ClipFormat, ClipHeader, LengthUnit, Limits, Motion, bvh, read_clip};
use serde_json::Value;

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

/// One take as BVH files of three rigs.
struct Files {
    /// The public conversions' layout.
    converted: PathBuf,
    /// Joint orients, translations added to offsets.
    rerigged: PathBuf,
    /// Joint orients, whole local translations in the channels, zero-length
    /// end sites.
    studio: PathBuf,
}

/// Writes `motion` as `name` in a folder of its own: tests run side by
/// side, and several write the same take in different rigs.
fn write_bvh(name: &str, motion: &Motion) -> PathBuf {
    static WRITTEN: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = WRITTEN.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = scratch().join(n.to_string());
    std::fs::create_dir_all(&dir).expect("scratch folder");
    let path = dir.join(name);
    let file = std::fs::File::create(&path).expect("create bvh");
    bvh::write(motion, std::io::BufWriter::new(file)).expect("write bvh");
    path
}

/// Writes the take in each rig.
fn bvh_files(take: &str) -> Files {
    let original = load_clip(&amc(take), LengthUnit::Auto).expect("sample loads");
    let converted = amc_as_bvh(&original.motion);
    Files {
        converted: write_bvh(&format!("{take}.bvh"), &converted),
        rerigged: write_bvh(&format!("{take}-rerigged.bvh"), &rerig(&converted, 7)),
        studio: write_bvh(&format!("{take}-studio.bvh"), &export(&converted, 11, Export::Studio)),
    }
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
        let from_amc = inspect(&amc(take));
        let from_bvh = inspect(&bvh_files(take).converted);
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
        let Files { converted, rerigged, .. } = bvh_files(take);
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
    let (prepared, behaviors) =
        prepare(&clips, &params.validate().expect("valid build params")).expect("prepare");
    build(&prepared, behaviors, &params.validate().expect("valid build params"), &Control::new())
        .expect("build")
        .0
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
    let files: Vec<Files> = runs.iter().map(|t| bvh_files(t)).collect();
    let map_of = |rig: fn(&Files) -> &PathBuf| {
        run_map(&run_graph(&files.iter().map(|f| rig(f).clone()).collect::<Vec<_>>()))
    };
    let a = map_of(|f| &f.converted);
    assert!(a.reached() > 50, "the run map covers the field: {}", a.reached());
    for (rig, b) in [("re-rigged", map_of(|f| &f.rerigged)), ("studio", map_of(|f| &f.studio))] {
        assert_eq!(a.reached(), b.reached(), "{rig}");
        for (i, (x, y)) in a.frames.iter().zip(&b.frames).enumerate() {
            assert!(
                x == y || (x - y).abs() <= 0.01 * x.abs(),
                "cell {i}: {x} vs {y} frames on the {rig} graph"
            );
        }
        // A runner is faster ahead than behind: the map is not mirrored.
        let mean = |x0: f64, x1: f64| {
            let (sum, n) = (0..b.grid.cells_x)
                .flat_map(|c| (0..b.grid.cells_y).map(move |r| (c, r)))
                .filter(|&(c, r)| {
                    let (x, y) = b.grid.cell_center(c, r);
                    (x0..=x1).contains(&x) && y.abs() < 1.0
                })
                .map(|(c, r)| b.seconds(c, r).unwrap_or(f64::INFINITY))
                .fold((0.0, 0), |(s, n), t| (s + t, n + 1));
            sum / f64::from(n)
        };
        let (ahead, behind) = (mean(3.0, 6.2), mean(-6.2, -3.0));
        assert!(behind > ahead + 0.5, "{rig}: {ahead} s ahead, {behind} s behind");
    }
}

#[test]
fn a_studio_export_reads_like_the_original_take() {
    for take in TAKES {
        let original = load_clip(&amc(take), LengthUnit::Auto).expect("sample loads");
        let converted = amc_as_bvh(&original.motion);
        let studio = export(&converted, 11, Export::Studio);
        // Every joint of the conversion has its namesake at the same place.
        let mpu = LengthUnit::Cmu.meters().unwrap();
        let (a, b) = (forward_kinematics(&converted, mpu), forward_kinematics(&studio, mpu));
        let worst = (0..a.frame_count())
            .flat_map(|f| {
                let (a, b) = (&a, &b);
                a.joint_names.iter().enumerate().map(move |(j, name)| {
                    let k = b.joint_names.iter().position(|n| n == name).expect(name);
                    (a.frame(f)[j] - b.frame(f)[k]).length()
                })
            })
            .fold(0.0, f64::max);
        assert!(worst <= 1e-3, "{take}: joints up to {worst} m apart");
        let turn = motioncost::mocap::wrap_angle(
            a.trajectory.poses[0].heading - b.trajectory.poses[0].heading,
        );
        assert!(turn.abs().to_degrees() < 0.5, "{take}: faces {} deg apart", turn.to_degrees());

        let path = bvh_files(take).studio;
        let (from_amc, from_studio) = (inspect(&amc(take)), inspect(&path));
        assert_same_figures(&from_amc, &from_studio, take);
        assert_eq!(from_studio["unit"], "cmu", "{take}: AUTO reads CMU units");
        let replaced = from_studio["offsets_replaced_by_channels"].as_u64().unwrap();
        assert!(replaced >= 30, "{take}: {replaced} offsets replaced");
        assert_eq!(from_studio["facing"]["source"], "feet", "{take}");
        assert!(from_studio["facing"]["confidence"].as_f64().unwrap() > 0.9, "{take}");
        assert_eq!(from_studio["warnings"], serde_json::json!([]), "{take}");
        for key in ["height_m", "top_speed_mps"] {
            let (x, y) = (from_amc[key].as_f64().unwrap(), from_studio[key].as_f64().unwrap());
            assert!((x - y).abs() <= 0.01 * x, "{take}: {key} {x} vs {y}");
        }
    }
}

/// Every bundled clip and its conversions, as clips.
fn every_locomotion_clip() -> Vec<Clip> {
    let mut clips = Vec::new();
    for folder in ["cmu-16", "cmu-17-sneak", "cmu-06-dribble"] {
        for path in sample_clips(folder, None) {
            let original = load_clip(&path, LengthUnit::Auto).expect("sample loads");
            let converted = amc_as_bvh(&original.motion);
            let studio = export(&converted, 3, Export::Studio);
            let name = original.name.clone();
            for (rig, motion) in [("converted", converted), ("studio", studio)] {
                let mut bytes = Vec::new();
                bvh::write(&motion, &mut bytes).expect("write bvh");
                let header = ClipHeader { name: format!("{name} ({rig})"), ..Default::default() };
                let clip = read_clip(bytes.as_slice(), ClipFormat::Bvh, header, &Limits::default())
                    .expect("conversion reads");
                clips.push(Clip { labels: original.labels.clone(), ..clip });
            }
            clips.push(original);
        }
    }
    clips
}

#[test]
fn facing_agrees_with_travel_on_every_locomotion_clip() {
    let clips = every_locomotion_clip();
    assert_eq!(clips.len(), 3 * 20);
    for clip in &clips {
        let offset = clip.figure.travel_offset_rad.expect("every sample travels");
        assert!(offset.abs().to_degrees() <= 30.0, "{}: travels {offset} rad off", clip.name);
        assert!(!clip.figure.facing.is_ambiguous(), "{}: {:?}", clip.name, clip.figure.facing);
        assert!(clip.warnings().is_empty(), "{}: {:?}", clip.name, clip.warnings());
    }
}

#[test]
fn a_rig_without_feet_says_where_its_facing_comes_from() {
    let original = load_clip(&amc("16_15"), LengthUnit::Auto).expect("sample loads");
    let converted = amc_as_bvh(&original.motion);
    // Legs end at the ankle: the walking knees still show the way.
    let footless = cut_below(&converted, &["lfoot", "rfoot"], false);
    let from_knees = inspect(&write_bvh("16_15-footless.bvh", &footless));
    assert_eq!(from_knees["facing"]["source"], "knees");
    assert_eq!(from_knees["facing"]["ambiguous"], false);
    let mpu = LengthUnit::Cmu.meters().unwrap();
    let turn = motioncost::mocap::wrap_angle(
        forward_kinematics(&converted, mpu).trajectory.poses[0].heading
            - forward_kinematics(&footless, mpu).trajectory.poses[0].heading,
    );
    assert!(turn.abs().to_degrees() < 0.5, "the knees face {} deg off", turn.to_degrees());
    // Straight legs and no feet: nothing says which way it faces, and the
    // report says so instead of guessing quietly.
    let still = cut_below(&converted, &["lfoot", "rfoot"], true);
    let guessed = inspect(&write_bvh("16_15-still.bvh", &still));
    assert_eq!(guessed["facing"]["source"], "convention");
    assert_eq!(guessed["facing"]["ambiguous"], true);
    let warnings = guessed["warnings"].as_array().unwrap();
    assert!(warnings.iter().any(|w| w.as_str().unwrap().contains("facing is a guess")));
}

#[test]
fn capture_no_person_made_is_refused_with_the_unit_that_fits() {
    let path = bvh_files("16_35").converted;
    let out = Command::new(env!("CARGO_BIN_EXE_motioncost"))
        .args(["inspect", path.to_str().unwrap(), "--unit", "meters", "--json"])
        .output()
        .expect("motioncost runs");
    assert!(!out.status.success(), "a 28 m runner is refused");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("implausible for a person in unit meters"), "{err}");
    assert!(err.contains("unit cmu would make it 1.6"), "{err}");
    let out = Command::new(env!("CARGO_BIN_EXE_motioncost"))
        .args(["inspect", path.to_str().unwrap(), "--unit", "meters", "--accept-implausible"])
        .args(["--json"])
        .output()
        .expect("motioncost runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let accepted: Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert!(accepted["height_m"].as_f64().unwrap() > 20.0);
    let warnings = accepted["warnings"].as_array().unwrap();
    assert!(warnings[0].as_str().unwrap().starts_with("accepted as it is: implausible"));
}
