//! `CostMapService`: one behavior's map, streamed with its progress.

use std::sync::Arc;

use tonic::{Request, Response, Status};

use super::account::CallerId;
use super::convert::{map_request, model, required};
use super::describe;
use super::engine::FoundMap;
use super::error::{ServiceError, ServiceResult};
use super::pb::cost_map_service_server::CostMapService;
use super::pb::{self, cost_map_event::Event};
use super::server::EngineSlot;
use super::stream::{EventStream, channel, deadline, follow};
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
        let map = map_request(&model.behavior, request.options.as_ref(), "options")?;
        let engine = self.engine.get()?;
        let account = engine.account(caller);
        let (class, index) = engine.graph(&account, &model).await?;
        // Started before the stream opens, so a full pool is refused at once.
        let job = engine.map_on(&account, Arc::clone(&class), index, &map).await?;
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
