//! `CostMapService`: one behavior's map, streamed with its progress.

use std::sync::Arc;

use tonic::{Request, Response, Status};

use super::account::CallerId;
use super::convert::{map_request, model, pose, required};
use super::describe;
use super::engine::Engine;
use super::engine::FoundMap;
use super::error::{Places, ServiceError, ServiceResult};
use super::pb::cost_map_service_server::CostMapService;
use super::pb::{self, cost_map_event::Event};
use super::server::EngineSlot;
use super::stream::{EventStream, channel, deadline, follow};
use super::worlds::{at_pose, named_world};
use crate::costmap::MapRequest;
use crate::costmap::render::{Panel, outlines, render_panels};

pub struct CostMaps {
    pub engine: EngineSlot,
}

#[tonic::async_trait]
impl CostMapService for CostMaps {
    type ComputeCostMapStream = EventStream<pb::CostMapEvent>;

    async fn compute_cost_map(
        &self,
        request: Request<pb::ComputeCostMapRequest>,
    ) -> Result<Response<Self::ComputeCostMapStream>, Status> {
        let deadline = deadline(request.metadata());
        let caller = CallerId::of(&request);
        let request = request.into_inner();
        let model = model(required(&request.model, "model")?, "model")?;
        let engine = self.engine.get()?;
        let (map, world) = in_world(&engine, &model.behavior, &request).await?;
        let account = engine.account(caller);
        let (class, index) = engine.graph(&account, &model).await?;
        // Started before the stream opens, so a full pool is refused at once.
        let places =
            Places { behavior: "model.behavior", current: "options.current", options: "options" };
        let job = engine
            .map_on(&account, Arc::clone(&class), index, &map)
            .await
            .map_err(|e| e.placed(&places))?;
        let (tx, events) = channel();
        tokio::spawn(async move {
            let progress = |p| pb::CostMapEvent { event: Some(Event::Progress(p)) };
            let following = |ticket| {
                let tx = tx.clone();
                async move { follow(ticket, &tx, progress, deadline).await }
            };
            let found = engine.map_finished(&account, &class, index, &map, job, following).await;
            // Rendering and packing are O(cells): work for the pool, like
            // any other that could hold a thread.
            let message = match found {
                Ok(found) => {
                    if let Some(world) = &world {
                        engine.note_world_map(world, found.key);
                    }
                    engine
                        .pool()
                        .run(&account.caller, move || {
                            let png = if request.png { png(&found, &map)? } else { Vec::new() };
                            let map = describe::cost_map(&found.map, found.key, found.cached, png);
                            Ok(pb::CostMapEvent { event: Some(Event::Map(map)) })
                        })
                        .await
                }
                Err(e) => Err(e),
            };
            let _ = tx.send(message.map_err(Status::from)).await;
        });
        Ok(Response::new(events))
    }
}

/// The map a request asks for, and the world it is in if it names one:
/// then the map is the one of the world's obstacles, zones and raster at
/// the request's start pose, exactly as if they had been sent inline (its
/// key is the digest of that content, so the world's id is in it).
async fn in_world(
    engine: &Engine,
    behavior: &str,
    request: &pb::ComputeCostMapRequest,
) -> ServiceResult<(MapRequest, Option<String>)> {
    let options = request.options.as_ref();
    let Some(record) = named_world(engine, options).await? else {
        if request.start.is_some() {
            let reason = "a start pose is for a map in a world (options.world); an inline \
                          environment carries its own";
            return Err(ServiceError::invalid("start", reason));
        }
        return Ok((map_request(behavior, options, "options")?, None));
    };
    let start = pose(request.start.as_ref(), "start")?;
    let map = at_pose(&record, options, behavior, start)?;
    Ok((map, Some(record.name.clone())))
}

/// The CLI's picture of the map: one panel titled by behavior and
/// algorithm, obstacles outlined.
fn png(found: &FoundMap, request: &MapRequest) -> ServiceResult<Vec<u8>> {
    let outlines = outlines(request.environment.as_ref(), &request.grid);
    let title = format!("{} {}", request.behavior, request.algorithm.name());
    let mut bytes = Vec::new();
    let panel = Panel { title: &title, map: &found.map.outcome.map, obstacles: &outlines };
    render_panels(&[panel], &mut bytes).map_err(|e| ServiceError::from(crate::Error::from(e)))?;
    Ok(bytes)
}
