//! Throughput of the all-pairs window distance pass (DESIGN.md §2):
//! seconds and GFLOP/s at several window counts, the machine's own f32 GEMM
//! rate for comparison, and peak memory of large passes (each in a child
//! process, so one size's allocations do not hide another's).
//!
//! `cargo bench --bench distance`; set `DISTANCE_BENCH_SKIP_LARGE=1` to skip
//! the 65536-window memory run.

#[path = "../tests/it/support/mod.rs"]
mod support;

use std::ops::Range;
use std::process::Command;
use std::time::Instant;

use glam::{DMat3, DVec3};
use motioncost::graph::distance::{CandidateParams, Threshold, Windows};
use motioncost::mocap::LengthUnit;
use motioncost::mocap::resample::resample;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const WINDOW: usize = 10;
const JOINTS: usize = 31;
const CHILD: &str = "DISTANCE_BENCH_CHILD";

/// Frame-major positions and clip ranges of a set of clips.
struct Clips {
    positions: Vec<DVec3>,
    ranges: Vec<Range<usize>>,
}

/// The motion the pass runs on: `windows` windows of real CMU capture (the
/// bundled subject-16 walks and runs at 30 Hz, 31 joints), replicated with
/// a rigid ground motion and 1 mm of noise per copy so copies are not
/// bit-identical (which would make every copy a zero-distance match).
fn bench_clips(windows: usize) -> Clips {
    let paths = support::sample_clips("cmu-16", None);
    let clips: Vec<_> = paths
        .iter()
        .map(|p| {
            let clip = support::load_clip(p, LengthUnit::Auto).expect("sample loads");
            resample(&clip.poses, 30.0, usize::MAX).expect("resample")
        })
        .collect();
    assert_eq!(clips[0].joints(), JOINTS);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (mut positions, mut ranges) = (Vec::new(), Vec::new());
    let mut left = windows;
    'copies: loop {
        let rot = DMat3::from_rotation_y(rng.random_range(-3.0..3.0));
        let shift = DVec3::new(rng.random_range(-5.0..5.0), 0.0, rng.random_range(-5.0..5.0));
        for clip in &clips {
            let n = (clip.frame_count() + 1 - WINDOW).min(left);
            let frames = n + WINDOW - 1;
            let start = positions.len() / JOINTS;
            for p in &clip.positions[..frames * JOINTS] {
                let noise = DVec3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                );
                positions.push(rot * *p + shift + 0.001 * noise);
            }
            ranges.push(start..start + frames);
            left -= n;
            if left == 0 {
                break 'copies;
            }
        }
    }
    Clips { positions, ranges }
}

/// The best of `repeats` passes (the machine is shared); returns (pass
/// seconds, GEMM flops, candidates, total seconds).
fn run(windows: usize, repeats: usize) -> (f64, u64, usize, f64) {
    let clips = bench_clips(windows);
    let weights = [1.0; JOINTS];
    let set = Windows::new(&clips.positions, JOINTS, &weights, WINDOW, &clips.ranges)
        .expect("valid bench data");
    assert_eq!(set.len(), windows);
    let params = CandidateParams {
        max_candidates: 1 << 18,
        ..CandidateParams::new(Threshold::Percentile(1.0))
    };
    let mut best = None;
    for _ in 0..repeats {
        let clock = Instant::now();
        let found = set.candidates(&params).expect("valid params");
        let total = clock.elapsed().as_secs_f64();
        if best.as_ref().is_none_or(|(t, _)| total < *t) {
            best = Some((total, found));
        }
    }
    let Some((total, found)) = best else {
        return (0.0, 0, 0, 0.0);
    };
    let s = found.seconds;
    println!(
        "  N = {windows:6}: prepare {:.3} s, pass {:.3} s, threshold {:.3} s, refine {:.3} s; \
         {} candidates under {:.3} m², {} pairs",
        s.prepare,
        s.pass,
        s.threshold,
        s.refine,
        found.pairs.len(),
        found.threshold,
        found.pairs_evaluated
    );
    (s.pass, found.gemm_flops, found.pairs.len(), total)
}

/// f32 GEMM rate of the same crate on a square product, two threads.
fn machine_gflops(n: usize) -> f64 {
    let (a, b) = (vec![1.0f32; n * n], vec![0.5f32; n * n]);
    let mut c = vec![0.0f32; n * n];
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let clock = Instant::now();
        // SAFETY: three distinct n×n row-major buffers.
        unsafe {
            gemm::gemm(
                n,
                n,
                n,
                c.as_mut_ptr(),
                1,
                n as isize,
                false,
                a.as_ptr(),
                1,
                n as isize,
                b.as_ptr(),
                1,
                n as isize,
                1.0,
                1.0,
                false,
                false,
                false,
                gemm::Parallelism::Rayon(2),
            );
        }
        best = best.min(clock.elapsed().as_secs_f64());
    }
    assert!(c[0] == 0.5 * n as f32);
    2.0 * (n * n * n) as f64 / best / 1e9
}

fn main() {
    if let Some(n) = std::env::var(CHILD).ok().and_then(|v| v.parse().ok()) {
        let (pass, _, _, total) = run(n, 1);
        let rss = support::peak_rss_mib().map_or("unknown".into(), |m| format!("{m:.0} MiB"));
        println!("  N = {n:6}: peak RSS {rss} (pass {pass:.2} s, total {total:.2} s)");
        return;
    }
    let machine = machine_gflops(2048);
    println!("gemm f32 2048³, 2 threads: {machine:.1} GFLOP/s");
    let targets = [(1024, 0.066), (4096, 0.63), (16384, 8.9)];
    println!("distance pass (WS = {WINDOW}, J = {JOINTS}, threshold = 1st percentile, best of 5):");
    for (n, numpy) in targets {
        let (pass, flops, _, total) = run(n, 5);
        let rate = flops as f64 / pass / 1e9;
        // The N×(WS·J) window formulation: 5·WS·J multiply-adds per pair,
        // over the pairs of the upper triangle.
        let window_flops = 2.0 * 5.0 * (WINDOW * JOINTS) as f64 * (n * n) as f64 / 2.0;
        println!(
            "    GEMM {rate:.1} GFLOP/s ({:.0}% of the machine), window-formulation equivalent {:.1} GFLOP/s; \
             numpy full N×N {numpy} s → {:.1}× faster (total incl. refine {total:.3} s)",
            100.0 * rate / machine,
            window_flops / pass / 1e9,
            numpy / total
        );
    }
    println!("peak memory (child processes):");
    let mut sizes = vec![16384];
    if std::env::var_os("DISTANCE_BENCH_SKIP_LARGE").is_none() {
        sizes.push(65536);
    }
    for n in sizes {
        let status = std::env::current_exe()
            .and_then(|exe| Command::new(exe).env(CHILD, n.to_string()).status());
        if !status.is_ok_and(|s| s.success()) {
            println!("  N = {n}: child run failed");
        }
    }
}
