//! Durable records of clips, class definitions, built graphs, worlds and
//! cost maps.
//!
//! One [`Store`] handle, so that the service never names an engine: the
//! default is [`RedbStore`], an embedded `redb` file under a data
//! directory; [`PgStore`] keeps the same records in PostgreSQL, so that
//! several replicas share them, and adds [`Leases`] so that they share
//! work too. Every write returns only after its transaction is durably
//! committed, so whatever the service acknowledges survives `kill -9`.
//! Checks that guard a write (a clip still in use, a class naming an
//! unknown clip) run in the write's own transaction, so no concurrent
//! writer can slip between the check and the change.
//!
//! The methods are async: PostgreSQL's driver runs on the caller's runtime,
//! and the embedded store, whose commits wait for the disk, runs each call
//! on a blocking thread of its own.

mod embedded;
mod postgres;
pub mod records;
#[cfg(test)]
mod tests;

pub use embedded::{DEFAULT_CACHE_BYTES, RedbStore};
pub use postgres::PgStore;
pub use records::{
    BuildSettings, ClassClip, ClassDefinition, ClassRecord, ClipRecord, EditRecord,
    GraphCacheRecord, GraphRecord, ThresholdSetting, VariantRecord, WorldRecord,
};

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use crate::digest::Digest;
use crate::world::World;

/// What a store operation can get wrong.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("{what} {id:?} not found")]
    NotFound { what: &'static str, id: String },
    #[error("clip {id:?} is in use by {by}")]
    InUse { id: String, by: String },
    #[error("unknown clip {id:?}")]
    UnknownClip { id: String },
    #[error("corrupt record in table {table}, key {key:?}: {reason}")]
    Corrupt { table: &'static str, key: String, reason: String },
    /// The engine failed (I/O, a full disk, a damaged file); the message
    /// names the operation and table.
    #[error("store: {0}")]
    Database(String),
    /// The database server cannot be reached now (refused, gone, out of
    /// connections, shutting down): the same operation may succeed later.
    #[error("store unavailable: {0}")]
    Unavailable(String),
}

/// Durable storage of everything the service must not lose: a cheap-clone
/// handle on one of the two backends.
///
/// Every method is async and may be dropped at any await: PostgreSQL runs
/// on the caller's runtime, and the embedded store runs each call on a
/// blocking thread of its own (a commit waits for the disk). Ids and
/// names are opaque keys here; validating them is the caller's job.
/// Listing methods return records in ascending key order.
#[derive(Clone)]
pub enum Store {
    /// A redb file under a data directory ([`RedbStore`]).
    Embedded(Arc<RedbStore>),
    /// A PostgreSQL database shared by replicas ([`PgStore`]).
    Postgres(Arc<PgStore>),
}

impl From<RedbStore> for Store {
    fn from(store: RedbStore) -> Self {
        Store::Embedded(Arc::new(store))
    }
}

impl From<PgStore> for Store {
    fn from(store: PgStore) -> Self {
        Store::Postgres(Arc::new(store))
    }
}

/// Where a store is, and how it is opened.
#[derive(Debug, Clone)]
pub struct StoreConfig {
    /// Where the embedded store lives.
    pub data_dir: PathBuf,
    /// The URL of a PostgreSQL store shared with other replicas, used
    /// instead of the embedded one.
    pub postgres: Option<String>,
    /// PEM CA certificates the PostgreSQL server's certificate may chain
    /// to, beside the system's roots (checked with `sslmode=require`).
    pub postgres_ca: Option<PathBuf>,
    /// Connections to the PostgreSQL store.
    pub pool: usize,
    /// The embedded store's page cache, bytes.
    pub cache_bytes: usize,
}

impl StoreConfig {
    /// The embedded store in `data_dir`, with the default page cache.
    pub fn embedded(data_dir: impl Into<PathBuf>) -> Self {
        Self {
            data_dir: data_dir.into(),
            postgres: None,
            postgres_ca: None,
            pool: 8,
            cache_bytes: DEFAULT_CACHE_BYTES,
        }
    }

    /// Opens the store: PostgreSQL when [`postgres`](Self::postgres) names
    /// one, else the embedded store.
    pub async fn open(&self) -> Result<Store, StoreError> {
        match &self.postgres {
            Some(url) => Store::connect_postgres(url, self.pool, self.postgres_ca.as_deref()).await,
            None => Store::open_embedded(&self.data_dir, self.cache_bytes).await,
        }
    }

    /// Where the store is, for messages: the data directory, or the URL
    /// without its password.
    #[must_use]
    pub fn location(&self) -> String {
        match &self.postgres {
            Some(url) => PgStore::redact(url),
            None => self.data_dir.display().to_string(),
        }
    }
}

/// Runs `f` on the embedded store on a blocking thread.
async fn embedded<T: Send + 'static>(
    store: &Arc<RedbStore>,
    f: impl FnOnce(&RedbStore) -> Result<T, StoreError> + Send + 'static,
) -> Result<T, StoreError> {
    let store = Arc::clone(store);
    tokio::task::spawn_blocking(move || f(&store)).await.map_err(|e| {
        let why = if e.is_panic() { "panicked" } else { "was cancelled" };
        StoreError::Database(format!("a store call {why}: {e}"))
    })?
}

