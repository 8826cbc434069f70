//! SKELETON — replaced by the PostgreSQL store. Signatures only.

use std::time::Duration;

use super::{ClassDefinition, ClassRecord, ClipRecord, GraphRecord, Leases, Store, StoreError};
use crate::digest::Digest;

/// A [`Store`] in a PostgreSQL database, shared by every replica.
pub struct PgStore {
    _private: (),
}

impl PgStore {
    /// Connects with a pool of up to `pool_size` connections and brings
    /// the schema up to date. Blocking: call it off the async runtime.
    pub fn connect(url: &str, pool_size: usize) -> Result<Self, StoreError> {
        let _ = (url, pool_size);
        Err(StoreError::Database("skeleton".into()))
    }

    /// `url` with any password replaced by `***`, for logs.
    pub fn redact(url: &str) -> String {
        url.to_string()
    }
}

fn skeleton<T>() -> Result<T, StoreError> {
    Err(StoreError::Database("skeleton".into()))
}

impl Store for PgStore {
    fn put_clip(&self, _: &ClipRecord, _: &[u8]) -> Result<bool, StoreError> {
        skeleton()
    }
    fn clip(&self, _: &str) -> Result<Option<ClipRecord>, StoreError> {
        skeleton()
    }
    fn clip_bytes(&self, _: &str) -> Result<Option<Vec<u8>>, StoreError> {
        skeleton()
    }
    fn clips(&self, _: Option<&str>, _: usize) -> Result<Vec<ClipRecord>, StoreError> {
        skeleton()
    }
    fn delete_clip(&self, _: &str) -> Result<(), StoreError> {
        skeleton()
    }
    fn put_class(&self, _: &ClassDefinition) -> Result<ClassRecord, StoreError> {
        skeleton()
    }
    fn class(&self, _: &str) -> Result<Option<ClassRecord>, StoreError> {
        skeleton()
    }
    fn classes(&self) -> Result<Vec<ClassRecord>, StoreError> {
        skeleton()
    }
    fn put_graph(&self, _: &GraphRecord) -> Result<(), StoreError> {
        skeleton()
    }
    fn graph(&self, _: &str, _: u64) -> Result<Option<GraphRecord>, StoreError> {
        skeleton()
    }
    fn put_map(&self, _: &Digest, _: &[u8]) -> Result<(), StoreError> {
        skeleton()
    }
    fn map(&self, _: &Digest) -> Result<Option<Vec<u8>>, StoreError> {
        skeleton()
    }
    fn size_bytes(&self) -> Result<u64, StoreError> {
        skeleton()
    }
    fn leases(&self) -> Option<&dyn Leases> {
        Some(self)
    }
}

impl Leases for PgStore {
    fn claim(&self, _: &str, _: &str, _: Duration) -> Result<bool, StoreError> {
        skeleton()
    }
    fn release(&self, _: &str, _: &str) -> Result<(), StoreError> {
        skeleton()
    }
}
