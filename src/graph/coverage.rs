//! What pruning kept of the capture: frames per behavior and per clip, and
//! the clips it dropped entirely. Pruning is where a class silently loses
//! motion (a behavior whose clips found no transitions has no cycle, so
//! none of it survives), and this is how a build says so.

use super::model::{EdgeKind, MotionGraph};

/// Frames of something before pruning and after.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct FramesKept {
    /// A behavior or clip name.
    pub name: String,
    /// Frames of its clip edges before pruning.
    pub frames: u64,
    /// Of those, the frames still in the pruned graph.
    pub kept: u64,
}

/// Frames kept per behavior and per clip.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Coverage {
    /// In the graph's behavior order: the frames of clip edges labelled
    /// with each behavior.
    pub behaviors: Vec<FramesKept>,
    /// In the graph's clip order: the frames of each clip's edges.
    pub clips: Vec<FramesKept>,
    /// Clips none of whose frames survive, in clip order.
    pub dropped_clips: Vec<String>,
}

/// Frames of clip edges per clip and per behavior.
fn clip_frames(graph: &MotionGraph) -> (Vec<u64>, Vec<u64>) {
    let mut per_clip = vec![0u64; graph.clips.len()];
    let mut per_behavior = vec![0u64; graph.behaviors.len()];
    for e in graph.edges.iter().filter(|e| e.kind == EdgeKind::Clip) {
        let frames = u64::from(e.frames);
        let clip = graph.nodes.get(e.from as usize).map(|n| n.clip as usize);
        if let Some(c) = clip.and_then(|c| per_clip.get_mut(c)) {
            *c += frames;
        }
        for (b, total) in per_behavior.iter_mut().enumerate() {
            if e.has_label(b) {
                *total += frames;
            }
        }
    }
    (per_clip, per_behavior)
}

/// One row per name, everything kept.
fn rows<'a>(names: impl Iterator<Item = &'a String>, frames: &[u64]) -> Vec<FramesKept> {
    names
        .zip(frames)
        .map(|(name, &frames)| FramesKept { name: name.clone(), frames, kept: frames })
        .collect()
}

impl Coverage {
    /// The frames of every clip and behavior of an unpruned graph, all
    /// counted as kept until [`kept_in`](Self::kept_in) says otherwise.
    ///
    /// # Complexity
    /// `O(E · B + clips)`.
    #[must_use]
    pub fn of(graph: &MotionGraph) -> Self {
        let (per_clip, per_behavior) = clip_frames(graph);
        Coverage {
            behaviors: rows(graph.behaviors.iter(), &per_behavior),
            clips: rows(graph.clips.iter().map(|c| &c.name), &per_clip),
            dropped_clips: Vec::new(),
        }
    }

    /// What a built graph keeps of each clip, read from the graph alone (a
    /// saved graph, or a variant derived by edits): before pruning a
    /// clip's edges spanned it whole, so its frames are its length at the
    /// graph rate less one (clip edges count steps). The graph no longer
    /// knows its behaviors' frames before pruning, so `behaviors` is empty.
    #[must_use]
    pub fn of_built(graph: &MotionGraph) -> Self {
        let (per_clip, _) = clip_frames(graph);
        let clips: Vec<FramesKept> = graph
            .clips
            .iter()
            .zip(per_clip)
            .map(|(c, kept)| FramesKept {
                name: c.name.clone(),
                frames: (c.frames.saturating_sub(1) as u64).max(kept),
                kept,
            })
            .collect();
        let dropped_clips = clips.iter().filter(|c| c.kept == 0).map(|c| c.name.clone()).collect();
        Coverage { behaviors: Vec::new(), clips, dropped_clips }
    }

    /// What is left of the frames in `pruned`, the same graph pruned (same
    /// clips and behaviors).
    #[must_use]
    pub fn kept_in(mut self, pruned: &MotionGraph) -> Self {
        let (per_clip, per_behavior) = clip_frames(pruned);
        for (row, kept) in self.clips.iter_mut().zip(per_clip) {
            row.kept = kept;
        }
        for (row, kept) in self.behaviors.iter_mut().zip(per_behavior) {
            row.kept = kept;
        }
        self.dropped_clips =
            self.clips.iter().filter(|c| c.kept == 0).map(|c| c.name.clone()).collect();
        self
    }

    /// Frames of all clips before pruning and after.
    #[must_use]
    pub fn total(&self) -> (u64, u64) {
        self.clips.iter().fold((0, 0), |(f, k), c| (f + c.frames, k + c.kept))
    }

    /// The behavior named `name`, if the graph has it.
    #[must_use]
    pub fn behavior(&self, name: &str) -> Option<&FramesKept> {
        self.behaviors.iter().find(|b| b.name == name)
    }
}
