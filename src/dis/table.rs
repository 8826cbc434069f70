//! The entities the gateway sees: a bounded table of the last update of
//! each mapped entity, read at query time through dead reckoning, with
//! the counts of what every PDU became and a broadcast of changes for
//! watchers.
//!
//! [`Entities`] is a cheap-clone handle. The table sits behind a std
//! `Mutex`: every holder does O(1) work (one insert, one lookup) or
//! O(entities) copying for a listing, never across an `.await`, so an
//! async lock would only add cost. An entity is dropped `timeout` after
//! its last PDU (the standard's 12 s heartbeat timeout by default) or at
//! once when a PDU marks it deactivated; a new entity when the table is
//! full is refused and counted, so a flood of invented ids cannot grow
//! memory.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use tokio::sync::broadcast;

use super::EntityId;
use super::geodesy::LocalFrame;
use super::pdu::{PduResult, Update};
use super::reckon::{Algorithm, GroundState, Kinematics};
use super::rules::{Actor, EntityType, Rules};

/// How the table behaves.
#[derive(Debug, Clone)]
pub struct TableConfig {
    /// The site's frame: ENU around `--dis-origin`.
    pub frame: LocalFrame,
    pub rules: Rules,
    /// Silence after which an entity is dropped.
    pub timeout: Duration,
    /// Most entities held at once.
    pub max_entities: usize,
}

/// The standard's heartbeat timeout (IEEE 1278.1: 5 s heartbeat × 2.4).
pub const DEFAULT_TIMEOUT: Duration = Duration::from_secs(12);
/// Most entities by default: far more than one site's people.
pub const DEFAULT_MAX_ENTITIES: usize = 10_000;
/// Changes a slow watcher may fall behind by before it is resent the
/// whole table.
const CHANGES_BUFFERED: usize = 4096;

/// An entity as it is now.
#[derive(Debug, Clone, PartialEq)]
pub struct EntitySnapshot {
    pub id: EntityId,
    pub actor: Arc<Actor>,
    pub entity_type: EntityType,
    /// Dead-reckoned to the moment of the snapshot.
    pub ground: GroundState,
    /// Seconds since its last PDU.
    pub age_s: f64,
    pub algorithm: Algorithm,
    pub version: u8,
}

/// Why an entity left the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Removal {
    Deactivated,
    Expired,
}

/// What watchers are told.
#[derive(Debug, Clone, PartialEq)]
pub enum Change {
    Updated(Box<EntitySnapshot>),
    Removed(EntityId, Removal),
}

/// An entity id the gateway does not hold.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Missing {
    #[error(
        "DIS entity {0} is not known (never heard, or its type matched no --dis-map rule, \
         or it was deactivated)"
    )]
    Unknown(EntityId),
    #[error("DIS entity {id} expired: no PDU for {silent_s:.1} s (the timeout is {timeout_s} s)")]
    Expired { id: EntityId, silent_s: f64, timeout_s: f64 },
    #[error("there is no DIS gateway: serve with --dis-listen to ask about entity {0}")]
    NoGateway(EntityId),
}

struct Tracked {
    actor: Arc<Actor>,
    entity_type: EntityType,
    kinematics: Kinematics,
    heard: Instant,
    /// The heading at the update, for a body facing straight up or down.
    heading: f64,
    version: u8,
}

struct Inner {
    config: TableConfig,
    table: Mutex<HashMap<EntityId, Tracked>>,
    counts: [AtomicU64; PduResult::ALL.len()],
    changes: broadcast::Sender<Change>,
}

/// The gateway's entities: a cheap-clone handle.
#[derive(Clone)]
pub struct Entities {
    inner: Arc<Inner>,
}

impl std::fmt::Debug for Entities {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Entities").field("entities", &self.len()).finish_non_exhaustive()
    }
}

impl Entities {
    #[must_use]
    pub fn new(config: TableConfig) -> Self {
        let capacity = config.max_entities.min(1024);
        Self {
            inner: Arc::new(Inner {
                config,
                table: Mutex::new(HashMap::with_capacity(capacity)),
                counts: std::array::from_fn(|_| AtomicU64::new(0)),
                changes: broadcast::channel(CHANGES_BUFFERED).0,
            }),
        }
    }

    #[must_use]
    pub fn config(&self) -> &TableConfig {
        &self.inner.config
    }

