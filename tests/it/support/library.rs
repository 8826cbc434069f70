//! A studio-sized mixed capture library, at any size: many short copies of
//! the bundled CMU subject-16 walks and runs (each turned and moved on the
//! ground, with its own ~1 mm of noise), and near-static clips of people
//! standing about (standing, waving, talking, looking around, pointing,
//! shifting their weight) made from a CMU standing pose with small smooth
//! motion and the same noise. Every clip shows one behavior. The scale
//! tests and the one-hour benchmark build their classes from it.

use std::f64::consts::TAU;

use glam::{DMat3, DVec3};
use motioncost::graph::GroundPose;
use motioncost::graph::build::GraphClip;
use motioncost::mocap::fk::forward_kinematics;
use motioncost::mocap::resample::resample;
use motioncost::mocap::{Axis, Channel, Clip, Motion, Poses};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::sample_clip;

/// Graph rate and transition window of the library's clips.
pub const FPS: f64 = 30.0;
pub const WINDOW: usize = 10;

/// The moving behaviors, and the CMU clips that show each.
pub const LOCOMOTION: [(&str, &[&str]); 4] = [
    ("walk", &["16_15", "16_16"]),
    ("walk_left", &["16_12", "16_17", "16_18", "16_24"]),
    ("walk_right", &["16_13", "16_26", "16_29"]),
    ("run", &["16_35", "16_36", "16_37", "16_39", "16_41", "16_43", "16_51", "16_53", "16_55"]),
];

/// The near-static behaviors.
pub const STANDING: [&str; 6] = ["stand", "wave", "talk", "look", "point", "shift"];

/// What library to make.
#[derive(Debug, Clone)]
pub struct Spec {
    /// At least this many windows of [`WINDOW`] frames in all.
    pub windows: usize,
    /// Share of the windows in near-static clips.
    pub standing_share: f64,
    /// Seconds of each near-static clip.
    pub standing_seconds: f64,
    /// Keep only these CMU joints (fewer joints, a cheaper distance pass);
    /// all 31 when `None`.
    pub joints: Option<&'static [&'static str]>,
    /// Whether every locomotion copy is performed anew ([`performed`]:
    /// its own bone lengths and tempo) rather than the same capture
    /// turned and moved.
    pub perform: bool,
    pub seed: u64,
}

/// Twelve joints that still show legs, trunk, head and both arms.
pub const TWELVE_JOINTS: &[&str] = &[
    "root", "lfemur", "ltibia", "lfoot", "rfemur", "rtibia", "rfoot", "thorax", "head", "lradius",
    "rradius", "rhand",
];

/// The clips, and the behavior names their label bits index.
pub struct Library {
    pub clips: Vec<GraphClip>,
    pub behaviors: Vec<String>,
}

impl Library {
    /// The clips showing `behavior`, in library order.
    pub fn only(&self, behavior: &str) -> Vec<GraphClip> {
        let bit = 1u64 << self.behaviors.iter().position(|b| b == behavior).expect("a behavior");
        self.clips.iter().filter(|c| c.labels[0] == bit).cloned().collect()
    }

    /// Frames of `behavior`'s clips a graph can keep at all: all but a
    /// window at each end of a clip (no transition arrives before a
    /// window's end or leaves within the last window), as clip-edge frames.
    pub fn inner_frames(&self, behavior: &str) -> u64 {
        let inner = |c: &GraphClip| (c.poses.frame_count() + 1).saturating_sub(2 * WINDOW);
        self.only(behavior).iter().map(|c| inner(c) as u64).sum()
    }

    pub fn windows(&self) -> usize {
        self.clips.iter().map(|c| c.poses.frame_count() + 1 - WINDOW).sum()
    }
}

fn windows_of(poses: &Poses) -> usize {
    poses.frame_count() + 1 - WINDOW
}

