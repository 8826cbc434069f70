//! `motioncost graph build|show|report`: motion graphs from clips, and
//! what a built graph holds (the capability report is in
//! [`super::graph_report`]).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use serde_json::{Value, json};

use super::clips::{ClipArg, ReadArgs, Reading, load_all};
use super::output::{Output, round, warn};
use motioncost::Control;
use motioncost::graph::build::{BuildParams, BuildReport, build, prepare};
use motioncost::graph::coverage::Coverage;
use motioncost::graph::distance::Threshold;
use motioncost::graph::{EdgeKind, Endurance, MotionGraph, format};

#[derive(Debug, Subcommand)]
pub enum GraphCommand {
    /// Build a motion graph from clips.
    Build(BuildArgs),
    /// Summarise a built graph.
    Show(ShowArgs),
    /// What a built graph can do per behavior: envelopes, clips kept and
    /// dropped, reachable area within 2, 5 and 10 s, asymmetry.
    Report(super::graph_report::ReportArgs),
}

#[derive(Debug, Args)]
pub struct BuildArgs {
    /// Agent class, e.g. soldier.
    #[arg(long)]
    pub class: String,
    /// ASF skeleton for AMC clips (default: SUBJECT.asf beside each clip).
    #[arg(long)]
    pub skeleton: Option<PathBuf>,
    #[command(flatten)]
    pub read: ReadArgs,
    /// Clips: PATH or PATH=LABEL[,LABEL…]; a PATH.labels sidecar adds labels.
    #[arg(required = true, value_name = "CLIP")]
    pub clips: Vec<String>,
    /// Where to write the graph.
    #[arg(long)]
    pub out: PathBuf,
    /// Graph frame rate.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Transition window, frames.
    #[arg(long, default_value_t = 10)]
    pub window: usize,
    /// Transition threshold as a percentile of all window distances.
    #[arg(long, conflicts_with = "threshold")]
    pub threshold_percentile: Option<f64>,
    /// Transition threshold as an absolute window distance (m², summed).
    #[arg(long)]
    pub threshold: Option<f64>,
    /// Each clip also enters the graph reflected left ↔ right.
    #[arg(long)]
    pub mirror: bool,
    #[command(flatten)]
    pub endurance: EnduranceArgs,
    #[arg(long)]
    pub json: bool,
}

/// How a class tires, for `graph build`, `validate` and `client class
/// put` alike: a preset, or the critical-speed model's settings (the flags
/// are the settings' names, so an error names the flag). None of them: it
/// never tires.
#[derive(Debug, Clone, Default, Args)]
pub struct EnduranceArgs {
    /// An endurance preset: `soldier` (a soldier under load; README,
    /// "Endurance").
    #[arg(
        long,
        value_name = "PRESET",
        value_parser = endurance_preset,
        conflicts_with_all = ["critical_speed_mps", "reserve_m", "recovery_tau_s"]
    )]
    pub endurance: Option<Endurance>,
    /// The class tires: the fastest root ground speed it can hold for
    /// ever, m/s (with --reserve-m).
    #[arg(long, value_name = "M_PER_S", requires = "reserve_m", allow_hyphen_values = true)]
    pub critical_speed_mps: Option<f64>,
    /// The meters it can run above --critical-speed-mps when fresh.
    #[arg(
        long,
        value_name = "METERS",
        requires = "critical_speed_mps",
        allow_hyphen_values = true
    )]
    pub reserve_m: Option<f64>,
    /// Its recovery time constant at rest, seconds (default --reserve-m
    /// over --critical-speed-mps).
    #[arg(long, value_name = "SECONDS", requires = "reserve_m", allow_hyphen_values = true)]
    pub recovery_tau_s: Option<f64>,
}

impl EnduranceArgs {
    /// The endurance these flags describe, checked; `None` without them.
    pub fn endurance(&self) -> anyhow::Result<Option<Endurance>> {
        let endurance = match (self.endurance, self.critical_speed_mps, self.reserve_m) {
            (Some(preset), ..) => preset,
            (None, Some(critical_speed_mps), Some(reserve_m)) => {
                Endurance { critical_speed_mps, reserve_m, recovery_tau_s: self.recovery_tau_s }
            }
            // clap asks for the two together.
            _ => return Ok(None),
        };
        if let Err(bad) = endurance.validate() {
            let flag = bad.field.trim_start_matches("endurance.").replace('_', "-");
            bail!("--{flag}: must be finite and positive");
        }
        Ok(Some(endurance))
    }
}

fn endurance_preset(name: &str) -> Result<Endurance, String> {
    Endurance::preset(name).ok_or_else(|| format!("no preset {name:?} (there is: soldier)"))
}

#[derive(Debug, Args)]
pub struct ShowArgs {
    pub graph: PathBuf,
    #[arg(long)]
    pub json: bool,
}

pub fn run(command: GraphCommand) -> anyhow::Result<()> {
    match command {
        GraphCommand::Build(args) => {
            let summary = build_command(&args)?;
            Output::from_flag(args.json).print(&summary)?;
        }
        GraphCommand::Show(args) => {
            let graph = read_graph(&args.graph)?;
            Output::from_flag(args.json).print(&describe(&graph))?;
        }
        GraphCommand::Report(args) => super::graph_report::run(&args)?,
    }
    Ok(())
}

