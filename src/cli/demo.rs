//! `motioncost demo`: the main job on the bundled CMU samples: inspect the
//! soldier's clips, build walk and run graphs and save them.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use serde_json::json;

use super::clips::ClipArg;
use super::graph::{build_from_files, build_summary};
use super::inspect::summary;
use super::output::Output;
use super::samples_dir;
use crate::graph::build::BuildParams;
use crate::graph::format;
use crate::mocap::Limits;
use crate::mocap::load::{LengthUnit, load_clip};

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Folder for the graphs (and pictures) the demo writes.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    #[arg(long)]
    pub json: bool,
}

/// Samples of subject 16 with their labels (from the `.labels` sidecars).
fn soldier_clips(behavior: &str) -> anyhow::Result<Vec<ClipArg>> {
    let dir = samples_dir().join("cmu-16");
    let mut clips = Vec::new();
    for entry in
        std::fs::read_dir(&dir).with_context(|| format!("reading samples in {}", dir.display()))?
    {
        let path = entry?.path();
        if path.extension().is_some_and(|e| e == "labels") {
            let label = std::fs::read_to_string(&path)?;
            if label.lines().any(|l| l.trim() == behavior) {
                clips.push(ClipArg { path: path.with_extension(""), labels: Vec::new() });
            }
        }
    }
    clips.sort_by(|a, b| a.path.cmp(&b.path));
    Ok(clips)
}

pub fn run(args: &DemoArgs) -> anyhow::Result<()> {
    let output = Output::from_flag(args.json);
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let mut inspected = Vec::new();
    let mut graphs = serde_json::Map::new();
    for behavior in ["walk", "run"] {
        let clips = soldier_clips(behavior)?;
        for clip in &clips {
            let loaded = load_clip(&clip.path, None, LengthUnit::Auto, &Limits::default())?;
            inspected.push(summary(&loaded));
        }
        let params = BuildParams { class: format!("soldier/{behavior}"), ..BuildParams::default() };
        let (graph, report) = build_from_files(&clips, None, LengthUnit::Auto, &params)?;
        let path = args.out.join(format!("soldier-{behavior}.mcgraph"));
        std::fs::write(&path, format::to_bytes(&graph))
            .with_context(|| format!("writing {}", path.display()))?;
        let mut s = build_summary(&graph, &report);
        s["out"] = json!(path.display().to_string());
        graphs.insert(behavior.to_string(), s);
    }
    match output {
        Output::Json => output.print(&json!({ "clips": inspected, "graphs": graphs })),
        Output::Text => {
            println!("clips (CMU subject 16):");
            for c in &inspected {
                println!(
                    "  {:<12} {:>4} frames  {:>5.2} s  height {:.2} m  path {:>4.2} m  {:>4.2} m/s  turn {:>+7.1}°",
                    c["clip"].as_str().unwrap_or("?"),
                    c["frames"],
                    c["duration_s"].as_f64().unwrap_or(0.0),
                    c["height_m"].as_f64().unwrap_or(0.0),
                    c["root_path_m"].as_f64().unwrap_or(0.0),
                    c["mean_speed_mps"].as_f64().unwrap_or(0.0),
                    c["heading_change_deg"].as_f64().unwrap_or(0.0),
                );
            }
            for (name, g) in &graphs {
                println!("graph soldier/{name}:");
                output.print(g);
            }
        }
    }
    Ok(())
}