/// Makes the library: locomotion copies and near-static clips, interleaved
/// as a studio's shot list would be (a copy of every walk and run, then a
/// batch of standing clips, and again).
pub fn library(spec: &Spec) -> Library {
    let load = |name: &str| -> Clip { sample_clip(&format!("cmu-16/{name}.amc")) };
    let mut behaviors: Vec<String> = LOCOMOTION.iter().map(|(b, _)| b.to_string()).collect();
    behaviors.extend(STANDING.iter().map(|b| b.to_string()));
    let sources: Vec<(usize, String, Clip)> = LOCOMOTION
        .iter()
        .enumerate()
        .flat_map(|(b, (_, names))| names.iter().map(move |n| (b, *n)))
        .map(|(b, name)| (b, format!("{name}.amc"), load(name)))
        .collect();
    let moving: Vec<(usize, String, Poses)> = sources
        .iter()
        .map(|(b, name, clip)| {
            (*b, name.clone(), resample(&clip.poses, FPS, usize::MAX).expect("resample"))
        })
        .collect();
    let pose_source = load("16_15");
    let per_copy: usize = moving.iter().map(|(_, _, p)| windows_of(p)).sum();
    let standing_frames = (spec.standing_seconds * FPS).round() as usize + 1;
    let standing_windows = (spec.windows as f64 * spec.standing_share).ceil() as usize;
    let standing_clips = standing_windows.div_ceil(standing_frames + 1 - WINDOW);
    let copies = (spec.windows - standing_windows.min(spec.windows)).div_ceil(per_copy).max(1);
    let batch = standing_clips.div_ceil(copies);

    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let mut clips = Vec::new();
    let mut standing_made = 0;
    for copy in 0..copies {
        for ((b, name, poses), (_, _, source)) in moving.iter().zip(&sources) {
            let moved = if spec.perform {
                place(&performed(source, &mut rng), &mut rng)
            } else {
                place(poses, &mut rng)
            };
            clips.push(graph_clip(format!("{name}#{copy}"), moved, *b, spec.joints));
        }
        for _ in 0..batch.min(standing_clips - standing_made) {
            let b = standing_made % STANDING.len();
            let poses = standing(&pose_source, STANDING[b], standing_frames, &mut rng);
            let moved = place(&poses, &mut rng);
            let name = format!("{}#{}", STANDING[b], standing_made / STANDING.len());
            clips.push(graph_clip(name, moved, LOCOMOTION.len() + b, spec.joints));
            standing_made += 1;
        }
    }
    Library { clips, behaviors }
}

/// `poses` turned about the vertical by a random angle, moved on the
/// ground, with independent noise of up to 1 mm on every coordinate.
fn place(poses: &Poses, rng: &mut ChaCha8Rng) -> Poses {
    let theta = rng.random_range(-3.1..3.1);
    let (tx, tz) = (rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0));
    let rot = DMat3::from_rotation_y(theta);
    let mut noise = || rng.random_range(-0.001..0.001);
    let positions = poses
        .positions
        .iter()
        .map(|p| rot * *p + DVec3::new(tx + noise(), noise(), tz + noise()))
        .collect();
    // The same motion on the ground: R_y(θ) is a left turn by θ.
    let moved = GroundPose::new(tx, -tz, theta);
    let mut out = poses.clone();
    out.positions = positions;
    out.trajectory.poses = poses.trajectory.poses.iter().map(|q| moved.compose(*q)).collect();
    out
}

/// `clip` as another performer would give it: every bone `±10%` longer
/// or shorter (one build for the performer, `±3%` more per bone), the
/// root's travel scaled with the build, and the tempo `±15%` (the motion
/// resampled faster or slower, then played at [`FPS`]).
fn performed(clip: &Clip, rng: &mut ChaCha8Rng) -> Poses {
    let build = rng.random_range(0.91..1.09);
    let mut motion = clip.motion.clone();
    for joint in motion.skeleton.joints.iter_mut().filter(|j| j.parent.is_some()) {
        joint.offset *= build * rng.random_range(0.97..1.03);
    }
    let root: Vec<usize> = [Axis::X, Axis::Y, Axis::Z]
        .iter()
        .map(|&a| column(&motion, "root", Channel::Translation(a)))
        .collect();
    let width = motion.skeleton.channel_count();
    for frame in motion.values.chunks_exact_mut(width) {
        root.iter().for_each(|&c| frame[c] *= build);
    }
    let tempo = rng.random_range(0.85..1.15);
    let poses = forward_kinematics(&motion, clip.meters_per_unit);
    let mut out = resample(&poses, FPS * tempo, usize::MAX).expect("resample");
    out.fps = FPS;
    out
}

/// A clip for the graph: `joints` only (all when `None`), every frame
/// labelled with behavior bit `behavior`.
fn graph_clip(name: String, poses: Poses, behavior: usize, joints: Option<&[&str]>) -> GraphClip {
    let poses = match joints {
        None => poses,
        Some(keep) => {
            let index: Vec<usize> = keep
                .iter()
                .map(|k| poses.joint_names.iter().position(|n| n == k).expect("a CMU joint"))
                .collect();
            let positions = poses
                .positions
                .chunks_exact(poses.joints())
                .flat_map(|frame| index.iter().map(|&j| frame[j]))
                .collect();
            let names = index.iter().map(|&j| poses.joint_names[j].clone()).collect();
            Poses { joint_names: names, parents: vec![None; index.len()], positions, ..poses }
        }
    };
    let labels = vec![1u64 << behavior; poses.frame_count()];
    GraphClip { name, poses, labels, warnings: Vec::new() }
}

