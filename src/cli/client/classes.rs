//! `client clips`, `client classes` and `client class put`: what the
//! server stores, and defining an agent class from uploaded clips with its
//! build settings and variants.
//!
//! A variant is `NAME=EDIT[,EDIT…]`, each edit one of `no-BEHAVIOR`
//! (disable that behavior's edges), `max-speed=V` (m/s) or
//! `max-turn-rate=V` (rad/s): `--variant wounded=no-run,max-speed=1.6`.
//! The first `=` ends the name; an edit with `no-` is a behavior name, so
//! no behavior name can be mistaken for a limit.

use super::Channel;
use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use serde_json::{Value, json};

use super::graph::endurance_of;
use super::options::endurance_message;
use super::status::status_error;
use super::upload::print_clips;
use crate::cli::clips::split_labelled;
use crate::cli::graph::{EnduranceArgs, endurance_json};
use crate::cli::output::{Output, emit};
use crate::cli::table::Table;
use motioncost::mocap::labels::is_label;
use motioncost::service::pb;
use pb::clip_service_client::ClipServiceClient;
use pb::graph_edit::Edit;
use pb::graph_service_client::GraphServiceClient;

/// Clips asked for per page when listing.
const PAGE_SIZE: u32 = 1000;

#[derive(Debug, Args)]
pub struct ListArgs {
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Subcommand)]
pub enum ClassCommand {
    /// Create or change a class: its clips, build settings and variants.
    Put(PutArgs),
}

#[derive(Debug, Args)]
pub struct PutArgs {
    /// The class, e.g. soldier.
    pub name: String,
    /// Clips by id, each `CLIP_ID` or `CLIP_ID=LABEL[,LABEL…]` (labels
    /// added to the clip's own).
    #[arg(required = true, value_name = "CLIP_ID[=LABEL,…]")]
    pub clips: Vec<String>,
    /// Graph frame rate (default 30).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Transition window, frames (default 10).
    #[arg(long)]
    pub window: Option<u32>,
    /// Transition threshold as a percentile of the window distances
    /// (default 10).
    #[arg(long, conflicts_with = "threshold")]
    pub threshold_percentile: Option<f64>,
    /// Transition threshold as an absolute window distance (m², summed).
    #[arg(long)]
    pub threshold: Option<f64>,
    /// A variant: NAME=EDIT[,EDIT…], each EDIT `no-BEHAVIOR`,
    /// `max-speed=M_PER_S` or `max-turn-rate=RAD_PER_S`, e.g.
    /// `wounded=no-run,max-speed=1.6` (repeatable).
    #[arg(long, value_name = "NAME=EDIT,…")]
    pub variant: Vec<String>,
    /// Standard deviation of the class's arrival times, seconds, for
    /// probabilistic reach first (default 0.45).
    #[arg(long, value_name = "SECONDS")]
    pub arrival_spread: Option<f64>,
    /// Each clip also enters the graph reflected left ↔ right (labels
    /// unchanged).
    #[arg(long)]
    pub mirror: bool,
    #[command(flatten)]
    pub endurance: EnduranceArgs,
    #[arg(long)]
    pub json: bool,
}

pub async fn run_clips(channel: Channel, args: &ListArgs) -> anyhow::Result<()> {
    let mut client = ClipServiceClient::new(channel);
    let mut clips = Vec::new();
    let mut page_token = String::new();
    loop {
        let request = pb::ListClipsRequest { page_size: PAGE_SIZE, page_token };
        let page = client.list_clips(request).await.map_err(status_error)?.into_inner();
        clips.extend(page.clips);
        if page.next_page_token.is_empty() {
            break;
        }
        page_token = page.next_page_token;
    }
    print_clips(&clips, Output::from_flag(args.json))
}

pub async fn run_classes(channel: Channel, args: &ListArgs) -> anyhow::Result<()> {
    let mut client = GraphServiceClient::new(channel);
    let classes = client
        .list_classes(pb::ListClassesRequest {})
        .await
        .map_err(status_error)?
        .into_inner()
        .classes;
    let output = Output::from_flag(args.json);
    if output == Output::Json {
        let classes: Vec<Value> = classes.iter().map(class_json).collect();
        return output.print(&json!({ "classes": classes }));
    }
    let mut table = Table::new(["class", "version", "built", "clips", "variants"]);
    for c in &classes {
        let variants: Vec<&str> = c.variants.iter().map(|v| v.name.as_str()).collect();
        let variants = if variants.is_empty() { "-".to_string() } else { variants.join(",") };
        let built =
            if c.built_version == 0 { "-".to_string() } else { c.built_version.to_string() };
        table.row([
            c.name.clone(),
            c.version.to_string(),
            built,
            c.clips.len().to_string(),
            variants,
        ]);
    }
    emit(&table.to_string())
}

pub async fn run_class(channel: Channel, command: ClassCommand) -> anyhow::Result<()> {
    let ClassCommand::Put(args) = command;
    let class = agent_class(&args)?;
    let mut client = GraphServiceClient::new(channel);
    let stored = client
        .put_class(pb::PutClassRequest { class: Some(class) })
        .await
        .map_err(status_error)
        .with_context(|| format!("putting class {:?}", args.name))?
        .into_inner();
    Output::from_flag(args.json).print(&class_json(&stored))
}

