//! The paths the fuzz targets drive, in one place: each target in
//! `fuzz_targets/` is one call into this file, and `tests/it/fuzz_corpus.rs`
//! replays the regression corpus through the same functions, so a replayed
//! input runs exactly what the fuzzer ran.
//!
//! Every function takes untrusted bytes and returns nothing: an error is a
//! fine answer, a panic (or an abort, a hang, an allocation past the RSS
//! limit) is a bug. Past the parsers, each path also checks a contract the
//! library states in its docs (a writer's output reads back, a sweep
//! equals the naive scan); a broken contract panics too.
//!
//! Limits are much smaller than [`Limits::default`] (see [`limits`]) so
//! one run stays in milliseconds; the bounds themselves are tested by the
//! main crate's own tests.

use std::sync::OnceLock;

use motioncost::Control;
use motioncost::costmap::{
    ExactParams, GridSpec, MapLimits, MonteCarloParams, Unroll, UnrollParams, UnrollRequest, exact,
    exact_at, grassfire, monte_carlo, planning_graph,
};
use motioncost::graph::build::{BuildParams, build, prepare};
use motioncost::graph::format;
use motioncost::graph::{GroundPose, MotionGraph};
use motioncost::mocap::resample::resample;
use motioncost::mocap::{
    Channel, Clip, ClipFormat, ClipHeader, LengthUnit, Limits, Motion, Skeleton, amc, asf, bvh,
    labels, read_clip,
};
use motioncost::world::{World, WorldLimits, ros};

/// The graph rate every path resamples to.
const FPS: f64 = 30.0;

/// The CMU skeleton AMC inputs move unless they pick the tiny one.
const CMU_ASF: &[u8] = include_bytes!("../samples/cmu-16/16.asf");

/// A five-bone hand-written skeleton (radians, odd axis orders): an AMC
/// input starting with [`TINY_MARKER`] moves it, so short inputs reach the
/// frame parser and FK with few bytes.
const TINY_ASF: &[u8] = include_bytes!("../tests/data/asf/handmade.asf");

/// First bytes of an AMC input that select [`TINY_ASF`]. It is an AMC
/// comment line, so the parser reads the whole input either way.
pub const TINY_MARKER: &[u8] = b"#tiny";

/// Small bounds so that each run is fast (a CMU clip is ~350 KB, < 10k
/// frames, 31 joints): 1 MiB files, 10,000 frames, 2^20 frames × joints
/// (24 MiB of positions), lines up to 64 KiB. The rest are the defaults.
#[must_use]
pub fn limits() -> Limits {
    Limits {
        max_bytes: 1 << 20,
        max_frames: 10_000,
        max_samples: 1 << 20,
        max_line_bytes: 64 << 10,
        ..Limits::default()
    }
}

/// Writers may spell a number longer than its input did (`1e300` is
/// written as 301 digits), so read-backs allow more bytes.
fn roomy_limits() -> Limits {
    Limits { max_bytes: 256 << 20, max_line_bytes: 16 << 20, ..limits() }
}

/// Graph builds run only on clips this small at the graph rate: a build
/// is the costliest stage, quadratic in frames.
const BUILD_MAX_FRAMES: usize = 90;
const BUILD_MAX_JOINTS: usize = 64;

/// A BVH clip: parse, unit (AUTO), FK, coordinate checks, resample; the
/// BVH writer's round trip; and for a small clip, a graph build whose
/// bytes then take the [`graph`] path.
pub fn bvh(data: &[u8]) {
    let limits = limits();
    let info = ClipHeader { name: "fuzz.bvh".into(), ..ClipHeader::default() };
    let Ok(clip) = read_clip(data, ClipFormat::Bvh, info, &limits) else {
        return;
    };
    let Ok(poses) = resample(&clip.poses, FPS, limits.max_samples) else {
        return;
    };
    // `bvh::write` promises that `parse` reads its output back equal.
    let mut text = Vec::new();
    if bvh::write(&clip.motion, &mut text).is_ok() {
        let back = bvh::parse(text.as_slice(), &roomy_limits());
        assert_eq!(back.as_ref().ok(), Some(&clip.motion), "BVH round trip: {back:?}");
    }
    if poses.frame_count() <= BUILD_MAX_FRAMES && poses.joints() <= BUILD_MAX_JOINTS {
        build_graph(clip);
    }
}

/// Builds a one-behavior graph from `clip` and runs its bytes through
/// [`graph`].
fn build_graph(clip: Clip) {
    let params = BuildParams { class: "fuzz".into(), window: 5, ..BuildParams::default() };
    let params = params.validate().expect("valid build params");
    let clips = [(clip, vec!["fuzz".to_string()])];
    let Ok((prepared, behaviors)) = prepare(&clips, &params) else {
        return;
    };
    if let Ok((g, _)) = build(&prepared, behaviors, &params, &motioncost::Control::new()) {
        graph(&format::to_bytes(&g));
    }
}

