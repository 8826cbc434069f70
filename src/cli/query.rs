//! `motioncost reach` and `motioncost select`: the planning queries a
//! simulator asks, answered from cost maps.

use std::collections::HashMap;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use serde_json::{Value, json};

use super::args::{ActorArg, parse_point, parse_pose};
use super::costmap::{MapOptions, compute, flag_error};
use super::graph::read_graph;
use super::output::{Output, round};
use motioncost::costmap::reach::{
    Contestant, DEFAULT_SPREAD_S, ReachFirst, ReachParams, Rule, Scoring, Situation,
};
use motioncost::costmap::render::reach_picture;
use motioncost::costmap::select::{Selection, plan_select, select_behavior};
use motioncost::costmap::{CostMap, CostMapError, MapLimits};
use motioncost::graph::MotionGraph;

#[derive(Debug, Args)]
pub struct ReachArgs {
    /// The agent: GRAPH:BEHAVIOR:x,y,heading (meters, degrees).
    #[arg(long = "self", allow_hyphen_values = true)]
    pub agent: String,
    /// An opponent: GRAPH:BEHAVIOR:x,y,heading (repeatable; the fastest counts).
    #[arg(long, required = true, allow_hyphen_values = true)]
    pub opponent: Vec<String>,
    #[command(flatten)]
    pub terms: ReachTerms,
    #[command(flatten)]
    pub map: MapOptions,
    /// Write the difference map (agent vs fastest opponent) as a PNG;
    /// with --sigma, the map of p_first.
    #[arg(long)]
    pub png: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

/// What counts as getting there first, shared by the local and client
/// `reach`.
#[derive(Debug, Clone, Args)]
pub struct ReachTerms {
    /// Seconds the agent needs at the spot to act (T_action).
    #[arg(long, default_value_t = 0.0)]
    pub action_time: f64,
    /// Seconds the agent must beat every opponent by (ε).
    #[arg(long, default_value_t = 0.0)]
    pub margin: f64,
    /// Score cells by closeness to this world point (e.g. the basket).
    #[arg(long, allow_hyphen_values = true)]
    pub target: Option<String>,
    /// Probabilistic reach first: arrival times get logistic noise of this
    /// standard deviation, seconds, for every actor (no value: each one's
    /// own, 0.45 s locally, each class's on a server). Every cell the
    /// agent reaches is listed with p_first, ranked by p_first × score.
    #[arg(long, value_name = "SECONDS", num_args = 0..=1, allow_negative_numbers = true)]
    pub sigma: Option<Option<f64>>,
}

impl ReachTerms {
    /// The `--target` point, if given.
    pub fn target(&self) -> anyhow::Result<Option<(f64, f64)>> {
        self.target.as_deref().map(|t| parse_point(t).context("--target")).transpose()
    }

    /// The rule `--sigma` asks for.
    #[must_use]
    pub fn rule(&self) -> Rule {
        if self.sigma.is_some() { Rule::Probabilistic } else { Rule::Deterministic }
    }

