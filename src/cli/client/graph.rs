//! `client graph`: a built class's graph as the server describes it (the
//! local `graph show` keys, plus versions and variants), with
//! `--capability` its capability report (the local `graph report` keys and
//! table) and with `--png` the report's sheet, drawn by the server.
//!
//! The report arrives as its figures, not its maps, so it becomes the
//! library's [`GraphReport`] without them (and each behavior's reach grid
//! beside it) for the local printers.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;
use serde_json::{Value, json};

use super::Channel;
use super::status::status_error;
use crate::cli::graph::endurance_json;
use crate::cli::graph_report::{report_json, table};
use crate::cli::output::{Output, emit, round, text};
use motioncost::capability::{BehaviorReport, Envelope, GraphReport, MotionEnvelopes, ReachArea};
use motioncost::graph::Endurance;
use motioncost::graph::coverage::FramesKept;
use motioncost::service::pb;
use pb::graph_service_client::GraphServiceClient;

/// Largest GetGraph answer accepted: every graph's sheet fits.
const MAX_GRAPH_BYTES: usize = 64 * 1024 * 1024;

#[derive(Debug, Args)]
pub struct GraphArgs {
    /// The class, e.g. soldier.
    pub name: String,
    /// One of the class's variants (e.g. wounded); default the class's own
    /// graph.
    #[arg(long, default_value = "")]
    pub variant: String,
    /// Add the capability report, as `graph report`: envelopes, reach
    /// within 2, 5 and 10 s, asymmetry (its maps take seconds the first
    /// time, then come from the server's cache).
    #[arg(long)]
    pub capability: bool,
    /// Write the capability report's sheet (PNG), drawn by the server.
    #[arg(long, value_name = "FILE")]
    pub png: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

pub async fn run(channel: Channel, args: &GraphArgs) -> anyhow::Result<()> {
    let mut client = GraphServiceClient::new(channel).max_decoding_message_size(MAX_GRAPH_BYTES);
    let request = pb::GetGraphRequest {
        class_name: args.name.clone(),
        capability: args.capability || args.png.is_some(),
        capability_png: args.png.is_some(),
    };
    let graph = client
        .get_graph(request)
        .await
        .map_err(status_error)
        .with_context(|| format!("getting the graph of class {:?}", args.name))?
        .into_inner();
    let Some(summary) = graph.graphs.iter().find(|g| g.variant == args.variant) else {
        let variants: Vec<&str> =
            graph.graphs.iter().map(|g| g.variant.as_str()).filter(|v| !v.is_empty()).collect();
        let variants = if variants.is_empty() { "none".into() } else { variants.join(", ") };
        bail!("class {:?} has no variant {:?} (its variants: {variants})", args.name, args.variant);
    };
    let class = model_name(&graph.class_name, &summary.variant);
    if let Some(path) = &args.png {
        let sheet = summary.capability.as_ref().map(|c| c.png.as_slice()).unwrap_or_default();
        if sheet.is_empty() {
            bail!("the server sent no capability sheet for {class}");
        }
        std::fs::write(path, sheet).with_context(|| format!("writing {}", path.display()))?;
    }
    let mut description = graph_json(&graph, summary);
    let capability = match (&summary.capability, args.capability) {
        (Some(c), true) => Some(capability_report(&class, summary.fps, c)),
        (None, true) => bail!("the server sent no capability report for {class}"),
        _ => None,
    };
    let output = Output::from_flag(args.json);
    match (output, capability) {
        (Output::Json, Some((report, grids))) => {
            description["capability"] = report_json(&report, &grids);
            output.print(&description)
        }
        (Output::Text, Some((report, _))) => {
            emit(&format!("{}\n{}", text(&description), table(&report)))
        }
        (_, None) => output.print(&description),
    }
}

/// `CLASS` or `CLASS/VARIANT`.
fn model_name(class: &str, variant: &str) -> String {
    if variant.is_empty() { class.to_string() } else { format!("{class}/{variant}") }
}

/// One graph in the local `graph show` keys: sizes and per-behavior counts.
#[must_use]
pub fn summary_json(class: &str, g: &pb::GraphSummary) -> Value {
    let behaviors: serde_json::Map<String, Value> = g
        .behaviors
        .iter()
        .map(|b| {
            let summary = json!({
                "edges": b.edges,
                "frames": b.frames,
                "seconds": round(b.seconds, 3),
                "top_speed_mps": round(b.top_speed_mps, 3),
            });
            (b.name.clone(), summary)
        })
        .collect();
    json!({
        "class": class,
        "fps": g.fps,
        "window": g.window,
        "clips": g.clips,
        "nodes": g.nodes,
        "edges": g.edges,
        "transitions": g.transitions,
        "mirror": g.mirror,
        "endurance": g.endurance.as_ref().map(|e| endurance_json(&endurance_of(e))),
        "behaviors": behaviors,
    })
}

/// An endurance the server sent, as the library's (for the local JSON).
#[must_use]
pub fn endurance_of(e: &pb::Endurance) -> Endurance {
    Endurance {
        critical_speed_mps: e.critical_speed_mps,
        reserve_m: e.reserve_m,
        recovery_tau_s: e.recovery_tau_s,
    }
}

/// What `client graph` prints of `summary`, one of `graph`'s graphs: the
/// `graph show` keys, the versions (built, and the class's current one),
/// the graph's digest, the class's variants and its build's warnings.
fn graph_json(graph: &pb::Graph, summary: &pb::GraphSummary) -> Value {
    let variants: Vec<&str> =
        graph.graphs.iter().map(|g| g.variant.as_str()).filter(|v| !v.is_empty()).collect();
    let mut value = json!({
        "class": graph.class_name,
        "variant": (!summary.variant.is_empty()).then_some(&summary.variant),
        "version": graph.version,
        "class_version": graph.class_version,
    });
    if let (Some(value), Value::Object(shown)) =
        (value.as_object_mut(), summary_json(&graph.class_name, summary))
    {
        value.extend(shown);
    }
    value["digest"] = json!(summary.digest);
    value["variants"] = json!(variants);
    value["warnings"] =
        json!(graph.report.as_ref().map(|r| r.warnings.clone()).unwrap_or_default());
    value
}

/// The server's report as the library's, without its maps, and each
/// behavior's reach grid (cell side and map side, m) for the JSON.
fn capability_report(
    class: &str,
    fps: f64,
    c: &pb::CapabilityReport,
) -> (GraphReport, Vec<Option<[f64; 2]>>) {
    let frames_kept = |clips: &[pb::ClipCoverage]| -> Vec<FramesKept> {
        clips
            .iter()
            .map(|c| FramesKept { name: c.clip.clone(), frames: c.frames, kept: c.kept })
            .collect()
    };
    let envelope = |e: &pb::Envelope| Envelope { min: e.min, median: e.median, max: e.max };
    let behavior = |b: &pb::BehaviorCapability| BehaviorReport {
        behavior: b.behavior.clone(),
        frames: b.frames,
        clips: frames_kept(&b.clips),
        dropped_clips: b.dropped_clips.clone(),
        envelopes: match (&b.speed_mps, &b.turn_rate_rad_per_s) {
            (Some(speed), Some(turn)) => Some(MotionEnvelopes {
                speed_mps: envelope(speed),
                turn_rate_rad_per_s: envelope(turn),
                // Not sent, and not printed.
                samples: 0,
            }),
            _ => None,
        },
        reach: b
            .reach
            .iter()
            .map(|r| ReachArea { horizon_s: r.seconds, area_m2: r.area_m2, clipped: r.clipped })
            .collect(),
        reach_map: None,
        truncated: b.truncated,
        behind_s: b.behind_s,
        ahead_s: b.ahead_s,
    };
    let report = GraphReport {
        class: class.to_string(),
        fps,
        clips: frames_kept(&c.clips),
        dropped_clips: c.dropped_clips.clone(),
        behaviors: c.behaviors.iter().map(behavior).collect(),
    };
    let grids = c
        .behaviors
        .iter()
        .map(|b| (!b.reach.is_empty()).then_some([b.reach_cell_m, b.reach_side_m]))
        .collect();
    (report, grids)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_served_report_prints_as_the_local_one() {
        let served = pb::CapabilityReport {
            clips: vec![pb::ClipCoverage { clip: "16_35.amc".into(), frames: 40, kept: 30 }],
            behaviors: vec![
                pb::BehaviorCapability {
                    behavior: "run".into(),
                    frames: 30,
                    speed_mps: Some(pb::Envelope { min: 1.0, median: 2.0, max: 3.0 }),
                    turn_rate_rad_per_s: Some(pb::Envelope { min: -1.0, median: 0.0, max: 1.0 }),
                    reach: vec![pb::ReachArea { seconds: 2.0, area_m2: 12.5, clipped: true }],
                    reach_cell_m: 0.5,
                    reach_side_m: 15.5,
                    behind_s: Some(3.0),
                    ahead_s: Some(1.5),
                    ..pb::BehaviorCapability::default()
                },
                pb::BehaviorCapability { behavior: "jump".into(), ..Default::default() },
            ],
            ..pb::CapabilityReport::default()
        };
        let (report, grids) = capability_report("soldier", 30.0, &served);
        let v = report_json(&report, &grids);
        let run = &v["behaviors"][0];
        assert_eq!(run["asymmetry"], json!(2.0));
        assert_eq!(run["reach_side_m"], json!(15.5));
        assert_eq!(run["speed_mps"]["median"], json!(2.0));
        assert_eq!(v["behaviors"][1]["reach_cell_m"], Value::Null);
        let t = table(&report);
        assert!(
            t.contains("1.00/2.00/3.00") && t.contains("12+") && t.contains("cannot loop"),
            "{t}"
        );
    }
}
