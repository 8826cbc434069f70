//! Cost maps held in memory by their canonical key, least recently used
//! out first, under a byte budget (`--cache-mb`).

use std::sync::{Arc, Mutex};

use lru::LruCache;
use serde::{Deserialize, Serialize};

use crate::costmap::MapOutcome;
use crate::digest::Digest;

/// A computed map as the service keeps and serves it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ServedMap {
    pub outcome: MapOutcome,
    /// Seconds the computation took.
    pub compute_s: f64,
}

impl ServedMap {
    /// Bytes the map holds in memory, about.
    pub fn bytes(&self) -> usize {
        std::mem::size_of::<Self>() + self.outcome.map.frames.len() * std::mem::size_of::<f64>()
    }
}

pub struct MapCache {
    budget: usize,
    inner: Mutex<Lru>,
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
        }
    }

    pub fn get(&self, key: &Digest) -> Option<Arc<ServedMap>> {
        self.lock().maps.get(key).cloned()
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
        }
    }

    /// Maps held and their bytes.
    pub fn usage(&self) -> (usize, usize) {
        let lru = self.lock();
        (lru.maps.len(), lru.bytes)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Lru> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }
}
