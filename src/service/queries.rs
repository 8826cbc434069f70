//! `QueryService`: path cost, reach first and behavior selection, answered
//! from cached maps (a missing map is computed once, then cached). In a
//! world the maps are those at each actor's own pose, and an exact path
//! cost comes from a search toward its target alone
//! ([`Engine::path_cost_at`]). Each path-cost batch, reach-first situation
//! and selection is a request of its own, with its own work budget.

use std::sync::Arc;

use tonic::{Request, Response, Status, Streaming};

use super::account::{Account, CallerId};
use super::cache::ServedMap;
use super::convert::{Element, in_message, map_request, map_spec, named, point, pose};
use super::engine::{Engine, ModelRef};
use super::entities::{EntityLookup, Resolved, as_entity};
use super::error::{Places, ServiceError, ServiceResult};
use super::path_batch::PathBatch;
use super::pb;
use super::pb::query_service_server::QueryService;
use super::reach::answer_reach;
use super::server::EngineSlot;
use super::stream::{EventStream, Inbound, StreamLimits, channel, deadline};
use super::worlds::{at_pose, named_world};
use crate::costmap::embed::path_cost;
use crate::costmap::select::{plan_select, select_behavior};
use crate::costmap::{CostMap, CostMapError, MapRequest};
use crate::graph::GroundPose;

pub struct Queries {
    pub engine: EngineSlot,
    pub limits: StreamLimits,
    /// Largest answer message, bytes: a reach-first answer lists cells.
    pub max_message_bytes: usize,
    /// The DIS gateway's entities, for queries that name one.
    pub entities: EntityLookup,
}

/// Most opponents in one reach-first situation, and behaviors in one
/// selection: each is a map to find or compute.
pub const MAX_MAPS_PER_QUERY: usize = 64;

fn at_most(field: &str, count: usize) -> ServiceResult<()> {
    crate::LimitExceeded::check(
        "max_maps_per_query",
        field,
        count as f64,
        MAX_MAPS_PER_QUERY as f64,
    )
    .map_err(ServiceError::from)
}

#[tonic::async_trait]
impl QueryService for Queries {
    type PathCostStream = EventStream<pb::PathCostAnswers>;

    async fn path_cost(
        &self,
        request: Request<Streaming<pb::PathCostBatch>>,
    ) -> Result<Response<Self::PathCostStream>, Status> {
        let deadline = deadline(request.metadata());
        let caller = CallerId::of(&request);
        let mut batches = Inbound::new(request.into_inner(), self.limits, deadline);
        let engine = self.engine.get()?;
        let lookup = self.entities.clone();
        let (tx, answers) = channel();
        tokio::spawn(async move {
            loop {
                let batch = match batches.next().await {
                    Ok(Some(batch)) => batch,
                    Ok(None) => break,
                    Err(status) => {
                        let _ = tx.send(Err(status)).await;
                        break;
                    }
                };
                let account = engine.account(caller.clone());
                let answer = answer_batch(&engine, &account, &lookup, &batch);
                let answer = batches.within_deadline(answer);
                let answer = answer.await.map_err(Status::from);
                let failed = answer.is_err();
                if tx.send(answer).await.is_err() || failed {
                    break;
                }
            }
        });
        Ok(Response::new(answers))
    }

    type ReachFirstStream = EventStream<pb::ReachFirstAnswer>;

    async fn reach_first(
        &self,
        request: Request<Streaming<pb::ReachFirstRequest>>,
    ) -> Result<Response<Self::ReachFirstStream>, Status> {
        let deadline = deadline(request.metadata());
        let caller = CallerId::of(&request);
        let mut situations = Inbound::new(request.into_inner(), self.limits, deadline);
        let engine = self.engine.get()?;
        let max_message_bytes = self.max_message_bytes;
        let lookup = self.entities.clone();
        let (tx, answers) = channel();
        tokio::spawn(async move {
            loop {
                let situation = match situations.next().await {
                    Ok(Some(s)) => s,
                    Ok(None) => break,
                    Err(status) => {
                        let _ = tx.send(Err(status)).await;
                        break;
                    }
                };
                let account = engine.account(caller.clone());
                let answer = reach(&engine, &account, &lookup, &situation, max_message_bytes);
                let answer = situations.within_deadline(answer);
                let answer = answer.await.map_err(Status::from);
                let failed = answer.is_err();
                if tx.send(answer).await.is_err() || failed {
                    break;
                }
            }
        });
        Ok(Response::new(answers))
    }