/// Column of `joint`'s `channel` in a frame of `motion`.
fn column(motion: &Motion, joint: &str, channel: Channel) -> usize {
    let (offsets, _) = motion.skeleton.channel_offsets();
    let j = motion.skeleton.joint_index(joint).expect("a CMU joint");
    let k = motion.skeleton.joints[j].channels.iter().position(|c| *c == channel);
    offsets[j] + k.expect("the joint has that channel")
}

/// A near-static clip of `frames` frames at [`FPS`]: the mean pose of a
/// CMU walk (legs under the body, arms down), standing at the origin
/// facing the clip's own way, with `behavior`'s small smooth motion on
/// top. Amplitudes, rates and phases vary from clip to clip.
fn standing(source: &Clip, behavior: &str, frames: usize, rng: &mut ChaCha8Rng) -> Poses {
    use Axis::{X, Y, Z};
    use Channel::{Rotation as R, Translation as T};
    let motion = &source.motion;
    let width = motion.skeleton.channel_count();
    let mut mean = vec![0.0; width];
    for f in 0..motion.frame_count() {
        mean.iter_mut().zip(motion.frame(f)).for_each(|(m, v)| *m += v);
    }
    mean.iter_mut().for_each(|m| *m /= motion.frame_count() as f64);
    mean[column(motion, "root", T(X))] = 0.0;
    mean[column(motion, "root", T(Z))] = 0.0;
    mean[column(motion, "root", R(Y))] = 0.0;
    let units = 1.0 / source.meters_per_unit;
    // (joint, channel, amplitude, hertz, offset): a sinusoid added to the
    // mean pose; lengths in meters, angles in degrees.
    let sway = [("root", T(X), 0.012, 0.25, 0.0), ("root", T(Z), 0.008, 0.2, 0.0)];
    let motion_of: &[(&str, Channel, f64, f64, f64)] = match behavior {
        "stand" => &[("thorax", R(X), 1.5, 0.3, 0.0)],
        "wave" => &[
            ("rhumerus", R(Z), 15.0, 0.2, 70.0),
            ("rradius", R(X), 30.0, 1.5, 60.0),
            ("rwrist", R(Y), 10.0, 1.5, 0.0),
        ],
        "talk" => &[
            ("lhumerus", R(X), 10.0, 0.7, -20.0),
            ("rhumerus", R(X), 10.0, 0.9, -20.0),
            ("rradius", R(X), 15.0, 0.8, 40.0),
            ("head", R(X), 5.0, 0.5, 0.0),
        ],
        "look" => &[("upperneck", R(Y), 30.0, 0.25, 0.0), ("head", R(Y), 10.0, 0.3, 0.0)],
        "point" => &[("rhumerus", R(X), 1.0, 3.0, -70.0), ("rradius", R(X), 2.0, 0.5, 10.0)],
        _ => &[
            ("root", T(X), 0.05, 0.2, 0.0),
            ("lfemur", R(Z), 3.0, 0.2, 0.0),
            ("rfemur", R(Z), 3.0, 0.2, 0.0),
            ("lowerback", R(Z), 3.0, 0.2, 0.0),
        ],
    };
    let terms: Vec<(usize, f64, f64, f64, f64)> = sway
        .iter()
        .chain(motion_of)
        .map(|&(joint, channel, amplitude, hertz, offset)| {
            let scale = if matches!(channel, T(_)) { units } else { 1.0 };
            (
                column(motion, joint, channel),
                scale * amplitude * rng.random_range(0.8..1.2),
                hertz * rng.random_range(0.8..1.2),
                rng.random_range(0.0..TAU),
                scale * offset,
            )
        })
        .collect();
    let mut values = Vec::with_capacity(frames * width);
    for f in 0..frames {
        let t = f as f64 / FPS;
        let start = values.len();
        values.extend_from_slice(&mean);
        for &(c, amplitude, hertz, phase, offset) in &terms {
            values[start + c] += offset + amplitude * (TAU * hertz * t + phase).sin();
        }
    }
    let made = Motion { skeleton: motion.skeleton.clone(), fps: FPS, values };
    forward_kinematics(&made, source.meters_per_unit)
}