/// The class `class put` sends.
fn agent_class(args: &PutArgs) -> anyhow::Result<pb::AgentClass> {
    let clips = args
        .clips
        .iter()
        .map(|c| {
            let (id, labels) = split_labelled(c)?;
            Ok(pb::ClassClip { clip_id: id.to_string(), labels })
        })
        .collect::<anyhow::Result<_>>()?;
    let threshold = match (args.threshold, args.threshold_percentile) {
        (Some(d), _) => Some(pb::build_settings::Threshold::ThresholdM2(d)),
        (None, Some(p)) => Some(pb::build_settings::Threshold::ThresholdPercentile(p)),
        (None, None) => None,
    };
    let variants = args
        .variant
        .iter()
        .map(|v| parse_variant(v).with_context(|| format!("--variant {v:?}")))
        .collect::<anyhow::Result<_>>()?;
    Ok(pb::AgentClass {
        name: args.name.clone(),
        clips,
        build: Some(pb::BuildSettings {
            fps: args.fps,
            window: args.window,
            threshold,
            mirror: args.mirror.then_some(true),
            endurance: args.endurance.endurance()?.as_ref().map(endurance_message),
        }),
        variants,
        arrival_spread_s: args.arrival_spread,
        ..pb::AgentClass::default()
    })
}

/// Parses `NAME=EDIT[,EDIT…]`.
pub fn parse_variant(text: &str) -> anyhow::Result<pb::Variant> {
    let Some((name, edits)) = text.split_once('=') else {
        bail!("expected NAME=EDIT[,EDIT…]");
    };
    if !is_label(name) {
        bail!("{name:?} is not a variant name (letters, digits, _ - /)");
    }
    let edits = edits.split(',').map(parse_edit).collect::<anyhow::Result<_>>()?;
    Ok(pb::Variant { name: name.to_string(), edits })
}

/// Parses one edit: `no-BEHAVIOR`, `max-speed=V` or `max-turn-rate=V`.
fn parse_edit(text: &str) -> anyhow::Result<pb::GraphEdit> {
    let limit = |value: &str| -> anyhow::Result<f64> {
        let v: f64 =
            value.parse().with_context(|| format!("{text:?}: {value:?} is not a number"))?;
        if !(v.is_finite() && v >= 0.0) {
            bail!("{text:?}: the limit must be a finite number ≥ 0");
        }
        Ok(v)
    };
    let edit = if let Some(behavior) = text.strip_prefix("no-") {
        if !is_label(behavior) {
            bail!("{text:?}: {behavior:?} is not a behavior name");
        }
        Edit::DisableBehavior(behavior.to_string())
    } else if let Some(v) = text.strip_prefix("max-speed=") {
        Edit::MaxSpeedMps(limit(v)?)
    } else if let Some(v) = text.strip_prefix("max-turn-rate=") {
        Edit::MaxTurnRateRadPerS(limit(v)?)
    } else {
        bail!("{text:?}: expected no-BEHAVIOR, max-speed=M_PER_S or max-turn-rate=RAD_PER_S");
    };
    Ok(pb::GraphEdit { edit: Some(edit) })
}

/// An edit in the syntax [`parse_edit`] reads.
fn edit_text(edit: &pb::GraphEdit) -> String {
    match &edit.edit {
        Some(Edit::DisableBehavior(b)) => format!("no-{b}"),
        Some(Edit::MaxSpeedMps(v)) => format!("max-speed={v}"),
        Some(Edit::MaxTurnRateRadPerS(v)) => format!("max-turn-rate={v}"),
        None => String::new(),
    }
}

/// A class as `class put` and `classes` print it.
fn class_json(class: &pb::AgentClass) -> Value {
    let clips: Vec<Value> =
        class.clips.iter().map(|c| json!({ "clip_id": c.clip_id, "labels": c.labels })).collect();
    let variants: Vec<Value> = class
        .variants
        .iter()
        .map(|v| json!({ "name": v.name, "edits": v.edits.iter().map(edit_text).collect::<Vec<_>>() }))
        .collect();
    let mut build = json!({});
    if let Some(b) = &class.build {
        build["fps"] = json!(b.fps);
        build["window"] = json!(b.window);
        match b.threshold {
            Some(pb::build_settings::Threshold::ThresholdPercentile(p)) => {
                build["threshold_percentile"] = json!(p);
            }
            Some(pb::build_settings::Threshold::ThresholdM2(d)) => build["threshold"] = json!(d),
            None => {}
        }
        build["mirror"] = json!(b.mirror.unwrap_or(false));
        build["endurance"] = json!(b.endurance.as_ref().map(|e| endurance_json(&endurance_of(e))));
    }
    json!({
        "name": class.name,
        "version": class.version,
        "built_version": class.built_version,
        "clips": clips,
        "build": build,
        "arrival_spread_s": class.arrival_spread_s,
        "variants": variants,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variant_syntax_round_trips() {
        let v = parse_variant("wounded=no-run,max-speed=1.6,max-turn-rate=0.5").unwrap();
        assert_eq!(v.name, "wounded");
        let texts: Vec<String> = v.edits.iter().map(edit_text).collect();
        assert_eq!(texts, ["no-run", "max-speed=1.6", "max-turn-rate=0.5"]);
        assert_eq!(v.edits[1].edit, Some(Edit::MaxSpeedMps(1.6)));
        // A behavior may be named like a limit: `no-` says which it is.
        let v = parse_variant("odd=no-max-speed").unwrap();
        assert_eq!(v.edits[0].edit, Some(Edit::DisableBehavior("max-speed".into())));
    }

    #[test]
    fn bad_variants_say_why() {
        for bad in [
            "wounded",
            "=no-run",
            "wounded=",
            "wounded=run",
            "wounded=max-speed=fast",
            "wounded=max-speed=-1",
            "wounded=max-speed=inf",
            "wounded=no-",
            "w ounded=no-run",
        ] {
            assert!(parse_variant(bad).is_err(), "{bad:?} should fail");
        }
    }
}