    async fn select_behavior(
        &self,
        request: Request<pb::SelectBehaviorRequest>,
    ) -> Result<Response<pb::SelectBehaviorResponse>, Status> {
        let engine = self.engine.get()?;
        let account = engine.account(CallerId::of(&request));
        let r = request.into_inner();
        at_most("behaviors", r.behaviors.len())?;
        // From an entity: one reading of it, its class unless one is named.
        let entity = if r.start_entity.is_empty() {
            named(&r.class_name, "class_name")?;
            None
        } else {
            if r.start.is_some() {
                let reason = "give start or start_entity, not both";
                return Err(ServiceError::invalid("start_entity", reason).into());
            }
            Some(self.entities.snapshot(&r.start_entity, "start_entity")?)
        };
        let start = match &entity {
            Some(e) => GroundPose::new(e.ground.x_m, e.ground.y_m, e.ground.heading_rad),
            None => pose(r.start.as_ref(), "start")?,
        };
        let goal = point(r.goal.as_ref(), "goal")?;
        let world = named_world(&engine, r.options.as_ref()).await?;
        let spec = map_spec(r.options.as_ref(), "options")?;
        let max_cells = engine.map_limits().max_cells_per_side;
        let plan =
            plan_select(&spec, &r.behaviors, start, goal, max_cells).map_err(|e| match e {
                CostMapError::InvalidParameter { field, reason } if field == "behaviors" => {
                    ServiceError::invalid(field, reason)
                }
                e => in_message("options", e),
            })?;
        // In a world each behavior's map is the one at the start there.
        let plan: Vec<MapRequest> = plan
            .into_iter()
            .map(|mut request| {
                request.environment = world.as_ref().map(|w| w.world.environment(start));
                request
            })
            .collect();
        let mut maps = Vec::with_capacity(plan.len());
        let mut entities = Vec::new();
        for (i, request) in plan.iter().enumerate() {
            let mut model = ModelRef {
                class: r.class_name.clone(),
                variant: r.variant.clone(),
                behavior: request.behavior.clone(),
            };
            let mut request = request.clone();
            if let Some(e) = &entity {
                let wire = pb::ModelRef {
                    class_name: model.class.clone(),
                    variant: model.variant.clone(),
                    behavior: model.behavior.clone(),
                };
                let found =
                    self.entities.resolve_snapshot(&engine, &account, e, Some(&wire), "").await?;
                as_entity(&mut request, found.motion);
                model = found.model;
                entities.push(found.wire);
            }
            let behavior = format!("behaviors[{i}]");
            let current = if entity.is_some() { "start_entity" } else { "options.current" };
            let places = Places { behavior: &behavior, current, options: "options" };
            let found = engine.map_now(&account, &model, &request).await;
            maps.push(found.map_err(|e| e.placed(&places))?.map);
        }
        let named_maps: Vec<(&str, &CostMap)> = r
            .behaviors
            .iter()
            .map(String::as_str)
            .zip(maps.iter().map(|m| &m.outcome.map))
            .collect();
        let selection = select_behavior(&named_maps, start, goal)
            .map_err(|e| ServiceError::from(crate::Error::from(e)))?;
        let best = selection.best_behavior().map(|c| c.behavior.clone()).unwrap_or_default();
        let costs = selection
            .costs
            .into_iter()
            .map(|c| pb::BehaviorCost {
                behavior: c.behavior,
                seconds: c.seconds.unwrap_or(0.0),
                reachable: c.reachable,
            })
            .collect();
        Ok(Response::new(pb::SelectBehaviorResponse { costs, best, entities }))
    }
}

