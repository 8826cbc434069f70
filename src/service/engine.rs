//! The service's state, shared by every handler: the store, the classes
//! and their built graphs in memory, the map cache, and the work in the
//! air. Handlers ask it for things by name; it decides whether they come
//! from memory, from the store or from new work on the pool.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use dashmap::DashMap;

use super::cache::{CacheStats, MapCache, ServedMap};
use super::classes::{BuiltClass, LoadedGraph, build_class, load_class, params};
use super::error::{ServiceError, ServiceResult};
use super::flight::{Flights, Ticket};
use super::pb;
use super::pool::Admission;
use super::pool::Pool;
use super::shared::{Claims, Turn};
use super::upload::{self, Parsed};
use super::validation::validate_class;
use crate::control::Control;
use crate::costmap::{MapLimits, MapRequest, ValidMapRequest, compute_map};
use crate::digest::Digest;
use crate::graph::edit::{EditError, derive};
use crate::mocap::{Limits, READER_VERSION};
use crate::store::{
    ClassDefinition, ClassRecord, ClipRecord, EditRecord, PgStore, RedbStore, Store,
};
use crate::validation::{Event, Report, ValidationParams};

/// How a server runs.
#[derive(Debug, Clone)]
pub struct Config {
    /// Where the embedded store lives.
    pub data_dir: PathBuf,
    /// The URL of a PostgreSQL store shared with other replicas, used
    /// instead of the embedded one.
    pub postgres: Option<String>,
    /// PEM CA certificates the PostgreSQL server's certificate may chain
    /// to, beside the system's roots (checked with `sslmode=require`).
    pub postgres_ca: Option<PathBuf>,
    /// Connections to the PostgreSQL store.
    pub store_pool: usize,
    /// How long a claim on shared work lasts unless renewed.
    pub lease: Duration,
    /// The map cache's budget, bytes.
    pub cache_bytes: usize,
    /// The store's page cache, bytes.
    pub store_cache_bytes: usize,
    /// Heavy work (parsing, builds, maps) running at once.
    pub work_threads: usize,
    /// Heavy work waiting for a thread; more is refused at once.
    pub queue_depth: usize,
    /// Bounds on one map request, memory among them.
    pub map_limits: MapLimits,
    /// Largest sum of a class's clip sizes, bytes.
    pub max_class_bytes: u64,
}

impl Config {
    pub fn new(data_dir: impl Into<PathBuf>) -> Self {
        let threads = std::thread::available_parallelism().map_or(2, usize::from);
        Self {
            data_dir: data_dir.into(),
            postgres: None,
            postgres_ca: None,
            store_pool: 8,
            lease: Duration::from_secs(10),
            cache_bytes: 256 << 20,
            store_cache_bytes: crate::store::DEFAULT_CACHE_BYTES,
            work_threads: threads,
            queue_depth: 64,
            map_limits: MapLimits::default(),
            max_class_bytes: 2 << 30,
        }
    }
}

/// Work done since the server started, for tests and logs.
#[derive(Debug, Default)]
pub struct Counts {
    pub maps_computed: AtomicU64,
    pub builds_run: AtomicU64,
}

/// A snapshot of what the engine holds and does, for metrics.
#[derive(Debug, Clone, Copy, Default)]
pub struct Stats {
    pub cache: CacheStats,
    /// Heavy work running on the pool, and waiting for it.
    pub work_running: usize,
    pub work_waiting: usize,
    /// Heavy work the pool turned away, since the server started.
    pub work_rejected: u64,
    pub builds_in_flight: usize,
    pub maps_in_flight: usize,
    /// The store's size on disk.
    pub store_bytes: u64,
}

pub struct Engine {
    store: Arc<dyn Store>,
    /// Whether other replicas share the store: then classes are read from
    /// it on every request, and work is claimed in it before it is done.
    shared: bool,
    claims: Claims,
    pool: Pool,
    limits: Limits,
    map_limits: MapLimits,
    max_class_bytes: u64,
    classes: DashMap<String, ClassRecord>,
    built: Arc<DashMap<String, Arc<BuiltClass>>>,
    builds: Flights<(String, u64), Arc<BuiltClass>>,
    maps: Arc<MapCache>,
    computing: Flights<Digest, FoundMap>,
    counts: Arc<Counts>,
}

