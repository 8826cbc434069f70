//! Tests of [`RedbStore`] on real files in temporary directories.

use super::*;
use crate::ErrorKind;
use crate::store::{BuildSettings, ClassClip, ThresholdSetting};

fn open() -> (tempfile::TempDir, RedbStore) {
    let dir = tempfile::tempdir().unwrap();
    let store = RedbStore::open(&dir.path().join("data")).unwrap();
    (dir, store)
}

fn clip(id: &str) -> ClipRecord {
    ClipRecord {
        id: id.into(),
        name: format!("{id}.bvh"),
        format: "bvh".into(),
        unit: "auto".into(),
        meters_per_unit: 0.01,
        unit_inferred: true,
        skeleton: None,
        labels: vec!["walk".into()],
        label_ranges: String::new(),
        frames: 120,
        fps: 120.0,
        duration_s: 1.0,
        joints: 31,
        height_m: 1.75,
        size_bytes: 4,
    }
}

fn amc(id: &str, asf: &str) -> ClipRecord {
    ClipRecord { format: "amc".into(), skeleton: Some(asf.into()), ..clip(id) }
}

fn class(name: &str, clips: &[&str]) -> ClassDefinition {
    ClassDefinition {
        name: name.into(),
        clips: clips
            .iter()
            .map(|id| ClassClip { clip_id: (*id).into(), labels: vec!["walk".into()] })
            .collect(),
        build: BuildSettings {
            fps: 30.0,
            window: 10,
            threshold: ThresholdSetting::Percentile(0.2),
        },
        variants: vec![],
    }
}

fn ids(clips: &[ClipRecord]) -> Vec<&str> {
    clips.iter().map(|c| c.id.as_str()).collect()
}

#[test]
fn put_clip_is_idempotent() {
    let (_dir, store) = open();
    assert!(store.put_clip(&clip("a"), b"first").unwrap());
    let changed = ClipRecord { name: "other".into(), ..clip("a") };
    assert!(!store.put_clip(&changed, b"second").unwrap());
    assert_eq!(store.clip("a").unwrap(), Some(clip("a")));
    assert_eq!(store.clip_bytes("a").unwrap().as_deref(), Some(&b"first"[..]));
    assert_eq!(store.clip("b").unwrap(), None);
    assert_eq!(store.clip_bytes("b").unwrap(), None);
}

#[test]
fn an_amc_needs_its_skeleton_stored() {
    let (_dir, store) = open();
    let err = store.put_clip(&amc("m", "s"), b"amc").unwrap_err();
    assert!(matches!(&err, StoreError::UnknownClip { id } if id == "s"), "{err}");
    assert_eq!(store.clip("m").unwrap(), None);
    assert_eq!(store.clip_bytes("m").unwrap(), None);
}

#[test]
fn clips_page_in_id_order() {
    let (_dir, store) = open();
    for id in ["c3", "c0", "c4", "c1", "c2"] {
        store.put_clip(&clip(id), id.as_bytes()).unwrap();
    }
    let mut pages = vec![];
    let mut after: Option<String> = None;
    loop {
        let page = store.clips(after.as_deref(), 2).unwrap();
        let Some(last) = page.last() else { break };
        after = Some(last.id.clone());
        pages.push(ids(&page).join(","));
    }
    assert_eq!(pages, ["c0,c1", "c2,c3", "c4"]);
    assert!(store.clips(None, 0).unwrap().is_empty());
    assert_eq!(ids(&store.clips(Some("b"), 10).unwrap()).len(), 5);
}

#[test]
fn delete_refused_while_in_use() {
    let (_dir, store) = open();
    store.put_clip(&clip("a"), b"a").unwrap();
    store.put_clip(&clip("s"), b"asf").unwrap();
    store.put_clip(&amc("m", "s"), b"amc").unwrap();
    store.put_class(&class("walker", &["a"])).unwrap();

    let err = store.delete_clip("a").unwrap_err();
    assert!(matches!(&err, StoreError::InUse { by, .. } if by == "class walker"), "{err}");
    assert_eq!(crate::Error::from(err).kind(), ErrorKind::FailedPrecondition);
    let err = store.delete_clip("s").unwrap_err();
    assert!(matches!(&err, StoreError::InUse { by, .. } if by == "clip m"), "{err}");
    assert!(store.clip("s").unwrap().is_some());

    store.delete_clip("m").unwrap();
    store.delete_clip("s").unwrap();
    store.put_class(&class("walker", &[])).unwrap();
    store.delete_clip("a").unwrap();
    assert_eq!(store.clip("a").unwrap(), None);
    assert_eq!(store.clip_bytes("a").unwrap(), None);

    let err = store.delete_clip("a").unwrap_err();
    assert!(matches!(&err, StoreError::NotFound { what: "clip", id } if id == "a"), "{err}");
    assert_eq!(crate::Error::from(err).kind(), ErrorKind::NotFound);
}

