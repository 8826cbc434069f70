//! `GraphService`: agent classes, their builds and their graphs.

use tonic::{Request, Response, Status};

use super::capability;
use super::convert::{class_definition, named, required};
use super::describe;
use super::engine::Job;
use super::error::ServiceError;
use super::pb::graph_service_server::GraphService;
use super::pb::{self, build_graph_event::Event};
use super::server::EngineSlot;
use super::stream::{EventStream, channel, deadline, follow};

pub struct Graphs {
    pub engine: EngineSlot,
}

#[tonic::async_trait]
impl GraphService for Graphs {
    async fn put_class(
        &self,
        request: Request<pb::PutClassRequest>,
    ) -> Result<Response<pb::AgentClass>, Status> {
        let request = request.into_inner();
        let definition = class_definition(required(&request.class, "class")?)?;
        let record = self.engine.get()?.put_class(definition).await?;
        let name = &record.definition.name;
        tracing::info!(class = %name, version = record.version, "class stored");
        Ok(Response::new(describe::class(&record, self.engine.get()?.built_version(name))))
    }

    async fn get_class(
        &self,
        request: Request<pb::GetClassRequest>,
    ) -> Result<Response<pb::AgentClass>, Status> {
        let name = request.into_inner().name;
        let record = self.engine.get()?.class(named(&name, "name")?).await?;
        Ok(Response::new(describe::class(&record, self.engine.get()?.built_version(&name))))
    }

    async fn list_classes(
        &self,
        _request: Request<pb::ListClassesRequest>,
    ) -> Result<Response<pb::ListClassesResponse>, Status> {
        let engine = self.engine.get()?;
        let classes = engine
            .classes()
            .await?
            .iter()
            .map(|r| describe::class(r, engine.built_version(&r.definition.name)))
            .collect();
        Ok(Response::new(pb::ListClassesResponse { classes }))
    }

    type BuildGraphStream = EventStream<pb::BuildGraphEvent>;

    async fn build_graph(
        &self,
        request: Request<pb::BuildGraphRequest>,
    ) -> Result<Response<Self::BuildGraphStream>, Status> {
        let deadline = deadline(request.metadata());
        let name = request.into_inner().class_name;
        named(&name, "class_name")?;
        let job = self.engine.get()?.build(&name).await?;
        let class_version = self.engine.get()?.class(&name).await?.version;
        let (tx, events) = channel();
        tokio::spawn(async move {
            let built = match job {
                Job::Ready(built) => Ok(built),
                Job::Running(ticket) => {
                    let progress = |p| pb::BuildGraphEvent { event: Some(Event::Progress(p)) };
                    follow(ticket, &tx, progress, deadline).await
                }
            };
            let message = built.map(|b| pb::BuildGraphEvent {
                event: Some(Event::Graph(b.describe(class_version))),
            });
            if let Err(e) = &message {
                tracing::info!(class = %name, error = %e, "build ended");
            }
            let _ = tx.send(message.map_err(Status::from)).await;
        });
        Ok(Response::new(events))
    }

    async fn get_graph(
        &self,
        request: Request<pb::GetGraphRequest>,
    ) -> Result<Response<pb::Graph>, Status> {
        let request = request.into_inner();
        let name = request.class_name;
        if request.capability_png && !request.capability {
            return Err(ServiceError::invalid(
                "capability_png",
                "asks for the sheet of a report not asked for: set capability too",
            )
            .into());
        }
        let engine = self.engine.get()?;
        let built = engine.latest_built(named(&name, "class_name")?).await?;
        let mut answer = built.describe(engine.class(&name).await?.version);
        if request.capability {
            for (index, summary) in answer.graphs.iter_mut().enumerate() {
                let report = capability::report(&engine, &built, index, request.capability_png);
                summary.capability = Some(report.await?);
            }
        }
        Ok(Response::new(answer))
    }
}