impl Store {
    /// The embedded store in `dir` with `cache_bytes` of page cache,
    /// created if missing.
    pub async fn open_embedded(dir: &Path, cache_bytes: usize) -> Result<Self, StoreError> {
        let dir = dir.to_path_buf();
        let opened =
            tokio::task::spawn_blocking(move || RedbStore::open_with_cache(&dir, cache_bytes));
        let opened = opened.await.map_err(|e| StoreError::Database(format!("opening: {e}")))?;
        Ok(opened?.into())
    }

    /// The PostgreSQL store at `url` (see [`PgStore::connect_with_ca`]).
    pub async fn connect_postgres(
        url: &str,
        pool_size: usize,
        ca: Option<&Path>,
    ) -> Result<Self, StoreError> {
        Ok(PgStore::connect_with_ca(url, pool_size, ca).await?.into())
    }

    /// Stores a clip's record and its uploaded bytes. Returns `false`,
    /// writing nothing, when a clip of that id is already stored, so that
    /// a retried upload is harmless; of two processes racing on one
    /// upload, one gets `true` and the other `false`, neither an error.
    /// An AMC's `skeleton` must name a stored clip, else
    /// [`StoreError::UnknownClip`].
    pub async fn put_clip(&self, clip: &ClipRecord, bytes: Vec<u8>) -> Result<bool, StoreError> {
        match self {
            Store::Embedded(s) => {
                let clip = clip.clone();
                embedded(s, move |s| s.put_clip(&clip, &bytes)).await
            }
            Store::Postgres(s) => s.put_clip(clip, &bytes).await,
        }
    }

    pub async fn clip(&self, id: &str) -> Result<Option<ClipRecord>, StoreError> {
        match self {
            Store::Embedded(s) => {
                let id = id.to_owned();
                embedded(s, move |s| s.clip(&id)).await
            }
            Store::Postgres(s) => s.clip(id).await,
        }
    }

    pub async fn clip_bytes(&self, id: &str) -> Result<Option<Vec<u8>>, StoreError> {
        match self {
            Store::Embedded(s) => {
                let id = id.to_owned();
                embedded(s, move |s| s.clip_bytes(&id)).await
            }
            Store::Postgres(s) => s.clip_bytes(id).await,
        }
    }

    /// At most `limit` clips with ids greater than `after`, in ascending
    /// id order: pass the last id of one page to get the next.
    pub async fn clips(
        &self,
        after: Option<&str>,
        limit: usize,
    ) -> Result<Vec<ClipRecord>, StoreError> {
        match self {
            Store::Embedded(s) => {
                let after = after.map(str::to_owned);
                embedded(s, move |s| s.clips(after.as_deref(), limit)).await
            }
            Store::Postgres(s) => s.clips(after, limit).await,
        }
    }

    /// Deletes a clip and its bytes. [`StoreError::NotFound`] if absent;
    /// [`StoreError::InUse`] while a class lists it (`by` = `class NAME`)
    /// or a stored AMC names it as its skeleton (`by` = `clip ID`).
    pub async fn delete_clip(&self, id: &str) -> Result<(), StoreError> {
        match self {
            Store::Embedded(s) => {
                let id = id.to_owned();
                embedded(s, move |s| s.delete_clip(&id)).await
            }
            Store::Postgres(s) => s.delete_clip(id).await,
        }
    }

    /// Stores a class definition. Every clip it lists must be stored,
    /// else [`StoreError::UnknownClip`] and nothing changes. An equal
    /// definition returns the stored record unchanged; a new or changed
    /// one gets the next version (the first is 1), so that a retried
    /// request does not bump the version and orphan its graph.
    pub async fn put_class(&self, definition: &ClassDefinition) -> Result<ClassRecord, StoreError> {
        match self {
            Store::Embedded(s) => {
                let definition = definition.clone();
                embedded(s, move |s| s.put_class(&definition)).await
            }
            Store::Postgres(s) => s.put_class(definition).await,
        }
    }

    pub async fn class(&self, name: &str) -> Result<Option<ClassRecord>, StoreError> {
        match self {
            Store::Embedded(s) => {
                let name = name.to_owned();
                embedded(s, move |s| s.class(&name)).await
            }
            Store::Postgres(s) => s.class(name).await,
        }
    }

    /// All classes, by name.
    pub async fn classes(&self) -> Result<Vec<ClassRecord>, StoreError> {
        match self {
            Store::Embedded(s) => embedded(s, RedbStore::classes).await,
            Store::Postgres(s) => s.classes().await,
        }
    }

    /// Stores a world under `name`. The same content as the current
    /// version returns that record unchanged (a retried request does not
    /// bump the version); new or changed content gets the next version
    /// (the first is 1). Every version stays readable until the world is
    /// deleted.
    pub async fn put_world(&self, name: &str, world: &World) -> Result<WorldRecord, StoreError> {
        match self {
            Store::Embedded(s) => {
                let (name, world) = (name.to_owned(), world.clone());
                embedded(s, move |s| s.put_world(&name, &world)).await
            }
            Store::Postgres(s) => s.put_world(name, world).await,
        }
    }

