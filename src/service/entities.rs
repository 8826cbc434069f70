//! DIS entities at the edge: `EntityService` (what the gateway sees), and
//! the one place a query's entity id becomes an actor: its class from its
//! `--dis-map` rule (unless the query names one), its dead-reckoned pose,
//! and the motion its maps are conditioned on.
//!
//! A simulator cannot choose what its entities do, so an entity's motion
//! is taken as it comes: its speed to 0.1 m/s and turn rate to 0.05 rad/s
//! (well inside the default tolerances, and a steady entity's map is then
//! computed once, not once per PDU), and a speed that no start frame of
//! the asked behavior shows falls back to the nearest frames' speed
//! ([`MotionState::or_nearest`]); the answer's `ResolvedEntity` says so.

use std::num::NonZeroUsize;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use lru::LruCache;
use tonic::{Request, Response, Status};

use super::account::Account;
use super::engine::{Engine, ModelRef};
use super::error::{ServiceError, ServiceResult};
use super::pb;
use super::pb::entity_service_server::EntityService;
use super::stream::{EventStream, channel};
use crate::costmap::motion::{DEFAULT_SPEED_TOLERANCE_MPS, DEFAULT_TURN_TOLERANCE_RAD_S};
use crate::costmap::start_motions;
use crate::costmap::{MapRequest, MotionState};
use crate::digest::Digest;
use crate::dis::reckon::Algorithm;
use crate::dis::table::{Change, Removal};
use crate::dis::{Entities, EntityId, EntitySnapshot, Missing};
use crate::graph::{FrameMotion, GroundPose};

/// Behaviors whose start frames' motions are kept (per graph version).
const FRAMES_CACHED: usize = 256;

/// Each (graph, behavior)'s start-frame motions; made on first use.
type FrameCache = Option<LruCache<(Digest, usize), Arc<[FrameMotion]>>>;

/// The gateway's table, if the server has one, and what resolving its
/// entities needs: a cheap-clone handle.
#[derive(Clone, Default)]
pub struct EntityLookup {
    entities: Option<Entities>,
    /// Each (graph, behavior)'s start-frame motions, for the fallback.
    frames: Arc<Mutex<FrameCache>>,
}

impl std::fmt::Debug for EntityLookup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EntityLookup").field("entities", &self.entities).finish_non_exhaustive()
    }
}

/// An entity id read as an actor for one behavior's map.
pub struct Resolved {
    pub model: ModelRef,
    pub pose: GroundPose,
    pub motion: MotionState,
    pub wire: pb::ResolvedEntity,
}

/// `request` as an entity's map: conditioned on its `motion`, and fresh,
/// since DIS says nothing of how tired an entity is (whatever the
/// options' `current` says of the agents the query spells).
pub fn as_entity(request: &mut MapRequest, motion: MotionState) {
    request.motion = Some(motion);
    request.params.reserve_fraction = 1.0;
}

impl EntityLookup {
    #[must_use]
    pub fn new(entities: Option<Entities>) -> Self {
        Self { entities, frames: Arc::default() }
    }

    /// The table, if there is a gateway.
    #[must_use]
    pub fn entities(&self) -> Option<&Entities> {
        self.entities.as_ref()
    }

    /// Entity `id` (as the request spelled it, in `field`) now.
    ///
    /// # Errors
    /// INVALID_ARGUMENT for an id that does not parse; NOT_FOUND naming it
    /// when unknown, expired, or without a gateway.
    pub fn snapshot(&self, id: &str, field: &str) -> ServiceResult<EntitySnapshot> {
        let id: EntityId = id
            .parse()
            .map_err(|e: crate::dis::BadEntityId| ServiceError::invalid(field, e.to_string()))?;
        let Some(entities) = &self.entities else {
            return Err(Missing::NoGateway(id).into());
        };
        Ok(entities.get(id, Instant::now())?)
    }

    /// Entity `id` as the actor of `wire`'s behavior (its class and
    /// variant when `wire` names none), its motion fallen back to the
    /// behavior's nearest frames if need be.
    ///
    /// # Errors
    /// As [`Self::snapshot`]; a missing behavior; the class's graph not
    /// found or not built.
    pub async fn resolve(
        &self,
        engine: &Engine,
        account: &Account,
        (id, id_field): (&str, &str),
        wire: Option<&pb::ModelRef>,
        field: &str,
    ) -> ServiceResult<Resolved> {
        let snapshot = self.snapshot(id, id_field)?;
        self.resolve_snapshot(engine, account, &snapshot, wire, field).await
    }

