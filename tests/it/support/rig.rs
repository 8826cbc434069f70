//! Other rigs of the same motion, for properties that must hold for any
//! exporter: a CMU ASF/AMC take written as BVH the way the public
//! conversions are, any BVH re-rigged the way joint-orient exporters lay it
//! out (every bone along its joint's local x, 6 channels per joint, the
//! real orientation carried in the motion), and the way studio pipelines
//! write it (that, with each joint's whole local translation in its
//! channels and every chain ending in a zero-length end site). The global
//! motion never changes, so no number computed from it may.

use glam::{DMat3, DVec3, EulerRot};
use motioncost::mocap::{AngleUnit, Axis, Channel, Joint, Motion, OffsetFrame, Skeleton};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::joint as bvh_joint;

/// Global rotation of every joint in frame `f`, by the skeleton model's
/// definition (written out again here, independently of the library's FK).
pub fn global_rotations(motion: &Motion, f: usize) -> Vec<DMat3> {
    let skeleton = &motion.skeleton;
    let (offsets, _) = skeleton.channel_offsets();
    let frame = motion.frame(f);
    let mut out: Vec<DMat3> = Vec::with_capacity(skeleton.joints.len());
    for (j, joint) in skeleton.joints.iter().enumerate() {
        let mut local = DMat3::IDENTITY;
        for &axis in &joint.rotation_order {
            let k = joint.channels.iter().position(|&c| c == Channel::Rotation(axis));
            let angle = k.map_or(0.0, |k| skeleton.angle_unit.to_radians(frame[offsets[j] + k]));
            local *= axis.rotation(angle);
        }
        let local = joint.axis * local * joint.axis.transpose();
        out.push(joint.parent.map_or(local, |p| out[p] * local));
    }
    out
}

/// The `EulerRot` (intrinsic, so `R(a)·R(b)·R(c)` in BVH's channel order)
/// of three distinct axes.
fn euler_order(order: [Axis; 3]) -> EulerRot {
    use Axis::*;
    match order {
        [X, Y, Z] => EulerRot::XYZ,
        [X, Z, Y] => EulerRot::XZY,
        [Y, X, Z] => EulerRot::YXZ,
        [Y, Z, X] => EulerRot::YZX,
        [Z, X, Y] => EulerRot::ZXY,
        [Z, Y, X] => EulerRot::ZYX,
        _ => panic!("{order:?} repeats an axis"),
    }
}

/// Degrees `[a, b, c]` with `R_order[0](a)·R_order[1](b)·R_order[2](c) = m`.
pub fn euler_degrees(order: [Axis; 3], m: DMat3) -> [f64; 3] {
    let (a, b, c) = m.to_euler(euler_order(order));
    let back = order[0].rotation(a) * order[1].rotation(b) * order[2].rotation(c);
    assert!((back - m).abs().to_cols_array().iter().all(|d| *d < 1e-9), "decomposition of {m}");
    [a.to_degrees(), b.to_degrees(), c.to_degrees()]
}

fn translations() -> [Channel; 3] {
    [Channel::Translation(Axis::X), Channel::Translation(Axis::Y), Channel::Translation(Axis::Z)]
}

fn rotations(order: [Axis; 3]) -> Vec<Channel> {
    order.iter().map(|&a| Channel::Rotation(a)).collect()
}

