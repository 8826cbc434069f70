//! `WorldService`: worlds stored once under a name, read back, listed and
//! deleted. A ROS map's image is decoded on the work pool (a 1000 × 1000
//! raster is a million pixels), never on the async runtime's threads.

use tonic::{Request, Response, Status};

use super::account::CallerId;
use super::convert::{named, required, stored_name, world, world_ref};
use super::describe;
use super::pb;
use super::pb::world_service_server::WorldService;
use super::server::EngineSlot;

pub struct Worlds {
    pub engine: EngineSlot,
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
