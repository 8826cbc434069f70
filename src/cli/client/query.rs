//! `client reach` and `client select`: the planning queries, asked of the
//! server, printed with the local `reach` and `select` JSON.

use std::path::PathBuf;

use super::Channel;
use anyhow::{Context, bail};
use clap::Args;

use super::options::{class_and_variant, map_options, model, motion_message, point, pose};
use super::status::status_error;
use crate::cli::args::{parse_point, parse_pose, split_actor};
use crate::cli::costmap::{MapOptions, flag_error};
use crate::cli::output::Output;
use crate::cli::query::{ReachTerms, reach_json, select_json};
use motioncost::costmap::MapSpec;
use motioncost::costmap::reach::{ReachCell, ReachFirst, Rule};
use motioncost::costmap::select::{BehaviorCost, Selection};
use motioncost::service::pb;
use pb::query_service_client::QueryServiceClient;

#[derive(Debug, Args)]
pub struct ReachArgs {
    /// The agent: CLASS[/VARIANT]:BEHAVIOR:x,y,heading (meters, degrees).
    #[arg(
        long = "self",
        allow_hyphen_values = true,
        required_unless_present = "self_entity",
        conflicts_with = "self_entity"
    )]
    pub agent: Option<String>,
    /// An opponent, as --self (repeatable; the fastest counts).
    #[arg(long, required_unless_present = "opponent_entity", allow_hyphen_values = true)]
    pub opponent: Vec<String>,
    /// The agent as a DIS entity of the server's gateway: ID=BEHAVIOR
    /// (e.g. 1:3101:42=run), its class from its entity type's --dis-map
    /// rule, its pose and motion as the gateway reckons them now.
    #[arg(long, value_name = "ID=BEHAVIOR")]
    pub self_entity: Option<String>,
    /// An opponent as a DIS entity, as --self-entity (repeatable).
    #[arg(long, value_name = "ID=BEHAVIOR")]
    pub opponent_entity: Vec<String>,
    #[command(flatten)]
    pub terms: ReachTerms,
    #[command(flatten)]
    pub map: MapOptions,
    /// The most cells to list, best first (0: all); the answer must fit
    /// the server's message size.
    #[arg(long, default_value_t = 0)]
    pub max_cells: u32,
    /// Write the server's picture: the difference map or, with --sigma,
    /// p_first.
    #[arg(long)]
    pub png: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct SelectArgs {
    /// The agent class.
    pub class: String,
    /// One of the class's variants; default the class's own graph.
    #[arg(long, default_value = "")]
    pub variant: String,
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

/// Parses `CLASS[/VARIANT]:BEHAVIOR:x,y,heading[@SPEED[,TURN_RATE]]`, the
/// actor `reserve_fraction` of its reserve short of fresh. The service
/// reads an actor's reserve from its motion, so a tired one needs a speed.
fn actor(text: &str, reserve_fraction: f64) -> anyhow::Result<pb::Actor> {
    let actor = split_actor(text, "CLASS[/VARIANT]")?;
    let (class, variant) = class_and_variant(actor.model);
    let current = actor.motion.as_ref().map(|m| motion_message(m, reserve_fraction));
    if current.is_none() && reserve_fraction != 1.0 {
        bail!("--reserve {reserve_fraction}: the service needs the actor's @SPEED with it");
    }
    Ok(pb::Actor {
        model: Some(model(class, variant, actor.behavior)),
        pose: Some(pose(actor.pose)),
        current,
        entity_id: String::new(),
    })
}

/// The reach's shared map options, and the reserve that each actor the
/// flags spell carries in its own motion (an entity's is fresh: DIS
/// carries none).
fn reach_options(map: &MapOptions) -> anyhow::Result<(pb::MapOptions, f64)> {
    let reserve = map.motion.reserve;
    let spec = MapSpec { reserve_fraction: reserve, ..MapSpec::default() };
    spec.check().map_err(flag_error)?;
    let mut shared = map.clone();
    shared.motion.reserve = 1.0;
    Ok((map_options(&shared, None)?, reserve))
}

/// Parses `ID=BEHAVIOR`: an entity of the gateway, asked about BEHAVIOR.
fn entity_actor(text: &str) -> anyhow::Result<pb::Actor> {
    let Some((id, behavior)) = text.split_once('=') else {
        bail!("{text:?}: give ID=BEHAVIOR, e.g. 1:3101:42=run");
    };
    let id: motioncost::dis::EntityId = id.parse()?;
    if behavior.is_empty() {
        bail!("{text:?}: name the behavior after '='");
    }
    Ok(pb::Actor {
        model: Some(model("", "", behavior)),
        pose: None,
        current: None,
        entity_id: id.to_string(),
    })
}

pub async fn run_reach(channel: Channel, args: &ReachArgs) -> anyhow::Result<()> {
    let (options, reserve) = reach_options(&args.map)?;
    let agent = match (&args.agent, &args.self_entity) {
        (Some(text), _) => actor(text, reserve).context("--self")?,
        (None, Some(text)) => entity_actor(text).context("--self-entity")?,
        (None, None) => bail!("give --self or --self-entity"),
    };
    let mut opponents = args
        .opponent
        .iter()
        .map(|o| actor(o, reserve).context("--opponent"))
        .collect::<anyhow::Result<Vec<_>>>()?;
    for o in &args.opponent_entity {
        opponents.push(entity_actor(o).context("--opponent-entity")?);
    }
    let request = pb::ReachFirstRequest {
        id: 0,
        agent: Some(agent),
        opponents,
        action_time_s: args.terms.action_time,
        margin_s: args.terms.margin,
        target: args.terms.target()?.map(point),
        options: Some(options),
        probabilistic: args.terms.rule() == Rule::Probabilistic,
        arrival_spread_s: args.terms.sigma.flatten(),
        max_cells: args.max_cells,
        png: args.png.is_some(),
    };
    let mut client = QueryServiceClient::new(channel);
    let mut answers =
        client.reach_first(tokio_stream::iter([request])).await.map_err(status_error)?.into_inner();
    let Some(answer) = answers.message().await.map_err(status_error)? else {
        bail!("the server ended the stream without an answer");
    };
    if let Some(path) = &args.png {
        std::fs::write(path, &answer.png).with_context(|| format!("writing {}", path.display()))?;
    }
    let mut json = reach_json(&reach_first(&answer));
    if !answer.entities.is_empty()
        && let Some(map) = json.as_object_mut()
    {
        map.insert("entities".into(), answer.entities.iter().map(resolved_json).collect());
    }
    Output::from_flag(args.json).print(&json)?;
    for e in answer.entities.iter().filter(|e| e.speed_fell_back) {
        let (seen, used) = (e.observed.unwrap_or_default(), e.used.unwrap_or_default());
        eprintln!(
            "note: entity {} moves at {:.2} m/s, which no frame of {} shows; its map starts \
             from the nearest frames' {:.2} m/s",
            e.id, seen.speed_mps, e.behavior, used.speed_mps
        );
    }
    Ok(())
}

/// How the server read an entity, for the JSON.
fn resolved_json(e: &pb::ResolvedEntity) -> serde_json::Value {
    let pose = e.pose.unwrap_or_default();
    let (seen, used) = (e.observed.unwrap_or_default(), e.used.unwrap_or_default());
    serde_json::json!({
        "id": e.id,
        "class": e.class_name,
        "variant": e.variant,
        "behavior": e.behavior,
        "x_m": pose.x_m,
        "y_m": pose.y_m,
        "heading_rad": pose.heading_rad,
        "speed_mps": seen.speed_mps,
        "turn_rate_rad_s": seen.turn_rate_rad_s.unwrap_or(0.0),
        "conditioned_speed_mps": used.speed_mps,
        "speed_fell_back": e.speed_fell_back,
    })
}

/// The server's answer as the library's, for the local `reach` JSON.
fn reach_first(answer: &pb::ReachFirstAnswer) -> ReachFirst {
    let cell = |c: &pb::ReachCell| ReachCell {
        col: c.col as usize,
        row: c.row as usize,
        x: c.x_m,
        y: c.y_m,
        self_s: c.self_s,
        opponent_s: c.opponent_reachable.then_some(c.opponent_s),
        // The library's margin over an opponent who never arrives.
        margin_s: if c.opponent_reachable { c.margin_s } else { f64::INFINITY },
        score: c.score,
        p_first: c.p_first,
    };
    ReachFirst { cells: answer.cells.iter().map(cell).collect() }
}

pub async fn run_select(channel: Channel, args: &SelectArgs) -> anyhow::Result<()> {
    let from = parse_pose(&args.from).context("--from")?;
    let to = parse_point(&args.to).context("--to")?;
    let request = pb::SelectBehaviorRequest {
        class_name: args.class.clone(),
        variant: args.variant.clone(),
        start: Some(pose(from)),
        goal: Some(point(to)),
        behaviors: args.behaviors.clone(),
        options: Some(map_options(&args.map, None)?),
        start_entity: String::new(),
    };
    let mut client = QueryServiceClient::new(channel);
    let response = client.select_behavior(request).await.map_err(status_error)?.into_inner();
    Output::from_flag(args.json).print(&select_json(&selection(&response)))
}

/// The server's answer as the library's, for the local `select` JSON.
fn selection(response: &pb::SelectBehaviorResponse) -> Selection {
    let costs: Vec<BehaviorCost> = response
        .costs
        .iter()
        .map(|c| BehaviorCost {
            behavior: c.behavior.clone(),
            seconds: c.reachable.then_some(c.seconds),
            reachable: c.reachable,
        })
        .collect();
    let best = costs.iter().position(|c| c.reachable && c.behavior == response.best);
    Selection { costs, best }
}

#[cfg(test)]
mod tests {
    use serde_json::{Value, json};

    use super::*;

    #[test]
    fn actors_name_class_variant_behavior_pose() {
        let a = actor("soldier/wounded:walk:1,-2,90", 1.0).unwrap();
        let m = a.model.unwrap();
        assert_eq!(
            (m.class_name.as_str(), m.variant.as_str(), m.behavior.as_str()),
            ("soldier", "wounded", "walk")
        );
        assert_eq!(a.pose.unwrap().y_m, -2.0);
        assert_eq!(actor("forward:dribble:0,0,0", 1.0).unwrap().model.unwrap().variant, "");
        assert!(actor("soldier:1,2,3", 1.0).is_err());
    }

    #[test]
    fn a_tired_actor_carries_its_reserve_in_its_motion() {
        let a = actor("soldier:run:0,0,0@3", 0.25).unwrap();
        assert_eq!(a.current.unwrap().reserve_fraction, Some(0.25));
        let err = actor("soldier:run:0,0,0", 0.25).unwrap_err().to_string();
        assert!(err.contains("@SPEED"), "{err}");
        assert!(actor("soldier:run:0,0,0", 1.0).unwrap().current.is_none());
    }

    #[test]
    fn unreachable_is_null() {
        let response = pb::SelectBehaviorResponse {
            costs: vec![
                pb::BehaviorCost { behavior: "walk".into(), seconds: 3.0, reachable: true },
                pb::BehaviorCost { behavior: "run".into(), seconds: 0.0, reachable: false },
            ],
            best: "walk".into(),
            entities: Vec::new(),
        };
        let v = select_json(&selection(&response));
        assert_eq!(v["behaviors"][1]["seconds"], Value::Null);
        assert_eq!(v["best"], json!("walk"));
        let none = select_json(&selection(&pb::SelectBehaviorResponse::default()));
        assert_eq!(none["best"], Value::Null);
    }
}
