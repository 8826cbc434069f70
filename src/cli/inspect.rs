//! `motioncost inspect`: what a clip holds, in meters and seconds.

use std::io::{BufWriter, Write};
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use serde_json::{Value, json};

use super::clips::{ReadArgs, load_clip};
use super::output::{Output, round, warn};
use motioncost::mocap::Clip;
use motioncost::mocap::Limits;

#[derive(Debug, Args)]
pub struct InspectArgs {
    /// A .bvh or .amc clip.
    pub file: PathBuf,
    /// The ASF skeleton of an AMC clip (default: SUBJECT.asf beside it).
    #[arg(long)]
    pub skeleton: Option<PathBuf>,
    #[command(flatten)]
    pub read: ReadArgs,
    /// Write `frame,joint,x,y,z` global positions (meters, mocap y-up axes).
    #[arg(long, value_name = "OUT.csv")]
    pub positions: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &InspectArgs) -> anyhow::Result<()> {
    let reading = args.read.reading()?;
    let clip = load_clip(&args.file, args.skeleton.as_deref(), reading, &Limits::default())?;
    if let Some(out) = &args.positions {
        write_positions(&clip, out).with_context(|| format!("writing {}", out.display()))?;
    }
    let warnings: Vec<String> = clip.warnings().iter().map(ToString::to_string).collect();
    warn(&clip.name, &warnings);
    Output::from_flag(args.json).print(&summary(&clip))
}

/// The figures `inspect` prints for a clip.
#[must_use]
pub fn summary(clip: &Clip) -> Value {
    let poses = &clip.poses;
    // Sample the path every ~0.1 s so gait sway does not count as travel.
    let stride = (poses.fps * 0.1).round().max(1.0) as usize;
    let joints = clip.motion.skeleton.joints.iter().filter(|j| !j.end_site).count();
    let figure = &clip.figure;
    let warnings: Vec<String> = clip.warnings().iter().map(ToString::to_string).collect();
    json!({
        "clip": clip.name,
        "frames": poses.frame_count(),
        "fps": poses.fps,
        "duration_s": round(poses.duration_s(), 4),
        "joints": joints,
        "height_m": round(figure.height_m, 4),
        "unit": clip.unit.name(),
        "unit_inferred": clip.unit_inferred,
        "meters_per_unit": clip.meters_per_unit,
        "offsets_replaced_by_channels": figure.replaced_offsets,
        "root_path_m": round(poses.trajectory.path_length(stride), 4),
        "mean_speed_mps": round(figure.mean_speed_mps, 4),
        "top_speed_mps": round(figure.top_speed_mps, 4),
        "heading_change_deg": round(poses.trajectory.heading_change().to_degrees(), 2),
        "facing": {
            "source": figure.facing.source.name(),
            "confidence": round(figure.facing.confidence, 3),
            "ambiguous": figure.facing.is_ambiguous(),
            "travel_offset_deg": figure.travel_offset_rad.map(|a| round(a.to_degrees(), 1)),
        },
        "labels": clip.labels.names(),
        "warnings": warnings,
    })
}

fn write_positions(clip: &Clip, out: &PathBuf) -> std::io::Result<()> {
    let mut w = BufWriter::new(std::fs::File::create(out)?);
    writeln!(w, "frame,joint,x,y,z")?;
    let poses = &clip.poses;
    for f in 0..poses.frame_count() {
        for (name, p) in poses.joint_names.iter().zip(poses.frame(f)) {
            writeln!(w, "{f},{name},{},{},{}", p.x, p.y, p.z)?;
        }
    }
    w.flush()
}
