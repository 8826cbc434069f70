//! Worlds by name: written through to the store, read back once and kept
//! in memory (a world may hold a raster of a million cells, and every map
//! request in it needs it), and the maps computed in each, so that
//! deleting a world can evict them.
//!
//! DeleteWorld's rule: every version goes from the store, and the maps
//! computed in the world go from the memory cache. Maps already stored
//! stay under their content key (they hold for that content, whatever its
//! name), and a map being computed finishes for whoever waits for it.

use std::sync::Arc;

use super::{Engine, ServiceResult};
use crate::digest::Digest;
use crate::service::error::ServiceError;
use crate::store::WorldRecord;
use crate::world::World;

/// Map keys remembered per world for eviction; older ones are forgotten
/// (the cache will have let most of them go by then).
const MAX_KEYS_PER_WORLD: usize = 4096;

/// World records kept in memory, most recently used first out last.
pub(super) const WORLDS_IN_MEMORY: usize = 64;

impl Engine {
    pub fn world_limits(&self) -> &crate::world::WorldLimits {
        &self.world_limits
    }

    /// Stores `world` (checked against the limits) under `name`: the
    /// current version if the content is the same, else the next.
    pub async fn put_world(&self, name: &str, world: World) -> ServiceResult<Arc<WorldRecord>> {
        world.check(&self.world_limits).map_err(crate::Error::from)?;
        let record = Arc::new(self.store.put_world(name, &world).await?);
        self.remember_world(&record);
        Ok(record)
    }

    /// Version `version` of world `name`, or its current one: from memory,
    /// else the store. The current version is read from the store when
    /// other replicas share it, so that their changes are seen at once.
    pub async fn world(&self, name: &str, version: Option<u64>) -> ServiceResult<Arc<WorldRecord>> {
        let version = match version {
            Some(v) => Some(v),
            None if self.shared => None,
            None => self.current_worlds.get(name).map(|v| *v),
        };
        if let Some(v) = version
            && let Some(found) = self.lock_worlds().get(&(name.to_string(), v)).cloned()
        {
            return Ok(found);
        }
        let record = self.store.world(name, version).await?.ok_or_else(|| {
            let name = match version {
                Some(v) => format!("{name}@{v}"),
                None => name.to_string(),
            };
            ServiceError::NotFound { what: "world", name }
        })?;
        let record = Arc::new(record);
        self.remember_world(&record);
        Ok(record)
    }

    /// The current version of every world, by name.
    pub async fn worlds(&self) -> ServiceResult<Vec<WorldRecord>> {
        Ok(self.store.worlds().await?)
    }

    /// Deletes every version of world `name` and evicts the maps computed
    /// in it from the memory cache: how many versions and maps went.
    pub async fn delete_world(&self, name: &str) -> ServiceResult<(u64, u64)> {
        let versions = self.store.delete_world(name).await?;
        self.current_worlds.remove(name);
        {
            let mut records = self.lock_worlds();
            let gone: Vec<_> =
                records.iter().map(|(k, _)| k.clone()).filter(|k| k.0 == name).collect();
            for key in gone {
                records.pop(&key);
            }
        }
        let keys = self.world_maps.remove(name).map(|(_, keys)| keys).unwrap_or_default();
        let evicted = keys.iter().filter(|k| self.maps.remove(k)).count() as u64;
        tracing::info!(world = %name, versions, evicted, "world deleted");
        Ok((versions, evicted))
    }

    /// Notes that the map of `key` was made in world `name`.
    pub fn note_world_map(&self, name: &str, key: Digest) {
        let mut keys = self.world_maps.entry(name.to_string()).or_default();
        if !keys.contains(&key) {
            if keys.len() >= MAX_KEYS_PER_WORLD {
                keys.remove(0);
            }
            keys.push(key);
        }
    }

    fn remember_world(&self, record: &Arc<WorldRecord>) {
        let current = self.current_worlds.get(&record.name).map(|v| *v);
        if current.is_none_or(|v| v <= record.version) {
            self.current_worlds.insert(record.name.clone(), record.version);
        }
        self.lock_worlds().put((record.name.clone(), record.version), Arc::clone(record));
    }

    fn lock_worlds(&self) -> std::sync::MutexGuard<'_, WorldCache> {
        self.world_records.lock().unwrap_or_else(|e| e.into_inner())
    }
}

pub(super) type WorldCache = lru::LruCache<(String, u64), Arc<WorldRecord>>;
