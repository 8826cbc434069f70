//! Forward kinematics, trajectory and resampling against exact answers.

use crate::support::{joint, walker};
use glam::{DMat3, DVec3};
use motioncost::mocap::fk::forward_kinematics;
use motioncost::mocap::resample::resample;
use motioncost::mocap::{AngleUnit, Axis, Channel, Motion, OffsetFrame, Skeleton};

fn assert_vec(a: DVec3, b: DVec3) {
    assert!((a - b).length() < 1e-9, "{a} != {b}");
}

#[test]
fn bvh_style_chain_matches_hand_computation() {
    use Channel::*;
    let skeleton = Skeleton {
        joints: vec![
            joint(
                "root",
                None,
                DVec3::ZERO,
                vec![
                    Translation(Axis::X),
                    Translation(Axis::Y),
                    Translation(Axis::Z),
                    Rotation(Axis::Y),
                ],
            ),
            joint("child", Some(0), DVec3::new(0.0, 0.0, 1.0), vec![Rotation(Axis::X)]),
            joint("tip", Some(1), DVec3::new(0.0, 1.0, 0.0), vec![]),
        ],
        angle_unit: AngleUnit::Degrees,
        meters_per_unit: None,
    };
    let motion = Motion { skeleton, fps: 30.0, values: vec![1.0, 2.0, 3.0, 90.0, 90.0] };
    let poses = forward_kinematics(&motion, 1.0);
    let p = poses.frame(0);
    assert_vec(p[0], DVec3::new(1.0, 2.0, 3.0));
    // R_y(90°)·(0,0,1) = (1,0,0).
    assert_vec(p[1], DVec3::new(2.0, 2.0, 3.0));
    // R_y(90°)·R_x(90°)·(0,1,0) = R_y(90°)·(0,0,1) = (1,0,0).
    assert_vec(p[2], DVec3::new(3.0, 2.0, 3.0));
    // Units scale lengths, not angles.
    let scaled = forward_kinematics(&motion, 0.01);
    assert_vec(scaled.frame(0)[2], DVec3::new(0.03, 0.02, 0.03));
}

#[test]
fn asf_style_bone_turns_with_its_own_axis_frame() {
    use Channel::*;
    let mut bone = joint("bone", Some(0), DVec3::new(0.0, 0.0, 1.0), vec![Rotation(Axis::X)]);
    bone.offset_frame = OffsetFrame::Own;
    // C = R_z(90°): the bone's local x is global y, so a local rx is a global ry.
    bone.axis = DMat3::from_rotation_z(90f64.to_radians());
    let mut root = joint("root", None, DVec3::ZERO, vec![Translation(Axis::X)]);
    root.offset_frame = OffsetFrame::Own;
    let skeleton = Skeleton {
        joints: vec![root, bone],
        angle_unit: AngleUnit::Radians,
        meters_per_unit: Some(1.0),
    };
    let motion = Motion { skeleton, fps: 120.0, values: vec![5.0, std::f64::consts::FRAC_PI_2] };
    let p = forward_kinematics(&motion, 1.0);
    assert_vec(p.frame(0)[1], DVec3::new(6.0, 0.0, 0.0));
}

#[test]
fn ground_frame_keeps_left_left() {
    // Walking toward mocap −z is ground +y: with y up, a character facing
    // −z who turns about +y turns counter-clockwise seen from above.
    let motion = walker(1.5, 2.0, 120.0, 0.0);
    let poses = forward_kinematics(&motion, 1.0);
    let traj = &poses.trajectory.poses;
    let (first, last) = (traj[0], traj[traj.len() - 1]);
    // The walker walks along mocap +z: ground −y, facing heading −90°.
    assert_close!(last.x - first.x, 0.0, 1e-9);
    assert_close!(last.y - first.y, -3.0, 0.02);
    assert_close!(first.heading.to_degrees(), -90.0, 1e-6);
}