    /// Version `version` of world `name`, or its current one.
    pub async fn world(
        &self,
        name: &str,
        version: Option<u64>,
    ) -> Result<Option<WorldRecord>, StoreError> {
        match self {
            Store::Embedded(s) => {
                let name = name.to_owned();
                embedded(s, move |s| s.world(&name, version)).await
            }
            Store::Postgres(s) => s.world(name, version).await,
        }
    }

    /// The current version of every world, by name.
    pub async fn worlds(&self) -> Result<Vec<WorldRecord>, StoreError> {
        match self {
            Store::Embedded(s) => embedded(s, RedbStore::worlds).await,
            Store::Postgres(s) => s.worlds().await,
        }
    }

    /// Deletes every version of world `name`, returning how many there
    /// were; [`StoreError::NotFound`] if none.
    pub async fn delete_world(&self, name: &str) -> Result<u64, StoreError> {
        match self {
            Store::Embedded(s) => {
                let name = name.to_owned();
                embedded(s, move |s| s.delete_world(&name)).await
            }
            Store::Postgres(s) => s.delete_world(name).await,
        }
    }

    /// Stores a built graph under its class and version, replacing any.
    pub async fn put_graph(&self, graph: GraphRecord) -> Result<(), StoreError> {
        match self {
            Store::Embedded(s) => embedded(s, move |s| s.put_graph(&graph)).await,
            Store::Postgres(s) => s.put_graph(&graph).await,
        }
    }

    pub async fn graph(
        &self,
        class: &str,
        version: u64,
    ) -> Result<Option<GraphRecord>, StoreError> {
        match self {
            Store::Embedded(s) => {
                let class = class.to_owned();
                embedded(s, move |s| s.graph(&class, version)).await
            }
            Store::Postgres(s) => s.graph(class, version).await,
        }
    }

    /// Stores what a class's build kept for the next one, replacing the
    /// class's last.
    pub async fn put_graph_cache(&self, cache: GraphCacheRecord) -> Result<(), StoreError> {
        match self {
            Store::Embedded(s) => embedded(s, move |s| s.put_graph_cache(&cache)).await,
            Store::Postgres(s) => s.put_graph_cache(&cache).await,
        }
    }

    /// What the class's last build kept for the next one, if any.
    pub async fn graph_cache(&self, class: &str) -> Result<Option<GraphCacheRecord>, StoreError> {
        match self {
            Store::Embedded(s) => {
                let class = class.to_owned();
                embedded(s, move |s| s.graph_cache(&class)).await
            }
            Store::Postgres(s) => s.graph_cache(class).await,
        }
    }

    /// Stores an encoded cost map under the digest of what determines it.
    pub async fn put_map(&self, key: &Digest, bytes: Vec<u8>) -> Result<(), StoreError> {
        match self {
            Store::Embedded(s) => {
                let key = *key;
                embedded(s, move |s| s.put_map(&key, &bytes)).await
            }
            Store::Postgres(s) => s.put_map(key, &bytes).await,
        }
    }

    pub async fn map(&self, key: &Digest) -> Result<Option<Vec<u8>>, StoreError> {
        match self {
            Store::Embedded(s) => {
                let key = *key;
                embedded(s, move |s| s.map(&key)).await
            }
            Store::Postgres(s) => s.map(key).await,
        }
    }

    /// Bytes the store takes on disk, for metrics.
    pub async fn size_bytes(&self) -> Result<u64, StoreError> {
        match self {
            Store::Embedded(s) => embedded(s, RedbStore::size_bytes).await,
            Store::Postgres(s) => s.size_bytes().await,
        }
    }

    /// Claims on work, when other processes share this store (PostgreSQL).
    /// `None` for a store this process holds alone (redb locks its file):
    /// then the in-process single flight is all the sharing there is to do.
    #[must_use]
    pub fn leases(&self) -> Option<Leases> {
        match self {
            Store::Embedded(_) => None,
            Store::Postgres(s) => Some(Leases(Arc::clone(s))),
        }
    }
}

/// Claims on work, shared by every process of one store, so that work
/// asked of several at once is done by one of them. A claim lapses `ttl`
/// after it was made or last renewed, by the store's clock, so that work
/// whose holder died is taken over by another.
#[derive(Clone)]
pub struct Leases(Arc<PgStore>);

impl Leases {
    /// Claims `key` for `holder` for `ttl`. True when the claim is now
    /// `holder`'s: it was free, it had lapsed, or it was `holder`'s
    /// already (and is renewed). False while another holder's claim runs.
    pub async fn claim(&self, key: &str, holder: &str, ttl: Duration) -> Result<bool, StoreError> {
        self.0.claim(key, holder, ttl).await
    }

    /// Gives up `holder`'s claim on `key`; nothing if it holds none.
    pub async fn release(&self, key: &str, holder: &str) -> Result<(), StoreError> {
        self.0.release(key, holder).await
    }
}
