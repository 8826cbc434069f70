//! `motioncost costmap`: one behavior's cost map, as JSON or text and an
//! optional PNG heat map.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, ValueEnum};
use serde_json::{Value, json};

use super::args::{parse_pose, parse_rectangle, parse_zone};
use super::graph::read_graph;
use super::output::{Output, emit, round};
use motioncost::Control;
use motioncost::costmap::motion::{DEFAULT_SPEED_TOLERANCE_MPS, DEFAULT_TURN_TOLERANCE_RAD_S};
use motioncost::costmap::obstacles::DEFAULT_CLEARANCE_M;
use motioncost::costmap::render::{Panel, outlines, render_panels};
use motioncost::costmap::spec::DEFAULT_TIME_LIMIT_S;
use motioncost::costmap::{
    AlgorithmSpec, CostMapError, Environment, ExactParams, MapLimits, MapOutcome, MapRequest,
    MapSpec, MapStats, MotionState, compute_map,
};
use motioncost::graph::MotionGraph;
use motioncost::world::{World, WorldLimits};

/// The paper's map: 50 ft square, 10 × 10 cells (the library's defaults).
pub use motioncost::costmap::spec::{DEFAULT_CELLS as PAPER_CELLS, DEFAULT_SIZE_M as PAPER_SIZE_M};

/// The flag of each map-spec field, so an error names what was typed.
const FLAGS: [(&str, &str); 16] = [
    ("grid.size_m", "--size-m"),
    ("grid.cells", "--cells"),
    ("alpha", "--alpha"),
    ("clearance_m", "--clearance-m"),
    ("max_depth_frames", "--max-depth-frames"),
    ("exact.heading_bins", "--heading-bins"),
    ("exact.subdivision", "--subdivision"),
    ("exact.min_lattice_m", "--lattice-m"),
    ("monte_carlo.time_limit_s", "--time-limit-s"),
    ("monte_carlo.patience", "--patience"),
    ("monte_carlo.max_walks", "--iterations"),
    ("current.speed_mps", "--speed"),
    ("current.speed_tolerance_mps", "--speed-tol"),
    ("current.turn_rate_rad_s", "--turn-rate"),
    ("current.turn_tolerance_rad_s", "--turn-tol"),
    ("current.reserve_fraction", "--reserve"),
];

