//! A class version's graphs: held in memory, loaded from the store, or
//! built once however many ask (and, over a shared store, by one replica
//! of all). A graph an older clip reader built is rebuilt on first use.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Instant;

use super::{Engine, Job, ModelRef, ServiceResult};
use crate::control::Control;
use crate::graph::incremental::BuildCache;
use crate::mocap::{Clip, Limits, READER_VERSION};
use crate::service::account::Account;
use crate::service::classes::{BuiltClass, StoredClip, build_class, load_class};
use crate::service::error::ServiceError;
use crate::service::pool::Admission;
use crate::service::shared::Turn;
use crate::store::{ClassRecord, GraphCacheRecord, Store};

/// What the store holds of a class version's graphs.
pub(super) enum Stored {
    Built(Arc<BuiltClass>),
    /// Built from clips an older reader read: to be built again.
    Stale,
    Absent,
}

/// Reads every clip of `record` from `store`, with its skeleton, checking
/// `control` between clips: the build's inputs, fetched before the build
/// takes a place on the pool.
pub(super) async fn fetch_clips(
    store: &Store,
    record: &ClassRecord,
    control: &Control,
) -> ServiceResult<Vec<StoredClip>> {
    let mut clips = Vec::with_capacity(record.definition.clips.len());
    for class_clip in &record.definition.clips {
        control.check().map_err(crate::Error::from)?;
        let id = &class_clip.clip_id;
        let missing = || ServiceError::NotFound { what: "clip", name: id.clone() };
        let clip = store.clip(id).await?.ok_or_else(missing)?;
        let bytes = store.clip_bytes(id).await?.ok_or_else(missing)?;
        let skeleton = match &clip.skeleton {
            Some(sid) => Some(store.clip_bytes(sid).await?.ok_or_else(|| {
                ServiceError::NotFound { what: "skeleton clip", name: sid.clone() }
            })?),
            None => None,
        };
        clips.push(StoredClip { record: clip, bytes, skeleton, labels: class_clip.labels.clone() });
    }
    Ok(clips)
}

/// Parses fetched clips, checking `control` between them; each clip's
/// bytes are let go once parsed.
pub(super) fn parse_clips(
    stored: Vec<StoredClip>,
    limits: &Limits,
    control: &Control,
) -> ServiceResult<Vec<(Clip, Vec<String>)>> {
    stored
        .into_iter()
        .map(|clip| {
            control.check().map_err(crate::Error::from)?;
            Ok((clip.parse(limits)?, clip.labels))
        })
        .collect()
}

/// A stored build cache this build can start from: of this clip reader,
/// and readable. One that is not is logged and the build runs in full
/// (and stores a new one): a cache only ever saves work.
fn usable_cache(stored: GraphCacheRecord) -> Option<BuildCache> {
    if stored.reader_version != READER_VERSION {
        tracing::info!(class = %stored.class, "build cache of an older clip reader; building in full");
        return None;
    }
    BuildCache::from_bytes(&stored.cache)
        .inspect_err(|e| {
            tracing::warn!(class = %stored.class, version = stored.version, cause = %e, "unusable build cache; building in full");
        })
        .ok()
}

impl Engine {
    /// The graph a model names: its built class and the graph's index.
    /// Loading or rebuilding it is `account`'s work.
    pub async fn graph(
        &self,
        account: &Account,
        model: &ModelRef,
    ) -> ServiceResult<(Arc<BuiltClass>, usize)> {
        let class = self.built(account, &model.class).await?;
        let index = class.graph(&model.variant)?;
        Ok((class, index))
    }

