//! The server: the four motioncost services, standard health (per
//! service, NOT_SERVING until the store is open) and reflection, behind
//! the observing layer (a tracing span, metrics and a request id per
//! call), on a listener the caller bound.

use std::future::Future;
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use tokio::net::TcpListener;
use tonic::Status;
use tonic::transport::server::TcpIncoming;
use tonic_health::ServingStatus;
use tonic_health::server::HealthReporter;

use super::clips::Clips;
use super::costmaps::CostMaps;
use super::engine::Engine;
use super::graphs::Graphs;
use super::observe::{Methods, ObserveLayer};
use super::pb;
use super::queries::Queries;
use super::stream::StreamLimits;

/// Where handlers find the engine once the store is open.
#[derive(Clone, Default)]
pub struct EngineSlot(Arc<OnceLock<Arc<Engine>>>);

impl EngineSlot {
    pub fn get(&self) -> Result<Arc<Engine>, Status> {
        self.0.get().cloned().ok_or_else(|| Status::unavailable("the store is not open yet"))
    }
}

/// The services health reports on, by their full proto names.
pub const SERVICES: [&str; 4] = [
    "motioncost.v1.ClipService",
    "motioncost.v1.GraphService",
    "motioncost.v1.CostMapService",
    "motioncost.v1.QueryService",
];

/// What a server accepts and how it is reached; [`Default`] is what
/// `motioncost serve` uses without flags.
#[derive(Debug, Clone)]
pub struct Options {
    /// Largest gRPC message either way, bytes.
    pub max_message_bytes: usize,
    /// Largest clip upload, bytes.
    pub max_upload_bytes: u64,
    /// Longest an upload may take, first message to last.
    pub upload_timeout: Duration,
    /// Query streams: the longest silence and the most batches a second.
    pub stream: StreamLimits,
    /// Calls open at once on one HTTP/2 connection.
    pub max_streams_per_connection: u32,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            max_message_bytes: 64 << 20,
            max_upload_bytes: 256 << 20,
            upload_timeout: Duration::from_secs(600),
            stream: StreamLimits { idle: Duration::from_secs(60), messages_per_s: 2000.0 },
            max_streams_per_connection: 128,
        }
    }
}

/// A running server: mark it ready once its engine is open.
pub struct Running {
    slot: EngineSlot,
    health: HealthReporter,
}

impl Running {
    /// Hands the engine to the handlers and reports every service SERVING.
    pub async fn ready(&self, engine: Arc<Engine>) {
        let _ = self.slot.0.set(engine);
        for service in SERVICES.into_iter().chain([""]) {
            self.health.set_service_status(service, ServingStatus::Serving).await;
        }
    }

    /// Where the engine will be, for those who watch it (metrics).
    pub fn engines(&self) -> EngineSlot {
        self.slot.clone()
    }
}

/// Starts serving on `listener` until `shutdown` completes; every service
/// answers UNAVAILABLE (and health NOT_SERVING) until [`Running::ready`].
///
/// # Errors
/// The reflection descriptor does not load (a build problem).
pub async fn start(
    listener: TcpListener,
    options: &Options,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<
    (Running, tokio::task::JoinHandle<Result<(), tonic::transport::Error>>),
    Box<dyn std::error::Error + Send + Sync>,
> {
    let (health, health_service) = tonic_health::server::health_reporter();
    for service in SERVICES.into_iter().chain([""]) {
        health.set_service_status(service, ServingStatus::NotServing).await;
    }
    let reflection_v1 = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()?;
    let reflection_v1alpha = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1alpha()?;
    let slot = EngineSlot::default();
    let clips = Clips {
        engine: slot.clone(),
        max_upload_bytes: options.max_upload_bytes,
        stream: StreamLimits { messages_per_s: f64::INFINITY, ..options.stream },
        upload_timeout: options.upload_timeout,
    };
    let router = tonic::transport::Server::builder()
        // First, so it sees every call as the caller does, refusals included.
        .layer(ObserveLayer::new(Methods::served()?))
        .max_concurrent_streams(options.max_streams_per_connection)
        .add_service(health_service)
        .add_service(reflection_v1)
        .add_service(reflection_v1alpha)
        .add_service(
            pb::clip_service_server::ClipServiceServer::new(clips)
                .max_decoding_message_size(options.max_message_bytes)
                .max_encoding_message_size(options.max_message_bytes),
        )
        .add_service(
            pb::graph_service_server::GraphServiceServer::new(Graphs { engine: slot.clone() })
                .max_decoding_message_size(options.max_message_bytes)
                .max_encoding_message_size(options.max_message_bytes),
        )
        .add_service(
            pb::cost_map_service_server::CostMapServiceServer::new(CostMaps {
                engine: slot.clone(),
            })
            .max_decoding_message_size(options.max_message_bytes)
            .max_encoding_message_size(options.max_message_bytes),
        )
        .add_service(
            pb::query_service_server::QueryServiceServer::new(Queries {
                engine: slot.clone(),
                limits: options.stream,
            })
            .max_decoding_message_size(options.max_message_bytes)
            .max_encoding_message_size(options.max_message_bytes),
        );
    // Answers are small frames on long-lived streams: without TCP_NODELAY,
    // Nagle holds a reply's last segment for the peer's delayed ACK (~40 ms).
    let incoming = TcpIncoming::from(listener).with_nodelay(Some(true));
    let handle = tokio::spawn(router.serve_with_incoming_shutdown(incoming, shutdown));
    Ok((Running { slot, health }, handle))
}
