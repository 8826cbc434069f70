//! Forward kinematics: channel values to global joint positions in meters,
//! and the root's trajectory on the ground.
//!
//! The trajectory follows the joint that carries the character's
//! translation (usually the root; some exporters put a static root above a
//! moving hips joint). Heading is where the pelvis *faces*: the skeleton's
//! forward axis in the pelvis's own frame, turned by the pelvis's global
//! rotation and projected on the ground. Walking backward keeps the heading.
//!
//! A [`Rig`] reads what the file leaves implicit from the motion itself:
//! whether each joint's translation channels add to its offset or replace
//! it ([`TranslationRule`]), and, from posed frames rather than the zero
//! pose, the forward axis and the standing height ([`Body`]). Any two rigs
//! of one global motion therefore give the same numbers.

use glam::{DMat3, DVec3};

use super::body::{Body, Posed};
use super::{Channel, GroundPose, Motion, OffsetFrame, Skeleton, wrap_angle};

/// Global joint positions per frame, meters, mocap y-up axes: every joint
/// of the skeleton but zero-length end sites, in skeleton order.
#[derive(Debug, Clone, PartialEq)]
pub struct Poses {
    pub joint_names: Vec<String>,
    pub parents: Vec<Option<usize>>,
    pub fps: f64,
    /// Frame-major: `positions[f * joints + j]`.
    pub positions: Vec<DVec3>,
    pub trajectory: Trajectory,
}

impl Poses {
    #[must_use]
    pub fn joints(&self) -> usize {
        self.joint_names.len()
    }

    #[must_use]
    pub fn frame_count(&self) -> usize {
        self.trajectory.poses.len()
    }

    #[must_use]
    pub fn frame(&self, f: usize) -> &[DVec3] {
        let j = self.joints();
        &self.positions[f * j..(f + 1) * j]
    }

    #[must_use]
    pub fn duration_s(&self) -> f64 {
        self.frame_count().saturating_sub(1) as f64 / self.fps
    }
}

/// The root on the ground, one pose per frame, heading unwrapped so that its
/// net change over a clip is the turn the character made.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trajectory {
    pub poses: Vec<GroundPose>,
    /// The joint the trajectory follows.
    pub pelvis: usize,
}

impl Trajectory {
    /// Net heading change, radians, counter-clockwise positive.
    #[must_use]
    pub fn heading_change(&self) -> f64 {
        match (self.poses.first(), self.poses.last()) {
            (Some(a), Some(b)) => b.heading - a.heading,
            _ => 0.0,
        }
    }

    /// Length of the ground path sampled every `stride` frames (a stride of
    /// about 0.1 s keeps gait sway out of the length).
    #[must_use]
    pub fn path_length(&self, stride: usize) -> f64 {
        let stride = stride.max(1);
        let mut samples: Vec<&GroundPose> = self.poses.iter().step_by(stride).collect();
        if let Some(last) = self.poses.last()
            && !(self.poses.len() - 1).is_multiple_of(stride)
        {
            samples.push(last);
        }
        samples.windows(2).map(|w| (w[1].x - w[0].x).hypot(w[1].y - w[0].y)).sum()
    }

    /// Mean ground speed at `fps`, m/s: the path sampled every 0.1 s (see
    /// [`path_length`](Self::path_length)) over the clip's duration; zero
    /// for a clip of one frame.
    #[must_use]
    pub fn mean_speed(&self, fps: f64) -> f64 {
        let duration = self.poses.len().saturating_sub(1) as f64 / fps;
        let stride = (fps * 0.1).round().max(1.0) as usize;
        if duration > 0.0 { self.path_length(stride) / duration } else { 0.0 }
    }

    /// The centred windows of [`WINDOW_S`](super::WINDOW_S) at `fps`, as
    /// (first, last) frames: one per frame that has a whole window, or the
    /// whole clip when it is shorter than one.
    fn windows(&self, fps: f64) -> impl Iterator<Item = (usize, usize)> {
        let half = super::window_half_frames(fps);
        let last = self.poses.len().saturating_sub(1);
        let whole = (last < 2 * half && last > 0).then_some((0, last));
        let centred =
            (2 * half <= last).then(|| (half..=last - half).map(move |k| (k - half, k + half)));
        whole.into_iter().chain(centred.into_iter().flatten())
    }

