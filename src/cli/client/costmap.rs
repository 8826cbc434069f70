//! `client costmap`: one behavior's cost map from the server, with a
//! progress bar on a terminal, printed with the local `costmap` keys plus
//! whether the server had it cached and how long computing it took, and
//! optionally the server's PNG heat map.

use std::path::PathBuf;

use super::Channel;
use anyhow::{Context, bail};
use clap::Args;
use serde_json::{Value, json};

use super::options::{ModelArgs, map_options, pose, world_ref};
use super::progress::Progress;
use super::status::status_error;
use crate::cli::args::parse_pose;
use crate::cli::costmap::{EnvironmentArgs, MapOptions, seconds_json, seconds_text};
use crate::cli::output::{Output, emit, round};
use motioncost::service::pb;
use pb::cost_map_event::Event;
use pb::cost_map_service_client::CostMapServiceClient;

/// Largest map message accepted (a 1000 × 1000 map with its PNG fits).
const MAX_MAP_BYTES: usize = 256 * 1024 * 1024;

#[derive(Debug, Args)]
pub struct CostmapArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    #[command(flatten)]
    pub map: MapOptions,
    #[command(flatten)]
    pub environment: EnvironmentArgs,
    /// A stored world, `NAME[@VERSION]`: the map is computed at --from in
    /// it (instead of --obstacle and --zone).
    #[arg(long, value_name = "NAME[@VERSION]")]
    pub world: Option<String>,
    /// Write the server's PNG heat map here.
    #[arg(long)]
    pub png: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

pub async fn run(channel: Channel, args: &CostmapArgs) -> anyhow::Result<()> {
    let request = request(args)?;
    let context =
        || format!("cost map of {:?} for class {:?}", args.model.behavior, args.model.class);
    let mut client = CostMapServiceClient::new(channel).max_decoding_message_size(MAX_MAP_BYTES);
    let mut events = client
        .compute_cost_map(request)
        .await
        .map_err(status_error)
        .with_context(context)?
        .into_inner();
    let progress = Progress::new(&format!("{} {}", args.model.class, args.model.behavior));
    let map = loop {
        let Some(event) = events.message().await.map_err(status_error).with_context(context)?
        else {
            bail!("{}: the server ended the stream without a map", context());
        };
        match event.event {
            Some(Event::Progress(p)) => progress.update(&p),
            Some(Event::Map(map)) => break map,
            None => {}
        }
    };
    progress.finish();
    let rows = seconds_rows(&map)?;
    if let Some(path) = &args.png {
        if map.png.is_empty() {
            bail!("{}: the server sent no PNG", context());
        }
        std::fs::write(path, &map.png).with_context(|| format!("writing {}", path.display()))?;
    }
    let summary = map_json(&map, &rows);
    let output = Output::from_flag(args.json);
    match output {
        Output::Json => output.print(&summary),
        Output::Text => {
            output.print(&json!({
                "cell_size_m": summary["cell_size_m"],
                "cached": summary["cached"],
                "stats": summary["stats"],
            }))?;
            emit(&seconds_text(&rows, [map.origin_col as usize, map.origin_row as usize]))
        }
    }
}

/// The request: inline obstacles and zones around --from, or a stored
/// world and --from in it.
fn request(args: &CostmapArgs) -> anyhow::Result<pb::ComputeCostMapRequest> {
    let Some(world) = &args.world else {
        let environment = args.environment.environment()?;
        return Ok(pb::ComputeCostMapRequest {
            model: Some(args.model.model()),
            options: Some(map_options(&args.map, environment.as_ref())?),
            png: args.png.is_some(),
            start: None,
        });
    };
    if !(args.environment.obstacle.is_empty() && args.environment.zone.is_empty()) {
        bail!("--world names the obstacles and zones: put any others in the world");
    }
    let start = parse_pose(&args.environment.from).context("--from")?;
    let mut options = map_options(&args.map, None)?;
    options.world = Some(world_ref(world).context("--world")?);
    Ok(pb::ComputeCostMapRequest {
        model: Some(args.model.model()),
        options: Some(options),
        png: args.png.is_some(),
        start: Some(pose(start)),
    })
}