#[test]
fn class_versions() {
    let (_dir, store) = open();
    store.put_clip(&clip("a"), b"a").unwrap();
    store.put_clip(&clip("b"), b"b").unwrap();
    assert_eq!(store.put_class(&class("walker", &["a"])).unwrap().version, 1);
    assert_eq!(store.put_class(&class("walker", &["a"])).unwrap().version, 1);
    let changed = store.put_class(&class("walker", &["a", "b"])).unwrap();
    assert_eq!(changed.version, 2);
    assert_eq!(store.class("walker").unwrap(), Some(changed.clone()));

    let err = store.put_class(&class("walker", &["a", "ghost"])).unwrap_err();
    assert!(matches!(&err, StoreError::UnknownClip { id } if id == "ghost"), "{err}");
    let err = store.put_class(&class("runner", &["ghost"])).unwrap_err();
    assert_eq!(crate::Error::from(err).kind(), ErrorKind::NotFound);
    assert_eq!(store.class("walker").unwrap(), Some(changed));
    assert_eq!(store.class("runner").unwrap(), None);

    store.put_class(&class("crawler", &["b"])).unwrap();
    let names: Vec<_> = store.classes().unwrap().into_iter().map(|c| c.definition.name).collect();
    assert_eq!(names, ["crawler", "walker"]);
}

#[test]
fn graphs_and_maps_round_trip() {
    let (_dir, store) = open();
    let graph = |version| GraphRecord {
        class: "walker".into(),
        version,
        graph: vec![1, 2, 3, version as u8],
        report: vec![9],
    };
    store.put_graph(&graph(1)).unwrap();
    store.put_graph(&graph(2)).unwrap();
    assert_eq!(store.graph("walker", 1).unwrap(), Some(graph(1)));
    assert_eq!(store.graph("walker", 2).unwrap(), Some(graph(2)));
    assert_eq!(store.graph("walker", 3).unwrap(), None);
    assert_eq!(store.graph("walk", 1).unwrap(), None);

    let key = Digest::of(b"request");
    store.put_map(&key, b"map bytes").unwrap();
    assert_eq!(store.map(&key).unwrap().as_deref(), Some(&b"map bytes"[..]));
    assert_eq!(store.map(&Digest::of(b"other")).unwrap(), None);
}

#[test]
fn everything_survives_reopening() {
    let dir = tempfile::tempdir().unwrap();
    let key = Digest::of(b"request");
    let graph = GraphRecord { class: "walker".into(), version: 1, graph: vec![7], report: vec![] };
    {
        let store = RedbStore::open(dir.path()).unwrap();
        store.put_clip(&clip("a"), b"bytes").unwrap();
        store.put_class(&class("walker", &["a"])).unwrap();
        store.put_graph(&graph).unwrap();
        store.put_map(&key, b"map").unwrap();
    }
    let store = RedbStore::open(dir.path()).unwrap();
    assert_eq!(store.clip("a").unwrap(), Some(clip("a")));
    assert_eq!(store.clip_bytes("a").unwrap().as_deref(), Some(&b"bytes"[..]));
    assert_eq!(store.class("walker").unwrap().unwrap().version, 1);
    assert_eq!(store.graph("walker", 1).unwrap(), Some(graph));
    assert_eq!(store.map(&key).unwrap().as_deref(), Some(&b"map"[..]));
    assert_eq!(store.put_class(&class("walker", &["a"])).unwrap().version, 1);
}

#[test]
fn garbage_records_are_corrupt_not_panics() {
    let (_dir, store) = open();
    store.put_clip(&clip("a"), b"a").unwrap();
    let txn = store.db.begin_write().unwrap();
    txn.open_table(CLIPS).unwrap().insert("bad", &[1u8, 0xff, 0xff][..]).unwrap();
    txn.open_table(CLASSES).unwrap().insert("broken", &[7u8][..]).unwrap();
    txn.commit().unwrap();

    assert_eq!(corrupt_at(store.clip("bad")), ("clips", "bad".into()));
    assert_eq!(corrupt_at(store.clips(None, 10)), ("clips", "bad".into()));
    assert_eq!(corrupt_at(store.class("broken")), ("classes", "broken".into()));
    assert_eq!(corrupt_at(store.classes()), ("classes", "broken".into()));
    // A delete reads every class to know the clip is free.
    assert_eq!(corrupt_at(store.delete_clip("a")), ("classes", "broken".into()));
    let err = store.clip("bad").unwrap_err();
    assert_eq!(crate::Error::from(err).kind(), ErrorKind::Internal);
    assert_eq!(store.clip("a").unwrap(), Some(clip("a")));
}

/// Where a result says the store is corrupt.
fn corrupt_at<T: std::fmt::Debug>(result: Result<T, StoreError>) -> (&'static str, String) {
    match result {
        Err(StoreError::Corrupt { table, key, .. }) => (table, key),
        other => panic!("expected Corrupt, got {other:?}"),
    }
}