/// A CMU ASF/AMC take as the public BVH conversions write it: one BVH
/// joint per bone, at the bone's start, turning with the bone; an end site
/// at each leaf bone's end; lengths in the ASF's own unit (so a CMU take
/// stays in CMU units, 1/0.45 inch).
pub fn amc_as_bvh(motion: &Motion) -> Motion {
    const ORDER: [Axis; 3] = [Axis::Z, Axis::Y, Axis::X];
    let asf = &motion.skeleton;
    let mut has_child = vec![false; asf.joints.len()];
    for j in &asf.joints {
        if let Some(p) = j.parent {
            has_child[p] = true;
        }
    }
    // BVH joint of each ASF joint: the root, then each bone at its start.
    let mut joints = Vec::new();
    let mut bvh_of = vec![0usize; asf.joints.len()];
    let mut root_channels = translations().to_vec();
    root_channels.extend(rotations(ORDER));
    joints.push(bvh_joint(&asf.joints[0].name, None, asf.joints[0].offset, root_channels));
    for (j, joint) in asf.joints.iter().enumerate().skip(1) {
        let parent = joint.parent.expect("a bone has a parent");
        // The bone starts where its parent bone ends (the root: at the root).
        let start = if parent == 0 { DVec3::ZERO } else { asf.joints[parent].offset };
        bvh_of[j] = joints.len();
        joints.push(bvh_joint(&joint.name, Some(bvh_of[parent]), start, rotations(ORDER)));
        if !has_child[j] {
            joints.push(bvh_joint(
                &format!("{}_tip", joint.name),
                Some(bvh_of[j]),
                joint.offset,
                vec![],
            ));
        }
    }
    let skeleton = Skeleton { joints, angle_unit: AngleUnit::Degrees, meters_per_unit: None };
    let (asf_offsets, _) = asf.channel_offsets();
    let root_translation = |frame: &[f64]| {
        let mut t = [0.0; 3];
        for (k, c) in asf.joints[0].channels.iter().enumerate() {
            if let Channel::Translation(a) = c {
                t[*a as usize] = frame[asf_offsets[0] + k];
            }
        }
        t
    };
    let mut values = Vec::new();
    for f in 0..motion.frame_count() {
        let global = global_rotations(motion, f);
        values.extend(root_translation(motion.frame(f)));
        values.extend(euler_degrees(ORDER, global[0]));
        for (j, joint) in asf.joints.iter().enumerate().skip(1) {
            let parent = joint.parent.expect("a bone has a parent");
            values.extend(euler_degrees(ORDER, global[parent].transpose() * global[j]));
        }
    }
    Motion { skeleton, fps: motion.fps, values }
}

/// A rotation taking +x to `direction` (any length), then turned about it
/// by `twist` radians.
fn along_x(direction: DVec3, twist: f64) -> DMat3 {
    let Some(d) = direction.try_normalize() else { return DMat3::from_rotation_x(twist) };
    let axis = DVec3::X.cross(d);
    let turn = match axis.try_normalize() {
        Some(a) => DMat3::from_axis_angle(a, DVec3::X.dot(d).clamp(-1.0, 1.0).acos()),
        None if d.x > 0.0 => DMat3::IDENTITY,
        None => DMat3::from_rotation_z(std::f64::consts::PI),
    };
    turn * DMat3::from_rotation_x(twist)
}

/// How a re-rigged BVH lays out translations and leaves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Export {
    /// Translation channels add to the offsets (zero but for the root);
    /// end sites keep their offsets.
    Summing,
    /// Every joint's channels hold its whole local translation (at rest,
    /// its offset restated); every end site becomes a joint of its own
    /// with 6 channels and a zero-length `End Site` below it.
    Studio,
}

/// The same global motion on a joint-orient rig: joint `j`'s rest frame is
/// turned by `Q_j` (its first child's bone along local +x, a random twist
/// about it), so offsets become `Q_pᵀ·offset` and local rotations
/// `Q_pᵀ·L·Q_j`; every joint gets 6 channels (zero translations) in the
/// rotation order XYZ. Positions are unchanged: `G'_j = G_j·Q_j`.
pub fn rerig(motion: &Motion, seed: u64) -> Motion {
    export(motion, seed, Export::Summing)
}

