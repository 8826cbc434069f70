//! `motioncost client …`: the service's commands for people. Each
//! subcommand is a thin gRPC call over the same option syntax and the same
//! JSON keys as its local twin, so a script can switch between a graph file
//! and a server by changing the command, not the parsing of its answers.
//!
//! The binary's `main` is synchronous; [`run`] builds a single-threaded
//! tokio runtime for the one call it makes (nothing here needs more than
//! one thread: the heavy work happens on the server).

mod build;
mod classes;
mod costmap;
mod options;
mod path_cost;
mod progress;
mod query;
mod status;
mod upload;

use anyhow::Context;
use clap::{Args, Subcommand};
use tonic::transport::{Channel, Endpoint};

/// Where `motioncost serve` listens by default.
pub const DEFAULT_SERVER: &str = "http://127.0.0.1:50051";

#[derive(Debug, Args)]
pub struct ClientArgs {
    /// The server, e.g. http://127.0.0.1:50051.
    #[arg(long, global = true, default_value = DEFAULT_SERVER)]
    pub server: String,
    #[command(subcommand)]
    pub command: ClientCommand,
}

#[derive(Debug, Subcommand)]
pub enum ClientCommand {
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
    /// One behavior's cost map from the server, as `motioncost costmap`.
    Costmap(costmap::CostmapArgs),
    /// Seconds from many start poses to targets, from a CSV file.
    PathCost(path_cost::PathCostArgs),
    /// Where the agent gets before every opponent, as `motioncost reach`.
    Reach(query::ReachArgs),
    /// The cheapest behavior from a pose to a goal, as `motioncost select`.
    Select(query::SelectArgs),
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
    let channel = connect(&args.server).await?;
    match args.command {
        ClientCommand::Upload(a) => upload::run(channel, &a).await,
        ClientCommand::Clips(a) => classes::run_clips(channel, &a).await,
        ClientCommand::Classes(a) => classes::run_classes(channel, &a).await,
        ClientCommand::Class(c) => classes::run_class(channel, c).await,
        ClientCommand::Build(a) => build::run(channel, &a).await,
        ClientCommand::Costmap(a) => costmap::run(channel, &a).await,
        ClientCommand::PathCost(a) => path_cost::run(channel, &a).await,
        ClientCommand::Reach(a) => query::run_reach(channel, &a).await,
        ClientCommand::Select(a) => query::run_select(channel, &a).await,
    }
}

/// One HTTP/2 connection every call of the command shares.
async fn connect(url: &str) -> anyhow::Result<Channel> {
    let endpoint =
        Endpoint::from_shared(url.to_string()).with_context(|| format!("--server {url:?}"))?;
    endpoint.connect().await.with_context(|| format!("connecting to {url}"))
}
