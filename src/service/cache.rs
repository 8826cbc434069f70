//! Cost maps held in memory by their canonical key, least recently used
//! out first, under a byte budget (`--cache-mb`).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use lru::LruCache;
use serde::{Deserialize, Serialize};

use crate::costmap::{MAP_VERSION, MapOutcome};
use crate::digest::Digest;

/// A computed map as the service keeps and serves it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ServedMap {
    pub outcome: MapOutcome,
    /// Seconds the computation took.
    pub compute_s: f64,
}

/// The first bytes of a stored map, before its [`MAP_VERSION`] (maps of
/// version 1 were stored without either).
const STORED_MAP: &[u8; 4] = b"mcm\0";

/// Why a stored map is not served.
#[derive(Debug, thiserror::Error)]
pub enum StoredMapError {
    #[error("computed by map version {0}, not {MAP_VERSION}")]
    OtherVersion(u32),
    #[error("does not decode: {0}")]
    Corrupt(String),
}

impl ServedMap {
    /// The bytes a store keeps: a tag, [`MAP_VERSION`], then the map.
    pub fn encode(&self) -> Result<Vec<u8>, postcard::Error> {
        let mut bytes = STORED_MAP.to_vec();
        bytes.extend(MAP_VERSION.to_le_bytes());
        postcard::to_extend(self, bytes)
    }

    /// A stored map, if this code computed it: a map of another
    /// [`MAP_VERSION`] (or of version 1, untagged) is another code's
    /// numbers, to be computed again.
    pub fn decode(bytes: &[u8]) -> Result<Self, StoredMapError> {
        let Some(rest) = bytes.strip_prefix(STORED_MAP.as_slice()) else {
            return Err(StoredMapError::OtherVersion(1));
        };
        let (version, body) = rest
            .split_first_chunk::<4>()
            .ok_or_else(|| StoredMapError::Corrupt("cut short before its version".into()))?;
        match u32::from_le_bytes(*version) {
            MAP_VERSION => {
                postcard::from_bytes(body).map_err(|e| StoredMapError::Corrupt(e.to_string()))
            }
            other => Err(StoredMapError::OtherVersion(other)),
        }
    }

    /// Bytes the map holds in memory, about.
    pub fn bytes(&self) -> usize {
        std::mem::size_of::<Self>() + self.outcome.map.frames.len() * std::mem::size_of::<f64>()
    }
}

pub struct MapCache {
    budget: usize,
    inner: Mutex<Lru>,
    hits: AtomicU64,
    misses: AtomicU64,
    evictions: AtomicU64,
}

/// What the cache holds now and what it has done since it was made.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CacheStats {
    pub maps: usize,
    pub bytes: usize,
    pub hits: u64,
    pub misses: u64,
    /// Maps pushed out to make room.
    pub evictions: u64,
}

struct Lru {
    maps: LruCache<Digest, Arc<ServedMap>>,
    bytes: usize,
}

impl MapCache {
    pub fn new(budget_bytes: usize) -> Self {
        Self {
            budget: budget_bytes,
            inner: Mutex::new(Lru { maps: LruCache::unbounded(), bytes: 0 }),
            hits: AtomicU64::new(0),
            misses: AtomicU64::new(0),
            evictions: AtomicU64::new(0),
        }
    }

    pub fn get(&self, key: &Digest) -> Option<Arc<ServedMap>> {
        let found = self.lock().maps.get(key).cloned();
        let counter = if found.is_some() { &self.hits } else { &self.misses };
        counter.fetch_add(1, Ordering::Relaxed);
        found
    }

