//! `motioncost reach` and `motioncost select`: the planning queries a
//! simulator asks, answered from cost maps.

use std::collections::HashMap;
use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;
use serde_json::{Value, json};

use super::args::{ActorArg, parse_point, parse_pose};
use super::costmap::{MapOptions, compute};
use super::graph::read_graph;
use super::output::{Output, round};
use motioncost::costmap::embed::cell_world_center;
use motioncost::costmap::reach::{
    Actor, ChanceMap, DEFAULT_SPREAD_S, Noisy, ReachFirst, ReachParams, Rule, Scoring,
    difference_map, opponent_grid, reach_first_noisy,
};
use motioncost::costmap::render::{ChancePanel, DifferencePanel, render_chance, render_difference};
use motioncost::costmap::select::{Selection, goal_grid, select_behavior};
use motioncost::costmap::{CostMap, MapLimits, MapRequest};
use motioncost::graph::{GroundPose, MotionGraph};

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
    let (result, maps) = reach(&agent, &opponents, &args.map, &params, rule, spread_s)?;
    if let Some(png) = &args.png {
        let title = format!("{} vs {} opponent(s)", agent.behavior, opponents.len());
        match rule {
            Rule::Deterministic => {
                write_difference_png(png, &title, &agent, &opponents, &maps, &result)?;
            }
            Rule::Probabilistic => {
                let title = format!("p_first, sigma {spread_s} s");
                write_chance_png(png, &title, &agent, &opponents, &maps[0], &result)?;
            }
        }
    }
    let mut summary = reach_json(&result);
    if rule == Rule::Probabilistic {
        // Every cell of the grid: those the agent cannot reach last, with
        // no arrival time and no chance.
        if let Some(cells) = summary["cells"].as_array_mut() {
            cells.extend(unreached_cells(&maps[0], agent.pose, &params.scoring));
        }
    }
    Output::from_flag(args.json).print(&summary);
    Ok(())
}

/// The cells of the agent's `map` it cannot reach, as `reach` prints
/// cells: no times, `p_first` 0.
fn unreached_cells(map: &CostMap, pose: GroundPose, scoring: &Scoring) -> Vec<Value> {
    let g = &map.grid;
    (0..g.cells_y)
        .flat_map(|row| (0..g.cells_x).map(move |col| (col, row)))
        .filter(|&(col, row)| map.seconds(col, row).is_none())
        .map(|(col, row)| {
            let (x, y) = cell_world_center(g, pose, col, row);
            json!({
                "x": round(x, 4),
                "y": round(y, 4),
                "self_s": null,
                "margin_s": null,
                "score": round(scoring.score((x, y)), 6),
                "p_first": 0.0,
            })
        })
        .collect()
}

/// Writes the probabilistic reach-first picture: `p_first` per cell, the
/// best boxed. `map` is the agent's.
pub fn write_chance_png(
    path: &std::path::Path,
    title: &str,
    agent: &ActorArg,
    opponents: &[ActorArg],
    map: &CostMap,
    result: &ReachFirst,
) -> anyhow::Result<()> {
    let poses: Vec<_> = opponents.iter().map(|o| o.pose).collect();
    let chance = ChanceMap::new(Actor { map, pose: agent.pose }, &poses, result);
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let panel = ChancePanel { title, chance: &chance, obstacles: &[] };
    render_chance(&panel, std::io::BufWriter::new(file))
        .with_context(|| format!("rendering {}", path.display()))
}

/// Writes the reach-first picture: who gets where first, qualifying cells
/// boxed. `maps` are the agent's then each opponent's, as [`reach`] returns.
pub fn write_difference_png(
    path: &std::path::Path,
    title: &str,
    agent: &ActorArg,
    opponents: &[ActorArg],
    maps: &[CostMap],
    result: &ReachFirst,
) -> anyhow::Result<()> {
    let actors: Vec<Actor<'_>> =
        opponents.iter().zip(&maps[1..]).map(|(o, map)| Actor { map, pose: o.pose }).collect();
    let diff = difference_map(Actor { map: &maps[0], pose: agent.pose }, &actors)?;
    let qualifying: Vec<(usize, usize)> = result.cells.iter().map(|c| (c.col, c.row)).collect();
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let panel = DifferencePanel { title, diff: &diff, qualifying: &qualifying, obstacles: &[] };
    render_difference(&panel, std::io::BufWriter::new(file))
        .with_context(|| format!("rendering {}", path.display()))
}

/// Maps for the agent (on the requested grid) and for each opponent (on a
/// grid with the same cells, grown to cover the agent's whole grid from
/// where the opponent stands, so no cell counts as out of its reach merely
/// for lying off its map), then reach first over the agent's cells under
/// `rule`, everyone's arrival times spread by `spread_s`.
pub fn reach(
    agent: &ActorArg,
    opponents: &[ActorArg],
    options: &MapOptions,
    params: &ReachParams,
    rule: Rule,
    spread_s: f64,
) -> anyhow::Result<(ReachFirst, Vec<CostMap>)> {
    if options.motion.speed.is_some() {
        bail!(
            "--speed: in reach each actor moves its own way: GRAPH:BEHAVIOR:x,y,heading@SPEED[,TURN_RATE]"
        );
    }
    let mut graphs = Graphs::default();
    let mut mine = options.request(&agent.behavior, None)?;
    mine.motion = agent.motion;
    let mut maps = vec![compute(graphs.get(&agent.graph)?, &mine)?.map];
    for o in opponents {
        let mut request = options.request(&o.behavior, None)?;
        request.grid = opponent_grid(&mine.grid, agent.pose, o.pose, max_cells())?;
        request.motion = o.motion;
        maps.push(compute(graphs.get(&o.graph)?, &request)?.map);
    }
    let noisy = |map, pose| Noisy { actor: Actor { map, pose }, spread_s };
    let actors: Vec<Noisy<'_>> =
        opponents.iter().zip(&maps[1..]).map(|(o, map)| noisy(map, o.pose)).collect();
    let result = reach_first_noisy(noisy(&maps[0], agent.pose), &actors, params, rule)?;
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
    if args.behaviors.is_empty() {
        bail!("--behaviors: name at least one behavior");
    }
    let mut maps = Vec::with_capacity(args.behaviors.len());
    for behavior in &args.behaviors {
        let mut request: MapRequest = args.map.request(behavior, None)?;
        request.grid = goal_grid(&request.grid, from, to, max_cells())?;
        maps.push(compute(&graph, &request)?.map);
    }
    let named: Vec<(&str, &CostMap)> =
        args.behaviors.iter().map(String::as_str).zip(&maps).collect();
    let selection = select_behavior(&named, from, to)?;
    Output::from_flag(args.json).print(&select_json(&selection));
    Ok(())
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
