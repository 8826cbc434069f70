//! Clips grouped by the behavior they show. A mixed class is modelled one
//! group at a time: each group gets its own transition threshold
//! ([`super::threshold`]) and its own blocks of the pair matrix
//! ([`super::blocks`]), so that what one behavior's clips look like cannot
//! change what another behavior's graph keeps.

use std::ops::Range;

use glam::DVec3;

use super::build::GraphClip;

/// Which clips show the same behavior.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Groups {
    /// Group of each clip.
    pub of_clip: Vec<usize>,
    /// Label bits of each group: what most frames of its clips carry.
    pub labels: Vec<u64>,
    /// Each group's behaviors, `a+b` (`unlabelled` for none).
    pub names: Vec<String>,
}

impl Groups {
    /// Groups `clips` by their dominant label bits; groups are numbered in
    /// the order their first clip appears. `behaviors` names the bits.
    #[must_use]
    pub fn of(clips: &[GraphClip], behaviors: &[String]) -> Self {
        let mut labels: Vec<u64> = Vec::new();
        let of_clip = clips
            .iter()
            .map(|clip| {
                let bits = dominant_labels(clip);
                labels.iter().position(|&b| b == bits).unwrap_or_else(|| {
                    labels.push(bits);
                    labels.len() - 1
                })
            })
            .collect();
        let names = labels.iter().map(|&bits| label_names(behaviors, bits)).collect();
        Groups { of_clip, labels, names }
    }

    /// Number of groups.
    #[must_use]
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }

    /// The clips of group `g`, in the caller's clip order.
    pub fn members(&self, g: usize) -> impl Iterator<Item = usize> + '_ {
        self.of_clip.iter().enumerate().filter(move |(_, of)| **of == g).map(|(c, _)| c)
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

/// `a+b` names of the behaviors in `bits`.
#[must_use]
pub fn label_names(behaviors: &[String], bits: u64) -> String {
    let names: Vec<&str> = behaviors
        .iter()
        .enumerate()
        .filter(|(i, _)| bits >> i & 1 == 1)
        .map(|(_, b)| b.as_str())
        .collect();
    if names.is_empty() { "unlabelled".into() } else { names.join("+") }
}

/// The frames of some clips one after another, as a window set takes
/// them.
#[derive(Debug, Clone, Default)]
pub struct Stack {
    /// Frame-major joint positions of every clip in turn.
    pub positions: Vec<DVec3>,
    /// Frames of each stacked clip in `positions`.
    pub ranges: Vec<Range<usize>>,
    /// The caller's index of each stacked clip.
    pub clips: Vec<usize>,
}

impl Stack {
    /// Stacks `members` (indices into `clips`) in the order given.
    #[must_use]
    pub fn of(clips: &[GraphClip], members: impl IntoIterator<Item = usize>) -> Self {
        let mut stack = Stack::default();
        for c in members {
            let poses = &clips[c].poses;
            let start = stack.positions.len() / poses.joints().max(1);
            stack.positions.extend_from_slice(&poses.positions);
            stack.ranges.push(start..start + poses.frame_count());
            stack.clips.push(c);
        }
        stack
    }

    /// The caller's (clip, frame) of global frame `frame` of the stack.
    #[must_use]
    pub fn locate(&self, frame: usize) -> (usize, usize) {
        let k = self.ranges.partition_point(|r| r.end <= frame);
        (self.clips[k], frame - self.ranges[k].start)
    }
}