fn build_command(args: &BuildArgs) -> anyhow::Result<Value> {
    let reading = args.read.reading()?;
    let clip_args =
        args.clips.iter().map(|c| ClipArg::parse(c)).collect::<anyhow::Result<Vec<_>>>()?;
    let threshold = match (args.threshold, args.threshold_percentile) {
        (Some(d), _) => Threshold::Absolute(d),
        (None, Some(p)) => Threshold::Percentile(p),
        (None, None) => BuildParams::default().threshold,
    };
    let params = BuildParams {
        class: args.class.clone(),
        fps: args.fps,
        window: args.window,
        threshold,
        mirror: args.mirror,
        endurance: args.endurance.endurance()?,
        ..BuildParams::default()
    };
    let (graph, report) = build_from_files(&clip_args, args.skeleton.as_deref(), reading, &params)?;
    let warnings: Vec<String> = report.warnings.iter().map(ToString::to_string).collect();
    warn(&format!("class {}", args.class), &warnings);
    let started = Instant::now();
    std::fs::write(&args.out, format::to_bytes(&graph))
        .with_context(|| format!("writing {}", args.out.display()))?;
    let mut summary = build_summary(&graph, &report);
    summary["seconds"]["write"] = json!(round(started.elapsed().as_secs_f64(), 4));
    summary["out"] = json!(args.out.display().to_string());
    Ok(summary)
}

/// Loads clips and builds their graph; the report's first stage is `load`.
pub fn build_from_files(
    clips: &[ClipArg],
    skeleton: Option<&Path>,
    reading: Reading,
    params: &BuildParams,
) -> anyhow::Result<(MotionGraph, BuildReport)> {
    let started = Instant::now();
    let loaded = load_all(clips, skeleton, reading)?;
    let params = params.validate()?;
    let (prepared, behaviors) = prepare(&loaded, &params)?;
    let load_s = started.elapsed().as_secs_f64();
    let (graph, mut report) = build(&prepared, behaviors, &params, &Control::new())?;
    report.seconds.insert(0, ("load".into(), load_s));
    Ok((graph, report))
}

/// Reads a graph file.
pub fn read_graph(path: &Path) -> anyhow::Result<MotionGraph> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    format::from_bytes(&bytes).with_context(|| format!("{} is not a usable graph", path.display()))
}

/// What `graph build` prints.
#[must_use]
pub fn build_summary(graph: &MotionGraph, report: &BuildReport) -> Value {
    let mut summary = describe(graph);
    summary["frames"] = json!(report.frames);
    summary["windows"] = json!(report.windows);
    summary["transitions"] = json!(report.transitions_kept);
    summary["transitions_found"] = json!(report.transitions);
    summary["threshold"] = json!(round(report.threshold, 6));
    if report.thresholds.len() > 1 {
        let per_group: serde_json::Map<String, Value> =
            report.thresholds.iter().map(|(g, t)| (g.clone(), json!(round(*t, 6)))).collect();
        summary["thresholds"] = Value::Object(per_group);
    }
    summary["scc_fraction"] = json!(round(report.scc_fraction, 4));
    summary["coverage"] = coverage(&report.coverage);
    let seconds: serde_json::Map<String, Value> =
        report.seconds.iter().map(|(stage, s)| (stage.clone(), json!(round(*s, 4)))).collect();
    summary["seconds"] = Value::Object(seconds);
    summary["warnings"] =
        json!(report.warnings.iter().map(ToString::to_string).collect::<Vec<_>>());
    summary
}

/// Frames kept per behavior and per clip, and the clips pruning dropped.
fn coverage(coverage: &Coverage) -> Value {
    let behaviors: serde_json::Map<String, Value> = coverage
        .behaviors
        .iter()
        .map(|b| (b.name.clone(), json!({ "frames": b.frames, "kept": b.kept })))
        .collect();
    let clips: Vec<Value> = coverage
        .clips
        .iter()
        .map(|c| json!({ "clip": c.name, "frames": c.frames, "kept": c.kept }))
        .collect();
    json!({ "behaviors": behaviors, "clips": clips, "dropped_clips": coverage.dropped_clips })
}

/// What `graph show` prints: sizes and per-behavior counts.
#[must_use]
pub fn describe(graph: &MotionGraph) -> Value {
    let transitions =
        graph.edges.iter().filter(|e| matches!(e.kind, EdgeKind::Transition { .. })).count();
    let behaviors: serde_json::Map<String, Value> = graph
        .behaviors
        .iter()
        .enumerate()
        .map(|(b, name)| {
            let edges = graph.edges.iter().filter(|e| e.has_label(b)).count();
            let frames = graph.frames_with(b);
            let top_speed = graph
                .edges
                .iter()
                .filter(|e| e.has_label(b))
                .map(|e| e.max_speed)
                .fold(0.0, f64::max);
            (
                name.clone(),
                json!({
                    "edges": edges,
                    "frames": frames,
                    "seconds": round(frames as f64 / graph.fps, 3),
                    "top_speed_mps": round(top_speed, 3),
                }),
            )
        })
        .collect();
    json!({
        "class": graph.class,
        "fps": graph.fps,
        "window": graph.window,
        "clips": graph.clips.len(),
        "nodes": graph.nodes.len(),
        "edges": graph.edges.len(),
        "transitions": transitions,
        "mirror": graph.mirror,
        "endurance": graph.endurance.as_ref().map(endurance_json),
        "behaviors": behaviors,
    })
}

/// An endurance as `graph show --json` lists it (its time constant null
/// when defaulted), and `client graph` too.
#[must_use]
pub fn endurance_json(e: &Endurance) -> Value {
    json!({
        "critical_speed_mps": e.critical_speed_mps,
        "reserve_m": e.reserve_m,
        "recovery_tau_s": e.recovery_tau_s,
    })
}
