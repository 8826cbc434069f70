//! Cost maps by the canonical key of everything that determines them: from
//! the memory cache, then the store, else computed once on the pool
//! however many ask at the same time (and, over a shared store, by one
//! replica of all), then stored and cached.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Instant;

use super::{Engine, Job, ModelRef, ServiceResult};
use crate::costmap::{MapRequest, ValidMapRequest, compute_map_over};
use crate::digest::Digest;
use crate::service::cache::ServedMap;
use crate::service::classes::{BuiltClass, LoadedGraph};
use crate::service::error::ServiceError;
use crate::service::flight::Ticket;
use crate::service::pool::Pool;
use crate::service::shared::Turn;
use crate::store::Store;

/// A map and where it came from.
#[derive(Clone)]
pub struct FoundMap {
    pub map: Arc<ServedMap>,
    pub key: Digest,
    pub cached: bool,
}

impl Engine {
    /// The map of `request` on the model's graph: from the cache, the
    /// store, or computed once however many ask at the same time.
    pub async fn map(
        &self,
        model: &ModelRef,
        request: &MapRequest,
    ) -> ServiceResult<Job<FoundMap>> {
        let (class, index) = self.graph(model).await?;
        self.map_on(class, index, request).await
    }

    /// The map, waiting for it if it is being computed.
    pub async fn map_now(&self, model: &ModelRef, request: &MapRequest) -> ServiceResult<FoundMap> {
        self.map(model, request).await?.finished().await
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
        if let Some(map) = read_map(&self.store, &self.pool, key).await? {
            self.maps.insert(key, Arc::clone(&map));
            return Ok(Job::Ready(FoundMap { map, key, cached: true }));
        }
        // A conditioned map is clamped to the map from any state: that one
        // comes from the cache like any other, computed once for every
        // motion.
        let floor = match valid.unconditioned() {
            Some(free) => {
                let found = Box::pin(self.map_on(Arc::clone(&class), index, &free)).await?;
                Some(found.finished().await?.map)
            }
            None => None,
        };
        Ok(Job::Running(self.compute(class, index, valid, floor)?))
    }

    fn compute(
        &self,
        class: Arc<BuiltClass>,
        index: usize,
        valid: ValidMapRequest,
        floor: Option<Arc<ServedMap>>,
    ) -> ServiceResult<Ticket<FoundMap>> {
        let (store, cache, counts, claims, pool) = (
            self.store.clone(),
            Arc::clone(&self.maps),
            Arc::clone(&self.counts),
            self.claims.clone(),
            self.pool.clone(),
        );
        let key = valid.key();
        self.computing.start(key, &self.pool, move |control, admission| async move {
            let (in_store, on_pool) = (&store, &pool);
            let stored = move || read_map(in_store, on_pool, key);
            match claims.find_or_claim(format!("map/{}", key.hex()), &control, stored).await? {
                Turn::Found(map) => {
                    cache.insert(key, Arc::clone(&map));
                    Ok(FoundMap { map, key, cached: true })
                }
                Turn::Mine(_claim) => {
                    let (map, bytes) = pool
                        .run_admitted(admission, move || {
                            counts.maps_computed.fetch_add(1, Ordering::Relaxed);
                            let started = Instant::now();
                            let graph = &class.graphs[index].graph;
                            let floor = floor.as_ref().map(|f| &f.outcome);
                            let outcome = compute_map_over(graph, &valid, floor, &control)
                                .map_err(crate::Error::from)?;
                            let compute_s = started.elapsed().as_secs_f64();
                            let map = Arc::new(ServedMap { outcome, compute_s });
                            metrics::histogram!(crate::service::observe::MAP_SECONDS)
                                .record(map.compute_s);
                            let bytes = map.encode().map_err(|e| {
                                ServiceError::Internal(format!("encoding a map: {e}"))
                            })?;
                            Ok((map, bytes))
                        })
                        .await?;
                    store.put_map(&key, bytes).await?;
                    cache.insert(key, Arc::clone(&map));
                    Ok(FoundMap { map, key, cached: false })
                }
            }
        })
    }
}

/// The stored map of `key`, decoded on the pool (a map may be hundreds of
/// megabytes). A map is derived data: one that another map version
/// computed, or that no longer decodes, is computed again (and replaces
/// it).
async fn read_map(
    store: &Store,
    pool: &Pool,
    key: Digest,
) -> ServiceResult<Option<Arc<ServedMap>>> {
    let Some(bytes) = store.map(&key).await? else { return Ok(None) };
    pool.run(move || match ServedMap::decode(&bytes) {
        Ok(map) => Ok(Some(Arc::new(map))),
        Err(e) => {
            tracing::warn!(key = %key.hex(), error = %e, "stored map not served; recomputing");
            Ok(None)
        }
    })
    .await
}