/// What the store holds of a class version's graphs.
enum Stored {
    Built(Arc<BuiltClass>),
    /// Built from clips an older reader read: to be built again.
    Stale,
    Absent,
}

/// A build or a map: done already, or running.
pub enum Job<T> {
    Ready(T),
    Running(Ticket<T>),
}

/// A map and where it came from.
#[derive(Clone)]
pub struct FoundMap {
    pub map: Arc<ServedMap>,
    pub key: Digest,
    pub cached: bool,
}

impl Engine {
    /// Opens the store (PostgreSQL when `config.postgres` names one,
    /// else redb under `config.data_dir`) and loads the classes.
    pub async fn open(config: &Config) -> ServiceResult<Self> {
        let store: Arc<dyn Store> = match &config.postgres {
            Some(url) => {
                let (url, pool, ca) = (url.clone(), config.store_pool, config.postgres_ca.clone());
                let connect = move || Ok(PgStore::connect_with_ca(&url, pool, ca.as_deref())?);
                Arc::new(blocking(connect).await?)
            }
            None => {
                let (dir, cache) = (config.data_dir.clone(), config.store_cache_bytes);
                Arc::new(blocking(move || Ok(RedbStore::open_with_cache(&dir, cache)?)).await?)
            }
        };
        let records = {
            let store = Arc::clone(&store);
            blocking(move || Ok(store.classes()?)).await?
        };
        Ok(Self {
            shared: store.leases().is_some(),
            claims: Claims::new(Arc::clone(&store), config.lease),
            store,
            pool: Pool::new(config.work_threads, config.queue_depth),
            limits: Limits::default(),
            map_limits: config.map_limits,
            max_class_bytes: config.max_class_bytes,
            classes: records.into_iter().map(|r| (r.definition.name.clone(), r)).collect(),
            built: Arc::default(),
            builds: Flights::default(),
            maps: Arc::new(MapCache::new(config.cache_bytes)),
            computing: Flights::default(),
            counts: Arc::default(),
        })
    }

    /// The name this replica's claims on shared work carry.
    pub fn replica(&self) -> &str {
        self.claims.holder()
    }

    pub fn counts(&self) -> &Counts {
        &self.counts
    }

    pub fn pool(&self) -> &Pool {
        &self.pool
    }

    /// Maps in the memory cache, and their bytes.
    pub fn cache_usage(&self) -> (usize, usize) {
        self.maps.usage()
    }

    /// What the engine holds and does now. Asks the store its size, so it
    /// runs off the async runtime.
    pub fn stats(&self) -> Stats {
        Stats {
            cache: self.maps.stats(),
            work_running: self.pool.running(),
            work_waiting: self.pool.waiting(),
            work_rejected: self.pool.rejected(),
            builds_in_flight: self.builds.len(),
            maps_in_flight: self.computing.len(),
            store_bytes: self.store.size_bytes().unwrap_or_else(|e| {
                tracing::debug!(error = %e, "store size unknown");
                0
            }),
        }
    }

    pub fn map_limits(&self) -> &MapLimits {
        &self.map_limits
    }

    /// Cancels every build and map in the air (at shutdown, once the
    /// grace period is over).
    pub fn cancel_work(&self) {
        self.builds.cancel_all();
        self.computing.cancel_all();
    }