    /// [`Self::resolve`] for an entity already read (one reading for
    /// several behaviors' maps); `field` holds the model (`field.model`).
    ///
    /// # Errors
    /// As [`Self::resolve`].
    pub async fn resolve_snapshot(
        &self,
        engine: &Engine,
        account: &Account,
        snapshot: &EntitySnapshot,
        wire: Option<&pb::ModelRef>,
        field: &str,
    ) -> ServiceResult<Resolved> {
        let wire = wire.cloned().unwrap_or_default();
        if wire.behavior.is_empty() {
            return Err(ServiceError::invalid(
                format!("{field}.model.behavior"),
                "name the behavior to ask the entity about",
            ));
        }
        let model = if wire.class_name.is_empty() {
            ModelRef {
                class: snapshot.actor.class.clone(),
                variant: snapshot.actor.variant.clone(),
                behavior: wire.behavior.clone(),
            }
        } else {
            super::convert::model(&wire, format_args!("{field}.model"))?
        };
        let observed = observed_motion(snapshot);
        let conditioning = MotionState {
            speed_mps: (observed.speed_mps * 10.0).round() / 10.0,
            turn_rate_rad_s: observed.turn_rate_rad_s.map(|r| (r * 20.0).round() / 20.0),
            ..observed
        };
        let shown = self.start_frames(engine, account, &model).await?;
        let fallback = shown.as_deref().and_then(|frames| conditioning.or_nearest(frames));
        let motion = fallback.unwrap_or(conditioning);
        let g = snapshot.ground;
        let pose = GroundPose::new(g.x_m, g.y_m, g.heading_rad);
        let wire = pb::ResolvedEntity {
            id: snapshot.id.to_string(),
            behavior: model.behavior.clone(),
            class_name: model.class.clone(),
            variant: model.variant.clone(),
            pose: Some(pb::Pose { x_m: g.x_m, y_m: g.y_m, heading_rad: g.heading_rad }),
            observed: Some(wire_motion(&observed)),
            used: Some(wire_motion(&motion)),
            speed_fell_back: fallback.is_some(),
            query_id: 0,
        };
        Ok(Resolved { model, pose, motion, wire })
    }

    /// The motions of the model's behavior's start frames, computed once
    /// per graph version on the pool; `None` for a behavior the graph does
    /// not have (the map request then says so).
    async fn start_frames(
        &self,
        engine: &Engine,
        account: &Account,
        model: &ModelRef,
    ) -> ServiceResult<Option<Arc<[FrameMotion]>>> {
        let (class, index) = engine.graph(account, model).await?;
        let Some(loaded) = class.graphs.get(index) else { return Ok(None) };
        let Some(behavior) = loaded.graph.behavior_index(&model.behavior) else {
            return Ok(None);
        };
        let key = (loaded.digest, behavior);
        let cached = {
            let mut cache = self.frames.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            let cache = cache.get_or_insert_with(|| {
                LruCache::new(NonZeroUsize::new(FRAMES_CACHED).unwrap_or(NonZeroUsize::MIN))
            });
            cache.get(&key).cloned()
        };
        if let Some(frames) = cached {
            return Ok(Some(frames));
        }
        let frames: Arc<[FrameMotion]> = engine
            .pool()
            .run(&account.caller, move || {
                let graph = &class.graphs[index].graph;
                Ok(start_motions(graph, behavior).into())
            })
            .await?;
        let mut cache = self.frames.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some(cache) = cache.as_mut() {
            cache.put(key, Arc::clone(&frames));
        }
        Ok(Some(frames))
    }
}

fn observed_motion(s: &EntitySnapshot) -> MotionState {
    MotionState {
        speed_mps: s.ground.speed_mps,
        speed_tolerance_mps: DEFAULT_SPEED_TOLERANCE_MPS,
        turn_rate_rad_s: Some(s.ground.turn_rate_rad_s),
        turn_tolerance_rad_s: DEFAULT_TURN_TOLERANCE_RAD_S,
    }
}

