//! `motioncost demo`: the paper's story on the bundled CMU samples. The
//! soldier (subject 16) gets walk and run graphs and maps beside the
//! grassfire baseline, the sneaker (subject 17) a sneak map, and a dribbler
//! (subject 6) asks where it gets before a running defender. Graphs, PNGs
//! and a JSON summary go to the output folder.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use serde_json::{Value, json};

use super::args::ActorArg;
use super::clips::{ClipArg, Reading, load_clip};
use super::costmap::{MapOptions, MotionArgs, PAPER_CELLS, PAPER_SIZE_M, compute, write_png};
use super::graph::{build_from_files, build_summary};
use super::inspect::summary;
use super::output::{Output, outln, round};
use super::query::{reach, reach_json, situation, write_reach_png};
use super::samples_dir;
use motioncost::costmap::obstacles::DEFAULT_CLEARANCE_M;
use motioncost::costmap::reach::{DEFAULT_SPREAD_S, ReachParams, Rule, Scoring};
use motioncost::costmap::render::Panel;
use motioncost::costmap::{CostMap, ExactParams, MapRequest};
use motioncost::graph::build::BuildParams;
use motioncost::graph::{GroundPose, MotionGraph, format};
use motioncost::mocap::Limits;

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Folder for the graphs, pictures and summary the demo writes.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    #[arg(long)]
    pub json: bool,
}

/// The sample clips of `folder` whose `.labels` sidecar names `behavior`.
fn sample_clips(folder: &str, behavior: &str) -> anyhow::Result<Vec<ClipArg>> {
    let paths = super::sample_clips(folder, Some(behavior))
        .with_context(|| format!("reading samples in {}", samples_dir().join(folder).display()))?;
    Ok(paths.into_iter().map(|path| ClipArg { path, labels: Vec::new() }).collect())
}

/// Builds and saves a graph; returns it, its path and its summary.
fn graph(
    out: &Path,
    class: &str,
    clips: &[ClipArg],
) -> anyhow::Result<(MotionGraph, PathBuf, Value)> {
    let params = BuildParams { class: class.to_string(), ..BuildParams::default() };
    let (graph, report) = build_from_files(clips, None, Reading::default(), &params)?;
    let path = out.join(format!("{}.mcgraph", class.replace('/', "-")));
    std::fs::write(&path, format::to_bytes(&graph))
        .with_context(|| format!("writing {}", path.display()))?;
    let mut summary = build_summary(&graph, &report);
    summary["out"] = json!(path.display().to_string());
    Ok((graph, path, summary))
}

/// The paper's map options with the given algorithm.
fn options(algorithm: super::costmap::AlgorithmName) -> MapOptions {
    MapOptions {
        size_m: PAPER_SIZE_M,
        cells: PAPER_CELLS,
        algorithm,
        iterations: None,
        patience: 100_000,
        time_limit_s: 60.0,
        seed: 0,
        heading_bins: ExactParams::default().heading_bins,
        subdivision: ExactParams::default().subdivision,
        lattice_m: ExactParams::default().min_lattice_m,
        max_depth_frames: None,
        alpha: 0.0,
        clearance_m: DEFAULT_CLEARANCE_M,
        motion: MotionArgs::default(),
    }
}

fn map(
    graph: &MotionGraph,
    behavior: &str,
    algorithm: super::costmap::AlgorithmName,
) -> anyhow::Result<(CostMap, MapRequest)> {
    let request = options(algorithm).request(behavior, None)?;
    Ok((compute(graph, &request)?.map, request))
}

/// Mean seconds over reachable cells in the agent's row and the rows beside
/// it, ahead (+x) or behind (−x), at the same distances on both sides; and
/// cells reached.
fn map_summary(map: &CostMap, request: &MapRequest) -> Value {
    let [c0, r0] = map.grid.origin;
    let reach = c0.min(map.grid.cells_x - 1 - c0);
    let side = |ahead: bool| {
        let values: Vec<f64> = (0..map.grid.cells_y)
            .flat_map(|row| (0..map.grid.cells_x).map(move |col| (col, row)))
            .filter(|&(col, row)| {
                let d = col.abs_diff(c0);
                (if ahead { col > c0 } else { col < c0 }) && d <= reach && row.abs_diff(r0) <= 1
            })
            .filter_map(|(col, row)| map.seconds(col, row))
            .collect();
        (!values.is_empty()).then(|| round(values.iter().sum::<f64>() / values.len() as f64, 3))
    };
    json!({
        "algorithm": request.algorithm.name(),
        "cells_reached": map.reached(),
        "cells": map.grid.len(),
        "mean_s_ahead": side(true),
        "mean_s_behind": side(false),
    })
}

