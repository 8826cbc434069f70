//! A validation's results as people and scripts read them, from the
//! library's report (`validate`) or the server's events (`client
//! validate`): one line per validated clip, the overall, the clips
//! skipped; a table or JSON.

use std::path::PathBuf;

use serde_json::{Value, json};

use super::output::round;
use motioncost::validation::{ClipSummary, Figures, Report, Tally};

/// One line of the results: the cells compared and the figures of the
/// cost map and of grassfire, for a clip or overall.
#[derive(Debug, Clone, Copy)]
pub struct Line {
    pub cells: u64,
    pub map: Figures,
    pub grassfire: Figures,
}

impl Line {
    fn of(map: &Tally, grassfire: &Tally) -> Self {
        Self { cells: map.cells as u64, map: map.figures(), grassfire: grassfire.figures() }
    }
}

/// A validated clip's line, and its picture if one was written.
#[derive(Debug, Clone)]
pub struct ClipLine {
    pub clip: String,
    pub fold: usize,
    pub line: Line,
    pub png: Option<PathBuf>,
}

/// What `validate` and `client validate` print: the library's report
/// here, the server's events there.
#[derive(Debug, Clone)]
pub struct Summary {
    pub behavior: String,
    pub folds: usize,
    pub clips: Vec<ClipLine>,
    pub overall: Line,
    /// Each skipped clip and why.
    pub skipped: Vec<(String, String)>,
}

impl Summary {
    /// The summary of a local report, with the pictures written per clip
    /// index.
    #[must_use]
    pub fn of(behavior: &str, report: &Report, pictures: &[(usize, PathBuf)]) -> Self {
        let clip = |c: &ClipSummary| ClipLine {
            clip: c.clip.clone(),
            fold: c.fold,
            line: Line::of(&c.map, &c.grassfire),
            png: pictures.iter().find(|(i, _)| *i == c.index).map(|(_, p)| p.clone()),
        };
        Self {
            behavior: behavior.to_string(),
            folds: report.folds,
            clips: report.clips.iter().map(clip).collect(),
            overall: Line::of(&report.map, &report.grassfire),
            skipped: report.skipped.iter().map(|s| (s.clip.clone(), s.reason.clone())).collect(),
        }
    }
}

/// The figures of a line under the JSON's keys.
fn figures_json(line: &Line) -> Value {
    let (m, g) = (line.map, line.grassfire);
    json!({
        "cells": line.cells,
        "violations": round(m.violations, 4),
        "tightness": m.tightness.map(|t| round(t, 4)),
        "grassfire_violations": round(g.violations, 4),
        "grassfire_tightness": g.tightness.map(|t| round(t, 4)),
    })
}

/// What `validate --json` prints.
#[must_use]
pub fn summary_json(summary: &Summary) -> Value {
    let clip = |c: &ClipLine| {
        let mut value = figures_json(&c.line);
        value["clip"] = json!(c.clip);
        value["fold"] = json!(c.fold);
        if let Some(path) = &c.png {
            value["png"] = json!(path.display().to_string());
        }
        value
    };
    let skipped: Vec<Value> = summary
        .skipped
        .iter()
        .map(|(clip, reason)| json!({ "clip": clip, "reason": reason }))
        .collect();
    json!({
        "behavior": summary.behavior,
        "folds": summary.folds,
        "clips": summary.clips.iter().map(clip).collect::<Vec<_>>(),
        "overall": figures_json(&summary.overall),
        "skipped": skipped,
    })
}

/// The summary as an aligned table, overall last, skipped clips below.
#[must_use]
pub fn table(summary: &Summary) -> String {
    let fmt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
    let row = |name: &str, line: &Line| {
        let (m, g) = (line.map, line.grassfire);
        let (mv, mt, gv, gt) = (m.violations, fmt(m.tightness), g.violations, fmt(g.tightness));
        format!("{name:<14} {:>6}  {mv:>10.3} {mt:>9}  {gv:>10.3} {gt:>9}\n", line.cells)
    };
    let mut out = format!("{:<22}  {:<20}  {}\n", "", "cost map", "grassfire");
    let (clip, cells, v, t) = ("clip", "cells", "violations", "tightness");
    out += &format!("{clip:<14} {cells:>6}  {v:>10} {t:>9}  {v:>10} {t:>9}\n");
    for c in &summary.clips {
        out += &row(&c.clip, &c.line);
    }
    out += &row("overall", &summary.overall);
    for (clip, reason) in &summary.skipped {
        out += &format!("skipped {clip}: {reason}\n");
    }
    out
}
