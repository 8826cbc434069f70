//! Writing ASF: the inverse of the parser, for skeletons shaped as it
//! stores them (tests write one synthetic take in several formats with it).

use std::collections::HashSet;
use std::io::{self, Write};

use glam::{DMat3, DVec3};

use super::{INCH, rotation_order};
use crate::mocap::{AngleUnit, Channel, OffsetFrame, Skeleton};

/// Writes `skeleton` as ASF that [`parse`](super::parse) reads back equal, up to rounding
/// in offsets and axis matrices (about 1e-12 relative).
///
/// Preconditions, checked (an `InvalidInput` error, and nothing is
/// written): joint 0 is the only root and is named `root`; joints are in
/// depth-first pre-order (as [`parse`](super::parse) stores them); every joint is
/// [`OffsetFrame::Own`], not an end site, with `rotation_order` its rotation
/// channels reversed; names are unique single tokens; numbers are finite.
/// Not checked: each `axis` is a rotation (it is written as XYZ angles).
/// Angles are written in the skeleton's unit, axis orders as `XYZ`, and
/// `meters_per_unit: None` as inches.
pub fn write(skeleton: &Skeleton, mut w: impl Write) -> io::Result<()> {
    check_writable(skeleton)?;
    let unit = skeleton.angle_unit;
    let length = INCH / skeleton.meters_per_unit.unwrap_or(INCH);
    let angle = if unit == AngleUnit::Degrees { "deg" } else { "rad" };
    let root = &skeleton.joints[0];
    let [x, y, z] = root.offset.to_array();
    write!(
        w,
        "# ASF written by motioncost\n:version 1.10\n:name motioncost\n\
         :units\n  mass 1.0\n  length {length}\n  angle {angle}\n\
         :root\n  order{}\n  axis XYZ\n  position {x} {y} {z}\n  orientation {}\n\
         :bonedata\n",
        channel_list(&root.channels, true),
        xyz_angles(&root.axis, unit),
    )?;
    for (id, joint) in skeleton.joints.iter().enumerate().skip(1) {
        // Scaled first: past 1e154 the plain length's square overflows.
        let scale = joint.offset.abs().max_element();
        let scaled = joint.offset / scale;
        let length = if scale > 0.0 { scale * scaled.length() } else { 0.0 };
        let [x, y, z] = scaled.try_normalize().unwrap_or(DVec3::Z).to_array();
        write!(
            w,
            "  begin\n    id {id}\n    name {}\n    direction {x} {y} {z}\n    length {length}\n    \
             axis {} XYZ\n",
            joint.name,
            xyz_angles(&joint.axis, unit),
        )?;
        if !joint.channels.is_empty() {
            writeln!(w, "    dof{}", channel_list(&joint.channels, false))?;
        }
        writeln!(w, "  end")?;
    }
    writeln!(w, ":hierarchy\n  begin")?;
    for (i, joint) in skeleton.joints.iter().enumerate() {
        let children = skeleton.joints.iter().filter(|c| c.parent == Some(i));
        let names: Vec<&str> = children.map(|c| c.name.as_str()).collect();
        if !names.is_empty() {
            writeln!(w, "    {} {}", joint.name, names.join(" "))?;
        }
    }
    writeln!(w, "  end")
}

fn check_writable(skeleton: &Skeleton) -> io::Result<()> {
    let bad = |msg: String| Err(io::Error::new(io::ErrorKind::InvalidInput, msg));
    let Some(root) = skeleton.joints.first() else {
        return bad("no joints".into());
    };
    if root.name != "root" || root.parent.is_some() {
        return bad("joint 0 must be the root, named `root`".into());
    }
    if skeleton.meters_per_unit.is_some_and(|m| !(m.is_finite() && m > 0.0)) {
        return bad("meters_per_unit must be positive".into());
    }
    let mut names = HashSet::new();
    for (i, joint) in skeleton.joints.iter().enumerate() {
        let name = joint.name.as_str();
        let reserved = i > 0 && ["root", "begin", "end"].contains(&name);
        if !is_token(name) || name.starts_with('(') || reserved || !names.insert(name) {
            return bad(format!("joint name {name:?} is reserved, repeated or not a token"));
        }
        let bone = joint.offset_frame == OffsetFrame::Own && !joint.end_site;
        if !bone || joint.rotation_order != rotation_order(&joint.channels) {
            return bad(format!("joint {name}: not an ASF bone or rotation order"));
        }
        if i > 0 && !follows_depth_first(skeleton, i) {
            return bad(format!("joint {name} breaks depth-first order"));
        }
        if !(joint.offset.is_finite() && joint.axis.is_finite()) {
            return bad(format!("joint {name} has a non-finite offset or axis"));
        }
    }
    Ok(())
}

/// Whether `name` reads back as one name token in ASF and AMC.
pub(crate) fn is_token(name: &str) -> bool {
    let special = name.starts_with([':', '#']) || name.contains(char::is_whitespace);
    !name.is_empty() && !special
}

/// Depth-first pre-order: joint `i`'s parent is `i - 1` or one of its
/// ancestors.
fn follows_depth_first(skeleton: &Skeleton, i: usize) -> bool {
    let Some(parent) = skeleton.joints[i].parent else {
        return false;
    };
    let mut at = Some(i - 1);
    while let Some(j) = at {
        if j == parent {
            return true;
        }
        at = skeleton.joints[j].parent.filter(|&p| p < j);
    }
    false
}

/// `"x y z"`, angles in `unit` with `c = Rz(z)·Ry(y)·Rx(x)`.
fn xyz_angles(c: &DMat3, unit: AngleUnit) -> String {
    let y = (-c.x_axis.z).atan2(c.x_axis.x.hypot(c.x_axis.y));
    let z = c.x_axis.y.atan2(c.x_axis.x);
    // x from what z and y leave, which stays exact near gimbal lock, where
    // z is ill-conditioned but x absorbs its error.
    let rest = (DMat3::from_rotation_z(z) * DMat3::from_rotation_y(y)).transpose() * *c;
    let x = rest.y_axis.z.atan2(rest.y_axis.y);
    let in_unit = |a: f64| {
        if unit == AngleUnit::Degrees { a.to_degrees() } else { a }
    };
    format!("{} {} {}", in_unit(x), in_unit(y), in_unit(z))
}

fn channel_list(channels: &[Channel], upper: bool) -> String {
    let name = |c: &Channel| {
        let (kind, axis) = match *c {
            Channel::Translation(a) => ("t", a),
            Channel::Rotation(a) => ("r", a),
        };
        let s = format!(" {kind}{}", ["x", "y", "z"][axis as usize]);
        if upper { s.to_ascii_uppercase() } else { s }
    };
    channels.iter().map(name).collect()
}
