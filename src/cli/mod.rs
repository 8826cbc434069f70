//! The command-line subcommands: argument parsing, then calls into the
//! library and printing. `main.rs` only calls [`run`].

mod args;
mod client;
mod clips;
mod costmap;
mod demo;
mod dis;
mod graph;
mod graph_report;
mod inspect;
mod output;
mod query;
mod serve;
mod serve_options;
mod table;
mod token;
mod validate;
mod validate_report;

use std::path::PathBuf;

use clap::{Parser, Subcommand};
use motioncost::mocap::Limits;
use motioncost::mocap::files::sidecar_path;
use motioncost::mocap::labels::names_in;
pub use output::is_broken_pipe;
pub use serve::LogFormat;

/// motioncost: physical-capability models from motion capture.
#[derive(Debug, Parser)]
#[command(name = "motioncost", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// The gRPC service (the main job): clips, classes, graphs, cost maps
    /// and queries, stored under --data.
    Serve(serve::ServeArgs),
    /// Summarise one clip: frames, rate, height, path, speed, net turn.
    Inspect(inspect::InspectArgs),
    /// Build and show motion graphs.
    #[command(subcommand)]
    Graph(graph::GraphCommand),
    /// One behavior's cost map: seconds to reach every cell.
    Costmap(costmap::CostmapArgs),
    /// Where the agent gets before every opponent (the paper's eq. 3).
    Reach(query::ReachArgs),
    /// The cheapest behavior from a pose to a goal.
    Select(query::SelectArgs),
    /// The main job on the bundled samples.
    Demo(demo::DemoArgs),
    /// Talk to a `motioncost serve` server: upload, build, cost maps,
    /// queries.
    Client(client::ClientArgs),
    /// Cross-validate a behavior's cost maps against held-out clips:
    /// violations and tightness, beside grassfire's.
    Validate(validate::ValidateArgs),
    /// Bearer tokens for `serve --tokens`.
    #[command(subcommand)]
    Token(token::TokenCommand),
    /// DIS (IEEE 1278.1) tools: send Entity State PDUs to a gateway.
    #[command(subcommand)]
    Dis(dis::DisCommand),
}

/// Runs the parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Serve(args) => serve::run(&args),
        Command::Inspect(args) => inspect::run(&args),
        Command::Graph(cmd) => graph::run(cmd),
        Command::Costmap(args) => costmap::run(&args),
        Command::Reach(args) => query::run_reach(&args),
        Command::Select(args) => query::run_select(&args),
        Command::Demo(args) => demo::run(&args),
        Command::Client(args) => client::run(args),
        Command::Validate(args) => validate::run(&args),
        Command::Token(cmd) => token::run(&cmd),
        Command::Dis(cmd) => dis::run(&cmd),
    }
}

/// The clips of a bundled sample folder (e.g. `cmu-16`), sorted; with
/// `behavior`, only those whose `.labels` sidecar names it.
pub fn sample_clips(folder: &str, behavior: Option<&str>) -> std::io::Result<Vec<PathBuf>> {
    let mut clips = Vec::new();
    for entry in std::fs::read_dir(samples_dir().join(folder))? {
        let path = entry?.path();
        let is_clip = path.extension().is_some_and(|e| e == "amc" || e == "bvh");
        if !is_clip {
            continue;
        }
        let wanted = behavior.is_none_or(|b| {
            let text = std::fs::read_to_string(sidecar_path(&path)).unwrap_or_default();
            names_in(&text, &Limits::default()).iter().any(|l| l == b)
        });
        if wanted {
            clips.push(path);
        }
    }
    clips.sort();
    Ok(clips)
}

/// Where the bundled samples live: `MOTIONCOST_SAMPLES`, else `samples/`
/// beside the crate (a source checkout), else `./samples`.
#[must_use]
pub fn samples_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("MOTIONCOST_SAMPLES") {
        return PathBuf::from(dir);
    }
    let beside_crate = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("samples");
    if beside_crate.is_dir() { beside_crate } else { PathBuf::from("samples") }
}