/// An ASF skeleton: parse, then a few synthetic frames of every channel
/// written as AMC and read back through the whole clip path (FK,
/// coordinate checks, resample); and the ASF writer's round trip.
pub fn asf(data: &[u8]) {
    let limits = limits();
    let Ok(skeleton) = asf::parse(data, &limits) else {
        return;
    };
    check_asf_round_trip(&skeleton);
    let width = skeleton.channel_count();
    if width == 0 {
        return;
    }
    let frames = 4;
    let values = (0..frames * width)
        .map(|k| {
            let (f, c) = ((k / width) as f64, k % width);
            match skeleton_channel(&skeleton, c) {
                Some(Channel::Translation(_)) => f * 0.5 + c as f64 * 0.1,
                _ => (f * 7.0 + c as f64 * 3.0) % 60.0 - 30.0,
            }
        })
        .collect();
    let motion = Motion { skeleton: skeleton.clone(), fps: amc::CMU_FPS, values };
    let mut text = Vec::new();
    if amc::write(&motion, &mut text).is_err() {
        return;
    }
    let info =
        ClipHeader { name: "fuzz.amc".into(), skeleton: Some(&skeleton), ..ClipHeader::default() };
    if let Ok(clip) = read_clip(text.as_slice(), ClipFormat::Amc, info, &roomy_limits()) {
        assert_eq!(clip.motion.values, motion.values, "AMC written for a fuzzed ASF");
        let _ = resample(&clip.poses, FPS, limits.max_samples);
    }
}

/// Channel `c` of the skeleton's row of values.
fn skeleton_channel(skeleton: &Skeleton, c: usize) -> Option<Channel> {
    skeleton.joints.iter().flat_map(|j| &j.channels).nth(c).copied()
}

/// `asf::write` promises that `parse` reads its output back equal up to
/// rounding in offsets and axis matrices.
fn check_asf_round_trip(skeleton: &Skeleton) {
    let mut text = Vec::new();
    if asf::write(skeleton, &mut text).is_err() {
        return;
    }
    let back = match asf::parse(text.as_slice(), &roomy_limits()) {
        Ok(back) => back,
        Err(e) => panic!("ASF round trip: {e}\n{}", String::from_utf8_lossy(&text)),
    };
    assert_eq!(back.joints.len(), skeleton.joints.len(), "ASF round trip: joints");
    assert_eq!(back.angle_unit, skeleton.angle_unit, "ASF round trip: angle unit");
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0);
    for (a, b) in back.joints.iter().zip(&skeleton.joints) {
        assert_eq!(
            (&a.name, a.parent, &a.channels, &a.rotation_order, a.end_site),
            (&b.name, b.parent, &b.channels, &b.rotation_order, b.end_site),
            "ASF round trip: joint {:?}",
            b.name
        );
        let offsets = a.offset.to_array().into_iter().zip(b.offset.to_array());
        assert!(offsets.clone().all(|(x, y)| close(x, y)), "ASF round trip: {:?} offset", b.name);
        let axes = a.axis.to_cols_array().into_iter().zip(b.axis.to_cols_array());
        assert!(axes.clone().all(|(x, y)| close(x, y)), "ASF round trip: {:?} axis", b.name);
    }
    match (back.meters_per_unit, skeleton.meters_per_unit) {
        (Some(x), Some(y)) => assert!(close(x, y), "ASF round trip: length unit {x} vs {y}"),
        (x, y) => assert_eq!(x, y, "ASF round trip: length unit"),
    }
}

/// An AMC clip over the CMU skeleton (or the tiny one after
/// [`TINY_MARKER`]): parse, FK, coordinate checks, resample; and the AMC
/// writer's round trip.
pub fn amc(data: &[u8]) {
    static CMU: OnceLock<Skeleton> = OnceLock::new();
    static TINY: OnceLock<Skeleton> = OnceLock::new();
    let limits = limits();
    let bundled = |bytes: &[u8]| asf::parse(bytes, &Limits::default()).expect("bundled ASF");
    let skeleton = if data.starts_with(TINY_MARKER) {
        TINY.get_or_init(|| bundled(TINY_ASF))
    } else {
        CMU.get_or_init(|| bundled(CMU_ASF))
    };
    let info =
        ClipHeader { name: "fuzz.amc".into(), skeleton: Some(skeleton), ..ClipHeader::default() };
    let Ok(clip) = read_clip(data, ClipFormat::Amc, info, &limits) else {
        return;
    };
    let _ = resample(&clip.poses, FPS, limits.max_samples);
    // `amc::write` promises that `parse` reads its values back equal.
    let mut text = Vec::new();
    if amc::write(&clip.motion, &mut text).is_ok() {
        let back =
            amc::parse(text.as_slice(), &clip.motion.skeleton, amc::CMU_FPS, &roomy_limits());
        match back {
            Ok(m) => assert_eq!(m.values, clip.motion.values, "AMC round trip"),
            Err(e) => panic!("AMC round trip: {e}"),
        }
    }
}

