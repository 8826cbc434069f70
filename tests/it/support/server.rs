//! The real server on `127.0.0.1:0` with a temporary store, and helpers
//! that talk to it through the generated clients.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use motioncost::service::pb::{
    self, clip_service_client::ClipServiceClient, graph_service_client::GraphServiceClient,
};
use motioncost::service::{Config, Engine, Options, Running};
use tonic::transport::Channel;

/// The store a test server runs on: the embedded one in a temporary
/// directory, or a fresh PostgreSQL database.
#[derive(Debug, Clone)]
pub enum Backend {
    Redb,
    Postgres(String),
}

impl Backend {
    /// A fresh PostgreSQL database (see [`super::postgres`]: a test that
    /// calls this is marked ignored unless PostgreSQL is there).
    pub fn postgres() -> Self {
        Backend::Postgres(super::postgres::fresh_database())
    }

    /// The engine's configuration on this store, with `dir` for the
    /// embedded store's file (and nothing else, with PostgreSQL). Two
    /// configurations of one backend open the same store.
    pub fn config(&self, dir: &Path) -> Config {
        let mut config = Config::new(dir);
        if let Backend::Postgres(url) = self {
            config.store.postgres = Some(url.clone());
            // Tests run side by side, several servers each.
            config.store.pool = 4;
        }
        config
    }
}

/// Runs each named `async fn(Backend)` of a suite on both stores: a test
/// module `redb` and a test module `postgres` (ignored, so counted as
/// skipped, unless `MOTIONCOST_TEST_POSTGRES` or `CI` was set when the
/// tests were built), each with one test per function.
#[macro_export]
macro_rules! on_both_stores {
    ($($test:ident),+ $(,)?) => {
        mod redb {
            $(
                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn $test() {
                    super::$test($crate::support::server::Backend::Redb).await;
                }
            )+
        }
        mod postgres {
            $(
                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                #[cfg_attr(
                    not(postgres_tests),
                    ignore = "needs PostgreSQL: set MOTIONCOST_TEST_POSTGRES"
                )]
                async fn $test() {
                    super::$test($crate::support::server::Backend::postgres()).await;
                }
            )+
        }
    };
}

pub struct TestServer {
    addr: SocketAddr,
    engine: Arc<Engine>,
    dir: PathBuf,
    _temp: Option<tempfile::TempDir>,
    running: Option<Running>,
}

impl TestServer {
    /// A server on an empty store.
    pub async fn start() -> Self {
        Self::start_empty(&Options::default()).await
    }

    /// A server with `options` on an empty store.
    pub async fn start_empty(options: &Options) -> Self {
        Self::start_on(&Backend::Redb, options).await
    }

    /// A server with `options` on `store`, empty unless another server
    /// used it before.
    pub async fn start_on(store: &Backend, options: &Options) -> Self {
        let temp = tempfile::tempdir().expect("temporary data directory");
        let mut server = Self::start_with_options(store.config(temp.path()), options).await;
        server._temp = Some(temp);
        server
    }

    /// A server with default options on `store`.
    pub async fn on(store: &Backend) -> Self {
        Self::start_on(store, &Options::default()).await
    }

    /// A server on the store in `config.data_dir` (which outlives it).
    pub async fn start_with(config: Config) -> Self {
        Self::start_with_options(config, &Options::default()).await
    }

    /// A server with `options` on the store in `config.data_dir`.
    pub async fn start_with_options(config: Config, options: &Options) -> Self {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let addr = listener.local_addr().expect("local address");
        let running = motioncost::service::start(listener, options).await.expect("server starts");
        let store = config.store.open().await.expect("store opens");
        let engine = Arc::new(Engine::new(store, &config).await.expect("engine opens"));
        running.ready(Arc::clone(&engine)).await;
        Self { addr, engine, dir: config.store.data_dir, _temp: None, running: Some(running) }
    }

    /// Serves health alone, in plaintext, on a free port; returns it.
    pub async fn serve_health(&mut self) -> SocketAddr {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let addr = listener.local_addr().expect("local address");
        self.running.as_mut().expect("running").serve_health(listener);
        addr
    }

    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    pub fn url(&self) -> String {
        format!("http://{}", self.addr)
    }

    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    pub fn data_dir(&self) -> &Path {
        &self.dir
    }

