//! Cost maps by the canonical key of everything that determines them: from
//! the memory cache, then the store, else computed once on the pool
//! however many ask at the same time (and, over a shared store, by one
//! replica of all), then stored and cached.
//!
//! A computed map is charged to the request that started it (its
//! caller's place in the pool, its budget); a map found ready costs
//! nothing, and neither does one joined while another request computes
//! it. A map stopped for its budget is kept nowhere, and a request that
//! was waiting for it with budget to spare asks again
//! ([`ask_again`]).

use std::future::Future;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Instant;

use super::{Engine, Job, ModelRef, ServiceResult};
use crate::control::Control;
use crate::costmap::embed::path_cost;
use crate::costmap::{Algorithm, MapRequest, ValidMapRequest, compute_map_over, pose_cost};
use crate::digest::Digest;
use crate::service::account::{Account, CallerId};
use crate::service::cache::ServedMap;
use crate::service::classes::{BuiltClass, LoadedGraph};
use crate::service::error::ServiceError;
use crate::service::flight::{Ticket, ask_again};
use crate::service::pool::{Admission, Pool};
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
    /// The map of `request` on the model's graph, for `account`'s request,
    /// waiting for it if it is being computed.
    pub async fn map_now(
        &self,
        account: &Account,
        model: &ModelRef,
        request: &MapRequest,
    ) -> ServiceResult<FoundMap> {
        let (class, index) = self.graph(account, model).await?;
        let job = self.map_on(account, Arc::clone(&class), index, request).await?;
        let wait = |ticket: Ticket<FoundMap>| async move { ticket.result().await };
        self.map_finished(account, &class, index, request, job, wait).await
    }

    /// The map of `request` on graph `index` of `class` (a version this
    /// server holds, the current one or not): from the cache, the store, or
    /// computed once however many ask at the same time, charged to
    /// `account` if this request starts it.
    pub async fn map_on(
        &self,
        account: &Account,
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
        if let Some(map) = read_map(&self.store, &self.pool, &account.caller, key).await? {
            self.maps.insert(key, Arc::clone(&map));
            return Ok(Job::Ready(FoundMap { map, key, cached: true }));
        }
        // A conditioned map is clamped to the map from any state: that one
        // comes from the cache like any other, computed once for every
        // motion (and charged to this request if it starts it).
        let floor = match valid.unconditioned() {
            Some(free) => {
                let job = Box::pin(self.map_on(account, Arc::clone(&class), index, &free)).await?;
                let wait = |ticket: Ticket<FoundMap>| async move { ticket.result().await };
                let found = self.map_finished(account, &class, index, &free, job, wait);
                Some(Box::pin(found).await?.map)
            }
            None => None,
        };
        Ok(Job::Running(self.compute(account, class, index, valid, floor)?))
    }

    /// The end of `job` (a [`map_on`](Self::map_on) of the same map), as
    /// `wait` follows a computation in the air (plainly, or streaming its
    /// progress). When the computation stopped for another request's
    /// budget, this request asks again under its own; when for its own,
    /// it is refused naming its budget.
    pub async fn map_finished<F>(
        &self,
        account: &Account,
        class: &Arc<BuiltClass>,
        index: usize,
        request: &MapRequest,
        mut job: Job<FoundMap>,
        mut wait: impl FnMut(Ticket<FoundMap>) -> F,
    ) -> ServiceResult<FoundMap>
    where
        F: Future<Output = ServiceResult<FoundMap>>,
    {
        loop {
            let result = match job {
                Job::Ready(found) => return Ok(found),
                Job::Running(ticket) => wait(ticket).await,
            };
            if !ask_again(&result, &account.budget) {
                return result.map_err(|e| self.refusal(account, e));
            }
            tracing::debug!(caller = %account.caller, "another's budget stopped the map; again");
            job = self.map_on(account, Arc::clone(class), index, request).await?;
        }
    }

    /// Seconds from `request`'s start (its environment's, a query's own
    /// pose in a world) to world point `target`, on the map `request`
    /// would make there: `None` off the grid or where no walk reaches. An
    /// exact map's value comes from the goal-directed search on the pool,
    /// charged to `account` (nothing to cache: no other query shares a
    /// start and a target); any other algorithm's from its map at that
    /// pose, cached like any map, so a still agent's map serves every
    /// target it is asked for.
    pub async fn path_cost_at(
        &self,
        account: &Account,
        model: &ModelRef,
        request: &MapRequest,
        target: (f64, f64),
    ) -> ServiceResult<Option<f64>> {
        let start = request.environment.as_ref().map(|e| e.start).unwrap_or_default();
        if !matches!(request.algorithm, Algorithm::Exact(_)) {
            let found = self.map_now(account, model, request).await?;
            return path_cost(&found.map.outcome.map, start, target)
                .map_err(|e| ServiceError::invalid("start", e.to_string()));
        }
        let (class, index) = self.graph(account, model).await?;
        let LoadedGraph { graph, digest, .. } = &class.graphs[index];
        let valid =
            request.validate(graph, *digest, &self.map_limits).map_err(crate::Error::from)?;
        let control = Control::new().with_budget(account.budget.clone());
        let seconds = self
            .pool
            .run(&account.caller, move || {
                let graph = &class.graphs[index].graph;
                let (seconds, _) =
                    pose_cost(graph, &valid, target, &control).map_err(crate::Error::from)?;
                Ok(seconds)
            })
            .await;
        seconds.map_err(|e| self.refusal(account, e))
    }

    fn compute(
        &self,
        account: &Account,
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
        let caller = account.caller.clone();
        let work = move |control: Control, admission: Admission| async move {
            let (in_store, on_pool, by) = (&store, &pool, &caller);
            let stored = move || read_map(in_store, on_pool, by, key);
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
        };
        self.computing.start(key, &self.pool, &account.caller, Some(account.budget.clone()), work)
    }
}

/// The stored map of `key`, decoded on the pool in a place of `caller`'s
/// (a map may be hundreds of megabytes). A map is derived data: one that
/// another map version computed, or that no longer decodes, is computed
/// again (and replaces it).
async fn read_map(
    store: &Store,
    pool: &Pool,
    caller: &CallerId,
    key: Digest,
) -> ServiceResult<Option<Arc<ServedMap>>> {
    let Some(bytes) = store.map(&key).await? else { return Ok(None) };
    pool.run(caller, move || match ServedMap::decode(&bytes) {
        Ok(map) => Ok(Some(Arc::new(map))),
        Err(e) => {
            tracing::warn!(key = %key.hex(), error = %e, "stored map not served; recomputing");
            Ok(None)
        }
    })
    .await
}