    /// Everyone's spread when the actors have no class of their own: the
    /// `--sigma` value, else Spearman's (the `p_first` a deterministic
    /// answer reports).
    #[must_use]
    pub fn local_spread_s(&self) -> f64 {
        self.sigma.flatten().unwrap_or(DEFAULT_SPREAD_S)
    }
}

#[derive(Debug, Args)]
pub struct SelectArgs {
    /// A graph file from `graph build`.
    pub graph: PathBuf,
    /// Start pose x,y,heading (meters, degrees).
    #[arg(long, allow_hyphen_values = true)]
    pub from: String,
    /// Goal point x,y (meters).
    #[arg(long, allow_hyphen_values = true)]
    pub to: String,
    /// Candidate behaviors, comma-separated.
    #[arg(long, value_delimiter = ',', required = true)]
    pub behaviors: Vec<String>,
    #[command(flatten)]
    pub map: MapOptions,
    #[arg(long)]
    pub json: bool,
}

/// Graph files read once each.
#[derive(Default)]
struct Graphs(HashMap<PathBuf, MotionGraph>);

impl Graphs {
    fn get(&mut self, path: &PathBuf) -> anyhow::Result<&MotionGraph> {
        if !self.0.contains_key(path) {
            let graph = read_graph(path)?;
            self.0.insert(path.clone(), graph);
        }
        Ok(&self.0[path])
    }
}

pub fn run_reach(args: &ReachArgs) -> anyhow::Result<()> {
    let agent = ActorArg::parse(&args.agent).context("--self")?;
    let opponents = args
        .opponent
        .iter()
        .map(|o| ActorArg::parse(o).context("--opponent"))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let scoring = match args.terms.target()? {
        Some((x, y)) => Scoring::NearTarget { x, y },
        None => Scoring::Uniform,
    };
    let params =
        ReachParams { action_s: args.terms.action_time, margin_s: args.terms.margin, scoring };
    let (rule, spread_s) = (args.terms.rule(), args.terms.local_spread_s());
    let situation = situation(&agent, &opponents, &args.map, params, rule, spread_s)?;
    let (result, maps) = reach(&situation)?;
    if let Some(png) = &args.png {
        write_reach_png(png, &situation, &maps, &result)?;
    }
    Output::from_flag(args.json).print(&reach_json(&result))
}

/// The situation the flags describe: the core's, over graph files.
pub fn situation(
    agent: &ActorArg,
    opponents: &[ActorArg],
    options: &MapOptions,
    params: ReachParams,
    rule: Rule,
    spread_s: f64,
) -> anyhow::Result<Situation<PathBuf>> {
    let contestant = |a: &ActorArg| Contestant {
        model: a.graph.clone(),
        behavior: a.behavior.clone(),
        pose: a.pose,
        motion: a.motion,
        // Every actor is as tired as --reserve says.
        reserve_fraction: None,
        spread_s,
    };
    Ok(Situation {
        agent: contestant(agent),
        opponents: opponents.iter().map(contestant).collect(),
        spec: options.spec(None)?,
        params,
        rule,
    })
}

/// Writes the picture of the answer (see [`reach_picture`]).
pub fn write_reach_png(
    path: &std::path::Path,
    situation: &Situation<PathBuf>,
    maps: &[CostMap],
    result: &ReachFirst,
) -> anyhow::Result<()> {
    let maps: Vec<&CostMap> = maps.iter().collect();
    let bytes = reach_picture(situation, &maps, result)
        .with_context(|| format!("rendering {}", path.display()))?;
    std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}

/// The maps the core plans for `situation`, computed from their graph
/// files (each read once), then its answer; the maps are the agent's,
/// then each opponent's.
pub fn reach(situation: &Situation<PathBuf>) -> anyhow::Result<(ReachFirst, Vec<CostMap>)> {
    let plan = situation.plan(max_cells()).map_err(|e| match &e {
        CostMapError::InvalidParameter { field, .. } if field == "current" => anyhow::anyhow!(
            "--speed: in reach each actor moves its own way: GRAPH:BEHAVIOR:x,y,heading@SPEED[,TURN_RATE]"
        ),
        _ => flag_error(e),
    })?;
    let mut graphs = Graphs::default();
    let mut maps = Vec::with_capacity(plan.len());
    for (graph, request) in &plan {
        maps.push(compute(graphs.get(graph)?, request)?.map);
    }
    let result = situation.finish(&maps.iter().collect::<Vec<_>>())?;
    Ok((result, maps))
}

/// Cells a side a grown grid may have.
fn max_cells() -> usize {
    MapLimits::default().max_cells_per_side
}

/// What `reach` prints.
#[must_use]
pub fn reach_json(result: &ReachFirst) -> Value {
    let cell = |c: &motioncost::costmap::reach::ReachCell| {
        json!({
            "x": round(c.x, 4),
            "y": round(c.y, 4),
            "self_s": round(c.self_s, 4),
            "opponent_s": c.opponent_s.map(|s| round(s, 4)),
            "margin_s": c.margin_s.is_finite().then(|| round(c.margin_s, 4)),
            "score": round(c.score, 6),
            "p_first": round(c.p_first, 6),
        })
    };
    json!({
        "cells": result.cells.iter().map(cell).collect::<Vec<_>>(),
        "best": result.best().map(cell),
    })
}

pub fn run_select(args: &SelectArgs) -> anyhow::Result<()> {
    let graph = read_graph(&args.graph)?;
    let from = parse_pose(&args.from).context("--from")?;
    let to = parse_point(&args.to).context("--to")?;
    let spec = args.map.spec(None)?;
    let plan =
        plan_select(&spec, &args.behaviors, from, to, max_cells()).map_err(|e| match &e {
            CostMapError::InvalidParameter { field, .. } if field == "behaviors" => {
                anyhow::anyhow!("--behaviors: name at least one behavior")
            }
            _ => flag_error(e),
        })?;
    let mut maps = Vec::with_capacity(plan.len());
    for request in &plan {
        maps.push(compute(&graph, request)?.map);
    }
    let named: Vec<(&str, &CostMap)> =
        args.behaviors.iter().map(String::as_str).zip(&maps).collect();
    let selection = select_behavior(&named, from, to)?;
    Output::from_flag(args.json).print(&select_json(&selection))
}

/// What `select` prints.
#[must_use]
pub fn select_json(selection: &Selection) -> Value {
    let behaviors: Vec<Value> = selection
        .costs
        .iter()
        .map(|c| json!({ "behavior": c.behavior, "seconds": c.seconds.map(|s| round(s, 4)), "reachable": c.reachable }))
        .collect();
    let best = selection.best_behavior().map(|c| c.behavior.clone());
    json!({ "behaviors": behaviors, "best": best })
}