/// Seconds per cell, rows by increasing y: the little-endian f32 seconds
/// where the LSB-first `reachable` bitset has a 1, `None` elsewhere.
pub fn seconds_rows(map: &pb::CostMap) -> anyhow::Result<Vec<Vec<Option<f64>>>> {
    let (cols, rows) = (map.cells_x as usize, map.cells_y as usize);
    let cells = cols * rows;
    if map.seconds_f32.len() != cells * 4 || map.reachable.len() != cells.div_ceil(8) {
        bail!(
            "the server's {cols} × {rows} map holds {} bytes of seconds and {} of reachable flags",
            map.seconds_f32.len(),
            map.reachable.len()
        );
    }
    let reachable = |i: usize| map.reachable[i / 8] >> (i % 8) & 1 == 1;
    let seconds = |i: usize| {
        let bytes: [u8; 4] = map.seconds_f32[i * 4..i * 4 + 4].try_into().unwrap_or_default();
        f64::from(f32::from_le_bytes(bytes))
    };
    Ok((0..rows)
        .map(|row| {
            (0..cols)
                .map(|col| {
                    let i = row * cols + col;
                    reachable(i).then(|| seconds(i))
                })
                .collect()
        })
        .collect())
}

/// The local `costmap` keys, plus `cached` and `compute_s`.
fn map_json(map: &pb::CostMap, rows: &[Vec<Option<f64>>]) -> Value {
    let s = map.stats.clone().unwrap_or_default();
    let mut stats = match s.algorithm.as_str() {
        "monte-carlo" => json!({
            "algorithm": s.algorithm,
            "iterations": s.walks,
            "frames_walked": s.frames_walked,
            "stop": (!s.stop.is_empty()).then_some(&s.stop),
            "seconds": round(s.compute_s, 4),
        }),
        "exact" => json!({
            "algorithm": s.algorithm,
            "states": s.states,
            "expansions": s.expansions,
            "truncated": s.truncated,
            "memory_bytes": s.memory_bytes,
            "seconds": round(s.compute_s, 4),
        }),
        _ => json!({ "algorithm": s.algorithm }),
    };
    stats["cells_reached"] = json!(s.cells_reached);
    stats["depth_frames"] = json!(s.depth_frames);
    stats["start_states"] = json!(s.start_states);
    stats["top_speed_mps"] = json!(round(s.top_speed_mps, 3));
    stats["nominal_speed_mps"] = json!(round(s.nominal_speed_mps, 3));
    stats["reproducible"] = json!(s.reproducible);
    json!({
        "cell_size_m": map.cell_size_m,
        "cells_x": map.cells_x,
        "cells_y": map.cells_y,
        "origin": [map.origin_col, map.origin_row],
        "seconds": seconds_json(rows),
        "stats": stats,
        "cached": map.cached,
        "compute_s": round(s.compute_s, 4),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(cols: u32, rows: u32, seconds: &[f32], reachable: &[u8]) -> pb::CostMap {
        pb::CostMap {
            cells_x: cols,
            cells_y: rows,
            seconds_f32: seconds.iter().flat_map(|s| s.to_le_bytes()).collect(),
            reachable: reachable.to_vec(),
            ..pb::CostMap::default()
        }
    }

    #[test]
    fn bitset_is_lsb_first_in_row_order() {
        // 3 × 3: cells 0, 2 and 8 reachable (bit 8 is the second byte's LSB).
        let s = [1.5, f32::NAN, 2.5, f32::NAN, f32::NAN, f32::NAN, f32::NAN, f32::NAN, 4.0];
        let rows = seconds_rows(&map(3, 3, &s, &[0b0000_0101, 0b1])).unwrap();
        assert_eq!(rows[0], [Some(1.5), None, Some(2.5)]);
        assert_eq!(rows[1], [None, None, None]);
        assert_eq!(rows[2], [None, None, Some(4.0)]);
    }

    #[test]
    fn short_buffers_are_refused() {
        assert!(seconds_rows(&map(2, 2, &[1.0; 3], &[0xf])).is_err());
        assert!(seconds_rows(&map(3, 3, &[1.0; 9], &[0xff])).is_err());
    }

    #[test]
    fn unreachable_is_null() {
        let m = map(2, 1, &[1.0, f32::NAN], &[0b01]);
        let v = map_json(&m, &seconds_rows(&m).unwrap());
        assert_eq!(v["seconds"], json!([[1.0, null]]));
        assert_eq!(v["cached"], json!(false));
    }
}
