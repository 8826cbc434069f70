//! Forward kinematics: channel values to global joint positions in meters,
//! and the root's trajectory on the ground.
//!
//! The trajectory follows the joint that carries the character's
//! translation (usually the root; some exporters put a static root above a
//! moving hips joint). Heading is where the pelvis *faces*: the skeleton's
//! forward axis in the pelvis's own frame, turned by the pelvis's global
//! rotation and projected on the ground. Walking backward keeps the heading.
//!
//! Nothing here trusts the zero pose. Exporters with joint orients lay
//! every bone along a local axis and carry the real orientation in the
//! channels, so their zero pose is no standing figure. The forward axis and
//! the height come from *posed* frames instead (see [`facing_axis`] and
//! [`posed_height`]), which makes them the same for any two rigs of one
//! global motion.

use glam::{DMat3, DVec3};

use super::{Channel, GroundPose, Motion, OffsetFrame, Skeleton, wrap_angle};

/// Global joint positions per frame, meters, mocap y-up axes.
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
}

/// Runs forward kinematics over every frame of `motion`, with lengths scaled
/// by `meters_per_unit`.
///
/// # Complexity
/// O(frames × joints); it stores frames × joints positions, which callers
/// bound first ([`Limits::check_samples`](super::Limits::check_samples)).
#[must_use]
pub fn forward_kinematics(motion: &Motion, meters_per_unit: f64) -> Poses {
    let skeleton = &motion.skeleton;
    let frames = motion.frame_count();
    let joints = skeleton.joints.len();
    let plan = JointPlan::new(skeleton);
    let pelvis = pelvis_joint(motion);
    let forward = facing_axis(motion, &plan, pelvis);
    let mut positions = Vec::with_capacity(frames * joints);
    let mut rotations = vec![DMat3::IDENTITY; joints];
    let mut poses = Vec::with_capacity(frames);
    let mut previous_heading: Option<f64> = None;
    for f in 0..frames {
        let start = positions.len();
        pose_frame(
            skeleton,
            &plan,
            motion.frame(f),
            meters_per_unit,
            &mut rotations,
            &mut positions,
        );
        let p = positions[start + pelvis];
        let facing = rotations[pelvis] * forward;
        let raw = (-facing.z).atan2(facing.x);
        let heading = match previous_heading {
            Some(prev) => prev + wrap_angle(raw - prev),
            None => raw,
        };
        previous_heading = Some(heading);
        poses.push(GroundPose::new(p.x, -p.z, heading));
    }
    Poses {
        joint_names: skeleton.joints.iter().map(|j| j.name.clone()).collect(),
        parents: skeleton.joints.iter().map(|j| j.parent).collect(),
        fps: motion.fps,
        positions,
        trajectory: Trajectory { poses, pelvis },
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

/// The sampled frames posed in file units: positions and global rotations
/// of every joint, frame after frame.
struct Posed {
    joints: usize,
    positions: Vec<DVec3>,
    rotations: Vec<DMat3>,
}

impl Posed {
    fn new(motion: &Motion, plan: &JointPlan) -> Self {
        let joints = motion.skeleton.joints.len();
        let mut positions = Vec::new();
        let mut rotations = Vec::new();
        let mut frame_rotations = vec![DMat3::IDENTITY; joints];
        for f in sample_frames(motion.frame_count()) {
            let values = motion.frame(f);
            pose_frame(&motion.skeleton, plan, values, 1.0, &mut frame_rotations, &mut positions);
            rotations.extend_from_slice(&frame_rotations);
        }
        Self { joints, positions, rotations }
    }

    fn frames(&self) -> usize {
        self.positions.len().checked_div(self.joints).unwrap_or(0)
    }

    fn position(&self, frame: usize, joint: usize) -> DVec3 {
        self.positions[frame * self.joints + joint]
    }

    fn rotation(&self, frame: usize, joint: usize) -> DMat3 {
        self.rotations[frame * self.joints + joint]
    }
}

/// The character's standing height in the file's units: the median over
/// posed frames of the vertical extent of its joints (end sites included,
/// so the head's tip counts). Zero for a clip without frames.
///
/// For a clip that never stands (crawling, lying), this is its posture's
/// height, not its stature: such uploads should name their unit.
#[must_use]
pub fn posed_height(motion: &Motion) -> f64 {
    let posed = Posed::new(motion, &JointPlan::new(&motion.skeleton));
    let mut extents: Vec<f64> = (0..posed.frames())
        .map(|f| {
            let ys = (0..posed.joints).map(|j| posed.position(f, j).y);
            let (lo, hi) =
                ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), y| (lo.min(y), hi.max(y)));
            if hi >= lo { hi - lo } else { 0.0 }
        })
        .collect();
    if extents.is_empty() {
        return 0.0;
    }
    let mid = extents.len() / 2;
    *extents.select_nth_unstable_by(mid, f64::total_cmp).1
}

