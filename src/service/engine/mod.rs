//! The service's state, shared by every handler: the store, the classes
//! and their built graphs in memory, the map cache, and the work in the
//! air. Handlers ask it for things in the library's terms (a [`ModelRef`],
//! a [`MapRequest`](crate::costmap::MapRequest), an [`Upload`]); it decides
//! whether they come from memory, from the store or from new work on the
//! pool. It never sees a protobuf message: the gRPC handlers convert at
//! the edge, so the same engine could serve any other front.
//!
//! - [`catalog`]: uploads, clips and class definitions;
//! - [`builds`]: a class version's graphs, loaded or built once;
//! - [`maps`]: cost maps from the cache, the store or the pool;
//! - [`worlds`]: named worlds, and the maps computed in each;
//! - [`config`]: how a server runs.

mod builds;
mod catalog;
mod config;
mod maps;
mod worlds;

pub use catalog::Upload;
pub use config::{Config, DEFAULT_MAX_HEAVY_PER_CALLER, DEFAULT_MAX_REQUEST_WORK};
pub use maps::FoundMap;

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use dashmap::DashMap;

use super::account::{Account, CallerId};
use super::cache::{CacheStats, MapCache};
use super::classes::BuiltClass;
use super::error::{ServiceError, ServiceResult};
use super::flight::{Flights, Ticket};
use super::pool::{Admission, Pool};
use super::shared::Claims;
use crate::control::{Control, Interrupted};
use crate::costmap::MapLimits;
use crate::digest::Digest;
use crate::mocap::Limits;
use crate::store::{ClassRecord, Store};
use crate::validation::{Event, Report, ValidationParams};

/// A graph of a class and one of its behaviors: what a map or a query is
/// about.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct ModelRef {
    pub class: String,
    /// Empty for the class's own graph.
    pub variant: String,
    pub behavior: String,
}

/// Work done since the server started, for tests and logs.
#[derive(Debug, Default)]
pub struct Counts {
    pub maps_computed: AtomicU64,
    pub builds_run: AtomicU64,
    /// Requests refused for passing their work budget.
    pub over_budget: AtomicU64,
}

/// A snapshot of what the engine holds and does, for metrics.
#[derive(Debug, Clone, Copy, Default)]
pub struct Stats {
    pub cache: CacheStats,
    /// Heavy work running on the pool, and waiting for it.
    pub work_running: usize,
    pub work_waiting: usize,
    /// Heavy work the pool turned away, since the server started: because
    /// the queue was full, because its caller held all its places.
    pub work_rejected: u64,
    pub work_refused_per_caller: u64,
    /// Requests refused for passing their work budget, since the start.
    pub work_over_budget: u64,
    pub builds_in_flight: usize,
    pub maps_in_flight: usize,
    /// The store's size on disk.
    pub store_bytes: u64,
}

pub struct Engine {
    store: Store,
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
    max_request_work: u64,
    world_limits: crate::world::WorldLimits,
    /// The current version of each world this replica has seen (used
    /// only when it alone writes the store).
    current_worlds: DashMap<String, u64>,
    world_records: std::sync::Mutex<worlds::WorldCache>,
    /// The keys of the maps computed in each world, for DeleteWorld.
    world_maps: DashMap<String, Vec<Digest>>,
}

/// A build or a map: done already, or running.
pub enum Job<T> {
    Ready(T),
    Running(Ticket<T>),
}

impl<T: Clone + Send + Sync + 'static> Job<T> {
    /// The result, waiting for it if it is being computed.
    pub async fn finished(self) -> ServiceResult<T> {
        match self {
            Job::Ready(done) => Ok(done),
            Job::Running(ticket) => ticket.result().await,
        }
    }
}

impl Engine {
    /// An engine on `store`, with the classes it holds.
    pub async fn new(store: Store, config: &Config) -> ServiceResult<Self> {
        let records = store.classes().await?;
        Ok(Self {
            shared: store.leases().is_some(),
            claims: Claims::new(&store, config.lease),
            store,
            pool: Pool::new(config.work_threads, config.queue_depth, config.max_heavy_per_caller),
            limits: Limits::default(),
            map_limits: config.map_limits,
            max_class_bytes: config.max_class_bytes,
            classes: records.into_iter().map(|r| (r.definition.name.clone(), r)).collect(),
            built: Arc::default(),
            builds: Flights::default(),
            maps: Arc::new(MapCache::new(config.cache_bytes)),
            computing: Flights::default(),
            counts: Arc::default(),
            max_request_work: config.max_request_work,
            world_limits: config.world_limits,
            current_worlds: DashMap::new(),
            world_records: std::sync::Mutex::new(lru::LruCache::new(
                std::num::NonZeroUsize::new(worlds::WORLDS_IN_MEMORY)
                    .unwrap_or(std::num::NonZeroUsize::MIN),
            )),
            world_maps: DashMap::new(),
        })
    }

    /// A new request's account: `caller`'s, with a fresh budget of
    /// `max_request_work` units.
    pub fn account(&self, caller: CallerId) -> Account {
        Account::new(caller, self.max_request_work)
    }

    /// The error a request answers with when its work failed with `e`:
    /// its own refusal naming its budget (counted), when `e` is work that
    /// stopped for that budget; else `e`.
    pub fn refusal(&self, account: &Account, e: ServiceError) -> ServiceError {
        if e.interruption() != Some(Interrupted::OverBudget) {
            return e;
        }
        self.counts.over_budget.fetch_add(1, Ordering::Relaxed);
        account.over_budget()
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

    /// What the engine holds and does now, the store's size included.
    pub async fn stats(&self) -> Stats {
        let store_bytes = self.store.size_bytes().await.unwrap_or_else(|e| {
            tracing::debug!(error = %e, "store size unknown");
            0
        });
        Stats {
            cache: self.maps.stats(),
            work_running: self.pool.running(),
            work_waiting: self.pool.waiting(),
            work_rejected: self.pool.rejected(),
            work_refused_per_caller: self.pool.refused_per_caller(),
            work_over_budget: self.counts.over_budget.load(Ordering::Relaxed),
            builds_in_flight: self.builds.len(),
            maps_in_flight: self.computing.len(),
            store_bytes,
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

    /// Cross-validates `record`'s clips under `params`: the clips are read
    /// from the store first, then the work runs on the pool in the place
    /// `admission` holds, its maps charged to `control`'s budget;
    /// `on_event` runs on the worker's thread. Nothing is cached or stored:
    /// each fold's graph is throwaway.
    pub async fn validate(
        &self,
        admission: Admission,
        record: ClassRecord,
        params: ValidationParams,
        control: Control,
        mut on_event: impl FnMut(Event<'_>) + Send + 'static,
    ) -> ServiceResult<Report> {
        let inputs = builds::fetch_clips(&self.store, &record, &control).await?;
        let limits = self.limits;
        self.pool
            .run_admitted(admission, move || {
                let clips = builds::parse_clips(inputs, &limits, &control)?;
                crate::validation::cross_validate(&clips, &params, &control, &mut on_event)
                    .map_err(|e| crate::Error::from(e).into())
            })
            .await
    }
}