    fn lock(&self) -> MutexGuard<'_, HashMap<EntityId, Tracked>> {
        // A panic while holding it leaves a table of whole entries: go on.
        self.inner.table.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Counts one PDU's outcome.
    pub fn count(&self, result: PduResult) {
        self.inner.counts[result.index()].fetch_add(1, Ordering::Relaxed);
    }

    /// How many PDUs came to each outcome since the start.
    #[must_use]
    pub fn counts(&self) -> Vec<(PduResult, u64)> {
        PduResult::ALL
            .iter()
            .map(|r| (*r, self.inner.counts[r.index()].load(Ordering::Relaxed)))
            .collect()
    }

    /// Entities held now (expired ones until the next sweep included).
    #[must_use]
    pub fn len(&self) -> usize {
        self.lock().len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Applies one checked PDU received at `now`; returns (and counts)
    /// what became of it.
    pub fn apply(&self, update: Update, now: Instant) -> PduResult {
        let result = self.apply_uncounted(update, now);
        self.count(result);
        result
    }

    fn apply_uncounted(&self, update: Update, now: Instant) -> PduResult {
        let config = &self.inner.config;
        let watched = self.inner.changes.receiver_count() > 0;
        if update.deactivated {
            if self.lock().remove(&update.id).is_some() && watched {
                let _ = self.inner.changes.send(Change::Removed(update.id, Removal::Deactivated));
            }
            return PduResult::Deactivated;
        }
        let mut table = self.lock();
        let actor = match table.get(&update.id) {
            // The same type as before: keep the rule's answer.
            Some(t) if t.entity_type == update.entity_type => Arc::clone(&t.actor),
            _ => match config.rules.classify(update.entity_type) {
                Some(actor) => Arc::new(actor.clone()),
                None => {
                    table.remove(&update.id);
                    return PduResult::Unmapped;
                }
            },
        };
        if !table.contains_key(&update.id) && table.len() >= config.max_entities {
            return PduResult::TableFull;
        }
        let heading = update.kinematics.ground(&config.frame, 0.0, 0.0).heading_rad;
        let tracked = Tracked {
            actor,
            entity_type: update.entity_type,
            kinematics: update.kinematics,
            heard: now,
            heading,
            version: update.version,
        };
        let snapshot = watched.then(|| snapshot(&config.frame, update.id, &tracked, now));
        table.insert(update.id, tracked);
        drop(table);
        if let Some(s) = snapshot {
            let _ = self.inner.changes.send(Change::Updated(Box::new(s)));
        }
        PduResult::Accepted
    }

    /// Drops the entities silent for the timeout; returns how many.
    pub fn sweep(&self, now: Instant) -> usize {
        let timeout = self.inner.config.timeout;
        let mut expired = Vec::new();
        self.lock().retain(|id, t| {
            let keep = now.saturating_duration_since(t.heard) <= timeout;
            if !keep {
                expired.push(*id);
            }
            keep
        });
        if self.inner.changes.receiver_count() > 0 {
            for id in &expired {
                let _ = self.inner.changes.send(Change::Removed(*id, Removal::Expired));
            }
        }
        expired.len()
    }

    /// Entity `id` dead-reckoned to `now`.
    ///
    /// # Errors
    /// Unknown, or silent for longer than the timeout.
    pub fn get(&self, id: EntityId, now: Instant) -> Result<EntitySnapshot, Missing> {
        let table = self.lock();
        let Some(t) = table.get(&id) else { return Err(Missing::Unknown(id)) };
        let silent = now.saturating_duration_since(t.heard);
        if silent > self.inner.config.timeout {
            return Err(Missing::Expired {
                id,
                silent_s: silent.as_secs_f64(),
                timeout_s: self.inner.config.timeout.as_secs_f64(),
            });
        }
        Ok(snapshot(&self.inner.config.frame, id, t, now))
    }

    /// Every live entity dead-reckoned to `now`, by id.
    ///
    /// # Complexity
    /// O(n log n) for n entities, under the lock for the O(n) copy.
    #[must_use]
    pub fn list(&self, now: Instant) -> Vec<EntitySnapshot> {
        let timeout = self.inner.config.timeout;
        let frame = &self.inner.config.frame;
        let mut all: Vec<EntitySnapshot> = self
            .lock()
            .iter()
            .filter(|(_, t)| now.saturating_duration_since(t.heard) <= timeout)
            .map(|(id, t)| snapshot(frame, *id, t, now))
            .collect();
        all.sort_by_key(|s| s.id);
        all
    }

    /// The changes from now on. A receiver that falls more than a few
    /// thousand changes behind gets `Lagged` and should list again.
    #[must_use]
    pub fn watch(&self) -> broadcast::Receiver<Change> {
        self.inner.changes.subscribe()
    }
}

fn snapshot(frame: &LocalFrame, id: EntityId, t: &Tracked, now: Instant) -> EntitySnapshot {
    let age = now.saturating_duration_since(t.heard).as_secs_f64();
    EntitySnapshot {
        id,
        actor: Arc::clone(&t.actor),
        entity_type: t.entity_type,
        ground: t.kinematics.ground(frame, age, t.heading),
        age_s: age,
        algorithm: t.kinematics.algorithm,
        version: t.version,
    }
}

#[cfg(test)]
mod tests {
    use glam::DVec3;

