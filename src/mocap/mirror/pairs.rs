//! Which joint of a rig is which joint's other side, by name: the rules
//! exporters use, checked against the hierarchy so that a mirror never
//! puts a left limb where a right one hangs.
//!
//! # Rules
//! A joint's name says its side by, in this order:
//! - a `Left`/`Right` (or `left`/`right`) prefix: `LeftUpLeg` ↔ `RightUpLeg`;
//! - a `_L`/`_R` or `.L`/`.R` suffix (either case): `thigh_L` ↔ `thigh_R`,
//!   `hand.L` ↔ `hand.R`;
//! - a leading `l`/`r` (either case): `lfemur` ↔ `rfemur` (CMU),
//!   `lThigh` ↔ `rThigh`. Followed by a lower-case letter this is only a
//!   side when the other name exists, since `lowerback` and `root` are the
//!   midline; followed by anything else (`lThigh`, `l_hip`) it is a side
//!   either way.
//!
//! A name no rule marks is on the midline and mirrors onto itself. An end
//! site (a BVH `End Site`) is its parent's: the k-th end site of a joint
//! pairs with the k-th end site of that joint's pair.
//!
//! # Refused
//! A joint whose name marks a side its rig lacks; a pair whose parents are
//! not each other's pair (or not both the midline), or one of which is a
//! point and the other not; and two or more midline joints with children
//! hanging off one parent, which are a left/right pair no rule recognises
//! (`leg1`, `leg2`) far more often than anything else.

use super::MirrorError;
use crate::mocap::Skeleton;

/// For each joint, the joint it mirrors onto (itself on the midline). An
/// involution: `pairs[pairs[j]] == j`.
///
/// # Errors
/// [`MirrorError::Unpaired`] naming every joint that cannot be paired (see
/// the module's rules).
///
/// # Complexity
/// O(joints × rules) name look-ups in a hash map.
pub fn pairs(skeleton: &Skeleton) -> Result<Vec<usize>, MirrorError> {
    let joints = &skeleton.joints;
    let index: std::collections::HashMap<&str, usize> =
        joints.iter().enumerate().map(|(j, joint)| (joint.name.as_str(), j)).collect();
    let mut pair: Vec<usize> = (0..joints.len()).collect();
    let mut unpaired: Vec<usize> = Vec::new();
    for (j, joint) in joints.iter().enumerate() {
        if joint.end_site {
            continue;
        }
        let mut sided = false;
        let found = other_names(&joint.name).into_iter().find_map(|(other, certain)| {
            sided |= certain;
            index.get(other.as_str()).copied().filter(|&k| k != j && !joints[k].end_site)
        });
        match found {
            Some(k) => pair[j] = k,
            None if sided => unpaired.push(j),
            None => {}
        }
    }
    for (j, &k) in pair.iter().enumerate() {
        if pair[k] != j {
            unpaired.push(j);
        }
    }
    pair_end_sites(skeleton, &mut pair, &mut unpaired);
    if unpaired.is_empty() {
        check_hierarchy(skeleton, &pair, &mut unpaired);
        check_midline_branches(skeleton, &pair, &mut unpaired);
    }
    if unpaired.is_empty() {
        return Ok(pair);
    }
    unpaired.sort_unstable();
    unpaired.dedup();
    Err(MirrorError::Unpaired {
        joints: unpaired.iter().map(|&j| joints[j].name.clone()).collect(),
    })
}

/// The names `name` would have on the other side, each with whether its
/// rule is sure `name` has a side at all.
fn other_names(name: &str) -> Vec<(String, bool)> {
    let mut out = Vec::new();
    for (this, that) in [("Left", "Right"), ("Right", "Left"), ("left", "right"), ("right", "left")]
    {
        if let Some(rest) = name.strip_prefix(this).filter(|r| !r.is_empty()) {
            out.push((format!("{that}{rest}"), true));
        }
    }
    for separator in ['_', '.'] {
        for (this, that) in [('L', 'R'), ('R', 'L'), ('l', 'r'), ('r', 'l')] {
            if let Some(stem) = name.strip_suffix(this).and_then(|s| s.strip_suffix(separator))
                && !stem.is_empty()
            {
                out.push((format!("{stem}{separator}{that}"), true));
            }
        }
    }
    let mut chars = name.chars();
    let (first, second) = (chars.next(), chars.next());
    let other = match first {
        Some('l') => Some('r'),
        Some('r') => Some('l'),
        Some('L') => Some('R'),
        Some('R') => Some('L'),
        _ => None,
    };
    if let (Some(other), Some(second)) = (other, second) {
        out.push((format!("{other}{}", &name[1..]), !second.is_lowercase()));
    }
    out
}

/// Pairs each end site with the end site of the same rank under its
/// parent's pair.
fn pair_end_sites(skeleton: &Skeleton, pair: &mut [usize], unpaired: &mut Vec<usize>) {
    let joints = &skeleton.joints;
    let mut ends: Vec<Vec<usize>> = vec![Vec::new(); joints.len()];
    for (j, joint) in joints.iter().enumerate() {
        if let Some(p) = joint.parent.filter(|_| joint.end_site) {
            ends[p].push(j);
        }
    }
    for (p, own) in ends.iter().enumerate() {
        let theirs = &ends[pair[p]];
        for (rank, &e) in own.iter().enumerate() {
            match theirs.get(rank) {
                Some(&other) if own.len() == theirs.len() => pair[e] = other,
                _ => unpaired.push(e),
            }
        }
    }
}

