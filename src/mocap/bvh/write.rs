//! Writing BVH: the inverse of the parser, for skeletons that are BVH-shaped
//! (tests write one synthetic take in several formats with it).

use std::collections::HashSet;
use std::io::{self, BufWriter, Write};

use glam::DMat3;

use super::channel_name;
use crate::mocap::{Channel, Motion, OffsetFrame, Skeleton};

/// Writes `motion` as BVH that [`parse`](super::parse) reads back to an equal `Motion`.
///
/// Channels are written in each joint's `channels` order, numbers in
/// shortest round-trip form. `fps` round-trips exactly when it is the
/// reciprocal of some `f64` (always so for parsed clips), otherwise to
/// within an ulp. End-site names are not stored in BVH: they read back as
/// `<parent>_end`.
///
/// # Errors
/// [`io::ErrorKind::InvalidInput`], before anything is written, unless the
/// skeleton is BVH-shaped: one root first, joints in pre-order,
/// [`OffsetFrame::Parent`], identity `axis`, `rotation_order` equal to the
/// rotation channels, end sites without channels or children, unique
/// names that survive tokenizing (no control characters, single inner
/// spaces, no `{` word), at least one channel, finite values that fill
/// whole frames and finite positive `fps`. Otherwise any error of `writer`.
pub fn write(motion: &Motion, writer: impl Write) -> io::Result<()> {
    let hierarchy = hierarchy_text(&motion.skeleton).map_err(invalid)?;
    let channels = motion.skeleton.channel_count();
    if channels == 0 || !motion.values.len().is_multiple_of(channels) {
        return Err(invalid("values do not fill whole frames of at least one channel".into()));
    }
    if !(motion.fps.is_finite() && motion.fps > 0.0) || motion.values.iter().any(|v| !v.is_finite())
    {
        return Err(invalid("fps and all values must be finite, fps positive".into()));
    }
    // 1/(1/fps) may miss fps by an ulp; a neighbour of 1/fps often hits it.
    let t = 1.0 / motion.fps;
    let t =
        [t, t.next_up(), t.next_down()].into_iter().find(|t| 1.0 / t == motion.fps).unwrap_or(t);

    let mut w = BufWriter::new(writer);
    w.write_all(hierarchy.as_bytes())?;
    writeln!(w, "MOTION\nFrames: {}\nFrame Time: {t}", motion.values.len() / channels)?;
    for frame in motion.values.chunks_exact(channels) {
        for (i, v) in frame.iter().enumerate() {
            let sep = if i == 0 { "" } else { " " };
            write!(w, "{sep}{v}")?;
        }
        writeln!(w)?;
    }
    w.flush()
}

fn invalid(why: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, why)
}

/// The HIERARCHY section, checking the preconditions of [`write`](fn@write).
fn hierarchy_text(skeleton: &Skeleton) -> Result<String, String> {
    use std::fmt::Write as _;
    let mut out = String::from("HIERARCHY\n");
    let mut open: Vec<usize> = Vec::new();
    let mut names = HashSet::new();
    let close = |out: &mut String, depth: usize| {
        let _ = writeln!(out, "{}}}", "\t".repeat(depth));
    };
    for (i, joint) in skeleton.joints.iter().enumerate() {
        let name = &joint.name;
        match (i, joint.parent) {
            (0, None) if !joint.end_site => {}
            (_, None) => return Err(format!("joint {name:?} is a second or end-site root")),
            (_, Some(p)) => {
                while open.last().is_some_and(|&top| top != p) {
                    open.pop();
                    close(&mut out, open.len());
                }
                if open.is_empty() {
                    return Err(format!("joint {name:?} is not in pre-order"));
                }
                if skeleton.joints.get(p).is_none_or(|parent| parent.end_site) {
                    return Err(format!("joint {name:?} has an end site as parent"));
                }
            }
        }
        if joint.offset_frame != OffsetFrame::Parent || joint.axis != DMat3::IDENTITY {
            return Err(format!("joint {name:?} is not BVH-shaped (offset frame, axis)"));
        }
        let rotations = joint.channels.iter().filter_map(|c| match c {
            Channel::Rotation(a) => Some(*a),
            Channel::Translation(_) => None,
        });
        if !rotations.eq(joint.rotation_order.iter().copied()) {
            return Err(format!("joint {name:?}: rotation_order differs from its channels"));
        }
        let indent = "\t".repeat(open.len());
        let o = joint.offset;
        if joint.end_site {
            if !joint.channels.is_empty() {
                return Err(format!("end site {name:?} has channels"));
            }
            let _ = writeln!(
                out,
                "{indent}End Site\n{indent}{{\n{indent}\tOFFSET {} {} {}",
                o.x, o.y, o.z
            );
        } else {
            let words: Vec<&str> = name.split_ascii_whitespace().collect();
            if words.join(" ") != *name || words.contains(&"{") || name.bytes().any(|b| b < 0x20) {
                return Err(format!("joint name {name:?} does not survive BVH tokenizing"));
            }
            if !names.insert(name) {
                return Err(format!("a second joint named {name:?}"));
            }
            let keyword = if i == 0 { "ROOT" } else { "JOINT" };
            let _ = writeln!(
                out,
                "{indent}{keyword} {name}\n{indent}{{\n{indent}\tOFFSET {} {} {}",
                o.x, o.y, o.z
            );
            if !joint.channels.is_empty() {
                let list: Vec<&str> = joint.channels.iter().map(|&c| channel_name(c)).collect();
                let _ = writeln!(out, "{indent}\tCHANNELS {} {}", list.len(), list.join(" "));
            }
        }
        open.push(i);
    }
    if open.is_empty() {
        return Err("the skeleton has no joints".into());
    }
    while !open.is_empty() {
        open.pop();
        close(&mut out, open.len());
    }
    Ok(out)
}