    /// The highest ground speed the root holds over a window of
    /// [`WINDOW_S`](super::WINDOW_S) at `fps`, m/s (straight-line
    /// displacement over the window, so that per-frame jitter does not
    /// count).
    #[must_use]
    pub fn top_speed(&self, fps: f64) -> f64 {
        self.windows(fps)
            .map(|(lo, hi)| {
                let (a, b) = (self.poses[lo], self.poses[hi]);
                (b.x - a.x).hypot(b.y - a.y) * fps / (hi - lo) as f64
            })
            .fold(0.0, f64::max)
    }

    /// Which way the root travels relative to where it faces: the angle of
    /// the summed displacement of every window, each turned into the frame
    /// of the heading at its centre (0 straight ahead, ±π backward, left
    /// positive). `None` when the summed displacement is under a meter:
    /// the clip does not travel.
    #[must_use]
    pub fn travel_offset(&self, fps: f64) -> Option<f64> {
        let (mut ahead, mut left) = (0.0, 0.0);
        for (lo, hi) in self.windows(fps) {
            let (a, b) = (self.poses[lo], self.poses[hi]);
            let centre = self.poses[(lo + hi) / 2];
            let local = GroundPose::new(0.0, 0.0, centre.heading).relative(GroundPose::new(
                b.x - a.x,
                b.y - a.y,
                0.0,
            ));
            ahead += local.x;
            left += local.y;
        }
        // Each frame of travel is counted by about a window's worth of windows.
        let per_window = 2.0 * super::window_half_frames(fps) as f64;
        (ahead.hypot(left) / per_window >= 1.0).then(|| left.atan2(ahead))
    }
}

/// Runs forward kinematics over every frame of `motion`, with lengths scaled
/// by `meters_per_unit`: [`Rig::of`] then [`Rig::pose`].
///
/// # Complexity
/// O(frames × joints); it stores frames × joints positions, which callers
/// bound first ([`Limits::check_samples`](super::Limits::check_samples)).
#[must_use]
pub fn forward_kinematics(motion: &Motion, meters_per_unit: f64) -> Poses {
    Rig::of(motion).pose(motion, meters_per_unit)
}

/// A motion's joints resolved once: where each joint's values sit, which
/// rule its translation channels follow, which joint carries the
/// character, and what posed frames say about the body (facing, height).
pub struct Rig {
    plan: JointPlan,
    pelvis: usize,
    body: Body,
}

impl Rig {
    /// Resolves `motion`'s rig from the motion itself (see
    /// [`TranslationRule`] and [`Body`]).
    ///
    /// # Complexity
    /// O(frames × channels) to read the channels once, plus FK of at most
    /// 64 sampled frames.
    #[must_use]
    pub fn of(motion: &Motion) -> Self {
        let plan = JointPlan::new(motion);
        let pelvis = pelvis_joint(motion);
        let posed = posed(motion, &plan);
        let body = Body::of(&motion.skeleton, &posed, pelvis);
        Self { plan, pelvis, body }
    }

    /// What posed frames say about the body, in the file's length unit.
    #[must_use]
    pub fn body(&self) -> &Body {
        &self.body
    }

    /// Joints whose translation channels replace their offset
    /// ([`TranslationRule::Replace`]).
    #[must_use]
    pub fn replaced_offsets(&self) -> usize {
        self.plan.rules.iter().filter(|&&r| r == TranslationRule::Replace).count()
    }

    /// Global positions of every frame and the root's ground trajectory,
    /// lengths scaled by `meters_per_unit`.
    #[must_use]
    pub fn pose(&self, motion: &Motion, meters_per_unit: f64) -> Poses {
        let skeleton = &motion.skeleton;
        let frames = motion.frame_count();
        let joints = skeleton.joints.len();
        // A zero-length end site is its parent's point again: it would
        // count that point twice in every distance, so it is left out.
        let point = |j: &super::Joint| !(j.end_site && j.offset == DVec3::ZERO);
        let mut index = vec![0usize; joints];
        let mut kept = 0;
        for (j, joint) in skeleton.joints.iter().enumerate() {
            index[j] = kept;
            kept += usize::from(point(joint));
        }
        let (pelvis, forward) = (self.pelvis, self.body.forward);
        let mut positions = Vec::with_capacity(frames * kept);
        let mut frame = Vec::with_capacity(joints);
        let mut rotations = vec![DMat3::IDENTITY; joints];
        let mut poses = Vec::with_capacity(frames);
        let mut previous_heading: Option<f64> = None;
        for f in 0..frames {
            frame.clear();
            pose_frame(
                skeleton,
                &self.plan,
                motion.frame(f),
                meters_per_unit,
                &mut rotations,
                &mut frame,
            );
            positions.extend(
                frame.iter().zip(&skeleton.joints).filter(|(_, j)| point(j)).map(|(p, _)| *p),
            );
            let p = frame[pelvis];
            let facing = rotations[pelvis] * forward;
            let raw = (-facing.z).atan2(facing.x);
            let heading = match previous_heading {
                Some(prev) => prev + wrap_angle(raw - prev),
                None => raw,
            };
            previous_heading = Some(heading);
            poses.push(GroundPose::new(p.x, -p.z, heading));
        }
        let points = || skeleton.joints.iter().filter(|j| point(j));
        Poses {
            joint_names: points().map(|j| j.name.clone()).collect(),
            parents: points().map(|j| j.parent.map(|p| index[p])).collect(),
            fps: motion.fps,
            positions,
            trajectory: Trajectory { poses, pelvis: index[pelvis] },
        }
    }
}

