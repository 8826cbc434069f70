//! `client validate`: `GraphService.ValidateClass`, the local `validate`
//! over a stored class's clips and build settings (its base graph), with
//! the local flags, table and JSON. Progress shows per fold on a
//! terminal; with `--png-dir`, each clip's picture is written as its fold
//! finishes.

use std::collections::BTreeSet;
use std::path::Path;

use anyhow::{Context, bail};
use clap::Args;

use super::Channel;
use super::progress::Progress;
use super::status::status_error;
use crate::cli::output::{Output, emit};
use crate::cli::validate::{ValidationFlags, stem};
use crate::cli::validate_report::{ClipLine, Line, Summary, summary_json, table};
use motioncost::service::pb;
use motioncost::validation::Figures;
use pb::graph_service_client::GraphServiceClient;
use pb::validate_class_event::Event;

/// Largest event accepted: one clip's figures and picture.
const MAX_EVENT_BYTES: usize = 64 * 1024 * 1024;

#[derive(Debug, Args)]
pub struct ValidateArgs {
    /// The class whose clips are held out, e.g. soldier.
    pub class: String,
    /// The behavior whose maps are validated.
    #[arg(long)]
    pub behavior: String,
    #[command(flatten)]
    pub validation: ValidationFlags,
    #[arg(long)]
    pub json: bool,
}

pub async fn run(channel: Channel, args: &ValidateArgs) -> anyhow::Result<()> {
    let request = request(args)?;
    args.validation.create_png_dir()?;
    let context = || format!("validating {:?} of class {:?}", args.behavior, args.class);
    let mut client = GraphServiceClient::new(channel).max_decoding_message_size(MAX_EVENT_BYTES);
    let mut events = client
        .validate_class(request)
        .await
        .map_err(status_error)
        .with_context(context)?
        .into_inner();
    let progress = Progress::new(&format!("validate {} {}", args.class, args.behavior));
    let mut clips = Vec::new();
    let mut stems = BTreeSet::new();
    let summary = loop {
        let Some(event) = events.message().await.map_err(status_error).with_context(context)?
        else {
            bail!("{}: the server ended the stream without the overall figures", context());
        };
        match event.event {
            Some(Event::Progress(p)) => {
                let phase = p.progress.as_ref().map_or("", |p| p.phase.as_str());
                progress.update(&pb::Progress {
                    phase: format!("fold {}/{} {phase}", p.fold + 1, p.folds),
                    fraction: p.progress.as_ref().map_or(0.0, |p| p.fraction),
                });
            }
            Some(Event::Clip(c)) => clips.push(clip_line(&c, args, &mut stems)?),
            Some(Event::Summary(s)) => break s,
            Some(Event::Skipped(_)) | None => {}
        }
    };
    progress.finish();
    let summary = Summary {
        behavior: args.behavior.clone(),
        folds: summary.folds as usize,
        clips,
        overall: line(summary.overall.unwrap_or_default()),
        skipped: summary.skipped.into_iter().map(|s| (s.clip, s.reason)).collect(),
    };
    match Output::from_flag(args.json) {
        output @ Output::Json => output.print(&summary_json(&summary)),
        Output::Text => emit(&table(&summary)),
    }
}

/// The request: the local flags as the service takes them, the grid as
/// the local `validate` would make it.
fn request(args: &ValidateArgs) -> anyhow::Result<pb::ValidateClassRequest> {
    let flags = &args.validation;
    let grid = flags.grid()?;
    let Ok(cells) = u32::try_from(grid.cells_x) else {
        bail!("--size-m {} --cell-m {}: too many cells", flags.size_m, flags.cell_m);
    };
    let folds = match flags.folds.map(u32::try_from) {
        None => 0,
        Some(Ok(folds)) if folds >= 2 => folds,
        Some(_) => bail!("--folds: at least 2 (leave it out to hold out one clip at a time)"),
    };
    let exact = flags.exact();
    Ok(pb::ValidateClassRequest {
        class_name: args.class.clone(),
        behavior: args.behavior.clone(),
        folds,
        grid: Some(pb::Grid { size_m: flags.size_m, cells }),
        exact: Some(pb::Exact {
            heading_bins: Some(exact.heading_bins),
            subdivision: Some(exact.subdivision),
            min_lattice_m: Some(exact.min_lattice_m),
        }),
        png: flags.png_dir.is_some(),
    })
}

/// A validated clip's line, its picture written to `--png-dir` first.
fn clip_line(
    c: &pb::ClipValidation,
    args: &ValidateArgs,
    stems: &mut BTreeSet<String>,
) -> anyhow::Result<ClipLine> {
    let png = match &args.validation.png_dir {
        Some(dir) if !c.png.is_empty() => {
            let stem = stem(Path::new(&c.clip));
            if !stems.insert(stem.clone()) {
                bail!("two clips are named {stem:?}: their pictures would overwrite each other");
            }
            let path = dir.join(format!("{stem}.png"));
            std::fs::write(&path, &c.png).with_context(|| format!("writing {}", path.display()))?;
            Some(path)
        }
        _ => None,
    };
    Ok(ClipLine {
        clip: c.clip.clone(),
        fold: c.fold as usize,
        line: line(c.figures.unwrap_or_default()),
        png,
    })
}

fn line(f: pb::ValidationFigures) -> Line {
    Line {
        cells: f.cells,
        map: Figures { violations: f.violations, tightness: f.tightness },
        grassfire: Figures { violations: f.grassfire_violations, tightness: f.grassfire_tightness },
    }
}