    pub async fn channel(&self) -> Channel {
        Channel::from_shared(self.url()).expect("url").connect().await.expect("connects")
    }

    /// Shuts down as `motioncost serve` does on SIGTERM, with `grace`.
    pub async fn shutdown(mut self, grace: Duration) {
        if let Some(running) = self.running.take() {
            running.shutdown(grace).await.expect("the server stops cleanly");
        }
    }

    /// Stops serving and waits until the server has let go of the port.
    pub async fn stop(self) {
        self.shutdown(Duration::from_secs(10)).await;
    }
}

/// Uploads one file as `format` with its `.labels` sidecar if any.
pub async fn upload_file(
    channel: &Channel,
    path: &Path,
    format: pb::ClipFormat,
    skeleton_id: &str,
) -> Result<pb::UploadResponse, tonic::Status> {
    let mut client = ClipServiceClient::new(channel.clone());
    let messages = file_upload(path, format, skeleton_id);
    client.upload(tokio_stream::iter(messages)).await.map(tonic::Response::into_inner)
}

/// The upload of one file as `format` with its `.labels` sidecar if any.
pub fn file_upload(
    path: &Path,
    format: pb::ClipFormat,
    skeleton_id: &str,
) -> Vec<pb::UploadRequest> {
    let bytes = std::fs::read(path).expect("sample readable");
    upload_messages(file_header(path, format, skeleton_id), &bytes)
}

/// The header that uploads a file as `format`: its name, and the labels
/// of its `.labels` sidecar if any.
pub fn file_header(path: &Path, format: pb::ClipFormat, skeleton_id: &str) -> pb::UploadHeader {
    let sidecar = motioncost::mocap::files::sidecar_path(path);
    pb::UploadHeader {
        name: path.file_name().unwrap().to_string_lossy().into_owned(),
        format: format as i32,
        unit: "auto".into(),
        skeleton_id: skeleton_id.into(),
        label_ranges: std::fs::read_to_string(&sidecar).unwrap_or_default(),
        ..Default::default()
    }
}

/// Uploads `bytes` under `header`, in 64 KiB chunks.
pub async fn upload_bytes(
    channel: &Channel,
    header: pb::UploadHeader,
    bytes: &[u8],
) -> Result<pb::UploadResponse, tonic::Status> {
    let mut client = ClipServiceClient::new(channel.clone());
    let messages = upload_messages(header, bytes);
    client.upload(tokio_stream::iter(messages)).await.map(tonic::Response::into_inner)
}

/// Uploads `motion` as a BVH clip in meters named `name`, labelled `walk`
/// (plausible or not: synthetic walkers are what it is for); its id.
pub async fn upload_walk_bvh(
    channel: &Channel,
    motion: &motioncost::mocap::Motion,
    name: &str,
) -> String {
    let mut bytes = Vec::new();
    motioncost::mocap::bvh::write(motion, &mut bytes).expect("BVH writes");
    let header = pb::UploadHeader {
        name: name.into(),
        format: pb::ClipFormat::Bvh as i32,
        unit: "meters".into(),
        labels: vec!["walk".into()],
        accept_implausible: true,
        ..Default::default()
    };
    let uploaded = upload_bytes(channel, header, &bytes).await.expect("uploads");
    uploaded.clip.expect("a clip").id
}

/// An upload's messages: `header`, then `bytes` in 64 KiB chunks.
pub fn upload_messages(header: pb::UploadHeader, bytes: &[u8]) -> Vec<pb::UploadRequest> {
    use pb::upload_request::Part;
    let mut messages = vec![pb::UploadRequest { part: Some(Part::Header(header)) }];
    messages.extend(
        bytes.chunks(64 << 10).map(|c| pb::UploadRequest { part: Some(Part::Chunk(c.to_vec())) }),
    );
    messages
}