pub fn run(args: &DemoArgs) -> anyhow::Result<()> {
    use super::costmap::AlgorithmName::{Exact, Grassfire};
    let out = &args.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;

    let walk_clips = sample_clips("cmu-16", "walk")?;
    let run_clips = sample_clips("cmu-16", "run")?;
    let inspected = walk_clips
        .iter()
        .chain(&run_clips)
        .map(|c| Ok(summary(&load_clip(&c.path, None, Reading::default(), &Limits::default())?)))
        .collect::<anyhow::Result<Vec<_>>>()?;

    let (walk_graph, walk_path, walk_summary) = graph(out, "soldier/walk", &walk_clips)?;
    let (run_graph, _, run_summary) = graph(out, "soldier/run", &run_clips)?;
    let (sneak_graph, _, sneak_summary) =
        graph(out, "sneaker", &sample_clips("cmu-17-sneak", "sneak")?)?;
    let (_, dribble_path, dribble_summary) =
        graph(out, "forward", &sample_clips("cmu-06-dribble", "dribble")?)?;

    let (walk_fire, walk_fire_req) = map(&walk_graph, "walk", Grassfire)?;
    let (walk, walk_req) = map(&walk_graph, "walk", Exact)?;
    let (run, run_req) = map(&run_graph, "run", Exact)?;
    let soldier_png = out.join("soldier.png");
    write_png(
        &soldier_png,
        &[
            Panel { title: "grassfire (walk)", map: &walk_fire, obstacles: &[] },
            Panel { title: "walk", map: &walk, obstacles: &[] },
            Panel { title: "run", map: &run, obstacles: &[] },
        ],
    )?;
    let (sneak_fire, sneak_fire_req) = map(&sneak_graph, "sneak", Grassfire)?;
    let (sneak, sneak_req) = map(&sneak_graph, "sneak", Exact)?;
    let sneak_png = out.join("sneak.png");
    write_png(
        &sneak_png,
        &[
            Panel { title: "grassfire (sneak)", map: &sneak_fire, obstacles: &[] },
            Panel { title: "sneak", map: &sneak, obstacles: &[] },
        ],
    )?;

    // The forward dribbles toward a basket 8 m ahead; a defender (the
    // soldier, walking: the capture's dribble is slow, and a runner would
    // take every cell but the dribbler's own) stands by the basket facing
    // him.
    let dribbler = ActorArg {
        graph: dribble_path,
        behavior: "dribble".into(),
        pose: GroundPose::new(0.0, 0.0, 0.0),
        motion: None,
    };
    let defender = ActorArg {
        graph: walk_path,
        behavior: "walk".into(),
        pose: GroundPose::new(8.0, 1.5, 180f64.to_radians()),
        motion: None,
    };
    let params = ReachParams {
        action_s: 0.5,
        margin_s: 0.2,
        scoring: Scoring::NearTarget { x: 8.0, y: 0.0 },
    };
    let defenders = std::slice::from_ref(&defender);
    let scene = situation(
        &dribbler,
        defenders,
        &options(Exact),
        params,
        Rule::Deterministic,
        DEFAULT_SPREAD_S,
    )?;
    let (reach_first, maps) = reach(&scene)?;
    let reach_png = out.join("reach.png");
    write_reach_png(&reach_png, &scene, &maps, &reach_first)?;

    let mut reach_summary = reach_json(&reach_first);
    reach_summary["qualifying_cells"] = json!(reach_first.cells.len());
    if let Some(cells) = reach_summary.get_mut("cells").and_then(Value::as_array_mut) {
        cells.truncate(5);
    }
    let result = json!({
        "clips": inspected,
        "graphs": {
            "soldier/walk": walk_summary,
            "soldier/run": run_summary,
            "sneaker": sneak_summary,
            "forward": dribble_summary,
        },
        "maps": {
            "soldier/walk grassfire": map_summary(&walk_fire, &walk_fire_req),
            "soldier/walk": map_summary(&walk, &walk_req),
            "soldier/run": map_summary(&run, &run_req),
            "sneaker grassfire": map_summary(&sneak_fire, &sneak_fire_req),
            "sneaker": map_summary(&sneak, &sneak_req),
        },
        "reach_first": reach_summary,
        "pictures": [soldier_png.display().to_string(), sneak_png.display().to_string(), reach_png.display().to_string()],
    });
    let summary_path = out.join("summary.json");
    std::fs::write(&summary_path, serde_json::to_string_pretty(&result)?)
        .with_context(|| format!("writing {}", summary_path.display()))?;
    match Output::from_flag(args.json) {
        Output::Json => Output::Json.print(&result),
        Output::Text => print_story(&result, &summary_path),
    }
}