/// Most frames the posed estimates look at: spread over the clip, enough
/// for a robust median, few enough to cost nothing next to the full FK.
const POSED_SAMPLES: usize = 64;

/// Frames `0..frames` spread evenly, at most [`POSED_SAMPLES`] of them.
fn sample_frames(frames: usize) -> impl Iterator<Item = usize> {
    let n = frames.min(POSED_SAMPLES);
    (0..n).map(move |i| if n > 1 { i * (frames - 1) / (n - 1) } else { 0 })
}

/// The sampled frames of `motion` posed in file units.
fn posed(motion: &Motion, plan: &JointPlan) -> Posed {
    let joints = motion.skeleton.joints.len();
    let mut positions = Vec::new();
    let mut rotations = Vec::new();
    let mut frame_rotations = vec![DMat3::IDENTITY; joints];
    for f in sample_frames(motion.frame_count()) {
        let values = motion.frame(f);
        pose_frame(&motion.skeleton, plan, values, 1.0, &mut frame_rotations, &mut positions);
        rotations.extend_from_slice(&frame_rotations);
    }
    Posed { joints, positions, rotations }
}

/// Global positions of the rest pose (every channel zero, translations
/// added to offsets), in file units.
#[must_use]
pub fn rest_positions(skeleton: &Skeleton) -> Vec<DVec3> {
    let plan = JointPlan::summing(skeleton);
    let zeros = vec![0.0; skeleton.channel_count()];
    let mut rotations = vec![DMat3::IDENTITY; skeleton.joints.len()];
    let mut positions = Vec::with_capacity(skeleton.joints.len());
    pose_frame(skeleton, &plan, &zeros, 1.0, &mut rotations, &mut positions);
    positions
}

/// What a joint's translation channels hold.
///
/// BVH files disagree. Most add a joint's translation channels to its
/// `OFFSET`, but exporters that write 6 channels for every joint put the
/// joint's whole local translation in them: at rest they restate the
/// `OFFSET`, which must then not be added again (that doubles every bone).
/// The clip itself tells which: a joint's channels **replace** its offset
/// when, in the first frame or as the median over the clip, they equal it
/// within 5% of its length on every axis where the offset is more than 5%
/// of its length (an axis the offset leaves at zero may carry travel).
/// Otherwise they **add** to it. A root always adds (its offset is where
/// the motion starts from), and so does every ASF bone, whose channels
/// Acclaim defines as added.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TranslationRule {
    Add,
    Replace,
}

/// How close channels must come to an offset to restate it, as a fraction
/// of the offset's length (see [`TranslationRule`]).
const RESTATES: f64 = 0.05;

/// Whether translations `t` restate `offset` (see [`TranslationRule`]).
fn restates(t: DVec3, offset: DVec3) -> bool {
    let length = offset.length();
    length > 0.0
        && (0..3).all(|axis| {
            offset[axis].abs() <= RESTATES * length
                || (t[axis] - offset[axis]).abs() <= RESTATES * length
        })
}

/// Where each joint's values sit in a frame, resolved once per clip.
struct JointPlan {
    /// Per joint: (column, axis) of translation channels.
    translations: Vec<Vec<(usize, super::Axis)>>,
    /// Per joint: columns of rotation channels in matrix-product order.
    rotations: Vec<Vec<(usize, super::Axis)>>,
    /// Per joint: what its translation channels hold.
    rules: Vec<TranslationRule>,
}