/// Uploads AMC clips of one subject (its ASF first); returns their ids.
pub async fn upload_amcs(channel: &Channel, asf: &Path, amcs: &[PathBuf]) -> Vec<String> {
    let skeleton = upload_file(channel, asf, pb::ClipFormat::Asf, "").await.expect("ASF uploads");
    let skeleton_id = skeleton.clip.unwrap().id;
    let mut ids = Vec::new();
    for amc in amcs {
        let clip = upload_file(channel, amc, pb::ClipFormat::Amc, &skeleton_id)
            .await
            .unwrap_or_else(|e| panic!("{} uploads: {e}", amc.display()));
        ids.push(clip.clip.unwrap().id);
    }
    ids
}

/// Defines a class of `clip_ids` with default settings and `variants`.
pub async fn put_class(
    channel: &Channel,
    name: &str,
    clip_ids: &[String],
    variants: Vec<pb::Variant>,
) -> pb::AgentClass {
    let class = class(name, clip_ids, variants);
    let mut client = GraphServiceClient::new(channel.clone());
    client
        .put_class(pb::PutClassRequest { class: Some(class) })
        .await
        .expect("class stored")
        .into_inner()
}

/// The field an INVALID_ARGUMENT status names, if any.
/// Seconds per cell as the service sent them: `None` where unreachable.
pub fn seconds(map: &pb::CostMap) -> Vec<Option<f32>> {
    map.seconds_f32
        .chunks_exact(4)
        .enumerate()
        .map(|(i, b)| {
            let reachable = map.reachable[i / 8] & (1 << (i % 8)) != 0;
            reachable.then(|| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        })
        .collect()
}

pub fn field_of(status: &tonic::Status) -> Option<String> {
    use tonic_types::StatusExt;
    status
        .get_details_bad_request()
        .and_then(|b| b.field_violations.first().map(|v| v.field.clone()))
}

/// A class of `clip_ids` with default settings and `variants`.
pub fn class(name: &str, clip_ids: &[String], variants: Vec<pb::Variant>) -> pb::AgentClass {
    pb::AgentClass {
        name: name.into(),
        clips: clip_ids
            .iter()
            .map(|id| pb::ClassClip { clip_id: id.clone(), labels: Vec::new() })
            .collect(),
        variants,
        ..Default::default()
    }
}

/// Builds a class; returns its progress events and the graph.
pub async fn build(channel: &Channel, name: &str) -> (Vec<pb::Progress>, pb::Graph) {
    build_with(channel, name, false).await
}

/// Builds a class, in full if `full`; returns its progress events and the
/// graph.
pub async fn build_with(
    channel: &Channel,
    name: &str,
    full: bool,
) -> (Vec<pb::Progress>, pb::Graph) {
    use pb::build_graph_event::Event;
    let mut client = GraphServiceClient::new(channel.clone());
    let mut events = client
        .build_graph(pb::BuildGraphRequest { class_name: name.into(), full })
        .await
        .expect("build starts")
        .into_inner();
    let mut progress = Vec::new();
    while let Some(event) = events.message().await.expect("build streams") {
        match event.event {
            Some(Event::Progress(p)) => progress.push(p),
            Some(Event::Graph(g)) => return (progress, g),
            None => panic!("empty build event"),
        }
    }
    panic!("build stream ended without a graph")
}

/// The `wounded` variant of the samples: no run, at most 1.6 m/s.
pub fn wounded() -> pb::Variant {
    use pb::graph_edit::Edit;
    pb::Variant {
        name: "wounded".into(),
        edits: vec![
            pb::GraphEdit { edit: Some(Edit::DisableBehavior("run".into())) },
            pb::GraphEdit { edit: Some(Edit::MaxSpeedMps(1.6)) },
        ],
    }
}

/// Map options that take seconds to compute: an exact walk map over a
/// 30 m field of 1 m cells (about 17M states expanded, within the default
/// work budget).
pub fn slow_map_options() -> pb::MapOptions {
    pb::MapOptions {
        grid: Some(pb::Grid { size_m: 30.0, cells: 30 }),
        algorithm: Some(pb::map_options::Algorithm::Exact(pb::Exact::default())),
        ..Default::default()
    }
}
