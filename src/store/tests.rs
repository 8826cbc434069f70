//! The [`Store`] contract, tested on every backend: each test below is a
//! function over a [`Backend`], run once on [`RedbStore`] (real files in a
//! temporary directory) and once on [`PgStore`] (a fresh database of the
//! server `MOTIONCOST_TEST_POSTGRES` names; ignored when it is unset).
//! PostgreSQL's own tests are in `postgres/tests.rs`.

use super::postgres::testing;
use super::*;
use crate::ErrorKind;
use crate::digest::Digest;

/// A store under test and a way to reach its data behind it.
trait Backend: Sized {
    /// A store on empty data.
    async fn fresh() -> Self;
    fn store(&self) -> &Store;
    /// Closes the store and opens it again on the same data.
    async fn reopen(&mut self);
    /// Writes raw `bytes` as the record of `key` in `table` (`clips` or
    /// `classes`), bypassing the encoding.
    async fn put_raw(&self, table: &str, key: &str, bytes: &[u8]);
}

struct Redb {
    dir: tempfile::TempDir,
    store: Option<Store>,
}

impl Redb {
    async fn open(dir: &Path) -> Store {
        Store::open_embedded(&dir.join("data"), DEFAULT_CACHE_BYTES).await.unwrap()
    }
}

impl Backend for Redb {
    async fn fresh() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let store = Self::open(dir.path()).await;
        Self { dir, store: Some(store) }
    }
    fn store(&self) -> &Store {
        self.store.as_ref().unwrap()
    }
    async fn reopen(&mut self) {
        self.store = None; // redb locks its file: close before opening
        self.store = Some(Self::open(self.dir.path()).await);
    }
    async fn put_raw(&self, table: &str, key: &str, bytes: &[u8]) {
        let Some(Store::Embedded(redb)) = &self.store else { unreachable!("an embedded store") };
        redb.put_raw(table, key, bytes);
    }
}

struct Pg {
    url: String,
    store: Store,
}

impl Backend for Pg {
    async fn fresh() -> Self {
        let url = testing::fresh_database();
        let store = Store::connect_postgres(&url, 4, None).await.unwrap();
        Self { url, store }
    }
    fn store(&self) -> &Store {
        &self.store
    }
    async fn reopen(&mut self) {
        self.store = Store::connect_postgres(&self.url, 4, None).await.unwrap();
    }
    async fn put_raw(&self, table: &str, key: &str, bytes: &[u8]) {
        let Store::Postgres(pg) = &self.store else { unreachable!("a PostgreSQL store") };
        pg.put_raw(table, key, bytes).await;
    }
}

