//! `motioncost validate`: cross-validation of a behavior's cost maps
//! against held-out clips, as a table or JSON, with a picture per clip.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Args;
use serde_json::{Value, json};

use super::clips::{ClipArg, ReadArgs, load_all};
use super::output::{Output, emit, round};
use motioncost::Control;
use motioncost::costmap::{Algorithm, ExactParams};
use motioncost::validation::{
    ClipSummary, DEFAULT_CELL_M, DEFAULT_SIZE_M, EXACT, Event, Report, Tally, ValidationParams,
    check_params, cross_validate, picture, square_grid,
};

#[derive(Debug, Args)]
pub struct ValidateArgs {
    /// Clips: PATH or PATH=LABEL[,LABEL…]; a PATH.labels sidecar adds labels.
    #[arg(required = true, value_name = "CLIP")]
    pub clips: Vec<String>,
    /// The behavior whose maps are validated.
    #[arg(long)]
    pub behavior: String,
    /// ASF skeleton for AMC clips (default: SUBJECT.asf beside each clip).
    #[arg(long)]
    pub skeleton: Option<PathBuf>,
    #[command(flatten)]
    pub read: ReadArgs,
    /// Folds, clips dealt round-robin in the order given (default: one
    /// clip per fold, leave-one-clip-out).
    #[arg(long)]
    pub folds: Option<usize>,
    /// Side of the square map, meters.
    #[arg(long, default_value_t = DEFAULT_SIZE_M, allow_hyphen_values = true)]
    pub size_m: f64,
    /// Side of one cell, meters (the side is rounded to whole cells).
    #[arg(long, default_value_t = DEFAULT_CELL_M, allow_hyphen_values = true)]
    pub cell_m: f64,
    /// Exact search: heading bins per turn.
    #[arg(long, default_value_t = EXACT.heading_bins)]
    pub heading_bins: u32,
    /// Exact search: smallest search lattice cell, meters.
    #[arg(long, default_value_t = EXACT.min_lattice_m)]
    pub lattice_m: f64,
    /// Write one PNG per validated clip here (`STEM.png`).
    #[arg(long)]
    pub png_dir: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &ValidateArgs) -> anyhow::Result<()> {
    let params = params(args)?;
    let reading = args.read.reading()?;
    let clip_args =
        args.clips.iter().map(|c| ClipArg::parse(c)).collect::<anyhow::Result<Vec<_>>>()?;
    // Refused before the clips are parsed, which can take a while.
    check_params(&params, clip_args.len())?;
    if args.png_dir.is_some() {
        let mut stems = BTreeSet::new();
        if let Some(dup) =
            clip_args.iter().map(|c| stem(&c.path)).find(|s| !stems.insert(s.clone()))
        {
            bail!("two clips are named {dup:?}: their pictures would overwrite each other");
        }
    }
    if let Some(dir) = &args.png_dir {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let clips = load_all(&clip_args, args.skeleton.as_deref(), reading)?;
    let mut pictures: Vec<(usize, PathBuf)> = Vec::new();
    let mut failure: Option<anyhow::Error> = None;
    let report = cross_validate(&clips, &params, &Control::new(), |event| match event {
        Event::Fold { fold, folds, held_out } => {
            eprintln!("fold {}/{folds}: {held_out} clip(s) held out", fold + 1);
        }
        Event::Validated(result) => {
            let Some(dir) = &args.png_dir else { return };
            let path = dir.join(format!("{}.png", stem(&clip_args[result.index].path)));
            let written = std::fs::File::create(&path)
                .with_context(|| format!("creating {}", path.display()))
                .and_then(|file| {
                    let out = std::io::BufWriter::new(file);
                    picture::render(result, &args.behavior, "exact", out)
                        .with_context(|| format!("rendering {}", path.display()))
                });
            match written {
                Ok(()) => pictures.push((result.index, path)),
                Err(e) => {
                    failure.get_or_insert(e);
                }
            }
        }
        Event::Skipped(skipped) => eprintln!("skipped {}: {}", skipped.clip, skipped.reason),
    })
    .with_context(|| format!("validating {:?}", args.behavior))?;
    if let Some(e) = failure {
        return Err(e);
    }
    let summary = report_json(&args.behavior, &report, &pictures);
    if args.json { Output::Json.print(&summary) } else { emit(&table(&report)) }
}

/// The validation these flags describe.
fn params(args: &ValidateArgs) -> anyhow::Result<ValidationParams> {
    let (size, cell) = (args.size_m, args.cell_m);
    let Some(grid) = square_grid(size, cell) else {
        bail!(
            "--size-m {size} --cell-m {cell}: the map needs positive sizes, a cell within the map"
        );
    };
    let mut params = ValidationParams::new(&args.behavior, grid);
    params.folds = args.folds;
    params.build.class = "validate".into();
    params.algorithm = Algorithm::Exact(ExactParams {
        heading_bins: args.heading_bins,
        min_lattice_m: args.lattice_m,
        ..EXACT
    });
    Ok(params)
}

fn stem(path: &Path) -> String {
    path.file_stem().map_or_else(|| "clip".into(), |s| s.to_string_lossy().into_owned())
}

/// The figures of a tally under the JSON's keys.
fn figures_json(map: &Tally, grassfire: &Tally) -> Value {
    let (m, g) = (map.figures(), grassfire.figures());
    json!({
        "cells": map.cells,
        "violations": round(m.violations, 4),
        "tightness": m.tightness.map(|t| round(t, 4)),
        "grassfire_violations": round(g.violations, 4),
        "grassfire_tightness": g.tightness.map(|t| round(t, 4)),
    })
}

/// What `validate --json` prints.
#[must_use]
pub fn report_json(behavior: &str, report: &Report, pictures: &[(usize, PathBuf)]) -> Value {
    let clip = |c: &ClipSummary| {
        let mut value = figures_json(&c.map, &c.grassfire);
        value["clip"] = json!(c.clip);
        value["fold"] = json!(c.fold);
        if let Some((_, path)) = pictures.iter().find(|(i, _)| *i == c.index) {
            value["png"] = json!(path.display().to_string());
        }
        value
    };
    let skipped: Vec<Value> =
        report.skipped.iter().map(|s| json!({ "clip": s.clip, "reason": s.reason })).collect();
    json!({
        "behavior": behavior,
        "folds": report.folds,
        "clips": report.clips.iter().map(clip).collect::<Vec<_>>(),
        "overall": figures_json(&report.map, &report.grassfire),
        "skipped": skipped,
    })
}

/// The report as an aligned table, overall last, skipped clips below.
#[must_use]
pub fn table(report: &Report) -> String {
    let fmt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
    let row = |name: &str, map: &Tally, grassfire: &Tally| {
        let (m, g) = (map.figures(), grassfire.figures());
        let (mv, mt, gv, gt) = (m.violations, fmt(m.tightness), g.violations, fmt(g.tightness));
        format!("{name:<14} {:>6}  {mv:>10.3} {mt:>9}  {gv:>10.3} {gt:>9}\n", map.cells)
    };
    let mut out = format!("{:<22}  {:<20}  {}\n", "", "cost map", "grassfire");
    let (clip, cells, v, t) = ("clip", "cells", "violations", "tightness");
    out += &format!("{clip:<14} {cells:>6}  {v:>10} {t:>9}  {v:>10} {t:>9}\n");
    for c in &report.clips {
        out += &row(&c.clip, &c.map, &c.grassfire);
    }
    out += &row("overall", &report.map, &report.grassfire);
    for s in &report.skipped {
        out += &format!("skipped {}: {}\n", s.clip, s.reason);
    }
    out
}