fn wire_motion(m: &MotionState) -> pb::MotionState {
    pb::MotionState {
        speed_mps: m.speed_mps,
        speed_tolerance_mps: Some(m.speed_tolerance_mps),
        turn_rate_rad_s: m.turn_rate_rad_s,
        turn_tolerance_rad_s: Some(m.turn_tolerance_rad_s),
        reserve_fraction: None,
    }
}

/// An entity as the proto has it.
#[must_use]
pub fn entity(s: &EntitySnapshot) -> pb::Entity {
    let g = s.ground;
    pb::Entity {
        id: s.id.to_string(),
        class_name: s.actor.class.clone(),
        variant: s.actor.variant.clone(),
        entity_type: s.entity_type.to_string(),
        pose: Some(pb::Pose { x_m: g.x_m, y_m: g.y_m, heading_rad: g.heading_rad }),
        z_m: g.z_m,
        current: Some(pb::MotionState {
            speed_mps: g.speed_mps,
            turn_rate_rad_s: Some(g.turn_rate_rad_s),
            ..Default::default()
        }),
        age_s: s.age_s,
        protocol_version: u32::from(s.version),
        dead_reckoning: algorithm_name(s.algorithm).into(),
    }
}

fn algorithm_name(a: Algorithm) -> &'static str {
    match a {
        Algorithm::Static => "static",
        Algorithm::Fpw => "FPW",
        Algorithm::Rpw => "RPW",
        Algorithm::Rvw => "RVW",
        Algorithm::Fvw => "FVW",
        Algorithm::Fpb => "FPB",
        Algorithm::Rpb => "RPB",
        Algorithm::Rvb => "RVB",
        Algorithm::Fvb => "FVB",
    }
}

/// `EntityService`: answers without the store, so it serves at once.
pub struct EntityServer {
    pub lookup: EntityLookup,
}

impl EntityServer {
    fn entities(&self) -> Result<&Entities, Status> {
        self.lookup.entities().ok_or_else(|| {
            Status::failed_precondition("there is no DIS gateway: serve with --dis-listen")
        })
    }
}

fn list(entities: &Entities) -> Vec<pb::Entity> {
    entities.list(Instant::now()).iter().map(entity).collect()
}

fn event(event: pb::entity_event::Event) -> pb::EntityEvent {
    pb::EntityEvent { event: Some(event) }
}

#[tonic::async_trait]
impl EntityService for EntityServer {
    async fn list_entities(
        &self,
        _: Request<pb::ListEntitiesRequest>,
    ) -> Result<Response<pb::ListEntitiesResponse>, Status> {
        let entities = self.entities()?;
        let pdus = entities.counts().into_iter().map(|(r, n)| (r.label().to_string(), n)).collect();
        Ok(Response::new(pb::ListEntitiesResponse { entities: list(entities), pdus }))
    }

    type WatchEntitiesStream = EventStream<pb::EntityEvent>;

    async fn watch_entities(
        &self,
        _: Request<pb::WatchEntitiesRequest>,
    ) -> Result<Response<Self::WatchEntitiesStream>, Status> {
        use pb::entity_event::Event;
        use tokio::sync::broadcast::error::RecvError;
        let entities = self.entities()?.clone();
        let (tx, events) = channel();
        // Subscribed before the listing, so that no change falls between.
        let mut changes = entities.watch();
        tokio::spawn(async move {
            loop {
                for e in list(&entities) {
                    if tx.send(Ok(event(Event::Updated(e)))).await.is_err() {
                        return;
                    }
                }
                if tx.send(Ok(event(Event::Synced(true)))).await.is_err() {
                    return;
                }
                loop {
                    let change = match changes.recv().await {
                        Ok(change) => change,
                        // Too far behind: the whole table again.
                        Err(RecvError::Lagged(_)) => break,
                        Err(RecvError::Closed) => return,
                    };
                    let message = match change {
                        Change::Updated(s) => Event::Updated(entity(&s)),
                        Change::Removed(id, why) => Event::Removed(pb::EntityRemoved {
                            id: id.to_string(),
                            reason: match why {
                                Removal::Deactivated => "deactivated",
                                Removal::Expired => "expired",
                            }
                            .into(),
                        }),
                    };
                    if tx.send(Ok(event(message))).await.is_err() {
                        return;
                    }
                }
            }
        });
        Ok(Response::new(events))
    }
}
