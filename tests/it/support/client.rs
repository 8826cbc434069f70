//! A client of a real server whose calls return their status instead of
//! panicking, for tools that count failures (the soak) or expect them
//! (the crash test), with one place where every call gets its metadata.

use motioncost::service::pb::{
    self, clip_service_client::ClipServiceClient, cost_map_service_client::CostMapServiceClient,
    graph_service_client::GraphServiceClient, query_service_client::QueryServiceClient,
};
use tonic::service::Interceptor;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;
use tonic::{Request, Status};
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::{HealthCheckRequest, health_client::HealthClient};

pub type Conn = InterceptedService<Channel, Metadata>;

/// The metadata every call carries. None by default: without `--tokens`
/// the server listens on loopback only and asks for none. A token is one
/// `authorization: Bearer …` header, added here.
#[derive(Clone, Default)]
pub struct Metadata {
    pub token: Option<String>,
}

impl Interceptor for Metadata {
    fn call(&mut self, mut request: Request<()>) -> Result<Request<()>, Status> {
        if let Some(token) = &self.token {
            let value = format!("Bearer {token}")
                .parse()
                .map_err(|_| Status::invalid_argument("the token is not printable ASCII"))?;
            request.metadata_mut().insert("authorization", value);
        }
        Ok(request)
    }
}

/// The generated clients of every service, over one channel.
#[derive(Clone)]
pub struct Client {
    pub clips: ClipServiceClient<Conn>,
    pub graphs: GraphServiceClient<Conn>,
    pub maps: CostMapServiceClient<Conn>,
    pub queries: QueryServiceClient<Conn>,
    pub health: HealthClient<Conn>,
}

impl Client {
    pub fn new(channel: Channel, metadata: Metadata) -> Self {
        let conn = InterceptedService::new(channel, metadata);
        Self {
            clips: ClipServiceClient::new(conn.clone()),
            graphs: GraphServiceClient::new(conn.clone()),
            maps: CostMapServiceClient::new(conn.clone()),
            queries: QueryServiceClient::new(conn.clone()),
            health: HealthClient::new(conn),
        }
    }

    /// Whether the server's overall health entry says SERVING.
    pub async fn serving(&mut self) -> bool {
        let check = self.health.check(HealthCheckRequest { service: String::new() }).await;
        check.is_ok_and(|r| r.into_inner().status() == ServingStatus::Serving)
    }

    /// Uploads `bytes` under `header` (see [`super::server::upload_messages`]).
    pub async fn upload(
        &mut self,
        header: pb::UploadHeader,
        bytes: &[u8],
    ) -> Result<pb::UploadResponse, Status> {
        let messages = super::server::upload_messages(header, bytes);
        Ok(self.clips.upload(tokio_stream::iter(messages)).await?.into_inner())
    }

    pub async fn put_class(&mut self, class: pb::AgentClass) -> Result<pb::AgentClass, Status> {
        let request = pb::PutClassRequest { class: Some(class) };
        Ok(self.graphs.put_class(request).await?.into_inner())
    }

    /// Builds a class: the graph its stream ends with.
    pub async fn build(&mut self, name: &str) -> Result<pb::Graph, Status> {
        let request = pb::BuildGraphRequest { class_name: name.into(), full: false };
        let mut events = self.graphs.build_graph(request).await?.into_inner();
        while let Some(event) = events.message().await? {
            if let Some(pb::build_graph_event::Event::Graph(graph)) = event.event {
                return Ok(graph);
            }
        }
        Err(Status::unknown("the build stream ended without a graph"))
    }

    pub async fn graph(&mut self, name: &str) -> Result<pb::Graph, Status> {
        let request = pb::GetGraphRequest { class_name: name.into(), ..Default::default() };
        Ok(self.graphs.get_graph(request).await?.into_inner())
    }

    /// Computes a map: the map its stream ends with.
    pub async fn map(&mut self, request: pb::ComputeCostMapRequest) -> Result<pb::CostMap, Status> {
        let mut events = self.maps.compute_cost_map(request).await?.into_inner();
        while let Some(event) = events.message().await? {
            if let Some(pb::cost_map_event::Event::Map(map)) = event.event {
                return Ok(map);
            }
        }
        Err(Status::unknown("the map stream ended without a map"))
    }
}