/// Declares each test once per backend: `redb::NAME` and `postgres::NAME`.
macro_rules! on_every_backend {
    ($($name:ident),* $(,)?) => {
        mod redb {
            $(#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn $name() {
                use super::Backend as _;
                super::$name(&mut super::Redb::fresh().await).await;
            })*
        }
        mod postgres {
            $(#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            #[cfg_attr(not(postgres_tests), ignore = "needs PostgreSQL: set MOTIONCOST_TEST_POSTGRES")]
            async fn $name() {
                use super::Backend as _;
                super::$name(&mut super::Pg::fresh().await).await;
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
    world_versions_round_trip_and_delete,
    a_class_keeps_one_graph_cache,
);

fn world(side: f64, raster: bool) -> crate::world::World {
    use crate::costmap::{Occupancy, Polygon};
    let square = Polygon { vertices: vec![[0.0, 0.0], [side, 0.0], [side, side], [0.0, side]] };
    let raster = raster.then(|| {
        Occupancy::new(100, 50, 0.05, [-1.0, -2.0], 0.1, noise(625, 7)).expect("a raster")
    });
    crate::world::World { obstacles: vec![square], zones: Vec::new(), raster }
}

async fn world_versions_round_trip_and_delete(b: &mut impl Backend) {
    let store = b.store();
    let first = store.put_world("town", &world(1.0, true)).await.unwrap();
    assert_eq!((first.version, first.id.clone()), (1, world(1.0, true).id().hex()));
    // The same content keeps its version; a change makes the next.
    assert_eq!(store.put_world("town", &world(1.0, true)).await.unwrap(), first);
    let second = store.put_world("town", &world(2.0, false)).await.unwrap();
    assert_eq!(second.version, 2);
    store.put_world("arena", &world(3.0, false)).await.unwrap();
    assert_eq!(store.world("town", None).await.unwrap(), Some(second.clone()));
    assert_eq!(store.world("town", Some(1)).await.unwrap(), Some(first.clone()));
    assert_eq!(store.world("town", Some(3)).await.unwrap(), None);
    assert_eq!(store.world("nowhere", None).await.unwrap(), None);
    let listed: Vec<_> =
        store.worlds().await.unwrap().into_iter().map(|w| (w.name, w.version)).collect();
    assert_eq!(listed, [("arena".to_string(), 1), ("town".to_string(), 2)]);
    b.reopen().await;
    let store = b.store();
    assert_eq!(store.world("town", Some(1)).await.unwrap(), Some(first));
    assert_eq!(store.delete_world("town").await.unwrap(), 2);
    assert_eq!(store.world("town", None).await.unwrap(), None);
    let err = store.delete_world("town").await.unwrap_err();
    assert!(matches!(err, StoreError::NotFound { what: "world", .. }), "{err}");
    // After a delete, the name starts again at version 1.
    assert_eq!(store.put_world("town", &world(2.0, false)).await.unwrap().version, 1);
    assert_eq!(store.worlds().await.unwrap().len(), 2);
}

pub(super) fn clip(id: &str) -> ClipRecord {
    ClipRecord {
        id: id.into(),
        name: format!("{id}.bvh"),
        format: crate::mocap::ClipFormat::Bvh,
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
    ClipRecord { format: crate::mocap::ClipFormat::Amc, skeleton: Some(asf.into()), ..clip(id) }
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
            mirror: false,
            endurance: None,
        },
        variants: vec![],
        arrival_spread_s: crate::costmap::reach::DEFAULT_SPREAD_S,
    }
}

fn ids(clips: &[ClipRecord]) -> Vec<&str> {
    clips.iter().map(|c| c.id.as_str()).collect()
}

async fn put_clip_is_idempotent(b: &mut impl Backend) {
    let store = b.store();
    assert!(store.put_clip(&clip("a"), b"first".to_vec()).await.unwrap());
    let changed = ClipRecord { name: "other".into(), ..clip("a") };
    assert!(!store.put_clip(&changed, b"second".to_vec()).await.unwrap());
    assert_eq!(store.clip("a").await.unwrap(), Some(clip("a")));
    assert_eq!(store.clip_bytes("a").await.unwrap().as_deref(), Some(&b"first"[..]));
    assert_eq!(store.clip("b").await.unwrap(), None);
    assert_eq!(store.clip_bytes("b").await.unwrap(), None);
}

async fn an_amc_needs_its_skeleton_stored(b: &mut impl Backend) {
    let store = b.store();
    let err = store.put_clip(&amc("m", "s"), b"amc".to_vec()).await.unwrap_err();
    assert!(matches!(&err, StoreError::UnknownClip { id } if id == "s"), "{err}");
    assert_eq!(store.clip("m").await.unwrap(), None);
    assert_eq!(store.clip_bytes("m").await.unwrap(), None);
}

async fn clips_page_in_id_order(b: &mut impl Backend) {
    let store = b.store();
    for id in ["c3", "c0", "c4", "c1", "c2"] {
        store.put_clip(&clip(id), id.as_bytes().to_vec()).await.unwrap();
    }
    let mut pages = vec![];
    let mut after: Option<String> = None;
    loop {
        let page = store.clips(after.as_deref(), 2).await.unwrap();
        let Some(last) = page.last() else { break };
        after = Some(last.id.clone());
        pages.push(ids(&page).join(","));
    }
    assert_eq!(pages, ["c0,c1", "c2,c3", "c4"]);
    assert!(store.clips(None, 0).await.unwrap().is_empty());
    assert_eq!(ids(&store.clips(Some("b"), 10).await.unwrap()).len(), 5);
}

async fn delete_refused_while_in_use(b: &mut impl Backend) {
    let store = b.store();
    store.put_clip(&clip("a"), b"a".to_vec()).await.unwrap();
    store.put_clip(&clip("s"), b"asf".to_vec()).await.unwrap();
    store.put_clip(&amc("m", "s"), b"amc".to_vec()).await.unwrap();
    store.put_class(&class("walker", &["a"])).await.unwrap();

    let err = store.delete_clip("a").await.unwrap_err();
    assert!(matches!(&err, StoreError::InUse { by, .. } if by == "class walker"), "{err}");
    assert_eq!(crate::Error::from(err).kind(), ErrorKind::FailedPrecondition);
    let err = store.delete_clip("s").await.unwrap_err();
    assert!(matches!(&err, StoreError::InUse { by, .. } if by == "clip m"), "{err}");
    assert!(store.clip("s").await.unwrap().is_some());

    store.delete_clip("m").await.unwrap();
    store.delete_clip("s").await.unwrap();
    store.put_class(&class("walker", &[])).await.unwrap();
    store.delete_clip("a").await.unwrap();
    assert_eq!(store.clip("a").await.unwrap(), None);
    assert_eq!(store.clip_bytes("a").await.unwrap(), None);

    let err = store.delete_clip("a").await.unwrap_err();
    assert!(matches!(&err, StoreError::NotFound { what: "clip", id } if id == "a"), "{err}");
    assert_eq!(crate::Error::from(err).kind(), ErrorKind::NotFound);
}

async fn class_versions(b: &mut impl Backend) {
    let store = b.store();
    store.put_clip(&clip("a"), b"a".to_vec()).await.unwrap();
    store.put_clip(&clip("b"), b"b".to_vec()).await.unwrap();
    assert_eq!(store.put_class(&class("walker", &["a"])).await.unwrap().version, 1);
    assert_eq!(store.put_class(&class("walker", &["a"])).await.unwrap().version, 1);
    let changed = store.put_class(&class("walker", &["a", "b"])).await.unwrap();
    assert_eq!(changed.version, 2);
    assert_eq!(store.class("walker").await.unwrap(), Some(changed.clone()));

    let err = store.put_class(&class("walker", &["a", "ghost"])).await.unwrap_err();
    assert!(matches!(&err, StoreError::UnknownClip { id } if id == "ghost"), "{err}");
    let err = store.put_class(&class("runner", &["ghost"])).await.unwrap_err();
    assert_eq!(crate::Error::from(err).kind(), ErrorKind::NotFound);
    assert_eq!(store.class("walker").await.unwrap(), Some(changed));
    assert_eq!(store.class("runner").await.unwrap(), None);

    store.put_class(&class("crawler", &["b"])).await.unwrap();
    let names: Vec<_> =
        store.classes().await.unwrap().into_iter().map(|c| c.definition.name).collect();
    assert_eq!(names, ["crawler", "walker"]);

    let steadier = ClassDefinition { arrival_spread_s: 0.2, ..class("walker", &["a", "b"]) };
    assert_eq!(
        store.put_class(&steadier).await.unwrap().version,
        3,
        "the spread is the definition's"
    );
    assert_eq!(store.put_class(&steadier).await.unwrap().version, 3);
}

/// A class stored before the arrival spread existed reads with the
/// default, and the same definition sent again keeps its version.
async fn a_version_1_class_still_reads(b: &mut impl Backend) {
    b.store().put_clip(&clip("a"), b"a".to_vec()).await.unwrap();
    let old = ClassRecord { definition: class("walker", &["a"]), version: 4 };
    b.put_raw("classes", "walker", &super::records::encode_v1_class(&old)).await;
    let store = b.store();
    assert_eq!(store.class("walker").await.unwrap(), Some(old.clone()));
    assert_eq!(store.classes().await.unwrap(), std::slice::from_ref(&old));
    assert_eq!(store.put_class(&old.definition).await.unwrap().version, 4, "nothing changed");
    let wider = ClassDefinition { arrival_spread_s: 0.9, ..old.definition };
    assert_eq!(store.put_class(&wider).await.unwrap().version, 5);
}

async fn graphs_and_maps_round_trip(b: &mut impl Backend) {
    let store = b.store();
    let graph = |version| GraphRecord {
        class: "walker".into(),
        version,
        graph: vec![1, 2, 3, version as u8],
        report: Default::default(),
        reader_version: 2,
    };
    store.put_graph(graph(1)).await.unwrap();
    store.put_graph(graph(2)).await.unwrap();
    assert_eq!(store.graph("walker", 1).await.unwrap(), Some(graph(1)));
    assert_eq!(store.graph("walker", 2).await.unwrap(), Some(graph(2)));
    assert_eq!(store.graph("walker", 3).await.unwrap(), None);
    assert_eq!(store.graph("walk", 1).await.unwrap(), None);

    let key = Digest::of(b"request");
    store.put_map(&key, b"map bytes".to_vec()).await.unwrap();
    assert_eq!(store.map(&key).await.unwrap().as_deref(), Some(&b"map bytes"[..]));
    assert_eq!(store.map(&Digest::of(b"other")).await.unwrap(), None);
}

/// A build cache is kept per class, the last one replacing the one before,
/// and survives reopening; one large enough for several chunks reads back
/// whole.
async fn a_class_keeps_one_graph_cache(b: &mut impl Backend) {
    let cache = |version, len| GraphCacheRecord {
        class: "walker".into(),
        version,
        reader_version: 2,
        cache: noise(len, version),
    };
    assert_eq!(b.store().graph_cache("walker").await.unwrap(), None);
    b.store().put_graph_cache(cache(1, 10)).await.unwrap();
    b.store().put_graph_cache(cache(2, 5 << 20)).await.unwrap();
    b.store()
        .put_graph_cache(GraphCacheRecord { class: "runner".into(), ..cache(7, 3) })
        .await
        .unwrap();
    b.reopen().await;
    assert_eq!(b.store().graph_cache("walker").await.unwrap(), Some(cache(2, 5 << 20)));
    assert_eq!(b.store().graph_cache("runner").await.unwrap().map(|c| c.version), Some(7));
    assert_eq!(b.store().graph_cache("walk").await.unwrap(), None);
}

async fn everything_survives_reopening(b: &mut impl Backend) {
    let key = Digest::of(b"request");
    let graph = GraphRecord {
        class: "walker".into(),
        version: 1,
        graph: vec![7],
        report: Default::default(),
        reader_version: 2,
    };
    {
        let store = b.store();
        store.put_clip(&clip("a"), b"bytes".to_vec()).await.unwrap();
        store.put_class(&class("walker", &["a"])).await.unwrap();
        store.put_graph(graph.clone()).await.unwrap();
        store.put_map(&key, b"map".to_vec()).await.unwrap();
    }
    b.reopen().await;
    let store = b.store();
    assert_eq!(store.clip("a").await.unwrap(), Some(clip("a")));
    assert_eq!(store.clip_bytes("a").await.unwrap().as_deref(), Some(&b"bytes"[..]));
    assert_eq!(store.class("walker").await.unwrap().unwrap().version, 1);
    assert_eq!(store.graph("walker", 1).await.unwrap(), Some(graph));
    assert_eq!(store.map(&key).await.unwrap().as_deref(), Some(&b"map"[..]));
    assert_eq!(store.put_class(&class("walker", &["a"])).await.unwrap().version, 1);
}

async fn garbage_records_are_corrupt_not_panics(b: &mut impl Backend) {
    b.store().put_clip(&clip("a"), b"a".to_vec()).await.unwrap();
    b.put_raw("clips", "bad", &[1u8, 0xff, 0xff]).await;
    b.put_raw("classes", "broken", &[7u8]).await;
    let store = b.store();

    assert_eq!(corrupt_at(store.clip("bad").await), ("clips", "bad".into()));
    assert_eq!(corrupt_at(store.clips(None, 10).await), ("clips", "bad".into()));
    assert_eq!(corrupt_at(store.class("broken").await), ("classes", "broken".into()));
    assert_eq!(corrupt_at(store.classes().await), ("classes", "broken".into()));
    // A delete reads every class to know the clip is free.
    assert_eq!(corrupt_at(store.delete_clip("a").await), ("classes", "broken".into()));
    let err = store.clip("bad").await.unwrap_err();
    assert_eq!(crate::Error::from(err).kind(), ErrorKind::Internal);
    assert_eq!(store.clip("a").await.unwrap(), Some(clip("a")));
}

async fn size_grows_with_data(b: &mut impl Backend) {
    let store = b.store();
    let before = store.size_bytes().await.unwrap();
    assert!(before > 0);
    store.put_map(&Digest::of(b"big"), noise(4 << 20, 1)).await.unwrap();
    let after = store.size_bytes().await.unwrap();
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
