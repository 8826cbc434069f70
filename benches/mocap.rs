//! Mocap and graph benchmark: parse frames/s (BVH, AMC), FK frames/s,
//! graph-build seconds end to end for the bundled sample set, and builds
//! at studio scale, a mixed class of ten behaviors at 30 Hz (the
//! subject-16 walks and runs, each copy performed anew with its own bone
//! lengths ±10% and tempo ±15%, turned, moved and with ~1 mm of joint
//! noise, among many near-static clips): one hour through the distance
//! pass's index and over every tile (recall and digests against it), and
//! 3.6 hours through the index; seconds per phase, peak memory (from the
//! start of each build), pairs computed against N²/2.
//!
//! Then the incremental build of issue 23: the one-hour class built with
//! its cache, then five more minutes of takes added to it ("1 h + 5 min
//! incremental": seconds per phase, peak RSS, pairs computed against N²/2
//! and against new × all), checked against a full build of the same clips
//! with the same thresholds (digests).
//!
//! Run: `cargo bench --bench mocap` (several minutes on two cores;
//! `MOCAP_BENCH=hour`: only the indexed one-hour build;
//! `MOCAP_BENCH=incremental`: only the incremental one).

#[path = "../tests/it/support/mod.rs"]
mod support;

use std::collections::BTreeSet;
use std::hint::black_box;
use std::time::Instant;

use motioncost::Control;
use motioncost::graph::EdgeKind;
use motioncost::graph::build::{BuildParams, BuildReport, build, prepare};
use motioncost::graph::incremental::{BuildCache, Built as CachedBuild, build_cached};
use motioncost::mocap::LengthUnit;
use motioncost::mocap::fk::forward_kinematics;
use motioncost::mocap::{Limits, amc, asf, bvh};
use support::library::{Library, Spec, library};

/// One hour of capture at 30 Hz: 108k windows, over half of them in
/// short near-static clips, as in a studio's library.
const HOUR: Spec = Spec {
    windows: 108_000,
    standing_share: 0.55,
    standing_seconds: 4.0,
    joints: None,
    perform: false,
    seed: 2004,
};

/// A studio library of `windows` windows: the mixed one-hour class's
/// shape, every locomotion copy performed anew (bones ±10%, tempo ±15%,
/// 1 mm joint noise).
fn studio(windows: usize) -> Spec {
    Spec { windows, perform: true, ..HOUR }
}

/// What one build took and made.
struct Built {
    graph: motioncost::graph::MotionGraph,
    report: BuildReport,
    seconds: f64,
    peak: String,
}

/// Builds `lib` once, the peak resident memory measured from here.
fn timed_build(lib: &Library, index: bool) -> Built {
    support::reset_peak_rss();
    let params = BuildParams { class: "studio".into(), index, ..BuildParams::default() };
    let started = Instant::now();
    let (graph, report) = build(
        &lib.clips,
        lib.behaviors.clone(),
        &params.validate().expect("valid build params"),
        &Control::new(),
    )
    .expect("build");
    let seconds = started.elapsed().as_secs_f64();
    let peak = support::peak_rss_mib().map_or("unknown".into(), |m| format!("{m:.0} MiB"));
    Built { graph, report, seconds, peak }
}

/// Pairs the blocks computed, and all pairs `N²/2` of the class.
fn pairs(report: &BuildReport) -> (u64, f64) {
    let computed = report.blocks.iter().map(|b| b.pairs - b.pairs_skipped).sum();
    let n = report.windows as f64;
    (computed, n * (n - 1.0) / 2.0)
}

fn print_build(label: &str, lib: &Library, built: &Built) {
    let (computed, all) = pairs(&built.report);
    println!(
        "{label:<22}{:>9.3} s end to end, peak RSS {}  ({} clips, {} windows, {} nodes, {} edges, {} transitions)",
        built.seconds,
        built.peak,
        lib.clips.len(),
        built.report.windows,
        built.graph.nodes.len(),
        built.graph.edges.len(),
        built.report.transitions,
    );
    let screened: usize = built.report.blocks.iter().map(|b| b.screened).sum();
    println!(
        "    pairs computed {computed} of N²/2 = {all:.3e} ({:.2}%), {screened} re-checked in f64; phases: {}",
        100.0 * computed as f64 / all,
        stages(&built.report)
    );
    // The digest says whether a change of code changed the graph.
    println!("    graph digest {}", built.graph.digest());
}

