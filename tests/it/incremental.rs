//! Incremental builds (issue 23): a class that gains clips computes only
//! the new pairs, one that loses clips computes none, and either way the
//! graph is a full build's with the same thresholds, digest for digest.

use motioncost::Control;
use motioncost::graph::build::{BuildParams, GraphClip, build, prepare};
use motioncost::graph::distance::Threshold;
use motioncost::graph::incremental::{BuildCache, Built, CacheError, build_cached};
use motioncost::mocap::{Clip, LengthUnit};
use motioncost::service::Options;

use crate::support::library::{FPS, Spec, TWELVE_JOINTS, WINDOW, library};
use crate::support::server::{Backend, TestServer, build_with, put_class, upload_amcs};
use crate::support::{load_clip, sample, sample_clips};

fn cmu() -> Vec<(Clip, Vec<String>)> {
    sample_clips("cmu-16", None)
        .iter()
        .map(|p| (load_clip(p, LengthUnit::Auto).expect("sample loads"), Vec::new()))
        .collect()
}

/// Builds `clips` from `cache` (or afresh).
fn run(clips: &[(Clip, Vec<String>)], params: &BuildParams, cache: Option<&BuildCache>) -> Built {
    let params = params.validate().expect("valid build params");
    let (prepared, behaviors) = prepare(clips, &params).expect("prepare");
    build_cached(&prepared, behaviors, &params, cache, &Control::new()).expect("build")
}

/// The full build of `clips` with `cache`'s thresholds pinned: what an
/// incremental build that made `cache` must equal.
fn full_pinned(
    clips: &[(Clip, Vec<String>)],
    params: &BuildParams,
    cache: &BuildCache,
) -> motioncost::graph::MotionGraph {
    let params = BuildParams { thresholds: cache.thresholds().to_vec(), ..params.clone() };
    let params = params.validate().expect("valid build params");
    let (prepared, behaviors) = prepare(clips, &params).expect("prepare");
    build(&prepared, behaviors, &params, &Control::new()).expect("build").0
}

/// Every third clip is the session's new take, so new clips sit between
/// stored ones (and, mirrored, before the stored clips' mirrors).
fn split<T: Clone>(all: &[T]) -> Vec<T> {
    all.iter().enumerate().filter(|(i, _)| i % 3 != 1).map(|(_, c)| c.clone()).collect()
}

#[test]
fn adding_cmu_clips_computes_new_pairs_only_and_equals_a_full_build() {
    let all = cmu();
    let before = split(&all);
    for mirror in [false, true] {
        let params = BuildParams { mirror, ..BuildParams::default() };
        let first = run(&before, &params, None);
        assert!(!first.increment.incremental);
        let added = run(&all, &params, Some(&first.cache));
        let inc = &added.increment;
        assert!(inc.incremental, "mirror {mirror}: {:?}", inc.full_reason);
        assert!(inc.thresholds_reused, "the groups' samples changed");
        let full = run(&all, &params, None);
        let new_windows = added.report.windows as u64 - first.report.windows as u64;
        assert_eq!(inc.windows_added, new_windows);
        assert!(inc.pairs_computed > 0);
        assert!(
            inc.pairs_computed < full.increment.pairs_computed,
            "mirror {mirror}: {} new pairs computed, a full build {}",
            inc.pairs_computed,
            full.increment.pairs_computed
        );
        let n = added.report.windows as u64;
        assert!(inc.pairs_computed <= new_windows * n, "new × all at most");
        let pinned = full_pinned(&all, &params, &added.cache);
        assert_eq!(added.graph.digest(), pinned.digest(), "mirror {mirror}");
    }
}

#[test]
fn removing_a_cmu_clip_computes_no_distance_and_equals_a_full_build() {
    let all = cmu();
    let params = BuildParams::default();
    let built = run(&all, &params, None);
    let fewer: Vec<_> =
        all.iter().enumerate().filter(|(i, _)| *i != 3).map(|(_, c)| c.clone()).collect();
    let removed = run(&fewer, &params, Some(&built.cache));
    let inc = &removed.increment;
    assert!(inc.incremental, "{:?}", inc.full_reason);
    assert_eq!(inc.pairs_computed, 0, "removing computes no distance");
    assert_eq!(inc.blocks_recomputed + inc.blocks_incremental, 0);
    assert_eq!(inc.windows_added, 0);
    assert!(inc.windows_removed > 0);
    assert!(removed.report.blocks.iter().all(|b| b.pairs == 0));
    let pinned = full_pinned(&fewer, &params, &removed.cache);
    assert_eq!(removed.graph.digest(), pinned.digest());
    // The same clips again: everything is reused.
    let same = run(&fewer, &params, Some(&removed.cache));
    assert_eq!(same.increment.pairs_computed, 0);
    assert_eq!(same.graph.digest(), removed.graph.digest());
    assert!(!same.increment.thresholds_reused, "nothing moved");
}

/// A studio mix of ten behaviors, small enough for a test: twelve joints,
/// a few thousand windows.
fn studio() -> crate::support::library::Library {
    library(&Spec {
        windows: 6_000,
        standing_share: 0.5,
        standing_seconds: 4.0,
        joints: Some(TWELVE_JOINTS),
        perform: true,
        seed: 23,
    })
}

fn studio_params() -> BuildParams {
    BuildParams { fps: FPS, window: WINDOW, ..BuildParams::default() }
}

/// Builds prepared clips from `cache` (or afresh).
fn run_prepared(
    clips: &[GraphClip],
    behaviors: &[String],
    params: &BuildParams,
    cache: Option<&BuildCache>,
) -> Built {
    let params = params.validate().expect("valid build params");
    build_cached(clips, behaviors.to_vec(), &params, cache, &Control::new()).expect("build")
}