/// Global positions of the rest pose (every channel zero), in file units.
#[must_use]
pub fn rest_positions(skeleton: &Skeleton) -> Vec<DVec3> {
    let plan = JointPlan::new(skeleton);
    let zeros = vec![0.0; skeleton.channel_count()];
    let mut rotations = vec![DMat3::IDENTITY; skeleton.joints.len()];
    let mut positions = Vec::with_capacity(skeleton.joints.len());
    pose_frame(skeleton, &plan, &zeros, 1.0, &mut rotations, &mut positions);
    positions
}

/// Where each joint's values sit in a frame, resolved once per clip.
struct JointPlan {
    /// Per joint: (column, axis) of translation channels.
    translations: Vec<Vec<(usize, super::Axis)>>,
    /// Per joint: columns of rotation channels in matrix-product order.
    rotations: Vec<Vec<(usize, super::Axis)>>,
}

impl JointPlan {
    fn new(skeleton: &Skeleton) -> Self {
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
        Self { translations, rotations }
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
        let vector = (joint.offset + translation) * scale;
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

/// The character's forward axis in the pelvis's own frame, from posed
/// frames: in each sampled frame, the horizontal direction perpendicular to
/// the hip line, toward the toes, carried back into the pelvis's frame by
/// the pelvis's global rotation; averaged. Falls back to the toes'
/// direction alone, then to local +z (the BVH and CMU convention).
fn facing_axis(motion: &Motion, plan: &JointPlan, pelvis: usize) -> DVec3 {
    let skeleton = &motion.skeleton;
    let posed = Posed::new(motion, plan);
    let flat = |v: DVec3| DVec3::new(v.x, 0.0, v.z);
    let legs = leg_chains(skeleton, &posed, pelvis);
    let mut sum = DVec3::ZERO;
    for f in 0..posed.frames() {
        let at = |j: usize| posed.position(f, j);
        let toes: DVec3 = legs
            .iter()
            .map(|chain| {
                skeleton.joints[chain[0]].parent.map_or(DVec3::ZERO, |p| flat(at(chain[0]) - at(p)))
            })
            .sum();
        let facing =
            match legs.as_slice() {
                [a, b] => hip_line(&posed, f, a, b, pelvis)
                    .and_then(|line| line.cross(DVec3::Y).try_normalize())
                    .map(|perpendicular| {
                        if perpendicular.dot(toes) < 0.0 { -perpendicular } else { perpendicular }
                    }),
                _ => None,
            }
            .or_else(|| toes.try_normalize());
        if let Some(facing) = facing {
            sum += posed.rotation(f, pelvis).transpose() * facing;
        }
    }
    sum.try_normalize().unwrap_or(DVec3::Z)
}

/// The horizontal line from one hip to the other in frame `f`: each hip is
/// the joint of its leg nearest the pelvis that sits clearly beside it
/// (more than 5% of the leg's height away on the ground).
fn hip_line(posed: &Posed, f: usize, a: &[usize], b: &[usize], pelvis: usize) -> Option<DVec3> {
    let flat = |v: DVec3| DVec3::new(v.x, 0.0, v.z);
    let root = posed.position(f, pelvis);
    let hip = |chain: &[usize]| {
        let leg = (root.y - posed.position(f, chain[0]).y).abs();
        chain
            .iter()
            .rev()
            .copied()
            .find(|&j| flat(posed.position(f, j) - root).length() > 0.05 * leg)
    };
    let (ha, hb) = (hip(a)?, hip(b)?);
    Some(flat(posed.position(f, ha) - posed.position(f, hb)))
}

/// The two leg chains below the pelvis, each from its lowest leaf (the toe)
/// up to the pelvis's child: the two leaves lowest in the median posed
/// frame that descend from different children of the pelvis.
fn leg_chains(skeleton: &Skeleton, posed: &Posed, pelvis: usize) -> Vec<Vec<usize>> {
    let n = skeleton.joints.len();
    let mut has_child = vec![false; n];
    for joint in &skeleton.joints {
        if let Some(p) = joint.parent {
            has_child[p] = true;
        }
    }
    let chain_to_pelvis = |leaf: usize| -> Option<Vec<usize>> {
        let mut chain = vec![leaf];
        let mut j = leaf;
        while let Some(p) = skeleton.joints[j].parent {
            if p == pelvis {
                return Some(chain);
            }
            chain.push(p);
            j = p;
        }
        None
    };
    let height = |j: usize| {
        let mut ys: Vec<f64> = (0..posed.frames()).map(|f| posed.position(f, j).y).collect();
        if ys.is_empty() {
            return 0.0;
        }
        let mid = ys.len() / 2;
        *ys.select_nth_unstable_by(mid, f64::total_cmp).1
    };
    let mut leaves: Vec<(f64, usize)> =
        (0..n).filter(|&j| !has_child[j] && j != pelvis).map(|j| (height(j), j)).collect();
    leaves.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut chains: Vec<Vec<usize>> = Vec::new();
    for (_, leaf) in leaves {
        let Some(chain) = chain_to_pelvis(leaf) else { continue };
        let branch = chain.last().copied();
        if chains.iter().all(|c| c.last().copied() != branch) {
            chains.push(chain);
        }
        if chains.len() == 2 {
            break;
        }
    }
    chains
}