/// A map-spec error as the command line says it: the flag, then why.
pub fn flag_error(e: CostMapError) -> anyhow::Error {
    match &e {
        CostMapError::InvalidParameter { field, reason } => {
            let flag = FLAGS.iter().find(|(f, _)| f == field).map_or(field.as_str(), |(_, g)| g);
            anyhow::anyhow!("{flag}: {reason}")
        }
        _ => e.into(),
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AlgorithmName {
    MonteCarlo,
    Exact,
    Grassfire,
}

/// Grid and algorithm options shared by the map commands.
#[derive(Debug, Clone, Args)]
pub struct MapOptions {
    /// Side of the square map, meters.
    #[arg(long, default_value_t = PAPER_SIZE_M, allow_hyphen_values = true)]
    pub size_m: f64,
    /// Cells per side.
    #[arg(long, default_value_t = PAPER_CELLS)]
    pub cells: usize,
    /// How to unroll: exact (best-first, deterministic), monte-carlo (the
    /// paper's random walks) or grassfire (the constant-speed baseline).
    #[arg(long, value_enum, default_value_t = AlgorithmName::Exact)]
    pub algorithm: AlgorithmName,
    /// Monte Carlo: most walks.
    #[arg(long)]
    pub iterations: Option<u64>,
    /// Monte Carlo: stop after this many walks in a row improve nothing.
    #[arg(long, default_value_t = 100_000)]
    pub patience: u64,
    /// Monte Carlo: stop after this many seconds (the map so far is the
    /// answer).
    #[arg(long, default_value_t = DEFAULT_TIME_LIMIT_S, allow_hyphen_values = true)]
    pub time_limit_s: f64,
    /// Monte Carlo seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Exact: heading bins per turn.
    #[arg(long, default_value_t = ExactParams::default().heading_bins)]
    pub heading_bins: u32,
    /// Exact: search lattice cells per map cell side (finer = closer to the
    /// true minimum, slower).
    #[arg(long, default_value_t = ExactParams::default().subdivision)]
    pub subdivision: u32,
    /// Exact: smallest search lattice cell, meters (0 = as fine as the map).
    #[arg(long, default_value_t = ExactParams::default().min_lattice_m)]
    pub lattice_m: f64,
    /// Longest walk or search path, frames (default: from map size and top speed).
    #[arg(long)]
    pub max_depth_frames: Option<u32>,
    /// Cost weight of the squared root-to-cell-centre distance, frames/m².
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub alpha: f64,
    /// How close the agent's root may come to an obstacle, meters (half its
    /// body's width: a doorway narrower than twice this is closed).
    #[arg(long, default_value_t = DEFAULT_CLEARANCE_M, allow_hyphen_values = true)]
    pub clearance_m: f64,
    #[command(flatten)]
    pub motion: MotionArgs,
}

/// The agent's current motion: the map starts only from frames moving so.
#[derive(Debug, Clone, Default, Args)]
pub struct MotionArgs {
    /// The agent's current ground speed, m/s (e.g. a DIS entity's
    /// velocity): start only from frames within --speed-tol of it.
    #[arg(long, allow_hyphen_values = true)]
    pub speed: Option<f64>,
    /// How far a start frame's speed may be from --speed, m/s.
    #[arg(long, default_value_t = DEFAULT_SPEED_TOLERANCE_MPS, allow_hyphen_values = true)]
    pub speed_tol: f64,
    /// The agent's current turn rate, rad/s, left positive (with --speed).
    #[arg(long, requires = "speed", allow_hyphen_values = true)]
    pub turn_rate: Option<f64>,
    /// How far a start frame's turn rate may be from --turn-rate, rad/s.
    #[arg(long, default_value_t = DEFAULT_TURN_TOLERANCE_RAD_S, allow_hyphen_values = true)]
    pub turn_tol: f64,
    /// What is left of the agent's reserve, 0 (spent) to 1 (fresh), for a
    /// class built with an endurance (ignored by one without).
    #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
    pub reserve: f64,
}

impl MotionArgs {
    /// The motion these flags describe, checked; `None` without --speed.
    pub fn state(&self) -> anyhow::Result<Option<MotionState>> {
        let Some(speed_mps) = self.speed else { return Ok(None) };
        let state = MotionState {
            speed_mps,
            speed_tolerance_mps: self.speed_tol,
            turn_rate_rad_s: self.turn_rate,
            turn_tolerance_rad_s: self.turn_tol,
        };
        state.validate().map_err(flag_error)?;
        Ok(Some(state))
    }
}

impl MapOptions {
    /// The map these flags describe, with `environment`: the library's
    /// spec, not yet checked.
    pub fn spec(&self, environment: Option<Environment>) -> anyhow::Result<MapSpec> {
        let algorithm = match self.algorithm {
            AlgorithmName::Grassfire => AlgorithmSpec::Grassfire,
            AlgorithmName::Exact => AlgorithmSpec::Exact(ExactParams {
                heading_bins: self.heading_bins,
                subdivision: self.subdivision,
                min_lattice_m: self.lattice_m,
            }),
            AlgorithmName::MonteCarlo => {
                let AlgorithmSpec::MonteCarlo { max_walks, .. } = AlgorithmSpec::monte_carlo()
                else {
                    unreachable!("the Monte Carlo defaults")
                };
                AlgorithmSpec::MonteCarlo {
                    seed: self.seed,
                    patience: self.patience,
                    max_walks: self.iterations.unwrap_or(max_walks),
                    time_limit_s: self.time_limit_s,
                }
            }
        };
        Ok(MapSpec {
            size_m: self.size_m,
            cells: self.cells,
            algorithm,
            alpha: self.alpha,
            max_depth_frames: self.max_depth_frames,
            clearance_m: self.clearance_m,
            environment,
            motion: self.motion.state()?,
            reserve_fraction: self.motion.reserve,
        })
    }

    /// The map request these options describe for `behavior`, checked.
    pub fn request(
        &self,
        behavior: &str,
        environment: Option<Environment>,
    ) -> anyhow::Result<MapRequest> {
        self.spec(environment)?.request(behavior).map_err(flag_error)
    }
}

/// Where the agent starts and what stands around it, shared by the local
/// and client `costmap`.
#[derive(Debug, Clone, Args)]
pub struct EnvironmentArgs {
    /// World start pose `x,y,heading` (meters, degrees); matters with obstacles.
    #[arg(long, default_value = "0,0,0", allow_hyphen_values = true)]
    pub from: String,
    /// An obstacle rectangle `x0,y0,x1,y1` in world meters (repeatable).
    #[arg(long, allow_hyphen_values = true)]
    pub obstacle: Vec<String>,
    /// Terrain only some behaviors cross, `x0,y0,x1,y1=BEHAVIOR[,…]` or
    /// `x,y;x,y;…=BEHAVIOR[,…]` in world meters (repeatable; the graph must
    /// hold those behaviors).
    #[arg(long, allow_hyphen_values = true)]
    pub zone: Vec<String>,
}

impl EnvironmentArgs {
    /// The environment these flags describe; `None` for an open map (no
    /// obstacles and no zones), which holds at any pose.
    pub fn environment(&self) -> anyhow::Result<Option<Environment>> {
        self.environment_in(None)
    }

    /// The environment these flags describe within `world` (its obstacles,
    /// zones and raster besides the flags'); `None` for an open map.
    pub fn environment_in(&self, world: Option<&World>) -> anyhow::Result<Option<Environment>> {
        let start = parse_pose(&self.from).context("--from")?;
        let mut env = world.map_or_else(
            || Environment { start, ..Environment::default() },
            |w| w.environment(start),
        );
        for o in &self.obstacle {
            env.obstacles.push(parse_rectangle(o)?);
        }
        for z in &self.zone {
            env.zones.push(parse_zone(z)?);
        }
        Ok((!env.obstacles.is_empty() || !env.zones.is_empty()).then_some(env))
    }
}

/// `--world FILE`: a world read from a file, JSON of the world's shape or a
/// ROS map's YAML (its image beside it), for the local commands.
#[derive(Debug, Clone, Args)]
pub struct WorldFileArg {
    /// A world file: JSON (`{"obstacles": [{"vertices": [[x, y], …]}],
    /// "zones": […]}`) or a ROS map_server YAML with its PGM or PNG.
    #[arg(long, value_name = "FILE")]
    pub world: Option<PathBuf>,
}

impl WorldFileArg {
    /// The world the file holds, checked against the default limits.
    pub fn world(&self) -> anyhow::Result<Option<World>> {
        let Some(path) = &self.world else { return Ok(None) };
        let world = World::from_file(path, &WorldLimits::default())
            .with_context(|| format!("--world {}", path.display()))?;
        Ok(Some(world))
    }
}

#[derive(Debug, Args)]
pub struct CostmapArgs {
    /// A graph file from `graph build`.
    pub graph: PathBuf,
    /// The behavior to unroll.
    #[arg(long)]
    pub behavior: String,
    #[command(flatten)]
    pub map: MapOptions,
    #[command(flatten)]
    pub environment: EnvironmentArgs,
    #[command(flatten)]
    pub world: WorldFileArg,
    /// Write a PNG heat map.
    #[arg(long)]
    pub png: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &CostmapArgs) -> anyhow::Result<()> {
    let graph = read_graph(&args.graph)?;
    let world = args.world.world()?;
    let environment = args.environment.environment_in(world.as_ref())?;
    let request = args.map.request(&args.behavior, environment)?;
    let outcome = compute(&graph, &request)?;
    if let Some(png) = &args.png {
        let outlines = outlines(request.environment.as_ref(), &request.grid);
        let title = format!("{} {}", args.behavior, request.algorithm.name());
        write_png(png, &[Panel { title: &title, map: &outcome.map, obstacles: &outlines }])?;
    }
    let output = Output::from_flag(args.json);
    let summary = map_json(&outcome);
    match output {
        Output::Json => output.print(&summary),
        Output::Text => {
            output.print(
                &json!({ "cell_size_m": summary["cell_size_m"], "stats": summary["stats"] }),
            )?;
            emit(&seconds_text(&outcome.map.seconds_rows(), outcome.map.grid.origin))
        }
    }
}

/// A map as a table of seconds, +y (the agent's left) at the top, the
/// agent's cell (`origin`, `[col, row]`) in brackets, `--` where
/// unreachable. `rows` are by increasing y, each by increasing x. A line
/// above says so.
#[must_use]
pub fn seconds_text(rows: &[Vec<Option<f64>>], origin: [usize; 2]) -> String {
    let mut out = String::from(
        "seconds to each cell (+x right, +y up; [the agent's cell], -- unreachable):\n",
    );
    for (row, cells) in rows.iter().enumerate().rev() {
        let line: Vec<String> = cells
            .iter()
            .enumerate()
            .map(|(col, seconds)| {
                let text = seconds.map_or("--".to_string(), |s| format!("{s:.1}"));
                if [col, row] == origin { format!("[{text:>4}]") } else { format!(" {text:>4} ") }
            })
            .collect();
        out.push_str(line.join("").trim_end());
        out.push('\n');
    }
    out
}

/// Validates and computes a map, with the graph's name in any error.
pub fn compute(graph: &MotionGraph, request: &MapRequest) -> anyhow::Result<MapOutcome> {
    let context = || format!("cost map of {:?} for graph {:?}", request.behavior, graph.class);
    let valid =
        request.validate(graph, graph.digest(), &MapLimits::default()).with_context(context)?;
    compute_map(graph, &valid, &Control::new()).with_context(context)
}

/// Writes panels side by side to a PNG file.
pub fn write_png(path: &std::path::Path, panels: &[Panel<'_>]) -> anyhow::Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    render_panels(panels, std::io::BufWriter::new(file))
        .with_context(|| format!("rendering {}", path.display()))
}

/// What `costmap` prints.
#[must_use]
pub fn map_json(outcome: &MapOutcome) -> Value {
    let map = &outcome.map;
    let seconds = seconds_json(&map.seconds_rows());
    let mut stats = match &outcome.stats {
        MapStats::MonteCarlo(s) => json!({
            "algorithm": "monte-carlo",
            "iterations": s.walks,
            "frames_walked": s.frames,
            "last_improvement": s.last_improving_walk,
            "stop": s.stop.map(|r| format!("{r:?}").to_lowercase()),
            "seconds": round(s.seconds, 4),
        }),
        MapStats::Exact(s) => json!({
            "algorithm": "exact",
            "states": s.states,
            "expansions": s.expansions,
            "truncated": s.truncated,
            "memory_bytes": s.memory_bytes,
            "seconds": round(s.seconds, 4),
        }),
        MapStats::Grassfire { .. } => json!({ "algorithm": "grassfire" }),
    };
    stats["cells_reached"] = json!(map.reached());
    stats["depth_frames"] = json!(outcome.depth_frames);
    stats["start_states"] = json!(outcome.start_states);
    stats["top_speed_mps"] = json!(round(outcome.top_speed_mps, 3));
    stats["nominal_speed_mps"] = json!(round(outcome.nominal_speed_mps, 3));
    stats["reproducible"] = json!(outcome.reproducible);
    json!({
        "cell_size_m": map.grid.cell_size_m,
        "cells_x": map.grid.cells_x,
        "cells_y": map.grid.cells_y,
        "origin": map.grid.origin,
        "seconds": seconds,
        "stats": stats,
    })
}

/// Seconds rows as `costmap` prints them: rounded, `null` where
/// unreachable.
#[must_use]
pub fn seconds_json(rows: &[Vec<Option<f64>>]) -> Value {
    rows.iter()
        .map(|row| {
            row.iter().map(|s| s.map_or(Value::Null, |s| json!(round(s, 4)))).collect::<Vec<_>>()
        })
        .collect()
}