impl JointPlan {
    /// The plan of `motion`, each joint's [`TranslationRule`] read from the
    /// motion's own values.
    fn new(motion: &Motion) -> Self {
        let mut plan = Self::summing(&motion.skeleton);
        let frames = motion.frame_count();
        for (j, joint) in motion.skeleton.joints.iter().enumerate() {
            let columns = &plan.translations[j];
            if joint.parent.is_none()
                || joint.offset_frame != OffsetFrame::Parent
                || columns.is_empty()
                || frames == 0
            {
                continue;
            }
            let at = |f: usize| -> DVec3 {
                columns.iter().map(|&(c, axis)| axis.unit() * motion.frame(f)[c]).sum()
            };
            let samples: Vec<DVec3> = sample_frames(frames).map(at).collect();
            let median_of =
                |axis: usize| crate::stats::median(samples.iter().map(|t| t[axis])).unwrap_or(0.0);
            let median = DVec3::new(median_of(0), median_of(1), median_of(2));
            if restates(at(0), joint.offset) || restates(median, joint.offset) {
                plan.rules[j] = TranslationRule::Replace;
            }
        }
        plan
    }

    /// The plan of `skeleton` with every translation added to its offset.
    fn summing(skeleton: &Skeleton) -> Self {
        let (offsets, _) = skeleton.channel_offsets();
        let mut translations = Vec::with_capacity(skeleton.joints.len());
        let mut rotations = Vec::with_capacity(skeleton.joints.len());
        for (joint, &first) in skeleton.joints.iter().zip(&offsets) {
            let column_of = |wanted: Channel| {
                joint.channels.iter().position(|&c| c == wanted).map(|k| first + k)
            };
            translations.push(
                joint
                    .channels
                    .iter()
                    .enumerate()
                    .filter_map(|(k, c)| match c {
                        Channel::Translation(a) => Some((first + k, *a)),
                        Channel::Rotation(_) => None,
                    })
                    .collect(),
            );
            rotations.push(
                joint
                    .rotation_order
                    .iter()
                    .filter_map(|&a| column_of(Channel::Rotation(a)).map(|c| (c, a)))
                    .collect(),
            );
        }
        let rules = vec![TranslationRule::Add; skeleton.joints.len()];
        Self { translations, rotations, rules }
    }
}

fn pose_frame(
    skeleton: &Skeleton,
    plan: &JointPlan,
    values: &[f64],
    scale: f64,
    rotations: &mut [DMat3],
    positions: &mut Vec<DVec3>,
) {
    let base = positions.len();
    for (j, joint) in skeleton.joints.iter().enumerate() {
        let mut translation = DVec3::ZERO;
        for &(column, axis) in &plan.translations[j] {
            translation += axis.unit() * values[column];
        }
        let mut local = DMat3::IDENTITY;
        for &(column, axis) in &plan.rotations[j] {
            local *= axis.rotation(skeleton.angle_unit.to_radians(values[column]));
        }
        let local = joint.axis * local * joint.axis.transpose();
        let rest = match plan.rules[j] {
            TranslationRule::Add => joint.offset,
            TranslationRule::Replace => DVec3::ZERO,
        };
        let vector = (rest + translation) * scale;
        let (rotation, position) = match joint.parent {
            None => (local, vector),
            Some(p) => {
                let rotation = rotations[p] * local;
                let turn = match joint.offset_frame {
                    OffsetFrame::Parent => rotations[p],
                    OffsetFrame::Own => rotation,
                };
                (rotation, positions[base + p] + turn * vector)
            }
        };
        rotations[j] = rotation;
        positions.push(position);
    }
}

/// The joint that carries the character's translation: the first joint
/// whose translation channels actually move over the clip, else the first
/// joint with translation channels, else the root.
fn pelvis_joint(motion: &Motion) -> usize {
    let skeleton = &motion.skeleton;
    let (offsets, _) = skeleton.channel_offsets();
    let frames = motion.frame_count();
    let mut first_translated = None;
    for (j, joint) in skeleton.joints.iter().enumerate() {
        let columns: Vec<usize> = joint
            .channels
            .iter()
            .enumerate()
            .filter(|(_, c)| matches!(c, Channel::Translation(_)))
            .map(|(k, _)| offsets[j] + k)
            .collect();
        if columns.is_empty() {
            continue;
        }
        first_translated.get_or_insert(j);
        let moves = columns.iter().any(|&c| {
            let (lo, hi) = (0..frames)
                .map(|f| motion.frame(f)[c])
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
            hi - lo > 1e-6 * (1.0 + hi.abs().max(lo.abs()))
        });
        if moves {
            return j;
        }
    }
    first_translated.unwrap_or(0)
}