/// The transition edges of a graph, by the frames they join.
fn transitions(graph: &motioncost::graph::MotionGraph) -> BTreeSet<(u32, u32, u32, u32)> {
    let at = |n: u32| (graph.nodes[n as usize].clip, graph.nodes[n as usize].frame);
    graph
        .edges
        .iter()
        .filter(|e| matches!(e.kind, EdgeKind::Transition { .. }))
        .map(|e| {
            let ((a, f), (b, g)) = (at(e.from), at(e.to));
            (a, f, b, g)
        })
        .collect()
}

/// Builds `clips` from `cache` (or afresh, keeping a cache), the peak
/// resident memory measured from here.
fn timed_cached(
    clips: &[motioncost::graph::build::GraphClip],
    lib: &Library,
    params: &BuildParams,
    cache: Option<&BuildCache>,
) -> (CachedBuild, f64, String) {
    support::reset_peak_rss();
    let started = Instant::now();
    let built = build_cached(
        clips,
        lib.behaviors.clone(),
        &params.validate().expect("valid build params"),
        cache,
        &Control::new(),
    )
    .expect("build");
    let seconds = started.elapsed().as_secs_f64();
    let peak = support::peak_rss_mib().map_or("unknown".into(), |m| format!("{m:.0} MiB"));
    (built, seconds, peak)
}

/// One hour built with its cache, then five minutes more added to it, and
/// the full build of the 65 minutes with the thresholds the incremental
/// one reused, for its digest and its cost.
fn incremental_builds() {
    let lib = library(&studio(HOUR.windows * 13 / 12));
    let windows = |c: &motioncost::graph::build::GraphClip| c.poses.frame_count() + 1 - 10;
    let (mut hour, mut total) = (0, 0);
    while total < HOUR.windows && hour < lib.clips.len() {
        total += windows(&lib.clips[hour]);
        hour += 1;
    }
    let params = BuildParams { class: "studio".into(), ..BuildParams::default() };
    let (first, seconds, peak) = timed_cached(&lib.clips[..hour], &lib, &params, None);
    println!(
        "studio 1 h, full      {seconds:>9.3} s end to end, peak RSS {peak}  ({hour} clips, {} windows; cache of {} candidates, {:.1} MiB)",
        first.report.windows,
        first.cache.candidates(),
        first.cache.to_bytes().len() as f64 / (1 << 20) as f64,
    );
    let (computed, all) = pairs(&first.report);
    println!(
        "    pairs computed {computed} of N²/2 = {all:.3e}; phases: {}",
        stages(&first.report)
    );
    let cache = first.cache;
    drop(first.graph);
    let (added, seconds, peak) = timed_cached(&lib.clips, &lib, &params, Some(&cache));
    let inc = &added.increment;
    let n = added.report.windows as f64;
    let new_all = inc.windows_added as f64 * n;
    println!(
        "1 h + 5 min incremental{seconds:>8.3} s end to end, peak RSS {peak}  ({} clips, {} windows added to {}; incremental {}, thresholds reused {})",
        lib.clips.len(),
        inc.windows_added,
        added.report.windows as u64 - inc.windows_added,
        inc.incremental,
        inc.thresholds_reused,
    );
    println!(
        "    pairs computed {} of N²/2 = {:.3e} ({:.2}%), of new × all = {new_all:.3e} ({:.1}%); blocks: {} reused, {} new × all, {} whole; phases: {}",
        inc.pairs_computed,
        n * (n - 1.0) / 2.0,
        100.0 * inc.pairs_computed as f64 / (n * (n - 1.0) / 2.0),
        100.0 * inc.pairs_computed as f64 / new_all.max(1.0),
        inc.blocks_reused,
        inc.blocks_incremental,
        inc.blocks_recomputed,
        stages(&added.report)
    );
    print_blocks(&added.report, params.max_candidates);
    let pinned = BuildParams { thresholds: added.cache.thresholds().to_vec(), ..params };
    let digest = added.graph.digest();
    drop((added, cache));
    let (full, seconds, peak) = timed_cached(&lib.clips, &lib, &pinned, None);
    let (computed, all) = pairs(&full.report);
    println!(
        "1 h + 5 min, full     {seconds:>9.3} s end to end, peak RSS {peak}  (same thresholds; pairs computed {computed} of N²/2 = {all:.3e}); graph digests {}",
        if digest == full.graph.digest() { "equal" } else { "DIFFER" },
    );
    println!("    phases: {}", stages(&full.report));
}