/// Frames of the clip a labels input annotates: longer than any sample's
/// annotated range (06_02 labels frames up to 650).
const LABELED_FRAMES: usize = 1200;

/// A labels sidecar for a fixed synthetic 120 Hz clip: parse, add to the
/// clip, per-frame bits (checked against a naive scan), then the graph
/// build's preparation (resample, bits at the graph rate).
pub fn labels(data: &[u8]) {
    static CLIP: OnceLock<Clip> = OnceLock::new();
    let limits = limits();
    let base = CLIP.get_or_init(labeled_clip);
    let Ok(parsed) = labels::parse(data, LABELED_FRAMES, &limits) else {
        return;
    };
    // What `parse` accepts, `check` (the header labels' test) accepts too.
    if let Err(e) = parsed.check(LABELED_FRAMES, &limits) {
        panic!("parsed labels fail their check: {e}");
    }
    let mut clip = base.clone();
    if clip.add_labels(parsed, &limits).is_err() {
        return;
    }
    let names = clip.labels.names();
    let bit = |name: &str| {
        names.iter().position(|n| *n == name).filter(|&i| i < 64).map_or(0, |i| 1 << i)
    };
    let bits = clip.labels.frame_bits(LABELED_FRAMES, bit);
    assert_eq!(bits.len(), LABELED_FRAMES);
    if clip.labels.ranges.len() <= 64 {
        let base = clip.labels.clip.iter().fold(0, |acc, l| acc | bit(l));
        for (f, &got) in bits.iter().enumerate() {
            let want = clip.labels.ranges.iter().filter(|(s, e, _)| (*s..*e).contains(&f));
            let want = want.fold(base, |acc, (_, _, l)| acc | bit(l));
            assert_eq!(got, want, "frame_bits at frame {f}");
        }
    }
    let clips = [(clip, Vec::new())];
    let _ = prepare(&clips, &BuildParams::default().validate().expect("valid build params"));
}

/// A two-joint clip walking +x at 1.2 m/s, [`LABELED_FRAMES`] at 120 Hz.
fn labeled_clip() -> Clip {
    let mut text = String::from(
        "HIERARCHY\nROOT hips\n{\nOFFSET 0 1 0\nCHANNELS 6 Xposition Yposition Zposition \
         Zrotation Xrotation Yrotation\nEnd Site\n{\nOFFSET 0 0.7 0\n}\n}\nMOTION\n",
    );
    text.push_str(&format!("Frames: {LABELED_FRAMES}\nFrame Time: 0.00833333333333\n"));
    for f in 0..LABELED_FRAMES {
        text.push_str(&format!("{} 1 0 0 0 0\n", f as f64 * 0.01));
    }
    // A stick of 0.7 m: no person, on purpose.
    let info = ClipHeader {
        name: "labeled.bvh".into(),
        unit: LengthUnit::Meters,
        accept_implausible: true,
        ..ClipHeader::default()
    };
    read_clip(text.as_bytes(), ClipFormat::Bvh, info, &Limits::default()).expect("synthetic clip")
}

/// Cost-map bounds for the graph path: walks and searches of at most
/// 3000 frames (100 s at 30 Hz) and 8 MiB of exact-search states (~80k),
/// so a graph whose behavior barely moves still maps in milliseconds.
fn map_limits() -> MapLimits {
    MapLimits { max_depth_frames: 3000, memory_bytes: 8 << 20, ..MapLimits::default() }
}

/// A graph file: load (structure checks), then for every behavior its
/// planning graph (which must itself save and load), a compiled 5 m,
/// 5 × 5 cell unroll, and its grassfire, exact and 64-walk Monte Carlo
/// maps.
pub fn graph(data: &[u8]) {
    let Ok(graph) = format::from_bytes(data) else {
        return;
    };
    let bytes = format::to_bytes(&graph);
    assert!(format::from_bytes(&bytes).is_ok(), "a loaded graph's bytes load again");
    for b in 0..graph.behaviors.len() {
        let planning = planning_graph(&graph, b, None);
        if let Err(e) = format::from_bytes(&format::to_bytes(&planning)) {
            panic!("planning graph of behavior {b} is not well formed: {e}");
        }
        let request = UnrollRequest {
            limits: map_limits(),
            ..UnrollRequest::new(&planning, b, GridSpec::square(5.0, 5))
        };
        if let Ok(unroll) = Unroll::new(&request) {
            let _ = grassfire(&unroll);
            let _ = exact(&unroll, &ExactParams::default(), &Control::new());
            let walks =
                MonteCarloParams { max_walks: Some(64), patience: None, ..Default::default() };
            let _ = monte_carlo(&unroll, &walks, &Control::new());
        }
    }
}

