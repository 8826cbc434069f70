//! The [`Store`] contract, tested on every backend: each test below is a
//! function over a [`Backend`], run once on [`RedbStore`] (real files in a
//! temporary directory) and once on [`PgStore`] (a fresh database of the
//! server `MOTIONCOST_TEST_POSTGRES` names; skipped when it is unset).
//! PostgreSQL's own tests are in `postgres/tests.rs`.

use super::*;
use crate::ErrorKind;
use crate::digest::Digest;

/// A store under test and a way to reach its data behind it.
trait Backend {
    /// A store on empty data; `None` when the backend is unavailable.
    fn fresh() -> Option<Self>
    where
        Self: Sized;
    fn store(&self) -> &dyn Store;
    /// Closes the store and opens it again on the same data.
    fn reopen(&mut self);
    /// Writes raw `bytes` as the record of `key` in `table` (`clips` or
    /// `classes`), bypassing the encoding.
    fn put_raw(&self, table: &str, key: &str, bytes: &[u8]);
}

struct Redb {
    dir: tempfile::TempDir,
    store: Option<RedbStore>,
}

impl Backend for Redb {
    fn fresh() -> Option<Self> {
        let dir = tempfile::tempdir().unwrap();
        let store = RedbStore::open(&dir.path().join("data")).unwrap();
        Some(Self { dir, store: Some(store) })
    }
    fn store(&self) -> &dyn Store {
        self.store.as_ref().unwrap()
    }
    fn reopen(&mut self) {
        self.store = None; // redb locks its file: close before opening
        self.store = Some(RedbStore::open(&self.dir.path().join("data")).unwrap());
    }
    fn put_raw(&self, table: &str, key: &str, bytes: &[u8]) {
        self.store.as_ref().unwrap().put_raw(table, key, bytes);
    }
}

struct Pg {
    url: String,
    store: PgStore,
}

impl Backend for Pg {
    fn fresh() -> Option<Self> {
        let url = testing::fresh_database()?;
        let store = PgStore::connect(&url, 4).unwrap();
        Some(Self { url, store })
    }
    fn store(&self) -> &dyn Store {
        &self.store
    }
    fn reopen(&mut self) {
        self.store = PgStore::connect(&self.url, 4).unwrap();
    }
    fn put_raw(&self, table: &str, key: &str, bytes: &[u8]) {
        self.store.put_raw(table, key, bytes);
    }
}

/// Declares each test once per backend: `redb::NAME` and `postgres::NAME`.
macro_rules! on_every_backend {
    ($($name:ident),* $(,)?) => {
        mod redb {
            $(#[test]
            fn $name() {
                super::run::<super::Redb>(super::$name);
            })*
        }
        mod postgres {
            $(#[test]
            fn $name() {
                super::run::<super::Pg>(super::$name);
            })*
        }
    };
}

on_every_backend!(
    put_clip_is_idempotent,
    an_amc_needs_its_skeleton_stored,
    clips_page_in_id_order,
    delete_refused_while_in_use,
    class_versions,
    a_version_1_class_still_reads,
    graphs_and_maps_round_trip,
    everything_survives_reopening,
    garbage_records_are_corrupt_not_panics,
    size_grows_with_data,
);

fn run<B: Backend>(test: fn(&mut dyn Backend)) {
    if let Some(mut backend) = B::fresh() {
        test(&mut backend);
    }
}

pub(super) fn clip(id: &str) -> ClipRecord {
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
        accept_implausible: false,
        mean_speed_mps: 1.3,
        top_speed_mps: 1.6,
        facing_source: "feet".into(),
        facing_confidence: 0.9,
        warnings: vec!["a warning".into()],
    }
}

pub(super) fn amc(id: &str, asf: &str) -> ClipRecord {
    ClipRecord { format: "amc".into(), skeleton: Some(asf.into()), ..clip(id) }
}

pub(super) fn class(name: &str, clips: &[&str]) -> ClassDefinition {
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
        arrival_spread_s: crate::costmap::reach::DEFAULT_SPREAD_S,
    }
}

fn ids(clips: &[ClipRecord]) -> Vec<&str> {
    clips.iter().map(|c| c.id.as_str()).collect()
}

fn put_clip_is_idempotent(b: &mut dyn Backend) {
    let store = b.store();
    assert!(store.put_clip(&clip("a"), b"first").unwrap());
    let changed = ClipRecord { name: "other".into(), ..clip("a") };
    assert!(!store.put_clip(&changed, b"second").unwrap());
    assert_eq!(store.clip("a").unwrap(), Some(clip("a")));
    assert_eq!(store.clip_bytes("a").unwrap().as_deref(), Some(&b"first"[..]));
    assert_eq!(store.clip("b").unwrap(), None);
    assert_eq!(store.clip_bytes("b").unwrap(), None);
}