/// The one-hour class through the index and exhaustively (every tile the
/// moment bound cannot rule out), the 3.6-hour class through the index.
fn studio_builds() {
    let hour = library(&studio(HOUR.windows));
    let indexed = timed_build(&hour, true);
    print_build("studio 1 h, indexed", &hour, &indexed);
    print_blocks(&indexed.report, BuildParams::default().max_candidates);
    if std::env::var("MOCAP_BENCH").is_ok_and(|v| v == "hour") {
        return;
    }
    // Only what the comparison needs stays: the first graph would count
    // in the second build's peak.
    let (found, digest) = (transitions(&indexed.graph), indexed.graph.digest());
    drop(indexed);
    let every = timed_build(&hour, false);
    print_build("studio 1 h, every tile", &hour, &every);
    print_blocks(&every.report, BuildParams::default().max_candidates);
    let truth = transitions(&every.graph);
    let recall = 100.0 * found.intersection(&truth).count() as f64 / truth.len().max(1) as f64;
    println!(
        "    recall against every tile: {recall:.3}% of {} transitions ({} extra); graph digests {}",
        truth.len(),
        found.difference(&truth).count(),
        if digest == every.graph.digest() { "equal" } else { "DIFFER" },
    );
    drop((every, hour));
    let long = library(&studio(HOUR.windows * 36 / 10));
    let built = timed_build(&long, true);
    print_build("studio 3.6 h, indexed", &long, &built);
    print_blocks(&built.report, BuildParams::default().max_candidates);
}

/// The blocks that computed the most pairs, and the caps hit.
fn print_blocks(report: &BuildReport, max_candidates: usize) {
    let mut blocks: Vec<_> = report.blocks.iter().collect();
    blocks.sort_by_key(|b| std::cmp::Reverse(b.pairs - b.pairs_skipped));
    let name = |b: &motioncost::graph::blocks::BlockStats| {
        format!("{}×{}", report.groups[b.groups.0], report.groups[b.groups.1])
    };
    let top: Vec<String> = blocks
        .iter()
        .take(5)
        .map(|b| {
            let share = 100.0 * (b.pairs - b.pairs_skipped) as f64 / b.pairs.max(1) as f64;
            format!(
                "{} {share:.0}% of {:.2e} ({:.1} + {:.1} s)",
                name(b),
                b.pairs as f64,
                b.pass_s,
                b.refine_s
            )
        })
        .collect();
    println!("    most pairs computed (share of the block's; pass + refine s): {}", top.join(", "));
    let capped: Vec<String> = report.blocks.iter().filter(|b| b.capped).map(name).collect();
    println!(
        "    {} blocks, {} hit the per-block cap of {max_candidates} candidates: {}",
        report.blocks.len(),
        capped.len(),
        if capped.is_empty() { "none".into() } else { capped.join(", ") }
    );
}

fn stages(report: &BuildReport) -> String {
    let stages: Vec<String> = report.seconds.iter().map(|(s, t)| format!("{s} {t:.3}")).collect();
    stages.join(", ")
}