#[test]
fn a_synthetic_studio_mix_grows_and_shrinks_incrementally() {
    let lib = studio();
    let before = split(&lib.clips);
    // An absolute threshold never moves; a percentile is reused; a cap
    // small enough to cut makes those blocks recompute whole.
    let cases = [
        ("absolute", BuildParams { threshold: Threshold::Absolute(0.5), ..studio_params() }),
        ("percentile", studio_params()),
        ("capped", BuildParams { max_candidates: 40, ..studio_params() }),
    ];
    for (case, params) in cases {
        let first = run_prepared(&before, &lib.behaviors, &params, None);
        let grown = run_prepared(&lib.clips, &lib.behaviors, &params, Some(&first.cache));
        let inc = &grown.increment;
        assert!(inc.incremental, "{case}: {:?}", inc.full_reason);
        assert_eq!(inc.thresholds_reused, case != "absolute", "{case}");
        let pinned =
            BuildParams { thresholds: grown.cache.thresholds().to_vec(), ..params.clone() };
        let full = run_prepared(&lib.clips, &lib.behaviors, &pinned, None);
        assert_eq!(grown.graph.digest(), full.graph.digest(), "{case}: grown");
        if case == "capped" {
            assert!(full.report.blocks.iter().any(|b| b.capped), "the cap cuts");
            assert!(inc.blocks_recomputed > 0, "{case}: {inc:?}");
        } else {
            // Behaviors whose every clip is new make whole blocks, but
            // those are new × all too.
            let n = grown.report.windows as u64;
            assert!(inc.pairs_computed <= inc.windows_added * n, "{case}: {inc:?}");
            assert!(inc.pairs_computed < full.increment.pairs_computed, "{case}: {inc:?}");
            assert!(inc.blocks_incremental > 0, "{case}: {inc:?}");
        }
        // And back: the new takes removed again.
        let shrunk = run_prepared(&before, &lib.behaviors, &params, Some(&grown.cache));
        assert!(shrunk.increment.incremental, "{case}");
        let pinned =
            BuildParams { thresholds: shrunk.cache.thresholds().to_vec(), ..params.clone() };
        let full = run_prepared(&before, &lib.behaviors, &pinned, None);
        assert_eq!(shrunk.graph.digest(), full.graph.digest(), "{case}: shrunk");
        if case != "capped" {
            assert_eq!(shrunk.increment.pairs_computed, 0, "{case}");
        }
    }
}

#[test]
fn a_cache_of_other_settings_or_bytes_means_a_full_build() {
    let all = cmu();
    let params = BuildParams::default();
    let built = run(&all[..4], &params, None);
    let bytes = built.cache.to_bytes();
    assert_eq!(BuildCache::from_bytes(&bytes).as_ref(), Ok(&built.cache));
    let mut other = bytes.clone();
    other[8] = 9;
    assert_eq!(BuildCache::from_bytes(&other), Err(CacheError::Version(9)));
    for cut in [0, 7, 12, bytes.len() / 2, bytes.len() - 1] {
        assert!(BuildCache::from_bytes(&bytes[..cut]).is_err(), "cut at {cut}");
    }
    let window = BuildParams { window: 12, ..params };
    let rebuilt = run(&all[..4], &window, Some(&built.cache));
    assert!(!rebuilt.increment.incremental);
    assert_eq!(rebuilt.increment.full_reason.as_deref(), Some("the build settings changed"));
}

crate::on_both_stores!(build_graph_starts_from_the_last_build_unless_asked_for_a_full_one);

/// Over gRPC, on a real port and either store: the class's second build
/// starts from its first, a build that only removed a clip computes no
/// distance, and `full` asks for a full one.
async fn build_graph_starts_from_the_last_build_unless_asked_for_a_full_one(store: Backend) {
    let server = TestServer::start_on(&store, &Options::default()).await;
    let channel = server.channel().await;
    let ids = upload_amcs(&channel, &sample("cmu-16/16.asf"), &sample_clips("cmu-16", None)).await;
    let increment = |graph: &motioncost::service::pb::Graph| {
        graph.increment.clone().expect("BuildGraph says how it built")
    };
    let fewer = split(&ids);
    put_class(&channel, "studio", &fewer, Vec::new()).await;
    let (_, first) = build_with(&channel, "studio", false).await;
    let first = increment(&first);
    assert!(!first.incremental, "nothing stored yet: {first:?}");
    assert_eq!(first.full_reason, "");

    put_class(&channel, "studio", &ids, Vec::new()).await;
    let (_, grown) = build_with(&channel, "studio", false).await;
    let added = increment(&grown);
    assert!(added.incremental, "{added:?}");
    assert!(added.windows_added > 0 && added.windows_removed == 0, "{added:?}");
    // Fewer than a full build of the grown class (checked below), not
    // necessarily than the first build's: new × all can pass the smaller
    // class's all × all once the index leaves most of that out.
    assert!(added.pairs_computed > 0, "{added:?}");
    assert!(added.thresholds_reused);

    put_class(&channel, "studio", &ids[1..], Vec::new()).await;
    let (_, shrunk) = build_with(&channel, "studio", false).await;
    let removed = increment(&shrunk);
    assert!(removed.incremental, "{removed:?}");
    assert_eq!(removed.pairs_computed, 0, "removing a clip computes no distance");
    assert!(removed.windows_removed > 0);

    put_class(&channel, "studio", &ids, Vec::new()).await;
    let (_, full) = build_with(&channel, "studio", true).await;
    let full = increment(&full);
    assert!(!full.incremental, "asked for a full build: {full:?}");
    assert!(!full.thresholds_reused);
    assert!(full.pairs_computed > added.pairs_computed, "{full:?} vs {added:?}");
    server.stop().await;
}
