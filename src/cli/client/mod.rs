//! `motioncost client …`: the service's commands for people. Each
//! subcommand is a thin gRPC call over the same option syntax and the same
//! JSON keys as its local twin, so a script can switch between a graph file
//! and a server by changing the command, not the parsing of its answers.
//!
//! The binary's `main` is synchronous; [`run`] builds a single-threaded
//! tokio runtime for the one call it makes (nothing here needs more than
//! one thread: the heavy work happens on the server).
//!
//! Every call goes over one [`Channel`]: the connection (TLS for an
//! `https://` server) with the caller's bearer token, if any, on each
//! request.

mod build;
mod classes;
mod costmap;
mod entities;
mod graph;
mod health;
mod options;
mod path_cost;
mod progress;
mod query;
mod status;
mod upload;
mod validate;
mod worlds;

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use tonic::metadata::{Ascii, MetadataValue};
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Certificate, ClientTlsConfig, Endpoint, Identity};

/// Where `motioncost serve` listens by default.
pub const DEFAULT_SERVER: &str = "http://127.0.0.1:50051";

#[derive(Debug, Args)]
pub struct ClientArgs {
    /// The server, e.g. http://127.0.0.1:50051.
    #[arg(long, global = true, default_value = DEFAULT_SERVER)]
    pub server: String,
    /// Bearer token, for a server started with --tokens.
    #[arg(long, global = true, env = "MOTIONCOST_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// The CA certificate (PEM) that signed an https:// server's.
    #[arg(long, global = true, value_name = "FILE")]
    pub tls_ca: Option<PathBuf>,
    /// This client's certificate (PEM), for a server that asks for one.
    #[arg(long, global = true, value_name = "FILE", requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// The key (PEM) of --tls-cert.
    #[arg(long, global = true, value_name = "FILE", requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    #[command(subcommand)]
    pub command: ClientCommand,
}

#[derive(Debug, Subcommand)]
pub enum ClientCommand {
    /// Whether the server is serving: overall and per service (exit 1 if
    /// not).
    Health(health::HealthArgs),
    /// Upload clips (.bvh, .amc) and skeletons (.asf).
    Upload(upload::UploadArgs),
    /// List every stored clip.
    Clips(classes::ListArgs),
    /// List the agent classes.
    Classes(classes::ListArgs),
    /// Define agent classes.
    #[command(subcommand)]
    Class(classes::ClassCommand),
    /// Build a class's motion graph, with progress.
    Build(build::BuildArgs),
    /// A built class's graph: sizes, behaviors, versions; with
    /// --capability its capability report, with --png the report's sheet.
    Graph(graph::GraphArgs),
    /// Cross-validate a class's behavior against its held-out clips, as
    /// `motioncost validate`.
    Validate(validate::ValidateArgs),
    /// One behavior's cost map from the server, as `motioncost costmap`.
    Costmap(costmap::CostmapArgs),
    /// Seconds from many start poses to targets, from a CSV file.
    PathCost(path_cost::PathCostArgs),
    /// List the stored worlds.
    Worlds(classes::ListArgs),
    /// Store and show worlds: obstacles, zones, ROS maps.
    #[command(subcommand)]
    World(worlds::WorldCommand),
    /// Where the agent gets before every opponent, as `motioncost reach`.
    Reach(query::ReachArgs),
    /// The cheapest behavior from a pose to a goal, as `motioncost select`.
    Select(query::SelectArgs),
    /// The DIS entities the server's gateway sees (serve --dis-listen).
    Entities(entities::EntitiesArgs),
}

/// Runs one client subcommand against `--server`.
pub fn run(args: ClientArgs) -> anyhow::Result<()> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the client's runtime")?;
    runtime.block_on(dispatch(args))
}

async fn dispatch(args: ClientArgs) -> anyhow::Result<()> {
    let channel = connect(&args).await?;
    match args.command {
        ClientCommand::Health(a) => health::run(channel, &a).await,
        ClientCommand::Upload(a) => upload::run(channel, &a).await,
        ClientCommand::Clips(a) => classes::run_clips(channel, &a).await,
        ClientCommand::Classes(a) => classes::run_classes(channel, &a).await,
        ClientCommand::Class(c) => classes::run_class(channel, c).await,
        ClientCommand::Build(a) => build::run(channel, &a).await,
        ClientCommand::Graph(a) => graph::run(channel, &a).await,
        ClientCommand::Validate(a) => validate::run(channel, &a).await,
        ClientCommand::Costmap(a) => costmap::run(channel, &a).await,
        ClientCommand::PathCost(a) => path_cost::run(channel, &a).await,
        ClientCommand::Worlds(a) => worlds::run_worlds(channel, &a).await,
        ClientCommand::World(c) => worlds::run_world(channel, c).await,
        ClientCommand::Reach(a) => query::run_reach(channel, &a).await,
        ClientCommand::Select(a) => query::run_select(channel, &a).await,
        ClientCommand::Entities(a) => entities::run(channel, &a).await,
    }
}

/// The channel every call of a command shares: one HTTP/2 connection,
/// each request carrying the caller's token.
pub type Channel = InterceptedService<tonic::transport::Channel, Bearer>;

/// Adds `authorization: Bearer TOKEN` to every request, when there is a
/// token.
#[derive(Clone)]
pub struct Bearer(Option<MetadataValue<Ascii>>);

impl tonic::service::Interceptor for Bearer {
    fn call(
        &mut self,
        mut request: tonic::Request<()>,
    ) -> Result<tonic::Request<()>, tonic::Status> {
        if let Some(value) = &self.0 {
            request.metadata_mut().insert("authorization", value.clone());
        }
        Ok(request)
    }
}

async fn connect(args: &ClientArgs) -> anyhow::Result<Channel> {
    let url = &args.server;
    let mut endpoint =
        Endpoint::from_shared(url.clone()).with_context(|| format!("--server {url:?}"))?;
    if let Some(tls) = tls_config(args)? {
        endpoint = endpoint.tls_config(tls).context("--server and the TLS flags")?;
    }
    let token = match args.token.as_deref().map(str::trim) {
        None | Some("") => None,
        Some(token) => Some(
            format!("Bearer {token}")
                .parse()
                .context("the token (--token or MOTIONCOST_TOKEN) is not printable ASCII")?,
        ),
    };
    let channel = endpoint.connect().await.with_context(|| format!("connecting to {url}"))?;
    Ok(InterceptedService::new(channel, Bearer(token)))
}

/// TLS for an `https://` server, which needs the CA to trust; the TLS
/// flags mean nothing to a plaintext one, so they are an error there.
fn tls_config(args: &ClientArgs) -> anyhow::Result<Option<ClientTlsConfig>> {
    if !args.server.starts_with("https://") {
        if args.tls_ca.is_some() || args.tls_cert.is_some() {
            bail!("--tls-ca and --tls-cert need an https:// --server, not {}", args.server);
        }
        return Ok(None);
    }
    let Some(ca) = &args.tls_ca else {
        bail!(
            "an https:// --server needs --tls-ca FILE: the CA certificate that signed the server's"
        );
    };
    let mut tls = ClientTlsConfig::new().ca_certificate(Certificate::from_pem(read_pem(ca)?));
    if let (Some(cert), Some(key)) = (&args.tls_cert, &args.tls_key) {
        tls = tls.identity(Identity::from_pem(read_pem(cert)?, read_pem(key)?));
    }
    Ok(Some(tls))
}

fn read_pem(path: &Path) -> anyhow::Result<Vec<u8>> {
    std::fs::read(path).with_context(|| format!("reading {}", path.display()))
}
