//! `motioncost inspect`: what a clip holds, in meters and seconds.

use std::io::{BufWriter, Write};
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use serde_json::{Value, json};

use super::clips::load_clip;
use super::clips::parse_unit;
use super::output::{Output, round};
use motioncost::mocap::Clip;
use motioncost::mocap::Limits;

#[derive(Debug, Args)]
pub struct InspectArgs {
    /// A .bvh or .amc clip.
    pub file: PathBuf,
    /// The ASF skeleton of an AMC clip (default: SUBJECT.asf beside it).
    #[arg(long)]
    pub skeleton: Option<PathBuf>,
    /// Length unit: meters, centimeters, millimeters, inches, cmu (1/0.45
    /// inch, the public CMU BVH conversions), a number of meters per unit,
    /// or auto (an ASF's own; for BVH, from the standing height).
    #[arg(long, default_value = "auto")]
    pub unit: String,
    /// Write `frame,joint,x,y,z` global positions (meters, mocap y-up axes).
    #[arg(long, value_name = "OUT.csv")]
    pub positions: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &InspectArgs) -> anyhow::Result<()> {
    let unit = parse_unit(&args.unit)?;
    let clip = load_clip(&args.file, args.skeleton.as_deref(), unit, &Limits::default())?;
    if let Some(out) = &args.positions {
        write_positions(&clip, out).with_context(|| format!("writing {}", out.display()))?;
    }
    Output::from_flag(args.json).print(&summary(&clip));
    Ok(())
}

/// The figures `inspect` prints for a clip.
#[must_use]
pub fn summary(clip: &Clip) -> Value {
    let poses = &clip.poses;
    let duration = poses.duration_s();
    // Sample the path every ~0.1 s so gait sway does not count as travel.
    let stride = (poses.fps * 0.1).round().max(1.0) as usize;
    let path = poses.trajectory.path_length(stride);
    let joints = clip.motion.skeleton.joints.iter().filter(|j| !j.end_site).count();
    json!({
        "clip": clip.name,
        "frames": poses.frame_count(),
        "fps": poses.fps,
        "duration_s": round(duration, 4),
        "joints": joints,
        "height_m": round(clip.height_m(), 4),
        "unit": clip.unit.name(),
        "unit_inferred": clip.unit_inferred,
        "meters_per_unit": clip.meters_per_unit,
        "root_path_m": round(path, 4),
        "mean_speed_mps": round(if duration > 0.0 { path / duration } else { 0.0 }, 4),
        "heading_change_deg": round(poses.trajectory.heading_change().to_degrees(), 2),
        "labels": clip.labels.names(),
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
