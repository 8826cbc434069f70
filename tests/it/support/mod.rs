//! Shared test helpers: tolerant float asserts, sample paths, a
//! procedural walker whose motion is known exactly, a studio-sized mixed
//! library ([`library`]), the process's peak memory, the server in
//! process ([`server`]) and two callers of it with tokens of their own
//! ([`callers`]), the real binary as a child ([`process`]) and mixed
//! traffic against it ([`soak`], through [`client`]), fresh
//! PostgreSQL databases ([`postgres`]), and an interpreter with the Python
//! package installed ([`python`]).
#![allow(dead_code)]

pub mod callers;
pub mod client;
pub mod geodesic;
pub mod library;
pub mod postgres;
pub mod process;
pub mod python;
pub mod rig;
pub mod server;
pub mod soak;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use glam::{DMat3, DVec3};
use motioncost::costmap::CostMap;
use motioncost::graph::prune::restrict_to_behavior;
use motioncost::graph::{EdgeKind, MotionGraph};
use motioncost::mocap::files::{find_skeleton, sidecar_path};
use motioncost::mocap::{
    AngleUnit, Axis, Channel, Clip, ClipFormat, ClipHeader, Joint, LengthUnit, Limits, Motion,
    OffsetFrame, ParseError, Skeleton, asf, labels, read_clip,
};

/// Asserts `|a - b| <= tol`, printing both and the difference.
#[macro_export]
macro_rules! assert_close {
    ($a:expr, $b:expr, $tol:expr) => {{
        let (a, b, tol): (f64, f64, f64) = ($a, $b, $tol);
        assert!(
            (a - b).abs() <= tol,
            "{} = {a} vs {} = {b}: diff {} > {tol}",
            stringify!($a),
            stringify!($b),
            (a - b).abs()
        );
    }};
}

/// A bundled sample file.
pub fn sample(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("samples").join(rel)
}

/// Reads a clip file as the bundled samples are laid out: an AMC moves the
/// `SUBJECT.asf` beside it; a `PATH.labels` sidecar, if any, adds labels.
pub fn load_clip(path: &Path, unit: LengthUnit) -> Result<Clip, ParseError> {
    let limits = Limits::default();
    let read = |p: &Path| std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let extension = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    let format = ClipFormat::from_extension(extension).expect("a .bvh or .amc clip");
    let skeleton = (format == ClipFormat::Amc).then(|| {
        let asf_path = find_skeleton(path).expect("the skeleton beside the clip");
        asf::parse(read(&asf_path).as_slice(), &limits).expect("sample skeleton parses")
    });
    let name = path.file_name().expect("file name").to_string_lossy().into_owned();
    let header = ClipHeader { name, unit, skeleton: skeleton.as_ref(), ..ClipHeader::default() };
    let mut clip = read_clip(read(path).as_slice(), format, header, &limits)?;
    if let Ok(text) = std::fs::read(sidecar_path(path)) {
        let found = labels::parse(text.as_slice(), clip.motion.frame_count(), &limits)?;
        clip.add_labels(found, &limits)?;
    }
    Ok(clip)
}

