//! Replays the fuzz regression corpus (`fuzz/regressions/<target>/`)
//! through the very paths the fuzz targets drive (`fuzz/paths.rs`): every
//! input the fuzzer once crashed on, and the hand-made tricky ones, must
//! come back without a panic. See `fuzz/README.md`.

use std::path::{Path, PathBuf};

use motioncost::mocap::{ClipFormat, ClipHeader, Limits, ParseErrorKind, read_clip};

#[path = "../../fuzz/paths.rs"]
mod paths;

/// Every file of `fuzz/regressions/<target>/`, sorted.
fn corpus(target: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/regressions").join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|entry| entry.expect("corpus entry").path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    files
}

/// Runs every input of `target` through `path`, naming the one that panics.
fn replay(target: &str, path: fn(&[u8])) {
    let files = corpus(target);
    assert!(!files.is_empty(), "no regression inputs for {target}");
    for file in files {
        let data = std::fs::read(&file).expect("read corpus file");
        let run = std::panic::catch_unwind(|| path(&data));
        assert!(run.is_ok(), "fuzz path {target} panicked on {}", file.display());
    }
}

#[test]
fn bvh_corpus_replays() {
    replay("bvh", paths::bvh);
}

#[test]
fn asf_corpus_replays() {
    replay("asf", paths::asf);
}

#[test]
fn amc_corpus_replays() {
    replay("amc", paths::amc);
}

#[test]
fn labels_corpus_replays() {
    replay("labels", paths::labels);
}

#[test]
fn graph_corpus_replays() {
    replay("graph", paths::graph);
}

#[test]
fn world_corpus_replays() {
    replay("world", paths::world);
}

/// The 2 MB input, made here rather than committed: a thousand
/// joints and a million one-value frames. Each factor is within its limit;
/// frames × joints is not, and that is refused at `Frames:`, before any
/// frame is read.
#[test]
fn thousand_joints_by_a_million_frames_is_refused_at_the_header() {
    let mut text = String::from("HIERARCHY\nROOT hips\n{\nOFFSET 0 0 0\nCHANNELS 1 Xposition\n");
    for k in 0..999 {
        text.push_str(&format!("JOINT j{k}\n{{\nOFFSET 0 1 0\n}}\n"));
    }
    text.push_str("}\nMOTION\nFrames: 1000000\nFrame Time: 0.01\n");
    text.push_str(&"0\n".repeat(1_000_000));
    assert!(text.len() > 2_000_000);
    paths::bvh(text.as_bytes());
    let info = ClipHeader { name: "wide.bvh".into(), ..ClipHeader::default() };
    let err = read_clip(text.as_bytes(), ClipFormat::Bvh, info, &Limits::default()).unwrap_err();
    let ParseErrorKind::Limit(limit) = &err.kind else {
        panic!("expected a limit, got {err}");
    };
    assert!(err.to_string().contains("max_samples"), "{limit:?}");
    let header = text[..text.find("Frames:").expect("header")].lines().count() + 1;
    assert_eq!(err.line, header, "{err}");
}