    use super::*;
    use crate::dis::geodesy::{Geodetic, euler_facing};

    fn origin() -> Geodetic {
        Geodetic::try_new(36.6, -121.9, 0.0).unwrap()
    }

    fn table(max_entities: usize) -> Entities {
        Entities::new(TableConfig {
            frame: LocalFrame::new(origin()),
            rules: Rules(vec!["3:1:*=soldier".parse().unwrap()]),
            timeout: Duration::from_secs(12),
            max_entities,
        })
    }

    fn update(entity: u16, kind: u8, east_mps: f64) -> Update {
        let frame = LocalFrame::new(origin());
        Update {
            id: EntityId { site: 1, application: 2, entity },
            entity_type: EntityType { kind, domain: 1, country: 225, ..EntityType::default() },
            kinematics: Kinematics {
                algorithm: Algorithm::Fpw,
                position: origin().to_ecef(),
                velocity: frame.ecef_vector(DVec3::new(east_mps, 0.0, 0.0)),
                acceleration: DVec3::ZERO,
                euler: euler_facing(origin(), 0.0),
                angular_velocity: DVec3::ZERO,
            },
            deactivated: false,
            version: 7,
        }
    }

    #[test]
    fn entities_are_reckoned_at_the_moment_asked() {
        let t = table(10);
        let start = Instant::now();
        assert_eq!(t.apply(update(1, 3, 2.0), start), PduResult::Accepted);
        let id = EntityId { site: 1, application: 2, entity: 1 };
        let later = t.get(id, start + Duration::from_secs(3)).unwrap();
        assert!((later.ground.x_m - 6.0).abs() < 1e-6, "{later:?}");
        assert_eq!(later.actor.class, "soldier");
        assert!((later.age_s - 3.0).abs() < 1e-9);
    }

    #[test]
    fn silence_and_deactivation_remove_entities() {
        let t = table(10);
        let start = Instant::now();
        let id = |entity| EntityId { site: 1, application: 2, entity };
        t.apply(update(1, 3, 0.0), start);
        t.apply(update(2, 3, 0.0), start);
        let late = start + Duration::from_secs(13);
        assert!(matches!(t.get(id(1), late), Err(Missing::Expired { .. })));
        assert_eq!(t.list(late), Vec::new());
        let mut gone = update(2, 3, 0.0);
        gone.deactivated = true;
        let mut changes = t.watch();
        assert_eq!(t.apply(gone, start), PduResult::Deactivated);
        assert_eq!(changes.try_recv().unwrap(), Change::Removed(id(2), Removal::Deactivated));
        assert_eq!(t.get(id(2), start), Err(Missing::Unknown(id(2))));
        assert_eq!(t.sweep(late), 1);
        assert_eq!(changes.try_recv().unwrap(), Change::Removed(id(1), Removal::Expired));
        assert!(t.is_empty());
    }

    #[test]
    fn unmapped_types_and_a_full_table_are_counted_not_kept() {
        let t = table(2);
        let now = Instant::now();
        assert_eq!(t.apply(update(1, 1, 0.0), now), PduResult::Unmapped, "a platform");
        assert_eq!(t.apply(update(2, 3, 0.0), now), PduResult::Accepted);
        assert_eq!(t.apply(update(3, 3, 0.0), now), PduResult::Accepted);
        assert_eq!(t.apply(update(4, 3, 0.0), now), PduResult::TableFull);
        assert_eq!(t.apply(update(2, 3, 1.0), now), PduResult::Accepted, "updates still land");
        assert_eq!(t.len(), 2);
        let counts: HashMap<_, _> = t.counts().into_iter().collect();
        assert_eq!(counts[&PduResult::Accepted], 3);
        assert_eq!(counts[&PduResult::Unmapped], 1);
        assert_eq!(counts[&PduResult::TableFull], 1);
    }
}