/// A bundled sample clip (`cmu-16/16_35.amc`), unit from its file or
/// inferred.
pub fn sample_clip(rel: &str) -> Clip {
    load_clip(&sample(rel), LengthUnit::Auto).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// The clips of a bundled sample folder (e.g. `cmu-16`), sorted; with
/// `behavior`, only those whose `.labels` sidecar names it.
pub fn sample_clips(folder: &str, behavior: Option<&str>) -> Vec<PathBuf> {
    let dir = sample(folder);
    let entries = std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let mut clips: Vec<PathBuf> = entries
        .map(|entry| entry.expect("sample folder entry").path())
        .filter(|path| path.extension().is_some_and(|e| e == "amc" || e == "bvh"))
        .filter(|path| {
            behavior.is_none_or(|b| {
                let text = std::fs::read_to_string(sidecar_path(path)).unwrap_or_default();
                labels::names_in(&text, &Limits::default()).iter().any(|l| l == b)
            })
        })
        .collect();
    clips.sort();
    clips
}

/// A BVH-style joint.
pub fn joint(name: &str, parent: Option<usize>, offset: DVec3, channels: Vec<Channel>) -> Joint {
    let rotation_order = channels
        .iter()
        .filter_map(|c| match c {
            Channel::Rotation(a) => Some(*a),
            Channel::Translation(_) => None,
        })
        .collect();
    Joint {
        name: name.into(),
        parent,
        offset,
        offset_frame: OffsetFrame::Parent,
        axis: DMat3::IDENTITY,
        end_site: channels.is_empty(),
        channels,
        rotation_order,
    }
}

/// A stick figure facing +z at rest (toes ahead, left hip at +x, as CMU),
/// 1 unit = 1 m: hips at 0.95 m, legs 0.9 m, torso and head 0.75 m.
pub fn walker_skeleton() -> Skeleton {
    use Axis::*;
    use Channel::*;
    let root =
        vec![Translation(X), Translation(Y), Translation(Z), Rotation(Z), Rotation(X), Rotation(Y)];
    let rot = || vec![Rotation(Z), Rotation(X), Rotation(Y)];
    let v = DVec3::new;
    let joints = vec![
        joint("hips", None, DVec3::ZERO, root),
        joint("lhip", Some(0), v(0.1, 0.0, 0.0), rot()),
        joint("lknee", Some(1), v(0.0, -0.45, 0.0), rot()),
        joint("lankle", Some(2), v(0.0, -0.45, 0.0), rot()),
        joint("ltoe", Some(3), v(0.0, -0.05, 0.15), vec![]),
        joint("rhip", Some(0), v(-0.1, 0.0, 0.0), rot()),
        joint("rknee", Some(5), v(0.0, -0.45, 0.0), rot()),
        joint("rankle", Some(6), v(0.0, -0.45, 0.0), rot()),
        joint("rtoe", Some(7), v(0.0, -0.05, 0.15), vec![]),
        joint("spine", Some(0), v(0.0, 0.3, 0.0), rot()),
        joint("head", Some(9), v(0.0, 0.45, 0.0), vec![]),
    ];
    Skeleton { joints, angle_unit: AngleUnit::Degrees, meters_per_unit: None }
}

/// A walker at `speed` m/s for `seconds` at `fps`, turning at a constant
/// rate by `turn_deg` in total (positive = left), legs swinging.
pub fn walker(speed: f64, seconds: f64, fps: f64, turn_deg: f64) -> Motion {
    let skeleton = walker_skeleton();
    let frames = (seconds * fps).round() as usize + 1;
    let channels = skeleton.channel_count();
    let mut values = Vec::with_capacity(frames * channels);
    let (mut x, mut z) = (0.0f64, 0.0f64);
    for f in 0..frames {
        let t = f as f64 / fps;
        let yaw = turn_deg * t / seconds;
        let swing = 25.0 * (t * 2.0 * std::f64::consts::PI).sin();
        // Root: position, then Z X Y rotations (only yaw about Y).
        values.extend([x, 0.95, z, 0.0, 0.0, yaw]);
        for leg_sign in [1.0, -1.0] {
            values.extend([0.0, swing * leg_sign, 0.0]);
            values.extend([0.0, (swing * leg_sign).max(0.0), 0.0]);
            values.extend([0.0, 0.0, 0.0]);
        }
        values.extend([0.0, 3.0, 0.0]);
        // Facing at this yaw: R_y(yaw)·(0,0,1) = (sin, 0, cos).
        let (s, c) = yaw.to_radians().sin_cos();
        x += s * speed / fps;
        z += c * speed / fps;
    }
    Motion { skeleton, fps, values }
}

/// Mean excess of `mc` over `ex`, in frames, over cells both reach.
pub fn mean_gap(mc: &CostMap, ex: &CostMap) -> f64 {
    let gaps: Vec<f64> = mc
        .frames
        .iter()
        .zip(&ex.frames)
        .filter(|(m, e)| m.is_finite() && e.is_finite())
        .map(|(m, e)| m - e)
        .collect();
    gaps.iter().sum::<f64>() / gaps.len() as f64
}

/// CPU seconds (user + system) this process has used, from
/// `/proc/self/stat` (in USER_HZ = 100 ticks per second); `None` where
/// there is no such file. On a shared machine, CPU seconds next to wall
/// seconds say how much of the machine a run had.
pub fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name, which is in parentheses and may hold
    // spaces: state is field 3, utime 14 and stime 15.
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| fields.get(i - 3)?.parse::<f64>().ok();
    Some((ticks(14)? + ticks(15)?) / 100.0)
}

/// Peak resident memory of this process in MiB (`VmHWM` of
/// `/proc/self/status`; `None` where there is no such file).
pub fn peak_rss_mib() -> Option<f64> {
    status_mib("self", "VmHWM")
}

/// Starts [`peak_rss_mib`] afresh from the memory resident now (Linux
/// `clear_refs`), so that one phase's peak can be told from an earlier
/// one's; does nothing where there is no such file.
pub fn reset_peak_rss() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// A memory figure (`VmRSS`, `VmHWM`, ...) of process `pid` (or `self`) in
/// MiB, from `/proc/PID/status`; `None` where there is no such file.
pub fn status_mib(pid: &str, field: &str) -> Option<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line =
        status.lines().find(|l| l.strip_prefix(field).is_some_and(|r| r.starts_with(':')))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// A behavior's subgraph as frames: per clip (by name) the runs of frames
/// its clip edges play, and its transitions (clip, frame, clip, frame,
/// exact distance bits). Other behaviors' transitions cut a behavior's
/// clips into more edges without changing this.
#[derive(Debug, PartialEq, Eq)]
pub struct FrameLevel {
    pub runs: BTreeMap<String, Vec<(u32, u32)>>,
    pub transitions: BTreeSet<(String, u32, String, u32, u64)>,
}

impl FrameLevel {
    /// Frames of `graph`'s clips in `behavior`'s subgraph.
    pub fn of(graph: &MotionGraph, behavior: &str) -> FrameLevel {
        let b = graph.behavior_index(behavior).expect("the graph has the behavior");
        let sub = restrict_to_behavior(graph, b);
        let at = |node: u32| {
            let n = sub.nodes[node as usize];
            (sub.clips[n.clip as usize].name.clone(), n.frame)
        };
        let mut runs: BTreeMap<String, Vec<(u32, u32)>> = BTreeMap::new();
        let mut transitions = BTreeSet::new();
        for e in &sub.edges {
            let ((from_clip, from), (to_clip, to)) = (at(e.from), at(e.to));
            match e.kind {
                EdgeKind::Clip => runs.entry(from_clip).or_default().push((from, to)),
                EdgeKind::Transition { distance } => {
                    transitions.insert((from_clip, from, to_clip, to, distance.to_bits()));
                }
            }
        }
        for spans in runs.values_mut() {
            spans.sort_unstable();
            let mut merged: Vec<(u32, u32)> = Vec::with_capacity(spans.len());
            for &(s, e) in spans.iter() {
                match merged.last_mut() {
                    Some(last) if last.1 == s => last.1 = e,
                    _ => merged.push((s, e)),
                }
            }
            *spans = merged;
        }
        FrameLevel { runs, transitions }
    }

    /// Frames of all runs.
    pub fn frames(&self) -> u64 {
        self.runs.values().flatten().map(|(s, e)| u64::from(e - s)).sum()
    }
}