fn an_amc_needs_its_skeleton_stored(b: &mut dyn Backend) {
    let store = b.store();
    let err = store.put_clip(&amc("m", "s"), b"amc").unwrap_err();
    assert!(matches!(&err, StoreError::UnknownClip { id } if id == "s"), "{err}");
    assert_eq!(store.clip("m").unwrap(), None);
    assert_eq!(store.clip_bytes("m").unwrap(), None);
}

fn clips_page_in_id_order(b: &mut dyn Backend) {
    let store = b.store();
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

fn delete_refused_while_in_use(b: &mut dyn Backend) {
    let store = b.store();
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

fn class_versions(b: &mut dyn Backend) {
    let store = b.store();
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

    let steadier = ClassDefinition { arrival_spread_s: 0.2, ..class("walker", &["a", "b"]) };
    assert_eq!(store.put_class(&steadier).unwrap().version, 3, "the spread is the definition's");
    assert_eq!(store.put_class(&steadier).unwrap().version, 3);
}

/// A class stored before the arrival spread existed reads with the
/// default, and the same definition sent again keeps its version.
fn a_version_1_class_still_reads(b: &mut dyn Backend) {
    b.store().put_clip(&clip("a"), b"a").unwrap();
    let old = ClassRecord { definition: class("walker", &["a"]), version: 4 };
    b.put_raw("classes", "walker", &super::records::encode_v1_class(&old));
    let store = b.store();
    assert_eq!(store.class("walker").unwrap(), Some(old.clone()));
    assert_eq!(store.classes().unwrap(), std::slice::from_ref(&old));
    assert_eq!(store.put_class(&old.definition).unwrap().version, 4, "nothing changed");
    let wider = ClassDefinition { arrival_spread_s: 0.9, ..old.definition };
    assert_eq!(store.put_class(&wider).unwrap().version, 5);
}

fn graphs_and_maps_round_trip(b: &mut dyn Backend) {
    let store = b.store();
    let graph = |version| GraphRecord {
        class: "walker".into(),
        version,
        graph: vec![1, 2, 3, version as u8],
        report: vec![9],
        reader_version: 2,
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

fn everything_survives_reopening(b: &mut dyn Backend) {
    let key = Digest::of(b"request");
    let graph = GraphRecord {
        class: "walker".into(),
        version: 1,
        graph: vec![7],
        report: vec![],
        reader_version: 2,
    };
    {
        let store = b.store();
        store.put_clip(&clip("a"), b"bytes").unwrap();
        store.put_class(&class("walker", &["a"])).unwrap();
        store.put_graph(&graph).unwrap();
        store.put_map(&key, b"map").unwrap();
    }
    b.reopen();
    let store = b.store();
    assert_eq!(store.clip("a").unwrap(), Some(clip("a")));
    assert_eq!(store.clip_bytes("a").unwrap().as_deref(), Some(&b"bytes"[..]));
    assert_eq!(store.class("walker").unwrap().unwrap().version, 1);
    assert_eq!(store.graph("walker", 1).unwrap(), Some(graph));
    assert_eq!(store.map(&key).unwrap().as_deref(), Some(&b"map"[..]));
    assert_eq!(store.put_class(&class("walker", &["a"])).unwrap().version, 1);
}

fn garbage_records_are_corrupt_not_panics(b: &mut dyn Backend) {
    b.store().put_clip(&clip("a"), b"a").unwrap();
    b.put_raw("clips", "bad", &[1u8, 0xff, 0xff]);
    b.put_raw("classes", "broken", &[7u8]);
    let store = b.store();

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

fn size_grows_with_data(b: &mut dyn Backend) {
    let store = b.store();
    let before = store.size_bytes().unwrap();
    assert!(before > 0);
    store.put_map(&Digest::of(b"big"), &noise(4 << 20, 1)).unwrap();
    let after = store.size_bytes().unwrap();
    assert!(after >= before + (1 << 20), "{before} -> {after}");
}

/// `len` bytes that do not compress (xorshift64 from `seed`), so that a
/// compressing engine stores them at full size.
pub(super) fn noise(len: usize, seed: u64) -> Vec<u8> {
    let mut x = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    let mut out = Vec::with_capacity(len + 8);
    while out.len() < len {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        out.extend_from_slice(&x.to_le_bytes());
    }
    out.truncate(len);
    out
}

/// Where a result says the store is corrupt.
fn corrupt_at<T: std::fmt::Debug>(result: Result<T, StoreError>) -> (&'static str, String) {
    match result {
        Err(StoreError::Corrupt { table, key, .. }) => (table, key),
        other => panic!("expected Corrupt, got {other:?}"),
    }
}