#[test]
fn procedural_walker_turning_left_reports_plus_90() {
    for fps in [120.0, 60.0, 100.0, 25.0] {
        let poses = forward_kinematics(&walker(1.4, 4.0, fps, 90.0), 1.0);
        let turn = poses.trajectory.heading_change().to_degrees();
        assert_close!(turn, 90.0, 1.0);
        let right = forward_kinematics(&walker(1.4, 4.0, fps, -90.0), 1.0);
        assert_close!(right.trajectory.heading_change().to_degrees(), -90.0, 1.0);
        // A left turn bends the path to the left of the start heading.
        let t = &poses.trajectory.poses;
        let end = t[0].relative(t[t.len() - 1]);
        assert!(end.y > 1.0 && end.x > 1.0, "left turn ends ahead-left, got {end:?}");
    }
}

#[test]
fn heading_is_facing_not_travel() {
    // Walk backward: move along −facing; the heading stays put.
    let mut motion = walker(1.0, 2.0, 30.0, 0.0);
    let c = motion.skeleton.channel_count();
    for f in 0..motion.frame_count() {
        motion.values[f * c + 2] = -(f as f64) / 30.0;
    }
    let poses = forward_kinematics(&motion, 1.0);
    for p in &poses.trajectory.poses {
        assert_close!(p.heading.to_degrees(), -90.0, 1e-6);
    }
}

#[test]
fn resampling_interpolates_any_rate() {
    for (source, target) in [(120.0, 30.0), (100.0, 30.0), (25.0, 30.0), (60.0, 30.0)] {
        let poses = forward_kinematics(&walker(1.5, 3.0, source, 45.0), 1.0);
        let out = resample(&poses, target, usize::MAX).unwrap();
        assert_eq!(out.frame_count(), 91, "{source} Hz → {target} Hz");
        assert_eq!(out.fps, target);
        // Straight-line speed along the arc is preserved at any rate.
        let path = out.trajectory.path_length(1);
        assert_close!(path, 4.5, 0.05);
        assert_close!(out.trajectory.heading_change().to_degrees(), 45.0, 0.01);
        if (1.5 * source).fract() == 0.0 {
            let mid = out.frame(45)[0];
            let src_mid = poses.trajectory.poses[(1.5 * source) as usize];
            assert_close!(mid.x, src_mid.x, 1e-6);
        }
    }
}

#[test]
fn trajectory_follows_the_moving_hips_under_a_static_root() {
    use Channel::*;
    // An exporter's static "world" root (6 channels, all constant) above
    // the hips that actually carry the translation.
    let mut take = walker(1.2, 2.0, 60.0, 30.0);
    let (c, frames) = (take.skeleton.channel_count(), take.frame_count());
    let world = joint(
        "world",
        None,
        DVec3::ZERO,
        vec![
            Translation(Axis::X),
            Translation(Axis::Y),
            Translation(Axis::Z),
            Rotation(Axis::Z),
            Rotation(Axis::X),
            Rotation(Axis::Y),
        ],
    );
    let mut joints = vec![world];
    for mut j in take.skeleton.joints.drain(..) {
        j.parent = Some(j.parent.map_or(0, |p| p + 1));
        joints.push(j);
    }
    take.skeleton.joints = joints;
    let mut values = Vec::with_capacity(take.values.len() + frames * 6);
    for f in 0..frames {
        values.extend([0.0; 6]);
        values.extend(&take.values[f * c..(f + 1) * c]);
    }
    take.values = values;
    let poses = forward_kinematics(&take, 1.0);
    assert_eq!(poses.frame_count(), frames);
    assert_eq!(poses.trajectory.pelvis, 1, "the hips carry the motion");
    assert_close!(poses.trajectory.heading_change().to_degrees(), 30.0, 0.5);
    assert!(poses.trajectory.path_length(6) > 2.0);
}

