//! `client reach` and `client select`: the planning queries, asked of the
//! server, printed with the local `reach` and `select` JSON.

use anyhow::{Context, bail};
use clap::Args;
use serde_json::{Value, json};
use tonic::transport::Channel;

use super::options::{class_and_variant, map_options, model, point, pose};
use super::status::status_error;
use crate::cli::args::{parse_point, parse_pose, split_actor};
use crate::cli::costmap::MapOptions;
use crate::cli::output::{Output, round};
use motioncost::service::pb;
use pb::query_service_client::QueryServiceClient;

#[derive(Debug, Args)]
pub struct ReachArgs {
    /// The agent: CLASS[/VARIANT]:BEHAVIOR:x,y,heading (meters, degrees).
    #[arg(long = "self", allow_hyphen_values = true)]
    pub agent: String,
    /// An opponent, as --self (repeatable; the fastest counts).
    #[arg(long, required = true, allow_hyphen_values = true)]
    pub opponent: Vec<String>,
    /// Seconds the agent needs at the spot to act (T_action).
    #[arg(long, default_value_t = 0.0)]
    pub action_time: f64,
    /// Seconds the agent must beat every opponent by (ε).
    #[arg(long, default_value_t = 0.0)]
    pub margin: f64,
    /// Score cells by closeness to this world point (e.g. the basket).
    #[arg(long, allow_hyphen_values = true)]
    pub target: Option<String>,
    #[command(flatten)]
    pub map: MapOptions,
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

/// Parses `CLASS[/VARIANT]:BEHAVIOR:x,y,heading`.
fn actor(text: &str) -> anyhow::Result<pb::Actor> {
    let (class, behavior, start) = split_actor(text, "CLASS[/VARIANT]")?;
    let (class, variant) = class_and_variant(class);
    Ok(pb::Actor { model: Some(model(class, variant, behavior)), pose: Some(pose(start)) })
}

pub async fn run_reach(channel: Channel, args: &ReachArgs) -> anyhow::Result<()> {
    let agent = actor(&args.agent).context("--self")?;
    let opponents = args
        .opponent
        .iter()
        .map(|o| actor(o).context("--opponent"))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let target = match &args.target {
        Some(t) => Some(point(parse_point(t).context("--target")?)),
        None => None,
    };
    let request = pb::ReachFirstRequest {
        id: 0,
        agent: Some(agent),
        opponents,
        action_time_s: args.action_time,
        margin_s: args.margin,
        target,
        options: Some(map_options(&args.map, None)?),
    };
    let mut client = QueryServiceClient::new(channel);
    let mut answers =
        client.reach_first(tokio_stream::iter([request])).await.map_err(status_error)?.into_inner();
    let Some(answer) = answers.message().await.map_err(status_error)? else {
        bail!("the server ended the stream without an answer");
    };
    Output::from_flag(args.json).print(&reach_json(&answer));
    Ok(())
}

/// The local `reach` JSON.
fn reach_json(answer: &pb::ReachFirstAnswer) -> Value {
    let cell = |c: &pb::ReachCell| {
        let beaten = c.opponent_reachable;
        json!({
            "x": round(c.x_m, 4),
            "y": round(c.y_m, 4),
            "self_s": round(c.self_s, 4),
            "opponent_s": beaten.then(|| round(c.opponent_s, 4)),
            "margin_s": (beaten && c.margin_s.is_finite()).then(|| round(c.margin_s, 4)),
            "score": round(c.score, 6),
        })
    };
    json!({
        "cells": answer.cells.iter().map(cell).collect::<Vec<_>>(),
        "best": answer.best.as_ref().map(cell),
    })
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
    };
    let mut client = QueryServiceClient::new(channel);
    let response = client.select_behavior(request).await.map_err(status_error)?.into_inner();
    Output::from_flag(args.json).print(&select_json(&response));
    Ok(())
}

/// The local `select` JSON.
fn select_json(response: &pb::SelectBehaviorResponse) -> Value {
    let behaviors: Vec<Value> = response
        .costs
        .iter()
        .map(|c| {
            json!({
                "behavior": c.behavior,
                "seconds": c.reachable.then(|| round(c.seconds, 4)),
                "reachable": c.reachable,
            })
        })
        .collect();
    let best = (!response.best.is_empty()).then_some(&response.best);
    json!({ "behaviors": behaviors, "best": best })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn actors_name_class_variant_behavior_pose() {
        let a = actor("soldier/wounded:walk:1,-2,90").unwrap();
        let m = a.model.unwrap();
        assert_eq!(
            (m.class_name.as_str(), m.variant.as_str(), m.behavior.as_str()),
            ("soldier", "wounded", "walk")
        );
        assert_eq!(a.pose.unwrap().y_m, -2.0);
        assert_eq!(actor("forward:dribble:0,0,0").unwrap().model.unwrap().variant, "");
        assert!(actor("soldier:1,2,3").is_err());
    }

    #[test]
    fn unreachable_is_null() {
        let response = pb::SelectBehaviorResponse {
            costs: vec![
                pb::BehaviorCost { behavior: "walk".into(), seconds: 3.0, reachable: true },
                pb::BehaviorCost { behavior: "run".into(), seconds: 0.0, reachable: false },
            ],
            best: "walk".into(),
        };
        let v = select_json(&response);
        assert_eq!(v["behaviors"][1]["seconds"], Value::Null);
        assert_eq!(v["best"], json!("walk"));
        let none = select_json(&pb::SelectBehaviorResponse::default());
        assert_eq!(none["best"], Value::Null);
    }
}
