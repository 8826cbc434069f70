//! `client build`: builds a class's motion graph on the server, with a
//! progress bar on a terminal, and prints what the local `graph build`
//! prints (the same keys) plus the class version the graph was built from
//! and, under `build`, whether the build was incremental (`--full` asks
//! for a full one).

use super::Channel;
use anyhow::{Context, bail};
use clap::Args;
use serde_json::{Value, json};

use super::graph::summary_json;
use super::progress::Progress;
use super::status::status_error;
use crate::cli::output::{Output, round, warn};
use motioncost::service::pb;
use pb::build_graph_event::Event;
use pb::graph_service_client::GraphServiceClient;

#[derive(Debug, Args)]
pub struct BuildArgs {
    /// The class to build.
    pub name: String,
    /// Build every window pair and sample each behavior's threshold afresh,
    /// instead of starting from the class's last build.
    #[arg(long)]
    pub full: bool,
    #[arg(long)]
    pub json: bool,
}

pub async fn run(channel: Channel, args: &BuildArgs) -> anyhow::Result<()> {
    let mut client = GraphServiceClient::new(channel);
    let context = || format!("building class {:?}", args.name);
    let request = pb::BuildGraphRequest { class_name: args.name.clone(), full: args.full };
    let mut events =
        client.build_graph(request).await.map_err(status_error).with_context(context)?.into_inner();
    let progress = Progress::new(&format!("build {}", args.name));
    while let Some(event) = events.message().await.map_err(status_error).with_context(context)? {
        match event.event {
            Some(Event::Progress(p)) => progress.update(&p),
            Some(Event::Graph(graph)) => {
                progress.finish();
                let warnings = graph.report.as_ref().map(|r| r.warnings.as_slice()).unwrap_or(&[]);
                warn(&format!("class {}", args.name), warnings);
                return Output::from_flag(args.json).print(&build_json(&graph)?);
            }
            None => {}
        }
    }
    bail!("{}: the server ended the stream without a graph", context())
}

/// The local `graph build` keys from a built graph, plus `version`.
pub fn build_json(graph: &pb::Graph) -> anyhow::Result<Value> {
    let Some(own) = graph.graphs.iter().find(|g| g.variant.is_empty()) else {
        bail!("the server's graph of {:?} has no base graph", graph.class_name);
    };
    let report = graph.report.clone().unwrap_or_default();
    let covered: serde_json::Map<String, Value> = own
        .behaviors
        .iter()
        .map(|b| (b.name.clone(), json!({ "frames": b.frames_in_clips, "kept": b.frames_kept })))
        .collect();
    let clips: Vec<Value> = report
        .clips
        .iter()
        .map(|c| json!({ "clip": c.clip, "frames": c.frames, "kept": c.kept }))
        .collect();
    let seconds: serde_json::Map<String, Value> =
        report.seconds.iter().map(|s| (s.stage.clone(), json!(round(s.seconds, 4)))).collect();
    // The local `graph build` counts the transitions its build kept.
    let mut summary = summary_json(&graph.class_name, own);
    summary["transitions"] = json!(report.transitions_kept);
    summary["version"] = json!(graph.version);
    summary["frames"] = json!(report.frames);
    summary["windows"] = json!(report.windows);
    summary["transitions_found"] = json!(report.transitions_found);
    summary["threshold"] = json!(round(report.threshold_m2, 6));
    summary["scc_fraction"] = json!(round(report.scc_fraction, 4));
    summary["coverage"] =
        json!({ "behaviors": covered, "clips": clips, "dropped_clips": report.dropped_clips });
    summary["seconds"] = Value::Object(seconds);
    summary["warnings"] = json!(report.warnings);
    if report.thresholds.len() > 1 {
        let per_group: serde_json::Map<String, Value> = report
            .thresholds
            .iter()
            .map(|t| (t.group.clone(), json!(round(t.threshold_m2, 6))))
            .collect();
        summary["thresholds"] = Value::Object(per_group);
    }
    let variants: Vec<Value> = graph
        .graphs
        .iter()
        .filter(|g| !g.variant.is_empty())
        .map(|g| json!({ "variant": g.variant, "nodes": g.nodes, "edges": g.edges }))
        .collect();
    if !variants.is_empty() {
        summary["variants"] = json!(variants);
    }
    if let Some(i) = &graph.increment {
        summary["build"] = json!({
            "incremental": i.incremental,
            "full_reason": i.full_reason,
            "windows_added": i.windows_added,
            "windows_removed": i.windows_removed,
            "pairs_computed": i.pairs_computed,
            "thresholds_reused": i.thresholds_reused,
        });
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_of_the_local_build() {
        let graph = pb::Graph {
            class_name: "soldier".into(),
            version: 3,
            graphs: vec![pb::GraphSummary {
                fps: 30.0,
                window: 10,
                behaviors: vec![pb::BehaviorSummary {
                    name: "walk".into(),
                    frames: 300,
                    seconds: 10.0,
                    ..pb::BehaviorSummary::default()
                }],
                ..pb::GraphSummary::default()
            }],
            ..pb::Graph::default()
        };
        let v = build_json(&graph).unwrap();
        for key in [
            "class",
            "fps",
            "window",
            "clips",
            "nodes",
            "edges",
            "transitions",
            "behaviors",
            "frames",
            "windows",
            "transitions_found",
            "threshold",
            "scc_fraction",
            "coverage",
            "seconds",
            "warnings",
            "version",
        ] {
            assert!(v.get(key).is_some(), "no {key}");
        }
        assert_eq!(v["behaviors"]["walk"]["seconds"], json!(10.0));
        assert!(v.get("variants").is_none());
        assert!(build_json(&pb::Graph::default()).is_err());
    }
}