/// A pair's parents are each other's pair, and the two are alike in being
/// end sites and points (a zero-length end site is no point of the poses).
fn check_hierarchy(skeleton: &Skeleton, pair: &[usize], unpaired: &mut Vec<usize>) {
    let joints = &skeleton.joints;
    let point = |j: usize| !(joints[j].end_site && joints[j].offset == glam::DVec3::ZERO);
    for (j, joint) in joints.iter().enumerate() {
        let k = pair[j];
        let parents_agree = joint.parent.map(|p| pair[p]) == joints[k].parent;
        if !parents_agree || joint.end_site != joints[k].end_site || point(j) != point(k) {
            unpaired.push(j);
        }
    }
}

/// Two or more midline joints with children of their own under one
/// parent: limbs the names leave unsided.
fn check_midline_branches(skeleton: &Skeleton, pair: &[usize], unpaired: &mut Vec<usize>) {
    let joints = &skeleton.joints;
    let mut has_children = vec![false; joints.len()];
    for joint in joints {
        if let Some(p) = joint.parent {
            has_children[p] = true;
        }
    }
    let mut midline_limbs: Vec<Vec<usize>> = vec![Vec::new(); joints.len()];
    for (j, joint) in joints.iter().enumerate() {
        if let Some(p) = joint.parent
            && pair[j] == j
            && has_children[j]
        {
            midline_limbs[p].push(j);
        }
    }
    for limbs in midline_limbs.into_iter().filter(|l| l.len() > 1) {
        unpaired.extend(limbs);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mocap::{AngleUnit, Joint, OffsetFrame};
    use glam::{DMat3, DVec3};

    fn rig(names: &[(&str, Option<usize>)]) -> Skeleton {
        let joints = names
            .iter()
            .map(|&(name, parent)| Joint {
                name: name.into(),
                parent,
                offset: DVec3::X,
                offset_frame: OffsetFrame::Parent,
                axis: DMat3::IDENTITY,
                channels: Vec::new(),
                rotation_order: Vec::new(),
                end_site: false,
            })
            .collect();
        Skeleton { joints, angle_unit: AngleUnit::Degrees, meters_per_unit: None }
    }

    fn names(skeleton: &Skeleton, pair: &[usize]) -> Vec<(String, String)> {
        let joints = &skeleton.joints;
        pair.iter()
            .enumerate()
            .map(|(j, &k)| (joints[j].name.clone(), joints[k].name.clone()))
            .collect()
    }

    #[test]
    fn cmu_leading_letters_pair_and_keep_the_midline() {
        let skeleton = rig(&[
            ("root", None),
            ("lowerback", Some(0)),
            ("lfemur", Some(0)),
            ("ltibia", Some(2)),
            ("rfemur", Some(0)),
            ("rtibia", Some(4)),
        ]);
        let pair = pairs(&skeleton).unwrap();
        assert_eq!(pair, vec![0, 1, 4, 5, 2, 3], "{:?}", names(&skeleton, &pair));
    }

    #[test]
    fn every_rule_pairs() {
        for (l, r) in
            [("LeftArm", "RightArm"), ("arm_L", "arm_R"), ("arm.l", "arm.r"), ("lThigh", "rThigh")]
        {
            let skeleton = rig(&[("Hips", None), (l, Some(0)), (r, Some(0))]);
            assert_eq!(pairs(&skeleton).unwrap(), vec![0, 2, 1], "{l} / {r}");
        }
    }

    #[test]
    fn a_missing_side_is_named() {
        let skeleton = rig(&[("Hips", None), ("LeftArm", Some(0)), ("RightLeg", Some(0))]);
        let err = pairs(&skeleton).unwrap_err();
        assert_eq!(
            err,
            MirrorError::Unpaired { joints: vec!["LeftArm".into(), "RightLeg".into()] }
        );
    }

    #[test]
    fn a_midline_joint_under_a_side_is_refused() {
        // `lfoo` has no `rfoo`, so it reads as the midline, under a left hip.
        let skeleton =
            rig(&[("root", None), ("lhip", Some(0)), ("lfoo", Some(1)), ("rhip", Some(0))]);
        let err = pairs(&skeleton).unwrap_err();
        assert_eq!(err, MirrorError::Unpaired { joints: vec!["lfoo".into()] });
    }

    #[test]
    fn unsided_limbs_are_refused() {
        let skeleton = rig(&[
            ("hips", None),
            ("leg1", Some(0)),
            ("foot1", Some(1)),
            ("leg2", Some(0)),
            ("foot2", Some(3)),
        ]);
        let err = pairs(&skeleton).unwrap_err();
        assert_eq!(err, MirrorError::Unpaired { joints: vec!["leg1".into(), "leg2".into()] });
    }
}