/// Runs `f` until at least `min_s` seconds have passed; returns runs/s.
fn rate(min_s: f64, mut f: impl FnMut()) -> f64 {
    let started = Instant::now();
    let mut runs = 0u64;
    while started.elapsed().as_secs_f64() < min_s {
        f();
        runs += 1;
    }
    runs as f64 / started.elapsed().as_secs_f64()
}

/// A CMU-sized BVH (31 joints, 96 channels) of `frames` frames.
fn synthetic_bvh(frames: usize) -> String {
    let mut text = String::from(
        "HIERARCHY\nROOT hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n",
    );
    for j in 0..30 {
        text += &format!(
            "JOINT j{j}\n{{\n OFFSET 0 1.5 0.2\n CHANNELS 3 Zrotation Xrotation Yrotation\n"
        );
    }
    text += "End Site\n{\n OFFSET 0 1 0\n}\n";
    for _ in 0..30 {
        text += "}\n";
    }
    text += &format!("}}\nMOTION\nFrames: {frames}\nFrame Time: 0.008333\n");
    for f in 0..frames {
        let line: Vec<String> = (0..96)
            .map(|c| format!("{:.5}", ((f * 31 + c * 7) % 360) as f64 * 0.173 - 31.1))
            .collect();
        text += &line.join(" ");
        text += "\n";
    }
    text
}

fn main() {
    if std::env::var("MOCAP_BENCH").is_ok_and(|v| v == "incremental") {
        incremental_builds();
        return;
    }
    let limits = Limits::default();
    let bvh_text = synthetic_bvh(4000);
    let bvh_rate = rate(1.0, || {
        black_box(bvh::parse(bvh_text.as_bytes(), &limits).ok());
    });
    println!("parse BVH            {:>12.0} frames/s  (31 joints, 96 channels)", bvh_rate * 4000.0);

    let dir = support::sample("cmu-16");
    let asf_text = std::fs::read(dir.join("16.asf")).expect("samples/cmu-16/16.asf");
    let amc_text = std::fs::read(dir.join("16_17.amc")).expect("samples/cmu-16/16_17.amc");
    let skeleton = asf::parse(asf_text.as_slice(), &limits).expect("16.asf parses");
    let motion =
        amc::parse(amc_text.as_slice(), &skeleton, amc::CMU_FPS, &limits).expect("16_17 parses");
    let frames = motion.frame_count() as f64;
    let amc_rate = rate(1.0, || {
        black_box(amc::parse(amc_text.as_slice(), &skeleton, amc::CMU_FPS, &limits).ok());
    });
    println!("parse AMC            {:>12.0} frames/s  (CMU 16_17, 31 bones)", amc_rate * frames);
    let fk_rate = rate(1.0, || {
        black_box(forward_kinematics(&motion, 0.0254 / 0.45));
    });
    println!("forward kinematics   {:>12.0} frames/s", fk_rate * frames);

    for behavior in ["walk", "run"] {
        let started = Instant::now();
        let clips: Vec<_> = support::sample_clips("cmu-16", Some(behavior))
            .iter()
            .map(|p| (support::load_clip(p, LengthUnit::Auto).expect("sample loads"), Vec::new()))
            .collect();
        let (prepared, behaviors) =
            prepare(&clips, &BuildParams::default().validate().expect("valid build params"))
                .expect("prepare");
        let load_s = started.elapsed().as_secs_f64();
        let (graph, report) = build(
            &prepared,
            behaviors,
            &BuildParams::default().validate().expect("valid build params"),
            &Control::new(),
        )
        .expect("build");
        let total = started.elapsed().as_secs_f64();
        println!(
            "graph build {behavior:<5}    {total:>9.3} s end to end  ({} clips, {} frames, {} nodes, {} edges; load {load_s:.3}, {})",
            clips.len(),
            report.frames,
            graph.nodes.len(),
            graph.edges.len(),
            stages(&report)
        );
    }
    studio_builds();
    if std::env::var("MOCAP_BENCH").is_err() {
        incremental_builds();
    }
}
