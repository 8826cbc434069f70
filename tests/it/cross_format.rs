//! One synthetic take written as BVH and as ASF/AMC must give the same
//! global positions: the two formats' conventions (offset frames, axis
//! matrices, rotation orders, units) meet in one skeleton model.

use crate::support::walker;
use glam::{DMat3, DVec3};
use motioncost::mocap::fk::forward_kinematics;
use motioncost::mocap::{
    AngleUnit, Axis, Channel, Joint, Limits, Motion, OffsetFrame, Skeleton, amc, asf, bvh,
};

/// Rotation channels of a BVH joint, in file order.
fn rotations(joint: &Joint) -> Vec<Axis> {
    joint
        .channels
        .iter()
        .filter_map(|c| match c {
            Channel::Rotation(a) => Some(*a),
            Channel::Translation(_) => None,
        })
        .collect()
}

/// The same take as an Acclaim skeleton and motion. A BVH joint's offset
/// turns with its parent's rotation; an ASF bone's vector turns with the
/// bone's own, so the ASF bone ending at BVH joint `j` carries the dofs of
/// `j`'s parent, listed in reverse (Acclaim applies the first dof first).
fn as_acclaim(take: &Motion) -> Motion {
    let b = &take.skeleton;
    let root_rot = rotations(&b.joints[0]);
    let mut order: Vec<Channel> = vec![
        Channel::Translation(Axis::X),
        Channel::Translation(Axis::Y),
        Channel::Translation(Axis::Z),
    ];
    order.extend(root_rot.iter().rev().map(|&a| Channel::Rotation(a)));
    let mut joints = vec![Joint {
        name: "root".into(),
        parent: None,
        offset: DVec3::ZERO,
        offset_frame: OffsetFrame::Own,
        axis: DMat3::IDENTITY,
        channels: order,
        rotation_order: root_rot.clone(),
        end_site: false,
    }];
    for joint in &b.joints[1..] {
        let parent = joint.parent.unwrap();
        let carried = if parent == 0 { Vec::new() } else { rotations(&b.joints[parent]) };
        joints.push(Joint {
            name: joint.name.clone(),
            parent: Some(parent),
            offset: joint.offset,
            offset_frame: OffsetFrame::Own,
            axis: DMat3::IDENTITY,
            channels: carried.iter().rev().map(|&a| Channel::Rotation(a)).collect(),
            rotation_order: carried,
            end_site: false,
        });
    }
    let skeleton = Skeleton { joints, angle_unit: AngleUnit::Degrees, meters_per_unit: Some(1.0) };
    let (offsets, _) = b.channel_offsets();
    let mut values = Vec::new();
    for f in 0..take.frame_count() {
        let frame = take.frame(f);
        // Root: translation, then its rotations reversed.
        values.extend(&frame[0..3]);
        values.extend(frame[3..6].iter().rev());
        for joint in &b.joints[1..] {
            let parent = joint.parent.unwrap();
            if parent != 0 {
                let first = offsets[parent];
                let n = b.joints[parent].channels.len();
                values.extend(frame[first..first + n].iter().rev());
            }
        }
    }
    Motion { skeleton, fps: take.fps, values }
}

#[test]
fn bvh_and_asf_amc_of_one_take_give_the_same_positions() {
    let take = walker(1.3, 3.0, 120.0, 75.0);
    let limits = Limits::default();

    let mut bvh_text = Vec::new();
    bvh::write(&take, &mut bvh_text).unwrap();
    let from_bvh = bvh::parse(bvh_text.as_slice(), &limits).unwrap();

    let acclaim = as_acclaim(&take);
    let (mut asf_text, mut amc_text) = (Vec::new(), Vec::new());
    asf::write(&acclaim.skeleton, &mut asf_text).unwrap();
    amc::write(&acclaim, &mut amc_text).unwrap();
    let skeleton = asf::parse(asf_text.as_slice(), &limits).unwrap();
    let from_amc = amc::parse(amc_text.as_slice(), &skeleton, 120.0, &limits).unwrap();
    assert_eq!(skeleton.meters_per_unit, Some(1.0));

    let a = forward_kinematics(&from_bvh, 1.0);
    let b = forward_kinematics(&from_amc, skeleton.meters_per_unit.unwrap());
    assert_eq!(a.joints(), b.joints());
    assert_eq!(a.frame_count(), b.frame_count());
    let worst =
        a.positions.iter().zip(&b.positions).map(|(p, q)| (*p - *q).length()).fold(0.0, f64::max);
    assert!(worst < 1e-9, "positions differ by up to {worst} m");
    for (p, q) in a.trajectory.poses.iter().zip(&b.trajectory.poses) {
        assert!((p.heading - q.heading).abs() < 1e-9 && (p.x - q.x).abs() < 1e-9);
    }
    assert!((a.trajectory.heading_change().to_degrees() - 75.0).abs() < 1.0);
}
