//! `client entities`: what the server's DIS gateway sees, once or as it
//! changes (`--watch`), as a table or as JSON in the site's ENU frame
//! (x east, y north, heading counter-clockwise from east).

use clap::Args;
use serde_json::{Value, json};

use super::Channel;
use super::status::status_error;
use crate::cli::output::{outln, round};
use motioncost::service::pb;
use pb::entity_service_client::EntityServiceClient;

#[derive(Debug, Args)]
pub struct EntitiesArgs {
    /// Keep printing: every change as it happens (one JSON object a line
    /// with --json), until interrupted.
    #[arg(long)]
    pub watch: bool,
    #[arg(long)]
    pub json: bool,
}

fn entity_json(e: &pb::Entity) -> Value {
    let pose = e.pose.unwrap_or_default();
    let current = e.current.unwrap_or_default();
    json!({
        "id": e.id,
        "class": e.class_name,
        "variant": e.variant,
        "x_m": round(pose.x_m, 3),
        "y_m": round(pose.y_m, 3),
        "heading_rad": round(pose.heading_rad, 5),
        "speed_mps": round(current.speed_mps, 3),
        "turn_rate_rad_s": round(current.turn_rate_rad_s.unwrap_or(0.0), 5),
        "age_s": round(e.age_s, 3),
    })
}

const HEADER: &str =
    "id                  class/variant          x_m       y_m   heading°  speed  turn°/s  age_s";

fn entity_line(e: &pb::Entity) -> String {
    let pose = e.pose.unwrap_or_default();
    let current = e.current.unwrap_or_default();
    let class = if e.variant.is_empty() {
        e.class_name.clone()
    } else {
        format!("{}/{}", e.class_name, e.variant)
    };
    format!(
        "{:<19} {:<18} {:>9.2} {:>9.2} {:>9.1} {:>6.2} {:>8.1} {:>6.2}",
        e.id,
        class,
        pose.x_m,
        pose.y_m,
        pose.heading_rad.to_degrees(),
        current.speed_mps,
        current.turn_rate_rad_s.unwrap_or(0.0).to_degrees(),
        e.age_s
    )
}

pub async fn run(channel: Channel, args: &EntitiesArgs) -> anyhow::Result<()> {
    let mut client = EntityServiceClient::new(channel);
    if !args.watch {
        let listed = client
            .list_entities(pb::ListEntitiesRequest {})
            .await
            .map_err(status_error)?
            .into_inner();
        if args.json {
            let entities: Vec<Value> = listed.entities.iter().map(entity_json).collect();
            let text = serde_json::to_string_pretty(&json!({ "entities": entities }))?;
            outln!("{text}")?;
        } else {
            outln!("{HEADER}")?;
            for e in &listed.entities {
                outln!("{}", entity_line(e))?;
            }
            let mut counts: Vec<_> = listed.pdus.iter().filter(|(_, n)| **n > 0).collect();
            counts.sort();
            let counts: Vec<String> = counts.iter().map(|(k, n)| format!("{k} {n}")).collect();
            outln!("{} entities; PDUs: {}", listed.entities.len(), counts.join(", "))?;
        }
        return Ok(());
    }
    let mut events = client
        .watch_entities(pb::WatchEntitiesRequest {})
        .await
        .map_err(status_error)?
        .into_inner();
    if !args.json {
        outln!("{HEADER}")?;
    }
    while let Some(event) = events.message().await.map_err(status_error)? {
        use pb::entity_event::Event;
        match event.event {
            Some(Event::Updated(e)) if args.json => {
                outln!("{}", json!({ "updated": entity_json(&e) }))?
            }
            Some(Event::Updated(e)) => outln!("{}", entity_line(&e))?,
            Some(Event::Removed(r)) if args.json => {
                outln!("{}", json!({ "removed": { "id": r.id, "reason": r.reason } }))?;
            }
            Some(Event::Removed(r)) => outln!("{:<19} removed: {}", r.id, r.reason)?,
            Some(Event::Synced(_)) if args.json => outln!("{}", json!({ "synced": true }))?,
            Some(Event::Synced(_)) => outln!("-- the whole table so far; changes follow --")?,
            None => {}
        }
    }
    Ok(())
}
