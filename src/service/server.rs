//! The server: the five motioncost services, standard health (per
//! service, NOT_SERVING until the store is open) and reflection, behind
//! the observing layer (a tracing span, metrics and a request id per
//! call) and the token check of [`auth`](super::auth), on a listener the
//! caller bound.

use std::sync::{Arc, OnceLock};
use std::time::Duration;

use tokio::net::TcpListener;
use tokio::sync::watch;
use tokio::task::JoinHandle;
use tonic::Status;
use tonic::transport::ServerTlsConfig;
use tonic::transport::server::TcpIncoming;
use tonic_health::ServingStatus;
use tonic_health::pb::health_server::HealthServer;
use tonic_health::server::{HealthReporter, HealthService};

use super::auth::{AuthLayer, Tokens};
use super::clips::Clips;
use super::costmaps::CostMaps;
use super::engine::Engine;
use super::entities::{EntityLookup, EntityServer};
use super::graphs::Graphs;
use super::observe::{Methods, ObserveLayer};
use super::pb;
use super::queries::Queries;
use super::stream::StreamLimits;
use super::worlds::Worlds;

/// Where handlers find the engine once the store is open.
#[derive(Clone, Default)]
pub struct EngineSlot(Arc<OnceLock<Arc<Engine>>>);

impl EngineSlot {
    pub fn get(&self) -> Result<Arc<Engine>, Status> {
        self.0.get().cloned().ok_or_else(|| Status::unavailable("the store is not open yet"))
    }
}

/// The services health reports on, by their full proto names.
pub const SERVICES: [&str; 6] = [
    "motioncost.v1.ClipService",
    "motioncost.v1.GraphService",
    "motioncost.v1.CostMapService",
    "motioncost.v1.QueryService",
    "motioncost.v1.WorldService",
    "motioncost.v1.EntityService",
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
    /// TLS (and, with a client CA, mutual TLS) on the gRPC port.
    pub tls: Option<ServerTlsConfig>,
    /// Who may call what; `None` lets every caller do everything.
    pub auth: Option<Tokens>,
    /// The DIS gateway's entities, for `EntityService` and queries by
    /// entity id; `None` without a gateway.
    pub entities: Option<crate::dis::Entities>,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            max_message_bytes: 64 << 20,
            max_upload_bytes: 256 << 20,
            upload_timeout: Duration::from_secs(600),
            stream: StreamLimits { idle: Duration::from_secs(60), messages_per_s: 2000.0 },
            max_streams_per_connection: 128,
            tls: None,
            auth: None,
            entities: None,
        }
    }
}

/// A running server: mark it ready once its engine is open, and shut it
/// down in order.
pub struct Running {
    slot: EngineSlot,
    health: HealthReporter,
    health_service: HealthServer<HealthService>,
    stop: watch::Sender<bool>,
    /// The gRPC server first, then the plaintext health server if any.
    servers: Vec<JoinHandle<Result<(), tonic::transport::Error>>>,
}

