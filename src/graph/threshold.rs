//! Transition thresholds per behavior. A percentile over all pairs of a
//! mixed class is dominated by its most self-similar clips (steady walks),
//! which starves the rest (runs vary more from stride to stride, so few of
//! their pairs fall under the walks' percentile). So each group of clips
//! that show the same behavior gets the percentile of its own pairs, and a
//! pair of windows must beat the lower threshold of its two groups.

use std::ops::Range;

use glam::DVec3;

use super::build::GraphClip;
use super::distance::{CandidateParams, DistanceError, Threshold, Windows};

/// Which threshold applies to which pair of clips.
#[derive(Debug, Clone, PartialEq)]
pub struct GroupThresholds {
    /// Group of each clip.
    pub group_of_clip: Vec<usize>,
    /// Behavior bits and threshold of each group.
    pub groups: Vec<(u64, f64)>,
}

impl GroupThresholds {
    /// The largest threshold: what the all-pairs pass must screen with.
    #[must_use]
    pub fn max(&self) -> f64 {
        self.groups.iter().map(|g| g.1).fold(0.0, f64::max)
    }

    /// The threshold a transition between these clips must beat.
    #[must_use]
    pub fn pair(&self, clip_a: usize, clip_b: usize) -> f64 {
        let of = |c: usize| self.groups[self.group_of_clip[c]].1;
        of(clip_a).min(of(clip_b))
    }
}

/// A clip's behavior: the label bits most of its frames carry.
fn dominant_labels(clip: &GraphClip) -> u64 {
    let mut counts: Vec<(u64, usize)> = Vec::new();
    for &bits in &clip.labels {
        match counts.iter_mut().find(|(b, _)| *b == bits) {
            Some((_, n)) => *n += 1,
            None => counts.push((bits, 1)),
        }
    }
    counts.into_iter().max_by_key(|&(bits, n)| (n, std::cmp::Reverse(bits))).map_or(0, |(b, _)| b)
}

/// Per-group thresholds for a percentile, or `None` when all clips form one
/// group (then the all-pairs percentile is already the group's).
///
/// # Complexity
/// One extra distance pass per group, over that group's clips only.
pub fn group_thresholds(
    clips: &[GraphClip],
    weights: &[f64],
    window: usize,
    percentile: f64,
    block: usize,
) -> Result<Option<GroupThresholds>, DistanceError> {
    let mut groups: Vec<(u64, f64)> = Vec::new();
    let group_of_clip: Vec<usize> = clips
        .iter()
        .map(|clip| {
            let bits = dominant_labels(clip);
            groups.iter().position(|g| g.0 == bits).unwrap_or_else(|| {
                groups.push((bits, 0.0));
                groups.len() - 1
            })
        })
        .collect();
    if groups.len() < 2 {
        return Ok(None);
    }
    let joints = weights.len();
    for (g, group) in groups.iter_mut().enumerate() {
        let mut positions: Vec<DVec3> = Vec::new();
        let mut ranges: Vec<Range<usize>> = Vec::new();
        for (clip, _) in clips.iter().zip(&group_of_clip).filter(|(_, c)| **c == g) {
            let start = positions.len() / joints;
            positions.extend_from_slice(&clip.poses.positions);
            ranges.push(start..start + clip.poses.frame_count());
        }
        let windows = Windows::new(&positions, joints, weights, window, &ranges)?;
        let params = CandidateParams {
            threshold: Threshold::Percentile(percentile),
            block,
            max_candidates: 1,
        };
        group.1 = windows.candidates(&params)?.threshold;
    }
    Ok(Some(GroupThresholds { group_of_clip, groups }))
}
