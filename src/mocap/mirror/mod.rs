//! Mirrored capture: a clip reflected left ↔ right, so that a graph built
//! from it turns as well one way as the other (a veer to the left held out
//! finds its mirror, a veer to the right, among the rest).
//!
//! The mirror is made on the *motion* (skeleton and channels), before
//! forward kinematics, so that every number downstream (poses, facing,
//! height, the graph's windows) is computed from it as from any clip.
//!
//! # The reflection
//! `S = diag(1, 1, −1)` in mocap space: the plane `z = 0`, which is the
//! ground's `y = 0` (`y = −z`), so ground `(x, y, heading)` becomes
//! `(x, −y, −heading)`. Any vertical plane gives the same motion up to a
//! turn and a shift, which a graph's alignment removes. A joint `j` of the
//! mirror takes the rest of its pair `k` ([`pairs`](fn@pairs)), reflected:
//! - offset `S·o_k`, ASF axis `S·A_k·S` (still a rotation);
//! - the local rotation `S·M_k·S`: a rotation about x or y turns the other
//!   way (its angle negated), one about z, the mirror plane's normal, is
//!   kept;
//! - translation along z negated, along x and y kept.
//!
//! Then each joint's global rotation is `S·R·S` and its position `S·p` of
//! its pair's, whatever the rig (BVH offsets in the parent's frame, ASF
//! bones in their own, joint orients, replaced offsets), so forward
//! kinematics of the mirror is the original's reflected. Names, hierarchy
//! and labels stay: a `walk_left` label stays `walk_left`. Mirroring twice
//! gives the motion back, bit for bit (every change is a sign or a swap).

mod pairs;

pub use pairs::pairs;

use glam::{DMat3, DVec3};

use super::fk::Rig;
use super::plausible::Figure;
use super::{Axis, Channel, Clip, Joint, Motion, Skeleton};

/// Why a rig cannot be mirrored.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MirrorError {
    #[error(
        "cannot mirror: no left/right pair for joint(s) {} (sides pair by a leading l/r, \
         Left/Right, _L/_R or .L/.R, under parents that pair too)",
        joints.join(", ")
    )]
    Unpaired { joints: Vec<String> },
}

/// What a clip's mirror is called: its name and ` (mirrored)`.
#[must_use]
pub fn mirrored_name(name: &str) -> String {
    format!("{name} (mirrored)")
}

/// The reflection of mocap space: z negated.
const S: DMat3 = DMat3::from_cols(DVec3::X, DVec3::Y, DVec3::NEG_Z);

/// The sign a channel's values take in the mirror (see the module docs).
fn sign(channel: Channel) -> f64 {
    match channel {
        Channel::Translation(Axis::Z) | Channel::Rotation(Axis::X | Axis::Y) => -1.0,
        _ => 1.0,
    }
}

/// `motion` reflected left ↔ right.
///
/// # Errors
/// [`MirrorError::Unpaired`] when its joints do not pair ([`pairs`](fn@pairs)).
///
/// # Complexity
/// O(frames × channels).
pub fn mirror_motion(motion: &Motion) -> Result<Motion, MirrorError> {
    let original = &motion.skeleton;
    let pair = pairs(original)?;
    let joints: Vec<Joint> = original
        .joints
        .iter()
        .zip(&pair)
        .map(|(joint, &k)| {
            let other = &original.joints[k];
            Joint {
                name: joint.name.clone(),
                parent: joint.parent,
                offset: S * other.offset,
                offset_frame: other.offset_frame,
                axis: S * other.axis * S,
                channels: other.channels.clone(),
                rotation_order: other.rotation_order.clone(),
                end_site: other.end_site,
            }
        })
        .collect();
    let skeleton = Skeleton { joints, ..original.clone() };
    let (from, _) = original.channel_offsets();
    let (to, count) = skeleton.channel_offsets();
    let mut values = vec![0.0; motion.values.len()];
    for (f, out) in values.chunks_exact_mut(count.max(1)).enumerate().take(motion.frame_count()) {
        let frame = motion.frame(f);
        for (j, joint) in skeleton.joints.iter().enumerate() {
            for (c, &channel) in joint.channels.iter().enumerate() {
                out[to[j] + c] = sign(channel) * frame[from[pair[j]] + c];
            }
        }
    }
    Ok(Motion { skeleton, fps: motion.fps, values })
}

impl Clip {
    /// This clip reflected left ↔ right (see [`mirror_motion`]), named
    /// [`mirrored_name`], with the same unit and labels, posed and measured
    /// again from the mirrored motion.
    ///
    /// # Errors
    /// [`MirrorError::Unpaired`] when the rig's joints do not pair.
    pub fn mirrored(&self) -> Result<Clip, MirrorError> {
        let motion = mirror_motion(&self.motion)?;
        let rig = Rig::of(&motion);
        let poses = rig.pose(&motion, self.meters_per_unit);
        let figure = Figure::of(&rig, &poses.trajectory, poses.fps, self.meters_per_unit);
        Ok(Clip {
            name: mirrored_name(&self.name),
            motion,
            poses,
            figure,
            labels: self.labels.clone(),
            unit: self.unit,
            unit_inferred: self.unit_inferred,
            meters_per_unit: self.meters_per_unit,
        })
    }
}
