//! Mocap and graph benchmark: parse frames/s (BVH, AMC), FK frames/s,
//! graph-build seconds end to end for the bundled sample set, and a build
//! of one hour of capture at 30 Hz in a mixed class of ten behaviors (the
//! subject-16 walks and runs, copied with rigid motions and ~1 mm of
//! noise, among many near-static clips): seconds per phase, peak memory
//! and the frames each behavior kept.
//!
//! Run: `cargo bench --bench mocap` (about two minutes on two cores).

#[path = "../tests/it/support/mod.rs"]
mod support;

use std::hint::black_box;
use std::time::Instant;

use motioncost::Control;
use motioncost::graph::build::{BuildParams, BuildReport, build, prepare};
use motioncost::mocap::LengthUnit;
use motioncost::mocap::fk::forward_kinematics;
use motioncost::mocap::{Limits, amc, asf, bvh};
use support::library::{Spec, library};

/// One hour of capture at 30 Hz: 108k windows, over half of them in
/// short near-static clips, as in a studio's library.
const HOUR: Spec = Spec {
    windows: 108_000,
    standing_share: 0.55,
    standing_seconds: 4.0,
    joints: None,
    seed: 2004,
};

/// Builds the one-hour class and prints what it took and what it kept.
fn hour_build() {
    let started = Instant::now();
    let lib = library(&HOUR);
    let make_s = started.elapsed().as_secs_f64();
    let params = BuildParams { class: "studio".into(), ..BuildParams::default() };
    let (started, cpu) = (Instant::now(), support::cpu_seconds());
    let (graph, report) = build(
        &lib.clips,
        lib.behaviors.clone(),
        &params.validate().expect("valid build params"),
        &Control::new(),
    )
    .expect("build");
    let total = started.elapsed().as_secs_f64();
    let cpu =
        support::cpu_seconds().zip(cpu).map_or("unknown".into(), |(b, a)| format!("{:.1}", b - a));
    let peak = support::peak_rss_mib().map_or("unknown".into(), |m| format!("{m:.0} MiB"));
    println!(
        "graph build 1 h       {total:>9.3} s end to end, {cpu} s CPU  ({} clips, {} behaviors, {} windows, {} nodes, {} edges, {} transitions; made in {make_s:.1} s); peak RSS {peak}",
        lib.clips.len(),
        lib.behaviors.len(),
        report.windows,
        graph.nodes.len(),
        graph.edges.len(),
        report.transitions_kept,
    );
    println!("    phases: {}", stages(&report));
    let capped: Vec<String> = report
        .blocks
        .iter()
        .filter(|b| b.capped)
        .map(|b| format!("{}×{}", report.groups[b.groups.0], report.groups[b.groups.1]))
        .collect();
    println!(
        "    {} blocks, {} hit the per-block cap of {} candidates: {}",
        report.blocks.len(),
        capped.len(),
        params.max_candidates,
        if capped.is_empty() { "none".into() } else { capped.join(", ") }
    );
    println!("    frames kept per behavior:");
    for b in &report.coverage.behaviors {
        let share = if b.frames == 0 { 0.0 } else { 100.0 * b.kept as f64 / b.frames as f64 };
        println!("      {:<11} {:>7} of {:>7} ({share:.0}%)", b.name, b.kept, b.frames);
    }
    println!("    clips dropped entirely: {}", report.coverage.dropped_clips.len());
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
    hour_build();
}
