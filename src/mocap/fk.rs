//! Forward kinematics: channel values to global joint positions in meters,
//! and the root's trajectory on the ground.
//!
//! The trajectory follows the joint that carries the character's
//! translation (usually the root; some exporters put a static root above a
//! moving hips joint). Heading is where the pelvis *faces*: the skeleton's
//! forward axis, found once from the rest pose (perpendicular to the hip
//! line, toward the toes), turned by the pelvis's global rotation and
//! projected on the ground. Walking backward keeps the heading.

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
/// O(frames × joints).
#[must_use]
pub fn forward_kinematics(motion: &Motion, meters_per_unit: f64) -> Poses {
    let skeleton = &motion.skeleton;
    let frames = motion.frame_count();
    let joints = skeleton.joints.len();
    let plan = JointPlan::new(skeleton);
    let mut positions = Vec::with_capacity(frames * joints);
    let mut rotations = vec![DMat3::IDENTITY; joints];
    let pelvis = pelvis_joint(motion);
    let forward = rest_forward(skeleton, pelvis);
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

/// The character's forward direction in the rest pose (global rest axes):
/// horizontal, perpendicular to the hip line, toward the toes. Falls back
/// to the toes' direction alone, then to +z (the BVH and CMU convention).
fn rest_forward(skeleton: &Skeleton, pelvis: usize) -> DVec3 {
    let rest = rest_positions(skeleton);
    let flat = |v: DVec3| DVec3::new(v.x, 0.0, v.z);
    let legs = leg_chains(skeleton, &rest, pelvis);
    let toe_direction: DVec3 = legs
        .iter()
        .map(|chain| {
            let toe = chain[0];
            skeleton.joints[toe].parent.map_or(DVec3::ZERO, |p| flat(rest[toe] - rest[p]))
        })
        .sum();
    if let [a, b] = legs.as_slice() {
        let hip = |chain: &[usize]| {
            chain.iter().rev().copied().find(|&j| flat(rest[j] - rest[pelvis]).length() > 1e-3)
        };
        if let (Some(ha), Some(hb)) = (hip(a), hip(b)) {
            let line = flat(rest[ha] - rest[hb]);
            if let Some(perpendicular) = line.cross(DVec3::Y).try_normalize() {
                let sign = if perpendicular.dot(toe_direction) < 0.0 { -1.0 } else { 1.0 };
                return perpendicular * sign;
            }
        }
    }
    toe_direction.try_normalize().unwrap_or(DVec3::Z)
}

/// The two leg chains below the pelvis, each from its lowest leaf (the toe)
/// up to the pelvis's child: the two lowest rest-pose leaves that descend
/// from different children of the pelvis.
fn leg_chains(skeleton: &Skeleton, rest: &[DVec3], pelvis: usize) -> Vec<Vec<usize>> {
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
    let mut leaves: Vec<usize> = (0..n).filter(|&j| !has_child[j] && j != pelvis).collect();
    leaves.sort_by(|&a, &b| rest[a].y.total_cmp(&rest[b].y));
    let mut chains: Vec<Vec<usize>> = Vec::new();
    for leaf in leaves {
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