/// The server could not start or stopped on an error of its own.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("the reflection descriptors do not load: {0}")]
    Reflection(#[from] tonic_reflection::server::Error),
    #[error("the method descriptors do not decode: {0}")]
    Methods(#[from] prost::DecodeError),
    #[error("TLS: {0}")]
    Tls(tonic::transport::Error),
    #[error("serving: {0}")]
    Transport(#[from] tonic::transport::Error),
    #[error("the server task ended: {0}")]
    Task(#[from] tokio::task::JoinError),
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

    /// Serves health alone, in plaintext, on `listener`: Kubernetes' gRPC
    /// probes cannot speak TLS.
    pub fn serve_health(&mut self, listener: TcpListener) {
        let router = tonic::transport::Server::builder().add_service(self.health_service.clone());
        let incoming = TcpIncoming::from(listener).with_nodelay(Some(true));
        let stop = stopped(self.stop.subscribe());
        self.servers.push(tokio::spawn(router.serve_with_incoming_shutdown(incoming, stop)));
    }

    /// Completes if the gRPC server stops by itself (it only does on an
    /// error).
    pub async fn failed(&mut self) -> Result<(), ServeError> {
        match self.servers.first_mut() {
            Some(server) => Ok(server.await??),
            None => std::future::pending().await,
        }
    }

    /// Shuts down in order: health says NOT_SERVING; the listeners close
    /// (new calls are refused) and open calls get `grace` to finish; then
    /// the builds and maps still running are cancelled and the calls left
    /// are cut. The store closes when the last handler lets go of the
    /// engine.
    pub async fn shutdown(mut self, grace: Duration) -> Result<(), ServeError> {
        for service in SERVICES.into_iter().chain([""]) {
            self.health.set_service_status(service, ServingStatus::NotServing).await;
        }
        let _ = self.stop.send(true);
        let until = tokio::time::Instant::now() + grace;
        let mut result = Ok(());
        for server in &mut self.servers {
            match tokio::time::timeout_at(until, &mut *server).await {
                Ok(ended) => {
                    result = result.and(ended.map_err(ServeError::from)?.map_err(ServeError::from))
                }
                Err(_) => {
                    if let Ok(engine) = self.slot.get() {
                        engine.cancel_work();
                    }
                    tracing::warn!(
                        grace_s = grace.as_secs_f64(),
                        "grace period over: cancelling work and the calls still open"
                    );
                    break;
                }
            }
        }
        for server in &self.servers {
            server.abort();
        }
        result
    }
}

/// Starts serving on `listener`; every service answers UNAVAILABLE (and
/// health NOT_SERVING) until [`Running::ready`].
///
/// # Errors
/// The TLS configuration or the reflection descriptors do not load.
pub async fn start(listener: TcpListener, options: &Options) -> Result<Running, ServeError> {
    let health = HealthReporter::new();
    let health_service = HealthServer::new(HealthService::from_health_reporter(health.clone()));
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
    let mut builder = tonic::transport::Server::builder();
    if let Some(tls) = &options.tls {
        builder = builder.tls_config(tls.clone()).map_err(ServeError::Tls)?;
    }
    let slot = EngineSlot::default();
    let entities = EntityLookup::new(options.entities.clone());
    let clips = Clips {
        engine: slot.clone(),
        max_upload_bytes: options.max_upload_bytes,
        stream: StreamLimits { messages_per_s: f64::INFINITY, ..options.stream },
        upload_timeout: options.upload_timeout,
    };
    let router = builder
        // Finds peers that vanished without closing (a cable pulled, a VM
        // frozen): their connections would otherwise hold calls forever.
        .http2_keepalive_interval(Some(Duration::from_secs(30)))
        .http2_keepalive_timeout(Some(Duration::from_secs(10)))
        .max_concurrent_streams(options.max_streams_per_connection)
        // Observing outermost, so it sees every call as the caller does,
        // auth's refusals included (and auth records the role in its span).
        .layer(ObserveLayer::new(Methods::served()?))
        .layer(AuthLayer::new(options.auth.clone()))
        .add_service(health_service.clone())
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
                max_message_bytes: options.max_message_bytes,
                entities: entities.clone(),
            })
            .max_decoding_message_size(options.max_message_bytes)
            .max_encoding_message_size(options.max_message_bytes),
        )
        .add_service(
            pb::world_service_server::WorldServiceServer::new(Worlds { engine: slot.clone() })
                .max_decoding_message_size(options.max_message_bytes)
                .max_encoding_message_size(options.max_message_bytes),
        )
        .add_service(
            pb::entity_service_server::EntityServiceServer::new(EntityServer { lookup: entities })
                .max_decoding_message_size(options.max_message_bytes)
                .max_encoding_message_size(options.max_message_bytes),
        );
    // Answers are small frames on long-lived streams: without TCP_NODELAY,
    // Nagle holds a reply's last segment for the peer's delayed ACK (~40 ms).
    let incoming = TcpIncoming::from(listener).with_nodelay(Some(true));
    let (stop, stopping) = watch::channel(false);
    let server = tokio::spawn(router.serve_with_incoming_shutdown(incoming, stopped(stopping)));
    Ok(Running { slot, health, health_service, stop, servers: vec![server] })
}

async fn stopped(mut stop: watch::Receiver<bool>) {
    let _ = stop.wait_for(|stop| *stop).await;
}