    /// Keeps `map`, evicting the least recently used maps until the budget
    /// holds; a map larger than the whole budget is not kept.
    pub fn insert(&self, key: Digest, map: Arc<ServedMap>) {
        let size = map.bytes();
        if size > self.budget {
            return;
        }
        let mut lru = self.lock();
        if let Some(old) = lru.maps.put(key, map) {
            lru.bytes -= old.bytes();
        }
        lru.bytes += size;
        while lru.bytes > self.budget {
            let Some((_, evicted)) = lru.maps.pop_lru() else { break };
            lru.bytes -= evicted.bytes();
            self.evictions.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Drops the map of `key`, if held: whether it was.
    pub fn remove(&self, key: &Digest) -> bool {
        let mut lru = self.lock();
        match lru.maps.pop(key) {
            Some(old) => {
                lru.bytes -= old.bytes();
                true
            }
            None => false,
        }
    }

    /// Maps held and their bytes.
    pub fn usage(&self) -> (usize, usize) {
        let lru = self.lock();
        (lru.maps.len(), lru.bytes)
    }

    pub fn stats(&self) -> CacheStats {
        let (maps, bytes) = self.usage();
        CacheStats {
            maps,
            bytes,
            hits: self.hits.load(Ordering::Relaxed),
            misses: self.misses.load(Ordering::Relaxed),
            evictions: self.evictions.load(Ordering::Relaxed),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Lru> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::costmap::{CostMap, GridSpec, MapStats};

    fn map(cells: usize) -> Arc<ServedMap> {
        let outcome = MapOutcome {
            map: CostMap::unreachable(GridSpec::square(10.0, cells), 30.0),
            stats: MapStats::Grassfire { nominal_speed_mps: 1.0 },
            depth_frames: 0,
            top_speed_mps: 1.0,
            nominal_speed_mps: 1.0,
            start_states: 1,
            reproducible: true,
        };
        Arc::new(ServedMap { outcome, compute_s: 0.0 })
    }

    #[test]
    fn least_recently_used_maps_go_first_under_the_byte_budget() {
        let size = map(10).bytes();
        let cache = MapCache::new(3 * size);
        let key = |i: u8| Digest([i; 32]);
        for i in 0..3 {
            cache.insert(key(i), map(10));
        }
        assert!(cache.get(&key(0)).is_some(), "touch 0: 1 is now the oldest");
        cache.insert(key(3), map(10));
        assert!(cache.get(&key(1)).is_none());
        assert!([0, 2, 3].iter().all(|&i| cache.get(&key(i)).is_some()));
        assert_eq!(cache.usage(), (3, 3 * size));
        cache.insert(key(9), map(100));
        assert!(cache.get(&key(9)).is_none(), "a map bigger than the budget is not kept");
        assert_eq!(cache.usage(), (3, 3 * size), "and evicts nothing");
        cache.insert(key(3), map(10));
        assert_eq!(cache.usage(), (3, 3 * size), "replacing a key counts its bytes once");
        let stats = cache.stats();
        assert_eq!((stats.hits, stats.misses, stats.evictions), (4, 2, 1));
    }

    #[test]
    fn a_stored_map_of_another_version_is_not_served() {
        let served = map(4);
        let bytes = served.encode().unwrap();
        assert_eq!(ServedMap::decode(&bytes).unwrap(), *served);
        // Version 1 stored the bare map; a later version tags its own.
        let bare = postcard::to_allocvec(served.as_ref()).unwrap();
        assert_eq!(bare, bytes[8..]);
        assert!(matches!(ServedMap::decode(&bare), Err(StoredMapError::OtherVersion(1))));
        let mut next = bytes.clone();
        next[4..8].copy_from_slice(&(MAP_VERSION + 1).to_le_bytes());
        let e = ServedMap::decode(&next).unwrap_err();
        assert!(matches!(e, StoredMapError::OtherVersion(v) if v == MAP_VERSION + 1), "{e}");
        assert!(matches!(ServedMap::decode(&bytes[..6]), Err(StoredMapError::Corrupt(_))));
        assert!(matches!(ServedMap::decode(&bytes[..20]), Err(StoredMapError::Corrupt(_))));
    }
}