fn print_story(result: &Value, summary_path: &Path) -> anyhow::Result<()> {
    outln!("clips (CMU subjects 16, 17, 6 in samples/):")?;
    for c in result["clips"].as_array().into_iter().flatten() {
        outln!(
            "  {:<10} {:>4} frames {:>5.2} s  height {:.2} m  path {:>4.2} m  {:>4.2} m/s  turn {:>+7.1}°  {}",
            c["clip"].as_str().unwrap_or("?"),
            c["frames"],
            c["duration_s"].as_f64().unwrap_or(0.0),
            c["height_m"].as_f64().unwrap_or(0.0),
            c["root_path_m"].as_f64().unwrap_or(0.0),
            c["mean_speed_mps"].as_f64().unwrap_or(0.0),
            c["heading_change_deg"].as_f64().unwrap_or(0.0),
            c["labels"]
                .as_array()
                .map(|l| l.iter().filter_map(Value::as_str).collect::<Vec<_>>().join(","))
                .unwrap_or_default(),
        )?;
    }
    outln!("graphs:")?;
    for (name, g) in result["graphs"].as_object().into_iter().flatten() {
        outln!(
            "  {name:<13} {:>5} frames  {:>4} nodes  {:>5} edges  {:>4} transitions  {:>3.0}% kept  build {:.2} s",
            g["frames"],
            g["nodes"],
            g["edges"],
            g["transitions"],
            g["scc_fraction"].as_f64().unwrap_or(0.0) * 100.0,
            g["seconds"]
                .as_object()
                .map(|s| s.values().filter_map(Value::as_f64).sum::<f64>())
                .unwrap_or(0.0),
        )?;
    }
    outln!(
        "cost maps ({PAPER_SIZE_M} m square, {PAPER_CELLS}×{PAPER_CELLS} cells; mean seconds to cells beside the agent's row):"
    )?;
    for (name, m) in result["maps"].as_object().into_iter().flatten() {
        let s = |v: &Value| v.as_f64().map_or("unreachable".to_string(), |s| format!("{s:.2} s"));
        outln!(
            "  {name:<24} reached {:>3}/{}  ahead {:>11}  behind {:>11}",
            m["cells_reached"],
            m["cells"],
            s(&m["mean_s_ahead"]),
            s(&m["mean_s_behind"])
        )?;
    }
    let r = &result["reach_first"];
    outln!(
        "reach first (dribbler at the origin facing a basket 8 m ahead, walking defender at (8, 1.5) facing him, T = 0.5 s, ε = 0.2 s):"
    )?;
    outln!("  {} cells where the dribbler arrives first", r["qualifying_cells"])?;
    if let Some(best) = r["best"].as_object() {
        outln!(
            "  best: ({:.2}, {:.2}) m, dribbler {:.2} s, defender {}",
            best["x"].as_f64().unwrap_or(0.0),
            best["y"].as_f64().unwrap_or(0.0),
            best["self_s"].as_f64().unwrap_or(0.0),
            best["opponent_s"]
                .as_f64()
                .map_or("cannot get there".to_string(), |s| format!("{s:.2} s")),
        )?;
    }
    for p in result["pictures"].as_array().into_iter().flatten() {
        outln!("wrote {}", p.as_str().unwrap_or("?"))?;
    }
    outln!("wrote {}", summary_path.display())
}
