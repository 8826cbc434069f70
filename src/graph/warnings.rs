//! What a build did to the capture that its user should know. Pruning can
//! gut a class without failing it (three short run clips that find few
//! transitions keep a handful of frames), and a clip can be doubtful in
//! itself (a facing that is a guess): a build says so, by name, in its
//! report.

use std::fmt;

use super::coverage::Coverage;
use crate::mocap::ClipWarning;

/// Least share of its frames a behavior may keep before the build warns.
pub const THIN_SHARE: f64 = 0.25;

/// One thing a build's user should know.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum BuildWarning {
    /// A behavior kept under [`THIN_SHARE`] of its frames.
    ThinBehavior { behavior: String, kept: u64, frames: u64 },
    /// A clip none of whose frames survived pruning.
    DroppedClip(String),
    /// A clip's own warning (see [`ClipWarning`]).
    Clip { clip: String, warning: ClipWarning },
}

impl fmt::Display for BuildWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BuildWarning::ThinBehavior { behavior, kept, frames } => write!(
                f,
                "behavior {behavior:?} keeps {kept} of its {frames} frames ({:.0}%): its clips \
                 found few transitions (more or longer clips, or a higher threshold, help)",
                100.0 * *kept as f64 / (*frames).max(1) as f64
            ),
            BuildWarning::DroppedClip(clip) => {
                write!(f, "clip {clip:?} was dropped whole: no transition reaches it")
            }
            BuildWarning::Clip { clip, warning } => write!(f, "clip {clip:?}: {warning}"),
        }
    }
}

/// The warnings of a build's `coverage` (thin behaviors, dropped clips),
/// after each clip's own, in clip order.
#[must_use]
pub fn build_warnings<'a>(
    clips: impl IntoIterator<Item = (&'a str, &'a [ClipWarning])>,
    coverage: &Coverage,
) -> Vec<BuildWarning> {
    let mut out: Vec<BuildWarning> = clips
        .into_iter()
        .flat_map(|(clip, warnings)| {
            warnings
                .iter()
                .map(|w| BuildWarning::Clip { clip: clip.to_string(), warning: w.clone() })
        })
        .collect();
    out.extend(
        coverage
            .behaviors
            .iter()
            .filter(|b| b.frames > 0 && (b.kept as f64) < THIN_SHARE * b.frames as f64)
            .map(|b| BuildWarning::ThinBehavior {
                behavior: b.name.clone(),
                kept: b.kept,
                frames: b.frames,
            }),
    );
    out.extend(coverage.dropped_clips.iter().cloned().map(BuildWarning::DroppedClip));
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::coverage::FramesKept;

    fn kept(name: &str, frames: u64, kept: u64) -> FramesKept {
        FramesKept { name: name.into(), frames, kept }
    }

    #[test]
    fn thin_behaviors_and_dropped_clips_are_named() {
        let coverage = Coverage {
            behaviors: vec![kept("walk", 400, 380), kept("run", 207, 3), kept("idle", 0, 0)],
            clips: vec![kept("a", 400, 380), kept("b", 207, 3), kept("c", 90, 0)],
            dropped_clips: vec!["c".into()],
        };
        let facing = ClipWarning::FacingAgainstTravel { label: "run".into(), offset_deg: 170.0 };
        let warnings = build_warnings([("b", std::slice::from_ref(&facing))], &coverage);
        assert_eq!(
            warnings,
            vec![
                BuildWarning::Clip { clip: "b".into(), warning: facing },
                BuildWarning::ThinBehavior { behavior: "run".into(), kept: 3, frames: 207 },
                BuildWarning::DroppedClip("c".into()),
            ]
        );
        let text = warnings[1].to_string();
        assert!(text.contains("\"run\" keeps 3 of its 207 frames (1%)"), "{text}");
    }
}