#[test]
fn bvh_unit_is_inferred_from_height_or_given() {
    use crate::support::load_clip;
    use motioncost::mocap::LengthUnit;
    use motioncost::mocap::bvh;
    let dir = std::env::temp_dir().join(format!("motioncost-units-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (unit, scale) in [
        (LengthUnit::Meters, 1.0),
        (LengthUnit::Centimeters, 100.0),
        (LengthUnit::Inches, 1.0 / 0.0254),
        (LengthUnit::Cmu, 0.45 / 0.0254),
        (LengthUnit::Millimeters, 1000.0),
    ] {
        let mut take = walker(1.4, 2.0, 120.0, 0.0);
        for j in &mut take.skeleton.joints {
            j.offset *= scale;
        }
        let c = take.skeleton.channel_count();
        for f in 0..take.frame_count() {
            for k in 0..3 {
                take.values[f * c + k] *= scale;
            }
        }
        let path = dir.join(format!("walker-{scale}.bvh"));
        bvh::write(&take, std::fs::File::create(&path).unwrap()).unwrap();
        let auto = load_clip(&path, LengthUnit::Auto).unwrap();
        assert_close!(auto.meters_per_unit, unit.meters().unwrap(), 1e-12);
        assert!(auto.unit_inferred && auto.unit == unit, "{:?} for {unit:?}", auto.unit);
        // Standing 1.7 m tall, legs swinging: a little less in the median frame.
        assert_close!(auto.height_m(), 1.68, 0.02);
        let given = load_clip(&path, unit).unwrap();
        assert_close!(given.poses.trajectory.path_length(12), 2.8, 0.01);
    }
}

/// A root, a hips joint and a leg bone, each with 6 channels, `frames`
/// frames of `values(frame)`.
fn six_channel_chain(
    offsets: [DVec3; 3],
    values: impl Fn(usize) -> Vec<f64>,
    frames: usize,
) -> Motion {
    use Channel::*;
    let six = || {
        vec![
            Translation(Axis::X),
            Translation(Axis::Y),
            Translation(Axis::Z),
            Rotation(Axis::Z),
            Rotation(Axis::X),
            Rotation(Axis::Y),
        ]
    };
    let skeleton = Skeleton {
        joints: vec![
            joint("root", None, offsets[0], six()),
            joint("hips", Some(0), offsets[1], six()),
            joint("knee", Some(1), offsets[2], six()),
            joint("knee_end", Some(2), DVec3::ZERO, vec![]),
        ],
        angle_unit: AngleUnit::Degrees,
        meters_per_unit: None,
    };
    Motion { skeleton, fps: 30.0, values: (0..frames).flat_map(values).collect() }
}

#[test]
fn translation_channels_that_restate_the_offset_replace_it() {
    let (hips, knee) = (DVec3::new(0.0, 95.0, 0.0), DVec3::new(9.0, -45.0, 0.0));
    // A static root above hips that carry the travel (x grows) at their
    // rest height, and a knee whose channels restate its offset: the
    // offsets are not added again.
    let restated = six_channel_chain(
        [DVec3::ZERO, hips, knee],
        |f| {
            let x = 4.0 * f as f64;
            let mut v = vec![0.0; 6];
            v.extend([x, 95.0 + (f % 3) as f64 * 0.5, 0.0, 0.0, 0.0, 0.0]);
            v.extend([9.0, -45.0, 0.0, 0.0, 0.0, 0.0]);
            v
        },
        40,
    );
    let poses = forward_kinematics(&restated, 1.0);
    assert_eq!(poses.trajectory.pelvis, 1, "the hips carry the travel");
    for f in [0, 17, 39] {
        let p = poses.frame(f);
        let hip_y = 95.0 + (f % 3) as f64 * 0.5;
        assert_vec(p[1], DVec3::new(4.0 * f as f64, hip_y, 0.0));
        assert_vec(p[2], DVec3::new(4.0 * f as f64 + 9.0, hip_y - 45.0, 0.0));
    }
    assert_eq!(motioncost::mocap::Rig::of(&restated).replaced_offsets(), 2);
    // Channels that hold displacements from the offset (zero at rest, as
    // BVH has it) add to it, the root's always.
    let added = six_channel_chain(
        [DVec3::new(1.0, 0.0, 0.0), hips, knee],
        |f| {
            let mut v = vec![2.0, 0.0, 0.0, 0.0, 0.0, 0.0];
            v.extend([f as f64, 0.5, 0.0, 0.0, 0.0, 0.0]);
            v.extend([0.0; 6]);
            v
        },
        10,
    );
    let poses = forward_kinematics(&added, 1.0);
    assert_vec(poses.frame(4)[1], DVec3::new(7.0, 95.5, 0.0));
    assert_vec(poses.frame(4)[2], DVec3::new(16.0, 50.5, 0.0));
    assert_eq!(motioncost::mocap::Rig::of(&added).replaced_offsets(), 0);
}