/// Bundled CMU walks, straight and veering both ways, whose graph every
/// world is mapped with.
const CMU_WALKS: [(&str, &[u8]); 3] = [
    ("16_12.amc", include_bytes!("../samples/cmu-16/16_12.amc")),
    ("16_13.amc", include_bytes!("../samples/cmu-16/16_13.amc")),
    ("16_15.amc", include_bytes!("../samples/cmu-16/16_15.amc")),
];

/// The graph of [`CMU_WALKS`], labelled `walk`, with the default build.
fn walk_graph() -> MotionGraph {
    let skeleton = asf::parse(CMU_ASF, &Limits::default()).expect("bundled ASF");
    let clip = |(name, bytes): (&str, &[u8])| {
        let info =
            ClipHeader { name: name.into(), skeleton: Some(&skeleton), ..ClipHeader::default() };
        let clip = read_clip(bytes, ClipFormat::Amc, info, &Limits::default());
        (clip.expect("bundled AMC"), vec!["walk".to_string()])
    };
    let params = BuildParams { class: "fuzz".into(), ..BuildParams::default() };
    let params = params.validate().expect("valid build params");
    let clips: Vec<_> = CMU_WALKS.into_iter().map(clip).collect();
    let (prepared, behaviors) = prepare(&clips, &params).expect("bundled clip prepares");
    build(&prepared, behaviors, &params, &Control::new()).expect("bundled clip builds").0
}

/// Small bounds on a world, so that one run stays in milliseconds.
fn world_limits() -> WorldLimits {
    WorldLimits {
        max_polygons: 64,
        max_vertices: 1024,
        max_zones: 8,
        max_raster_cells: 1 << 16,
        max_yaml_bytes: 4 << 10,
    }
}

/// A world as an upload or `--world FILE` gives it: JSON of the world's
/// own shape, or a ROS map's YAML, a NUL byte, then its image (PGM or
/// PNG). A world that reads and passes its checks gets an id, and is then
/// mapped from the origin (its start refused inside a wall is a fine
/// answer): the grassfire and exact maps of three bundled CMU walks on a
/// 6 m grid of 1 m cells, 240 frames deep, and one goal-directed cost,
/// which must equal the exact map's value at its cell.
pub fn world(data: &[u8]) {
    let limits = world_limits();
    let world = match data.iter().position(|&b| b == 0) {
        Some(nul) => {
            let Ok(yaml) = std::str::from_utf8(&data[..nul]) else { return };
            let Ok(raster) = ros::ros_map(yaml, &data[nul + 1..], &limits) else { return };
            let world = World { raster: Some(raster), ..World::default() };
            if world.check(&limits).is_err() {
                return;
            }
            world
        }
        // Checked as it is read.
        None => {
            let Ok(text) = std::str::from_utf8(data) else { return };
            let Ok(world) = World::from_json(text, &limits) else { return };
            world
        }
    };
    let _ = world.id();
    static GRAPH: OnceLock<MotionGraph> = OnceLock::new();
    let graph = GRAPH.get_or_init(walk_graph);
    let Some(walk) = graph.behavior_index("walk") else { return };
    let env = world.environment(GroundPose::default());
    let planning = planning_graph(graph, walk, Some(&env));
    let request = UnrollRequest {
        environment: Some(&env),
        params: UnrollParams { max_depth_frames: Some(240), ..UnrollParams::default() },
        limits: map_limits(),
        ..UnrollRequest::new(&planning, walk, GridSpec::square(6.0, 6))
    };
    let Ok(unroll) = Unroll::new(&request) else { return };
    let _ = grassfire(&unroll);
    let Ok(map) = exact(&unroll, &ExactParams::default(), &Control::new()) else { return };
    if map.stats.truncated {
        return;
    }
    let cell = data.len() % map.map.frames.len();
    if let Ok(goal) = exact_at(&unroll, &ExactParams::default(), cell, &Control::new()) {
        assert!(
            goal.stats.truncated || goal.frames.to_bits() == map.map.frames[cell].to_bits(),
            "the goal-directed cost of cell {cell} is {}, the exact map's {}",
            goal.frames,
            map.map.frames[cell],
        );
    }
}
