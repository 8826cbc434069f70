//! Transition thresholds per behavior group. A percentile over all pairs
//! of a mixed class is dominated by its most self-similar clips (steady
//! walks, people standing), which starves the rest (runs vary more from
//! stride to stride, so few of their pairs fall under the walks'
//! percentile). So each group of clips that show the same behavior
//! ([`Groups`]) gets the percentile of its own pairs, and a pair of windows
//! from two groups must beat the lower threshold of the two.
//!
//! A group's percentile comes from an exact sample of its own window pairs
//! ([`Windows::percentile`]) over the same window set the group's block of
//! the pair matrix uses, so it is bitwise the threshold the group would get
//! built alone.

use super::build::GraphClip;
use super::distance::{DistanceError, Threshold, Windows};
use super::groups::{Groups, Stack};
use crate::control::{Control, Phase};

/// The threshold of each group, in m² (summed over the window): the
/// absolute one for all, or each group's own percentile, except the groups
/// `pinned` names, which keep the value given there (an incremental build's
/// reused thresholds, see [`super::incremental`]). Reports
/// [`Phase::Thresholds`] once per group.
///
/// # Complexity
/// `O(G · min(pairs, PERCENTILE_SAMPLE) · WS · J)` for a percentile.
///
/// # Errors
/// Invalid window data or weights, a percentile outside `0..=100`, or
/// [`DistanceError::Interrupted`].
pub fn group_thresholds(
    clips: &[GraphClip],
    groups: &Groups,
    weights: &[f64],
    window: usize,
    threshold: Threshold,
    pinned: &[(String, f64)],
    control: &Control,
) -> Result<Vec<f64>, DistanceError> {
    let p = match threshold {
        Threshold::Absolute(t) => return Ok(vec![t; groups.len()]),
        Threshold::Percentile(p) if (0.0..=100.0).contains(&p) => p,
        Threshold::Percentile(p) => {
            return Err(DistanceError::Params(format!("percentile {p} is not within 0..=100")));
        }
    };
    control.report(Phase::Thresholds, 0.0);
    let mut out = Vec::with_capacity(groups.len());
    for g in 0..groups.len() {
        control.check()?;
        if let Some(&(_, t)) = pinned.iter().find(|(name, _)| *name == groups.names[g]) {
            out.push(t);
            continue;
        }
        let stack = Stack::of(clips, groups.members(g));
        let joints = weights.len();
        let windows = Windows::new(&stack.positions, joints, weights, window, &stack.ranges)?;
        out.push(windows.percentile(p, control)?);
        control.report(Phase::Thresholds, (g + 1) as f64 / groups.len() as f64);
    }
    Ok(out)
}

/// The threshold of the block between groups `g` and `h`: the lower of
/// their two (a transition between behaviors must be as good as either
/// behavior asks of its own).
#[must_use]
pub fn block_threshold(thresholds: &[f64], g: usize, h: usize) -> f64 {
    thresholds[g].min(thresholds[h])
}