/// [`rerig`], laid out as `style` says. A [`Export::Studio`] end site
/// keeps its name as a joint (its zero-length end site reads back as
/// `NAME_end`), so every joint of `motion` has a namesake at the same
/// place in every frame.
pub fn export(motion: &Motion, seed: u64, style: Export) -> Motion {
    const ORDER: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];
    let old = &motion.skeleton;
    assert!(old.joints.iter().all(|j| j.offset_frame == OffsetFrame::Parent), "a BVH rig");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = old.joints.len();
    let q: Vec<DMat3> = (0..n)
        .map(|j| {
            let child = old.joints.iter().find(|c| c.parent == Some(j));
            let twist = rng.random_range(-3.0..3.0);
            along_x(child.map_or(DVec3::X, |c| c.offset), twist)
        })
        .collect();
    let mut six = translations().to_vec();
    six.extend(rotations(ORDER));
    let studio = style == Export::Studio;
    // New joint of each old one; a studio end site adds its own end site.
    let mut joints: Vec<Joint> = Vec::new();
    let mut new_of = vec![0usize; n];
    for (j, joint) in old.joints.iter().enumerate() {
        let offset = joint.parent.map_or(joint.offset, |p| q[p].transpose() * joint.offset);
        let parent = joint.parent.map(|p| new_of[p]);
        new_of[j] = joints.len();
        let channels = if joint.end_site && !studio { vec![] } else { six.clone() };
        joints.push(bvh_joint(&joint.name, parent, offset, channels));
        if joint.end_site && studio {
            joints.push(bvh_joint("", Some(new_of[j]), DVec3::ZERO, vec![]));
        }
    }
    let skeleton = Skeleton { joints, ..old.clone() };
    let (offsets, _) = old.channel_offsets();
    let mut values = Vec::new();
    for f in 0..motion.frame_count() {
        let frame = motion.frame(f);
        let global = global_rotations(motion, f);
        for (j, joint) in old.joints.iter().enumerate() {
            if joint.end_site && !studio {
                continue;
            }
            let mut t = DVec3::ZERO;
            for (k, c) in joint.channels.iter().enumerate() {
                if let Channel::Translation(a) = c {
                    t[*a as usize] = frame[offsets[j] + k];
                }
            }
            // A translation adds to the offset, so it turns with it; a
            // studio joint's channels hold both (the root's offset stays
            // where the motion starts from).
            let (t, local) = match joint.parent {
                None => (t, global[j] * q[j]),
                Some(p) => {
                    let held = if studio { joint.offset + t } else { t };
                    let local = if joint.end_site {
                        DMat3::IDENTITY
                    } else {
                        q[p].transpose() * global[p].transpose() * global[j] * q[j]
                    };
                    (q[p].transpose() * held, local)
                }
            };
            values.extend(t.to_array());
            values.extend(euler_degrees(ORDER, local));
        }
    }
    Motion { skeleton, fps: motion.fps, values }
}

/// The same motion with every joint below `cut` (by name) removed and a
/// zero-length end site under each: a rig whose legs end at the ankle has
/// no feet to say which way it faces. With `still`, every rotation but the
/// root's is zero, so the legs never bend either.
pub fn cut_below(motion: &Motion, cut: &[&str], still: bool) -> Motion {
    let old = &motion.skeleton;
    let mut keep = vec![true; old.joints.len()];
    for (j, joint) in old.joints.iter().enumerate() {
        if let Some(p) = joint.parent
            && (!keep[p] || cut.contains(&old.joints[p].name.as_str()))
        {
            keep[j] = false;
        }
    }
    let mut joints: Vec<Joint> = Vec::new();
    let mut new_of = vec![0usize; old.joints.len()];
    for (j, joint) in old.joints.iter().enumerate().filter(|(j, _)| keep[*j]) {
        new_of[j] = joints.len();
        joints.push(Joint { parent: joint.parent.map(|p| new_of[p]), ..joint.clone() });
        if cut.contains(&joint.name.as_str()) {
            joints.push(bvh_joint("", Some(new_of[j]), DVec3::ZERO, vec![]));
        }
    }
    let (offsets, _) = old.channel_offsets();
    let mut values = Vec::new();
    for f in 0..motion.frame_count() {
        let frame = motion.frame(f);
        for (j, joint) in old.joints.iter().enumerate().filter(|(j, _)| keep[*j]) {
            for (k, c) in joint.channels.iter().enumerate() {
                let rotation = matches!(c, Channel::Rotation(_));
                let zeroed = still && rotation && joint.parent.is_some();
                values.push(if zeroed { 0.0 } else { frame[offsets[j] + k] });
            }
        }
    }
    Motion { skeleton: Skeleton { joints, ..old.clone() }, fps: motion.fps, values }
}
