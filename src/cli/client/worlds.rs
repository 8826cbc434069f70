//! `client world put|get` and `client worlds`: worlds stored on the server
//! under a name (obstacle rectangles and polygons, terrain zones, a ROS
//! map), so that `client costmap --world NAME` computes maps in them.
//!
//! The flags spell shapes as the local commands do (`--obstacle
//! x0,y0,x1,y1`, `--zone POLY=BEHAVIOR[,…]`), plus `--polygon
//! "x,y;x,y;…"`; `--ros-map map.yaml` sends the YAML's text and the bytes
//! of the image it names (read beside it), which the server decodes.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use serde_json::{Value, json};

use super::Channel;
use super::classes::ListArgs;
use super::options::{polygon, world_ref};
use super::status::status_error;
use crate::cli::args::{parse_polygon, parse_rectangle, parse_zone};
use crate::cli::output::{Output, emit};
use crate::cli::table::Table;
use motioncost::costmap::Obstacle;
use motioncost::service::pb;
use motioncost::world::WorldLimits;
use pb::world_service_client::WorldServiceClient;

/// Largest world message accepted (a world at the default limits fits).
const MAX_WORLD_BYTES: usize = 64 * 1024 * 1024;

#[derive(Debug, Subcommand)]
pub enum WorldCommand {
    /// Store a world under a name: a change makes the next version.
    Put(PutArgs),
    /// Show a world, `NAME[@VERSION]`.
    Get(GetArgs),
}

#[derive(Debug, Args)]
pub struct PutArgs {
    /// The world, e.g. town.
    pub name: String,
    /// An obstacle rectangle `x0,y0,x1,y1` in world meters (repeatable).
    #[arg(long, allow_hyphen_values = true)]
    pub obstacle: Vec<String>,
    /// An obstacle polygon `x,y;x,y;x,y[;…]` in world meters (repeatable).
    #[arg(long, allow_hyphen_values = true)]
    pub polygon: Vec<String>,
    /// Terrain only some behaviors cross: `x0,y0,x1,y1=BEHAVIOR[,…]` or
    /// `x,y;x,y;…=BEHAVIOR[,…]` (repeatable).
    #[arg(long, allow_hyphen_values = true)]
    pub zone: Vec<String>,
    /// A ROS map_server YAML; the image it names is read beside it.
    #[arg(long, value_name = "MAP.yaml")]
    pub ros_map: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct GetArgs {
    /// `NAME[@VERSION]`.
    pub world: String,
    #[arg(long)]
    pub json: bool,
}

pub async fn run_world(channel: Channel, command: WorldCommand) -> anyhow::Result<()> {
    let mut client = WorldServiceClient::new(channel)
        .max_decoding_message_size(MAX_WORLD_BYTES)
        .max_encoding_message_size(MAX_WORLD_BYTES);
    match command {
        WorldCommand::Put(args) => {
            let request = put_request(&args)?;
            let stored = client
                .put_world(request)
                .await
                .map_err(status_error)
                .with_context(|| format!("putting world {:?}", args.name))?
                .into_inner();
            Output::from_flag(args.json).print(&world_json(&stored))?;
        }
        WorldCommand::Get(args) => {
            let request =
                pb::GetWorldRequest { world: Some(world_ref(&args.world)?), content: false };
            let found = client
                .get_world(request)
                .await
                .map_err(status_error)
                .with_context(|| format!("getting world {:?}", args.world))?
                .into_inner();
            let mut shown = world_json(&found);
            shown["occupied_cells"] = json!(found.occupied_cells);
            Output::from_flag(args.json).print(&shown)?;
        }
    }
    Ok(())
}

pub async fn run_worlds(channel: Channel, args: &ListArgs) -> anyhow::Result<()> {
    let mut client = WorldServiceClient::new(channel);
    let worlds = client
        .list_worlds(pb::ListWorldsRequest {})
        .await
        .map_err(status_error)?
        .into_inner()
        .worlds;
    let output = Output::from_flag(args.json);
    if output == Output::Json {
        let worlds: Vec<Value> = worlds.iter().map(world_json).collect();
        return output.print(&json!({ "worlds": worlds }));
    }
    let mut table = Table::new(["world", "version", "obstacles", "zones", "raster_cells", "id"]);
    for w in &worlds {
        table.row([
            w.name.clone(),
            w.version.to_string(),
            w.obstacles.to_string(),
            w.zones.to_string(),
            w.raster_cells.to_string(),
            w.id.chars().take(12).collect(),
        ]);
    }
    emit(&table.to_string())
}

/// The request `world put` sends.
fn put_request(args: &PutArgs) -> anyhow::Result<pb::PutWorldRequest> {
    let mut obstacles = Vec::new();
    for o in &args.obstacle {
        let Obstacle::Polygon(p) =
            parse_rectangle(o).with_context(|| format!("--obstacle {o:?}"))?
        else {
            bail!("--obstacle {o:?}: not a rectangle");
        };
        obstacles.push(polygon(&p));
    }
    for p in &args.polygon {
        obstacles.push(polygon(&parse_polygon(p).with_context(|| format!("--polygon {p:?}"))?));
    }
    let zones = args
        .zone
        .iter()
        .map(|z| {
            let zone = parse_zone(z).with_context(|| format!("--zone {z:?}"))?;
            Ok(pb::TerrainZone { polygon: Some(polygon(&zone.polygon)), behaviors: zone.behaviors })
        })
        .collect::<anyhow::Result<_>>()?;
    let ros_map = args.ros_map.as_deref().map(read_ros_map).transpose()?;
    Ok(pb::PutWorldRequest {
        name: args.name.clone(),
        content: Some(pb::WorldContent { obstacles, zones, raster: None }),
        ros_map,
    })
}

/// A ROS map's YAML and the bytes of the image it names, beside it.
fn read_ros_map(path: &Path) -> anyhow::Result<pb::RosMap> {
    let yaml = std::fs::read_to_string(path)
        .with_context(|| format!("--ros-map: reading {}", path.display()))?;
    let meta = motioncost::world::ros::parse_yaml(&yaml, &WorldLimits::default())
        .with_context(|| format!("--ros-map {}", path.display()))?;
    let image_path = path.parent().unwrap_or(Path::new(".")).join(&meta.image);
    let image = std::fs::read(&image_path)
        .with_context(|| format!("--ros-map: reading its image {}", image_path.display()))?;
    Ok(pb::RosMap { yaml, image })
}

/// A world as `world put`, `world get` and `worlds` print it.
fn world_json(w: &pb::World) -> Value {
    json!({
        "name": w.name,
        "version": w.version,
        "id": w.id,
        "obstacles": w.obstacles,
        "zones": w.zones,
        "raster_cells": w.raster_cells,
    })
}
