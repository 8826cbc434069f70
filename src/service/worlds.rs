//! `WorldService`: worlds stored once under a name, read back, listed and
//! deleted. A ROS map's image is decoded on the work pool (a 1000 × 1000
//! raster is a million pixels), never on the async runtime's threads.

use std::sync::Arc;

use tonic::{Request, Response, Status};

use super::account::CallerId;
use super::convert::{in_message, map_spec, named, required, stored_name, world, world_ref};
use super::describe;
use super::engine::Engine;
use super::error::{ServiceError, ServiceResult};
use super::pb;
use super::pb::world_service_server::WorldService;
use super::server::EngineSlot;
use crate::costmap::MapRequest;
use crate::graph::GroundPose;
use crate::store::WorldRecord;

pub struct Worlds {
    pub engine: EngineSlot,
}

/// The world map options name, if they name one (never with an inline
/// environment as well).
pub(super) async fn named_world(
    engine: &Engine,
    options: Option<&pb::MapOptions>,
) -> ServiceResult<Option<Arc<WorldRecord>>> {
    let Some(wire) = options.and_then(|o| o.world.as_ref()) else { return Ok(None) };
    if options.is_some_and(|o| o.environment.is_some()) {
        let reason = "name a world or send an environment, not both";
        return Err(ServiceError::invalid("options.world", reason));
    }
    let (name, version) = world_ref(wire, "options.world")?;
    Ok(Some(engine.world(&name, version).await?))
}

/// The map options would make at `start` in `world`: its obstacles, zones
/// and raster, exactly as if they had been sent inline.
pub(super) fn at_pose(
    world: &WorldRecord,
    options: Option<&pb::MapOptions>,
    behavior: &str,
    start: GroundPose,
) -> ServiceResult<MapRequest> {
    let mut spec = map_spec(options, "options")?;
    spec.environment = Some(world.world.environment(start));
    spec.request(behavior).map_err(|e| in_message("options", e))
}

#[tonic::async_trait]
impl WorldService for Worlds {
    #[tracing::instrument(skip_all, fields(world = %request.get_ref().name))]
    async fn put_world(
        &self,
        request: Request<pb::PutWorldRequest>,
    ) -> Result<Response<pb::World>, Status> {
        let caller = CallerId::of(&request);
        let request = request.into_inner();
        let name = stored_name(&request.name, "name")?.to_string();
        let engine = self.engine.get()?;
        let limits = *engine.world_limits();
        let parsed = engine.pool().run(&caller, move || world(&request, &limits)).await?;
        let record = engine.put_world(&name, parsed).await?;
        tracing::info!(world = %name, version = record.version, id = %record.id, "world stored");
        Ok(Response::new(describe::world(&record, false)))
    }

    async fn get_world(
        &self,
        request: Request<pb::GetWorldRequest>,
    ) -> Result<Response<pb::World>, Status> {
        let request = request.into_inner();
        let (name, version) = world_ref(required(&request.world, "world")?, "world")?;
        let record = self.engine.get()?.world(&name, version).await?;
        Ok(Response::new(describe::world(&record, request.content)))
    }

    async fn list_worlds(
        &self,
        _request: Request<pb::ListWorldsRequest>,
    ) -> Result<Response<pb::ListWorldsResponse>, Status> {
        let records = self.engine.get()?.worlds().await?;
        let worlds = records.iter().map(|r| describe::world(r, false)).collect();
        Ok(Response::new(pb::ListWorldsResponse { worlds }))
    }

    async fn delete_world(
        &self,
        request: Request<pb::DeleteWorldRequest>,
    ) -> Result<Response<pb::DeleteWorldResponse>, Status> {
        let name = request.into_inner().name;
        named(&name, "name")?;
        let (versions, maps_evicted) = self.engine.get()?.delete_world(&name).await?;
        Ok(Response::new(pb::DeleteWorldResponse { versions, maps_evicted }))
    }
}
