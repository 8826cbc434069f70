//! Motion graphs at studio scale: a class of over 100k windows that mixes
//! locomotion with many near-static clips (people standing, waving,
//! talking) models each behavior as it would be modelled alone and keeps
//! most of the locomotion it can (a one-hour library once kept none of
//! it), and a build of that size stops promptly when cancelled or out of
//! time.

use std::sync::mpsc;
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use crate::support::FrameLevel;
use crate::support::library::{FPS, LOCOMOTION, Library, Spec, TWELVE_JOINTS, WINDOW, library};
use motioncost::graph::build::{BuildError, BuildParams, build};
use motioncost::{Control, Interrupted, Phase};

/// Over 100k windows, half in near-static clips; twelve joints keep the
/// distance pass affordable in a test.
fn studio() -> &'static Library {
    static LIBRARY: OnceLock<Library> = OnceLock::new();
    LIBRARY.get_or_init(|| {
        library(&Spec {
            windows: 100_000,
            standing_share: 0.5,
            standing_seconds: 5.0,
            joints: Some(TWELVE_JOINTS),
            perform: false,
            seed: 1,
        })
    })
}

fn params() -> BuildParams {
    BuildParams { fps: FPS, window: WINDOW, ..BuildParams::default() }
}

#[test]
fn every_behavior_of_a_hundred_thousand_windows_is_its_graph_alone() {
    let library = studio();
    assert!(library.windows() >= 100_000, "{} windows", library.windows());
    let behaviors = library.behaviors.clone();
    let (mixed, report) = build(
        &library.clips,
        behaviors.clone(),
        &params().validate().expect("valid build params"),
        &Control::new(),
    )
    .expect("the mixed class builds");
    assert_eq!(report.windows, library.windows());
    for behavior in &behaviors {
        let (alone, _) = build(
            &library.only(behavior),
            behaviors.clone(),
            &params().validate().expect("valid build params"),
            &Control::new(),
        )
        .unwrap_or_else(|e| panic!("{behavior} alone: {e}"));
        let (in_mixed, by_itself) =
            (FrameLevel::of(&mixed, behavior), FrameLevel::of(&alone, behavior));
        assert!(by_itself.frames() > 0, "{behavior} alone has a graph");
        assert!(in_mixed == by_itself, "{behavior}'s subgraph differs from its graph alone");
    }
    for (behavior, _) in LOCOMOTION {
        let kept = report.coverage.behavior(behavior).expect("a behavior of the class");
        let inner = library.inner_frames(behavior);
        assert!(3 * kept.kept > 2 * inner, "{behavior} keeps {kept:?} of {inner} inner frames");
    }
    // The blocks between moving groups never came near their cap.
    let moving = |g: usize| LOCOMOTION.iter().any(|(b, _)| report.groups[g] == *b);
    for block in report.blocks.iter().filter(|b| moving(b.groups.0) && moving(b.groups.1)) {
        assert!(!block.capped, "{block:?}");
    }
}

#[test]
fn a_cancelled_build_stops_inside_the_distance_pass() {
    let library = studio();
    // Cancel from another thread once a tenth of the distance pass is done.
    let (tx, rx) = mpsc::channel();
    let once = Mutex::new(Some(tx));
    let control = Control::new().with_progress(move |p| {
        if p.phase == Phase::Distances
            && p.fraction >= 0.1
            && let Some(tx) = once.lock().expect("sender").take()
        {
            let _ = tx.send(());
        }
    });
    let canceller = control.clone();
    let cancel = std::thread::spawn(move || {
        rx.recv().expect("the pass reports progress");
        canceller.cancel();
        Instant::now()
    });
    let result = build(
        &library.clips,
        library.behaviors.clone(),
        &params().validate().expect("valid build params"),
        &control,
    );
    let returned = Instant::now();
    let cancelled = cancel.join().expect("cancel thread");
    assert!(matches!(result, Err(BuildError::Interrupted(Interrupted::Cancelled))), "{result:?}");
    let latency = returned.saturating_duration_since(cancelled);
    assert!(latency < Duration::from_secs(2), "returned {latency:?} after the cancel");

    let past = Control::new().with_deadline(Instant::now() - Duration::from_millis(1));
    let result = build(
        &library.clips,
        library.behaviors.clone(),
        &params().validate().expect("valid build params"),
        &past,
    );
    assert!(matches!(result, Err(BuildError::Interrupted(Interrupted::DeadlineExceeded))));
}
