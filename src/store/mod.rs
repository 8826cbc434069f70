//! Durable records of clips, class definitions, built graphs and cost maps.
//!
//! One [`Store`] trait, so that the service never names an engine: the
//! default is [`RedbStore`], an embedded `redb` file under a data
//! directory; [`PgStore`] keeps the same records in PostgreSQL, so that
//! several replicas share them, and adds [`Leases`] so that they share
//! work too. Every write returns only after its transaction is durably
//! committed, so whatever the service acknowledges survives `kill -9`.
//! Checks that guard a write (a clip still in use, a class naming an
//! unknown clip) run in the write's own transaction, so no concurrent
//! writer can slip between the check and the change.
//!
//! Methods are synchronous: callers on an async runtime run them in
//! `spawn_blocking`, since a commit waits for the disk.

mod embedded;
mod postgres;
pub mod records;
#[cfg(test)]
mod tests;

pub use embedded::{DEFAULT_CACHE_BYTES, RedbStore};
pub use postgres::PgStore;
/// Test helpers: fresh PostgreSQL databases (`tests/support/postgres.rs`).
#[doc(hidden)]
pub use postgres::testing;
pub use records::{
    BuildSettings, ClassClip, ClassDefinition, ClassRecord, ClipRecord, EditRecord, GraphRecord,
    ThresholdSetting, VariantRecord,
};

use std::time::Duration;

use crate::digest::Digest;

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

/// Durable storage of everything the service must not lose.
///
/// Ids and names are opaque keys here; validating them is the caller's
/// job. Listing methods return records in ascending key order.
pub trait Store: Send + Sync {
    /// Stores a clip's record and its uploaded bytes. Returns `false`,
    /// writing nothing, when a clip of that id is already stored, so that
    /// a retried upload is harmless; of two processes racing on one
    /// upload, one gets `true` and the other `false`, neither an error.
    /// An AMC's `skeleton` must name a stored clip, else
    /// [`StoreError::UnknownClip`].
    fn put_clip(&self, clip: &ClipRecord, bytes: &[u8]) -> Result<bool, StoreError>;

    fn clip(&self, id: &str) -> Result<Option<ClipRecord>, StoreError>;

    fn clip_bytes(&self, id: &str) -> Result<Option<Vec<u8>>, StoreError>;

    /// At most `limit` clips with ids greater than `after`, in ascending
    /// id order: pass the last id of one page to get the next.
    fn clips(&self, after: Option<&str>, limit: usize) -> Result<Vec<ClipRecord>, StoreError>;

    /// Deletes a clip and its bytes. [`StoreError::NotFound`] if absent;
    /// [`StoreError::InUse`] while a class lists it (`by` = `class NAME`)
    /// or a stored AMC names it as its skeleton (`by` = `clip ID`).
    fn delete_clip(&self, id: &str) -> Result<(), StoreError>;

    /// Stores a class definition. Every clip it lists must be stored,
    /// else [`StoreError::UnknownClip`] and nothing changes. An equal
    /// definition returns the stored record unchanged; a new or changed
    /// one gets the next version (the first is 1), so that a retried
    /// request does not bump the version and orphan its graph.
    fn put_class(&self, definition: &ClassDefinition) -> Result<ClassRecord, StoreError>;

    fn class(&self, name: &str) -> Result<Option<ClassRecord>, StoreError>;

    /// All classes, by name.
    fn classes(&self) -> Result<Vec<ClassRecord>, StoreError>;

    /// Stores a built graph under its class and version, replacing any.
    fn put_graph(&self, graph: &GraphRecord) -> Result<(), StoreError>;

    fn graph(&self, class: &str, version: u64) -> Result<Option<GraphRecord>, StoreError>;

    /// Stores an encoded cost map under the digest of what determines it.
    fn put_map(&self, key: &Digest, bytes: &[u8]) -> Result<(), StoreError>;

    fn map(&self, key: &Digest) -> Result<Option<Vec<u8>>, StoreError>;

    /// Bytes the store takes on disk, for metrics.
    fn size_bytes(&self) -> Result<u64, StoreError>;

    /// Claims on work, when other processes share this store. `None` for
    /// a store this process holds alone (redb locks its file): then the
    /// in-process single flight is all the sharing there is to do.
    fn leases(&self) -> Option<&dyn Leases> {
        None
    }
}

/// Claims on work, shared by every process of one store, so that work
/// asked of several at once is done by one of them. A claim lapses `ttl`
/// after it was made or last renewed, by the store's clock, so that work
/// whose holder died is taken over by another.
pub trait Leases: Send + Sync {
    /// Claims `key` for `holder` for `ttl`. True when the claim is now
    /// `holder`'s: it was free, it had lapsed, or it was `holder`'s
    /// already (and is renewed). False while another holder's claim runs.
    fn claim(&self, key: &str, holder: &str, ttl: Duration) -> Result<bool, StoreError>;

    /// Gives up `holder`'s claim on `key`; nothing if it holds none.
    fn release(&self, key: &str, holder: &str) -> Result<(), StoreError>;
}
