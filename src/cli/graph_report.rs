//! `motioncost graph report`: a built graph's capability report, as a
//! table for people, JSON for machines and optionally a PNG sheet.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use serde_json::{Value, json};

use super::graph::read_graph;
use super::output::{Output, emit, round};
use motioncost::Control;
use motioncost::capability::envelope::{Envelope, WINDOW_S};
use motioncost::capability::render_sheet;
use motioncost::capability::report::{ASYMMETRY_M, BehaviorReport, GraphReport, report};
use motioncost::costmap::{GridSpec, MapLimits};
use motioncost::graph::coverage::FramesKept;

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// A graph file from `graph build`.
    pub graph: PathBuf,
    /// A behavior to report (repeatable; default: every behavior).
    #[arg(long = "behavior")]
    pub behaviors: Vec<String>,
    /// Write the report's PNG sheet.
    #[arg(long)]
    pub png: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &ReportArgs) -> anyhow::Result<()> {
    let graph = read_graph(&args.graph)?;
    let started = Instant::now();
    let report = report(&graph, &args.behaviors, &MapLimits::default(), &Control::new())
        .with_context(|| format!("capability report of {}", args.graph.display()))?;
    let seconds = started.elapsed().as_secs_f64();
    if let Some(path) = &args.png {
        let mut bytes = Vec::new();
        render_sheet(&report, &mut bytes)
            .with_context(|| format!("drawing the sheet for {}", path.display()))?;
        std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))?;
    }
    if args.json {
        let mut value = report_json(&report, &reach_grids_m(&report));
        value["seconds"] = json!(round(seconds, 3));
        Output::Json.print(&value)
    } else {
        emit(&table(&report))
    }
}

fn envelope(e: Option<Envelope>) -> Value {
    e.map_or(
        Value::Null,
        |e| json!({ "min": round(e.min, 3), "median": round(e.median, 3), "max": round(e.max, 3) }),
    )
}

fn clips(rows: &[FramesKept]) -> Vec<Value> {
    rows.iter().map(|c| json!({ "clip": c.name, "frames": c.frames, "kept": c.kept })).collect()
}

/// Each behavior's reach map as the JSON gives it: its cells' side and
/// its own side, meters; `None` for a behavior that cannot loop.
#[must_use]
pub fn reach_grids_m(report: &GraphReport) -> Vec<Option<[f64; 2]>> {
    let sides = |g: GridSpec| [g.cell_size_m, g.cell_size_m * g.cells_x as f64];
    report.behaviors.iter().map(|b| b.reach_map.as_ref().map(|m| sides(m.grid))).collect()
}

fn behavior_json(b: &BehaviorReport, reach_grid_m: Option<[f64; 2]>) -> Value {
    let reach: Vec<Value> = b
        .reach
        .iter()
        .map(|r| json!({ "seconds": r.horizon_s, "area_m2": round(r.area_m2, 2), "clipped": r.clipped }))
        .collect();
    json!({
        "behavior": b.behavior,
        "frames": b.frames,
        "clips": clips(&b.clips),
        "dropped_clips": b.dropped_clips,
        "speed_mps": envelope(b.envelopes.map(|e| e.speed_mps)),
        "turn_rate_rad_per_s": envelope(b.envelopes.map(|e| e.turn_rate_rad_per_s)),
        "reach": reach,
        "reach_cell_m": reach_grid_m.map(|[cell, _]| round(cell, 4)),
        "reach_side_m": reach_grid_m.map(|[_, side]| round(side, 2)),
        "truncated": b.truncated,
        "behind_s": b.behind_s.map(|s| round(s, 3)),
        "ahead_s": b.ahead_s.map(|s| round(s, 3)),
        "asymmetry": b.asymmetry().map(|a| round(a, 3)),
    })
}

/// What `graph report --json` prints; `reach_grids_m` as
/// [`reach_grids_m`] gives them, one per behavior (a report from the
/// server carries them instead of its maps).
#[must_use]
pub fn report_json(report: &GraphReport, reach_grids_m: &[Option<[f64; 2]>]) -> Value {
    let behaviors: Vec<Value> = report
        .behaviors
        .iter()
        .enumerate()
        .map(|(i, b)| behavior_json(b, reach_grids_m.get(i).copied().flatten()))
        .collect();
    json!({
        "class": report.class,
        "fps": report.fps,
        "envelope_window_s": WINDOW_S,
        "asymmetry_m": ASYMMETRY_M,
        "clips": clips(&report.clips),
        "dropped_clips": report.dropped_clips,
        "behaviors": behaviors,
    })
}

/// The readable table `graph report` prints by default.
#[must_use]
pub fn table(report: &GraphReport) -> String {
    let (frames, kept) = report.clips.iter().fold((0, 0), |(f, k), c| (f + c.frames, k + c.kept));
    let dropped = if report.dropped_clips.is_empty() {
        "none".to_string()
    } else {
        report.dropped_clips.join(", ")
    };
    let mut out = format!(
        "{} ({} Hz): {} clips, {kept} of {frames} frames kept; dropped clips: {dropped}\n\n",
        report.class,
        report.fps,
        report.clips.len()
    );
    out.push_str(&format!(
        "{:<10} {:>7}  {:<20}  {:<22}  {:<22}  {ASYMMETRY_M:.0} m behind/ahead (s)\n",
        "behavior",
        "frames",
        "speed m/s min/med/max",
        "turn rad/s min/med/max",
        "reach m2 2/5/10 s",
    ));
    let three = |e: Option<Envelope>| {
        e.map_or("-".to_string(), |e| format!("{:.2}/{:.2}/{:.2}", e.min, e.median, e.max))
    };
    let seconds = |s: Option<f64>| s.map_or("unreachable".to_string(), |s| format!("{s:.2}"));
    for b in &report.behaviors {
        let reach = if b.reach.is_empty() {
            "cannot loop".to_string()
        } else {
            let areas: Vec<String> = b
                .reach
                .iter()
                .map(|r| format!("{:.0}{}", r.area_m2, if r.clipped { "+" } else { "" }))
                .collect();
            areas.join("/")
        };
        let asymmetry = match b.asymmetry() {
            Some(a) => format!("{}/{} = {a:.2}", seconds(b.behind_s), seconds(b.ahead_s)),
            None if b.reach.is_empty() => "-".to_string(),
            None => format!("{}/{}", seconds(b.behind_s), seconds(b.ahead_s)),
        };
        out.push_str(&format!(
            "{:<10} {:>7}  {:<20}  {:<22}  {:<22}  {asymmetry}\n",
            b.behavior,
            b.frames,
            three(b.envelopes.map(|e| e.speed_mps)),
            three(b.envelopes.map(|e| e.turn_rate_rad_per_s)),
            reach,
        ));
    }
    out.push_str(&format!(
        "\nspeed and turn rate over {WINDOW_S} s windows, turn left +; reach `+`: touches the map's edge (a lower bound)\n"
    ));
    if report.behaviors.iter().any(|b| b.truncated) {
        out.push_str("some maps hit the search's memory budget: their areas are lower bounds\n");
    }
    for b in report.behaviors.iter().filter(|b| !b.dropped_clips.is_empty()) {
        out.push_str(&format!(
            "{}: clips it cannot use: {}\n",
            b.behavior,
            b.dropped_clips.join(", ")
        ));
    }
    out
}