    async fn with_store<T: Send + 'static>(
        &self,
        f: impl FnOnce(&dyn Store) -> ServiceResult<T> + Send + 'static,
    ) -> ServiceResult<T> {
        let store = Arc::clone(&self.store);
        blocking(move || f(store.as_ref())).await
    }

    // --- clips

    /// Parses and stores an upload; a retried upload returns the stored
    /// clip with `false`.
    pub async fn upload(
        &self,
        header: pb::UploadHeader,
        bytes: Vec<u8>,
    ) -> ServiceResult<(ClipRecord, bool)> {
        let id = upload::clip_id(&header, &bytes);
        if let Some(existing) = self.with_store(move |s| Ok(s.clip(&id.hex())?)).await? {
            return Ok((existing, false));
        }
        let skeleton = match header.skeleton_id.as_str() {
            "" => None,
            sid => {
                let sid = sid.to_string();
                let found = self.with_store(move |s| Ok(s.clip_bytes(&sid)?)).await?;
                Some(found.ok_or_else(|| {
                    ServiceError::invalid(
                        "header.skeleton_id",
                        format!("no uploaded skeleton {:?}", header.skeleton_id),
                    )
                })?)
            }
        };
        let limits = self.limits;
        let (record, bytes) = self
            .pool
            .run(move || {
                let parsed = upload::parse(&header, &bytes, skeleton.as_deref(), &limits)?;
                if let (Parsed::Skeleton(_), false) = (&parsed, header.skeleton_id.is_empty()) {
                    return Err(ServiceError::invalid("header.skeleton_id", "an ASF has none"));
                }
                Ok((upload::record(&header, id, bytes.len(), &parsed), bytes))
            })
            .await?;
        let stored = record.clone();
        let created = self.with_store(move |s| Ok(s.put_clip(&stored, &bytes)?)).await?;
        Ok((record, created))
    }

    pub async fn clip(&self, id: String) -> ServiceResult<ClipRecord> {
        let found = self.with_store({
            let id = id.clone();
            move |s| Ok(s.clip(&id)?)
        });
        found.await?.ok_or(ServiceError::NotFound { what: "clip", name: id })
    }

    pub async fn clips(
        &self,
        after: Option<String>,
        limit: usize,
    ) -> ServiceResult<Vec<ClipRecord>> {
        self.with_store(move |s| Ok(s.clips(after.as_deref(), limit)?)).await
    }

    pub async fn delete_clip(&self, id: String) -> ServiceResult<()> {
        self.with_store(move |s| Ok(s.delete_clip(&id)?)).await
    }

    // --- classes

    /// Stores a class definition after checking it against its clips: each
    /// is motion (not a skeleton) and each disabled behavior is a label of
    /// them.
    pub async fn put_class(&self, definition: ClassDefinition) -> ServiceResult<ClassRecord> {
        let probe = ClassRecord { definition, version: 0 };
        params(&probe).validate().map_err(crate::Error::from)?;
        let definition = probe.definition;
        self.check_variants(&definition).await?;
        let max_class_bytes = self.max_class_bytes;
        let record = self
            .with_store(move |s| {
                let mut labels: Vec<String> = Vec::new();
                let mut class_bytes = 0u64;
                for (i, c) in definition.clips.iter().enumerate() {
                    let field = || format!("class.clips[{i}].clip_id");
                    let clip = s.clip(&c.clip_id)?.ok_or_else(|| {
                        ServiceError::invalid(field(), format!("no uploaded clip {:?}", c.clip_id))
                    })?;
                    if clip.format == "asf" {
                        return Err(ServiceError::invalid(field(), "is a skeleton, not motion"));
                    }
                    class_bytes += clip.size_bytes;
                    crate::LimitExceeded::check(
                        "max_class_bytes",
                        "the class's clip bytes",
                        class_bytes as f64,
                        max_class_bytes as f64,
                    )?;
                    labels.extend(clip.labels);
                    labels.extend(range_labels(&clip.label_ranges));
                    labels.extend(c.labels.iter().cloned());
                }
                for (i, v) in definition.variants.iter().enumerate() {
                    for (j, e) in v.edits.iter().enumerate() {
                        if let EditRecord::DisableBehavior(b) = e
                            && !labels.contains(b)
                        {
                            return Err(ServiceError::invalid(
                                format!("class.variants[{i}].edits[{j}].disable_behavior"),
                                format!("no clip of the class is labelled {b:?}"),
                            ));
                        }
                    }
                }
                Ok(s.put_class(&definition)?)
            })
            .await?;
        self.classes.insert(record.definition.name.clone(), record.clone());
        Ok(record)
    }

    /// Refuses a variant whose edits leave nothing of the graph, when the
    /// class's last build already shows it: the definition keeps that
    /// build's clips and settings, so its base graph would be the same.
    /// Other variants are checked when the class is built.
    async fn check_variants(&self, definition: &ClassDefinition) -> ServiceResult<()> {
        let Ok(current) = self.class(&definition.name).await else { return Ok(()) };
        let same_base = current.definition.clips == definition.clips
            && current.definition.build == definition.build;
        if !same_base {
            return Ok(());
        }
        let Stored::Built(built) = self.built_for(&current).await? else { return Ok(()) };
        let definition = definition.clone();
        self.pool
            .run(move || {
                let base = &built.graphs[0].graph;
                for (i, variant) in definition.variants.iter().enumerate() {
                    let name = format!("{}/{}", definition.name, variant.name);
                    let edits: Vec<_> = variant.edits.iter().map(super::classes::edit).collect();
                    if let Err(e @ EditError::Emptied { .. }) = derive(base, &name, &edits) {
                        let field = format!("class.variants[{i}].edits");
                        return Err(ServiceError::invalid(field, e.to_string()));
                    }
                }
                Ok(())
            })
            .await
    }

    /// The class's current record: from memory when this replica alone
    /// writes the store, else from the store, so that a change another
    /// replica acknowledged is seen at once.
    pub async fn class(&self, name: &str) -> ServiceResult<ClassRecord> {
        let not_found = || ServiceError::NotFound { what: "class", name: name.to_string() };
        if !self.shared {
            return self.classes.get(name).map(|r| r.clone()).ok_or_else(not_found);
        }
        let key = name.to_string();
        match self.with_store(move |s| Ok(s.class(&key)?)).await? {
            Some(record) => {
                self.classes.insert(name.to_string(), record.clone());
                Ok(record)
            }
            None => Err(not_found()),
        }
    }

    /// Every class, by name (from the store, when it is shared).
    pub async fn classes(&self) -> ServiceResult<Vec<ClassRecord>> {
        if self.shared {
            return self.with_store(|s| Ok(s.classes()?)).await;
        }
        let mut all: Vec<ClassRecord> = self.classes.iter().map(|r| r.clone()).collect();
        all.sort_by(|a, b| a.definition.name.cmp(&b.definition.name));
        Ok(all)
    }

    /// The version of `name` whose graph is in memory, 0 if none.
    pub fn built_version(&self, name: &str) -> u64 {
        self.built.get(name).map_or(0, |b| b.version)
    }

    /// The built graphs of the class's current version or, when it changed
    /// since, of the last version built while this server ran.
    pub async fn latest_built(&self, name: &str) -> ServiceResult<Arc<BuiltClass>> {
        match self.built(name).await {
            Err(ServiceError::NotBuilt { class, version }) => match self.built.get(name) {
                Some(older) => Ok(Arc::clone(&older)),
                None => Err(ServiceError::NotBuilt { class, version }),
            },
            found => found,
        }
    }

    /// The built graphs of the class's current version, from memory or the
    /// store. A graph an older clip reader built ([`READER_VERSION`]) is
    /// rebuilt here, on first use, and waited for.
    pub async fn built(&self, name: &str) -> ServiceResult<Arc<BuiltClass>> {
        let record = self.class(name).await?;
        match self.built_for(&record).await? {
            Stored::Built(b) => Ok(b),
            Stored::Stale => match self.build(name).await? {
                Job::Ready(built) => Ok(built),
                Job::Running(ticket) => ticket.result().await,
            },
            Stored::Absent => {
                Err(ServiceError::NotBuilt { class: name.to_string(), version: record.version })
            }
        }
    }

    /// The built graphs of `record`'s version, if built: from memory, or
    /// loaded from the store.
    async fn built_for(&self, record: &ClassRecord) -> ServiceResult<Stored> {
        let (name, version) = (&record.definition.name, record.version);
        if let Some(b) = self.built.get(name).filter(|b| b.version == version) {
            return Ok(Stored::Built(Arc::clone(&b)));
        }
        let key = name.clone();
        let Some(stored) = self.with_store(move |s| Ok(s.graph(&key, version)?)).await? else {
            return Ok(Stored::Absent);
        };
        if stored.reader_version < READER_VERSION {
            tracing::info!(
                class = %name,
                version,
                reader = stored.reader_version,
                "stored graph was built from clips read by an older reader; rebuilding"
            );
            return Ok(Stored::Stale);
        }
        let record = record.clone();
        let built = Arc::new(self.pool.run(move || load_class(&record, &stored)).await?);
        self.built.insert(name.clone(), Arc::clone(&built));
        Ok(Stored::Built(built))
    }

    /// Builds the class's current version, or finds it built. When other
    /// replicas share the store, the build is claimed there first, and a
    /// build another replica is running is waited for rather than redone.
    pub async fn build(&self, name: &str) -> ServiceResult<Job<Arc<BuiltClass>>> {
        let record = self.class(name).await?;
        if let Stored::Built(built) = self.built_for(&record).await? {
            return Ok(Job::Ready(built));
        }
        let (store, limits, built, counts, claims, pool) = (
            Arc::clone(&self.store),
            self.limits,
            Arc::clone(&self.built),
            Arc::clone(&self.counts),
            self.claims.clone(),
            self.pool.clone(),
        );
        let key = (name.to_string(), record.version);
        let claim = format!("graph/{}/{}", record.version, name);
        Ok(Job::Running(self.builds.start(
            key,
            &self.pool,
            move |control, admission| async move {
                let (class, version) = (record.definition.name.clone(), record.version);
                // Another replica's build counts once it is of this reader.
                let current = move |s: &dyn Store| {
                    Ok(s.graph(&class, version)?.filter(|g| g.reader_version >= READER_VERSION))
                };
                let turn = claims.find_or_claim(claim, &control, current);
                let name = record.definition.name.clone();
                let class = match turn.await? {
                    Turn::Found(stored) => {
                        pool.run_admitted(admission, move || load_class(&record, &stored)).await?
                    }
                    Turn::Mine(_claim) => {
                        pool.run_admitted(admission, move || {
                            counts.builds_run.fetch_add(1, Ordering::Relaxed);
                            let started = Instant::now();
                            let (class, stored) =
                                build_class(store.as_ref(), &record, &limits, &control)?;
                            store.put_graph(&stored)?;
                            metrics::histogram!(super::observe::BUILD_SECONDS)
                                .record(started.elapsed());
                            Ok(class)
                        })
                        .await?
                    }
                };
                let class = Arc::new(class);
                built.insert(name, Arc::clone(&class));
                Ok(class)
            },
        )?))
    }

    // --- maps

    /// The graph a model names.
    pub async fn graph(&self, model: &pb::ModelRef) -> ServiceResult<(Arc<BuiltClass>, usize)> {
        let class = self.built(&model.class_name).await?;
        let index =
            class.graphs.iter().position(|g| g.variant == model.variant).ok_or_else(|| {
                ServiceError::NotFound {
                    what: "variant",
                    name: format!("{}/{}", model.class_name, model.variant),
                }
            })?;
        Ok((class, index))
    }

    /// The map of `request` on the model's graph: from the cache, the
    /// store, or computed once however many ask at the same time.
    pub async fn map(
        &self,
        model: &pb::ModelRef,
        request: &MapRequest,
    ) -> ServiceResult<Job<FoundMap>> {
        let (class, index) = self.graph(model).await?;
        self.map_on(class, index, request).await
    }

    /// The map of `request` on graph `index` of `class` (a version this
    /// server holds, the current one or not), as [`map`](Self::map) finds
    /// or computes it.
    pub async fn map_on(
        &self,
        class: Arc<BuiltClass>,
        index: usize,
        request: &MapRequest,
    ) -> ServiceResult<Job<FoundMap>> {
        let Some(LoadedGraph { graph, digest, .. }) = class.graphs.get(index) else {
            return Err(ServiceError::NotFound {
                what: "graph",
                name: format!("{}#{index}", class.name),
            });
        };
        let valid =
            request.validate(graph, *digest, &self.map_limits).map_err(crate::Error::from)?;
        let key = valid.key();
        if let Some(map) = self.maps.get(&key) {
            return Ok(Job::Ready(FoundMap { map, key, cached: true }));
        }
        if let Some(map) = self.stored_map(key).await? {
            self.maps.insert(key, Arc::clone(&map));
            return Ok(Job::Ready(FoundMap { map, key, cached: true }));
        }
        Ok(Job::Running(self.compute(class, index, valid)?))
    }

    /// The map, waiting for it if it is being computed.
    pub async fn map_now(
        &self,
        model: &pb::ModelRef,
        request: &MapRequest,
    ) -> ServiceResult<FoundMap> {
        match self.map(model, request).await? {
            Job::Ready(found) => Ok(found),
            Job::Running(ticket) => ticket.result().await,
        }
    }

    fn compute(
        &self,
        class: Arc<BuiltClass>,
        index: usize,
        valid: ValidMapRequest,
    ) -> ServiceResult<Ticket<FoundMap>> {
        let (store, cache, counts, claims, pool) = (
            Arc::clone(&self.store),
            Arc::clone(&self.maps),
            Arc::clone(&self.counts),
            self.claims.clone(),
            self.pool.clone(),
        );
        let key = valid.key();
        self.computing.start(key, &self.pool, move |control, admission| async move {
            let turn = claims
                .find_or_claim(format!("map/{}", key.hex()), &control, move |s| read_map(s, key));
            match turn.await? {
                Turn::Found(map) => {
                    cache.insert(key, Arc::clone(&map));
                    Ok(FoundMap { map, key, cached: true })
                }
                Turn::Mine(_claim) => {
                    pool.run_admitted(admission, move || {
                        counts.maps_computed.fetch_add(1, Ordering::Relaxed);
                        let started = Instant::now();
                        let outcome = compute_map(&class.graphs[index].graph, &valid, &control)
                            .map_err(crate::Error::from)?;
                        let compute_s = started.elapsed().as_secs_f64();
                        let map = Arc::new(ServedMap { outcome, compute_s });
                        metrics::histogram!(super::observe::MAP_SECONDS).record(map.compute_s);
                        let bytes = map.encode().map_err(|e| {
                            ServiceError::Unavailable(format!("encoding a map: {e}"))
                        })?;
                        store.put_map(&key, &bytes)?;
                        cache.insert(key, Arc::clone(&map));
                        Ok(FoundMap { map, key, cached: false })
                    })
                    .await
                }
            }
        })
    }

    // --- validation

    /// Cross-validates `record`'s clips under `params` on the pool, in the
    /// place `admission` holds; `on_event` runs on the worker's thread.
    /// Nothing is cached or stored: each fold's graph is throwaway.
    pub async fn validate(
        &self,
        admission: Admission,
        record: ClassRecord,
        params: ValidationParams,
        control: Control,
        on_event: impl FnMut(Event<'_>) + Send + 'static,
    ) -> ServiceResult<Report> {
        let (store, limits) = (Arc::clone(&self.store), self.limits);
        self.pool
            .run_admitted(admission, move || {
                validate_class(store.as_ref(), &record, &params, &limits, &control, on_event)
            })
            .await
    }

    async fn stored_map(&self, key: Digest) -> ServiceResult<Option<Arc<ServedMap>>> {
        // Decoded off the runtime too: a map may be hundreds of megabytes.
        self.with_store(move |s| read_map(s, key)).await
    }
}

/// The stored map of `key`, decoded. A map is derived data: one that
/// another map version computed, or that no longer decodes, is computed
/// again (and replaces it).
fn read_map(store: &dyn Store, key: Digest) -> ServiceResult<Option<Arc<ServedMap>>> {
    let Some(bytes) = store.map(&key)? else { return Ok(None) };
    match ServedMap::decode(&bytes) {
        Ok(map) => Ok(Some(Arc::new(map))),
        Err(e) => {
            tracing::warn!(key = %key.hex(), error = %e, "stored map not served; recomputing");
            Ok(None)
        }
    }
}

/// Labels named in a sidecar-format text: `LABEL` or `START END LABEL`
/// lines, `#` comments.
fn range_labels(text: &str) -> impl Iterator<Item = String> + '_ {
    text.lines().filter_map(|line| {
        let words: Vec<&str> = line.split('#').next().unwrap_or("").split_whitespace().collect();
        matches!(words.len(), 1 | 3).then(|| words[words.len() - 1].to_string())
    })
}

/// Runs short blocking work (a store call) off the runtime's threads.
pub(super) async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> ServiceResult<T> + Send + 'static,
) -> ServiceResult<T> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| ServiceError::Unavailable(format!("store call failed: {e}")))?
}