    /// The built graphs of the class's current version or, when it changed
    /// since, of the last version built while this server ran.
    pub async fn latest_built(
        &self,
        account: &Account,
        name: &str,
    ) -> ServiceResult<Arc<BuiltClass>> {
        match self.built(account, name).await {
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
    pub async fn built(&self, account: &Account, name: &str) -> ServiceResult<Arc<BuiltClass>> {
        let record = self.class(name).await?;
        match self.built_for(account, &record).await? {
            Stored::Built(b) => Ok(b),
            Stored::Stale => self.build(account, name, false).await?.finished().await,
            Stored::Absent => {
                Err(ServiceError::NotBuilt { class: name.to_string(), version: record.version })
            }
        }
    }

    /// The built graphs of `record`'s version, if built: from memory, or
    /// loaded from the store (on the pool, in a place of `account`'s).
    pub(super) async fn built_for(
        &self,
        account: &Account,
        record: &ClassRecord,
    ) -> ServiceResult<Stored> {
        let (name, version) = (&record.definition.name, record.version);
        if let Some(b) = self.built.get(name).filter(|b| b.version == version) {
            return Ok(Stored::Built(Arc::clone(&b)));
        }
        let Some(stored) = self.store.graph(name, version).await? else {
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
        let load = move || load_class(&record, stored);
        let built = Arc::new(self.pool.run(&account.caller, load).await?);
        self.built.insert(name.clone(), Arc::clone(&built));
        Ok(Stored::Built(built))
    }

    /// Builds the class's current version, or finds it built. When other
    /// replicas share the store, the build is claimed there first, and a
    /// build another replica is running is waited for rather than redone.
    /// The clips are read from the store before the build takes its place
    /// on the pool, one of `account`'s caller's; a build spends no request's
    /// budget (it is not a map, and those who wait for it share it).
    ///
    /// The build starts from what the class's last build stored
    /// ([`crate::graph::incremental`]) unless `full`; either way it stores
    /// what the next one starts from.
    pub async fn build(
        &self,
        account: &Account,
        name: &str,
        full: bool,
    ) -> ServiceResult<Job<Arc<BuiltClass>>> {
        let record = self.class(name).await?;
        if let Stored::Built(built) = self.built_for(account, &record).await? {
            return Ok(Job::Ready(built));
        }
        let (store, limits, built, counts, claims, pool) = (
            self.store.clone(),
            self.limits,
            Arc::clone(&self.built),
            Arc::clone(&self.counts),
            self.claims.clone(),
            self.pool.clone(),
        );
        let key = (name.to_string(), record.version);
        let claim = format!("graph/{}/{}", record.version, name);
        let work = move |control: Control, admission: Admission| async move {
            let (class, version) = (record.definition.name.clone(), record.version);
            // Another replica's build counts once it is of this reader.
            let (in_store, class) = (&store, &class);
            let current = move || async move {
                let stored = in_store.graph(class, version).await?;
                Ok(stored.filter(|g| g.reader_version >= READER_VERSION))
            };
            let class = match claims.find_or_claim(claim, &control, current).await? {
                Turn::Found(stored) => {
                    pool.run_admitted(admission, move || load_class(&record, stored)).await?
                }
                Turn::Mine(_claim) => {
                    let inputs = fetch_clips(&store, &record, &control).await?;
                    let previous = if full { None } else { store.graph_cache(class).await? };
                    let started = Instant::now();
                    let control = control.clone();
                    let (class, graph, cache) = pool
                        .run_admitted(admission, move || {
                            counts.builds_run.fetch_add(1, Ordering::Relaxed);
                            let clips = parse_clips(inputs, &limits, &control)?;
                            let previous = previous.and_then(usable_cache);
                            build_class(&record, &clips, previous.as_ref(), &control)
                        })
                        .await?;
                    store.put_graph(graph).await?;
                    store.put_graph_cache(cache).await?;
                    metrics::histogram!(crate::service::observe::BUILD_SECONDS)
                        .record(started.elapsed());
                    class
                }
            };
            let class = Arc::new(class);
            built.insert(class.name.clone(), Arc::clone(&class));
            Ok(class)
        };
        let job = self.builds.start(key, &self.pool, &account.caller, None, work)?;
        Ok(Job::Running(job))
    }
}