/// One batch's answers, in order and in the form it came in. On open
/// ground, queries naming the same model share one map, and a query from
/// an entity has one of its own, conditioned on the entity's motion; in a
/// world each query is answered from its own start
/// ([`Engine::path_cost_at`]).
async fn answer_batch(
    engine: &Engine,
    account: &Account,
    lookup: &EntityLookup,
    batch: &pb::PathCostBatch,
) -> ServiceResult<pb::PathCostAnswers> {
    let entities = from_entities(engine, account, lookup, &batch.queries).await?;
    let queries = PathBatch::parse(batch, &entities)?;
    let options = batch.options.as_ref();
    let mut seconds = Vec::with_capacity(queries.queries.len());
    if let Some(world) = named_world(engine, options).await? {
        for (index, q) in queries.queries.iter().enumerate() {
            let model = &queries.models[q.model];
            let mut request = at_pose(world.as_ref(), options, &model.behavior, q.start)?;
            if let Some(motion) = q.motion {
                as_entity(&mut request, motion);
            }
            let found = engine.path_cost_at(account, model, &request, q.target).await;
            seconds.push(found.map_err(|e| queries.placed(index, e))?);
        }
    } else {
        // One map per model on open ground; a query from an entity has a
        // map of its own, conditioned on the entity's motion.
        let mut maps: Vec<Option<Arc<ServedMap>>> = vec![None; queries.models.len()];
        for (index, q) in queries.queries.iter().enumerate() {
            let model = &queries.models[q.model];
            let map = match (q.motion, &maps[q.model]) {
                (None, Some(map)) => Arc::clone(map),
                (motion, _) => {
                    let mut request: MapRequest = map_request(&model.behavior, options, "options")?;
                    if let Some(motion) = motion {
                        as_entity(&mut request, motion);
                    }
                    let found = engine.map_now(account, model, &request).await;
                    let map = found.map_err(|e| queries.placed(index, e))?.map;
                    if motion.is_none() {
                        maps[q.model] = Some(Arc::clone(&map));
                    }
                    map
                }
            };
            seconds.push(
                path_cost(&map.outcome.map, q.start, q.target).map_err(|e| {
                    ServiceError::invalid(queries.start_field(index), e.to_string())
                })?,
            );
        }
    }
    let mut answers = queries.answers(&seconds);
    answers.entities = batch
        .queries
        .iter()
        .zip(entities)
        .filter_map(|(q, found)| found.map(|f| pb::ResolvedEntity { query_id: q.id, ..f.wire }))
        .collect();
    Ok(answers)
}

/// The entity each row starts from, read now, for the rows that name one.
async fn from_entities(
    engine: &Engine,
    account: &Account,
    lookup: &EntityLookup,
    rows: &[pb::PathCostQuery],
) -> ServiceResult<Vec<Option<Resolved>>> {
    let mut found = Vec::with_capacity(rows.len());
    for (index, q) in rows.iter().enumerate() {
        if q.start_entity.is_empty() {
            found.push(None);
            continue;
        }
        let field = Element { list: "queries", index, field: "start_entity" }.to_string();
        if q.start.is_some() {
            return Err(ServiceError::invalid(field, "give start or start_entity, not both"));
        }
        let within = format!("queries[{index}]");
        let id = (q.start_entity.as_str(), field.as_str());
        found.push(Some(lookup.resolve(engine, account, id, q.model.as_ref(), &within).await?));
    }
    Ok(found)
}

/// A reach-first situation: the checks of every query, then its answer.
async fn reach(
    engine: &Engine,
    account: &Account,
    lookup: &EntityLookup,
    r: &pb::ReachFirstRequest,
    max_message_bytes: usize,
) -> ServiceResult<pb::ReachFirstAnswer> {
    at_most("opponents", r.opponents.len())?;
    answer_reach(engine, account, lookup, r, max_message_bytes).await
}
