//! Is this capture of a person? The figures a clip cuts (standing height,
//! mean and top root speed, how sure its facing is) and the warnings they
//! raise, so that a wrong unit, a doubled skeleton or a figure facing
//! backward is caught at upload, before anyone builds a class on it.
//!
//! A clip outside [`HEIGHT_RANGE_M`] or faster than [`MAX_ROOT_SPEED_MPS`]
//! is refused unless its uploader accepts it as it is; a facing that is a
//! guess, or that forward locomotion contradicts, is a warning.

use std::fmt;
use std::ops::RangeInclusive;

use super::fk::{Rig, Trajectory};
use super::labels::is_forward_locomotion;
use super::{Facing, FacingSource, LengthUnit};

/// Standing heights of people, meters: a small adult to a very tall one.
pub const HEIGHT_RANGE_M: RangeInclusive<f64> = 1.2..=2.2;

/// Fastest root speed a person holds over half a second, m/s: about a
/// sprinter's.
pub const MAX_ROOT_SPEED_MPS: f64 = 11.0;

/// Largest angle between facing and travel that forward locomotion may
/// show before it is called a contradiction, degrees.
pub const MAX_TRAVEL_OFFSET_DEG: f64 = 60.0;

/// The figures a clip cuts, in meters and seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Figure {
    pub height_m: f64,
    /// Head to foot whatever the posture (see [`Body`](super::Body)).
    pub length_m: f64,
    pub mean_speed_mps: f64,
    /// Highest speed held over a [`WINDOW_S`](super::WINDOW_S) window.
    pub top_speed_mps: f64,
    pub facing: Facing,
    /// Which way the root travels relative to its facing, radians (see
    /// [`Trajectory::travel_offset`]); `None` for a clip that stays put.
    pub travel_offset_rad: Option<f64>,
    /// Joints whose translation channels replace their offset (see
    /// [`TranslationRule`](super::TranslationRule)).
    pub replaced_offsets: usize,
}

impl Figure {
    /// The figure of a clip posed by `rig` with `meters_per_unit`.
    #[must_use]
    pub fn of(rig: &Rig, trajectory: &Trajectory, fps: f64, meters_per_unit: f64) -> Self {
        Self {
            height_m: rig.body().height * meters_per_unit,
            length_m: rig.body().length * meters_per_unit,
            mean_speed_mps: trajectory.mean_speed(fps),
            top_speed_mps: trajectory.top_speed(fps),
            facing: rig.body().facing,
            travel_offset_rad: trajectory.travel_offset(fps),
            replaced_offsets: rig.replaced_offsets(),
        }
    }

    /// Whether a person could cut this figure in a unit `scale` times this
    /// one: no taller than the tallest, no shorter than the smallest unless
    /// the body is as long as a person's (crouching, crawling, lying), no
    /// faster than a sprinter.
    fn plausible_at(&self, scale: f64) -> bool {
        let (lo, hi) = (*HEIGHT_RANGE_M.start(), *HEIGHT_RANGE_M.end());
        let (height, length) = (self.height_m * scale, self.length_m * scale);
        height <= hi && height.max(length) >= lo && self.top_speed_mps * scale <= MAX_ROOT_SPEED_MPS
    }

    /// Whether a person could cut this figure.
    #[must_use]
    pub fn is_plausible(&self) -> bool {
        self.plausible_at(1.0)
    }

    /// Why the figure is no person's, naming the figures and, when one
    /// exists, the length unit that would make it one; `None` when it is
    /// plausible. `unit` is the unit the figures are in.
    #[must_use]
    pub fn implausibility(&self, unit: LengthUnit) -> Option<String> {
        if self.is_plausible() {
            return None;
        }
        let (h, v) = (self.height_m, self.top_speed_mps);
        let (lo, hi) = (HEIGHT_RANGE_M.start(), HEIGHT_RANGE_M.end());
        let mut why = format!(
            "implausible for a person in unit {}: stands {h:.2} m tall and moves up to {v:.1} m/s \
             (people stand {lo}–{hi} m and hold at most {MAX_ROOT_SPEED_MPS} m/s)",
            unit.name()
        );
        let here = unit.meters().unwrap_or(1.0);
        let better = LengthUnit::INFERABLE
            .into_iter()
            .filter(|u| *u != unit)
            .filter_map(|u| Some((u, u.meters()? / here)))
            .filter(|(_, scale)| self.plausible_at(*scale))
            .min_by(|a, b| {
                let off = |s: f64| (self.height_m * s / super::TYPICAL_HEIGHT_M).ln().abs();
                off(a.1).total_cmp(&off(b.1))
            });
        match better {
            Some((u, scale)) => {
                let (h, v) = (self.height_m * scale, self.top_speed_mps * scale);
                why +=
                    &format!("; unit {} would make it {h:.2} m tall at up to {v:.1} m/s", u.name());
            }
            None => why += "; no length unit makes it plausible: check the rig's bone lengths",
        }
        Some(why)
    }
}

/// What a clip's figures say is doubtful about it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum ClipWarning {
    /// Accepted although no person cuts this figure.
    Implausible(String),
    /// No source agreed enough on which way the figure faces.
    FacingAmbiguous(Facing),
    /// Forward locomotion that travels away from its facing.
    FacingAgainstTravel { label: String, offset_deg: f64 },
}

impl fmt::Display for ClipWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ClipWarning::Implausible(why) => write!(f, "accepted as it is: {why}"),
            ClipWarning::FacingAmbiguous(facing) => match facing.source {
                FacingSource::Convention => write!(
                    f,
                    "facing is a guess: neither feet nor knees show which way the figure \
                     faces (no foot bone with length, legs never bent), so local +z was taken"
                ),
                source => write!(
                    f,
                    "facing is doubtful: the {} agree with it only {:.0}% (toes beside the \
                     hip line?)",
                    source.name(),
                    100.0 * facing.confidence
                ),
            },
            ClipWarning::FacingAgainstTravel { label, offset_deg } => write!(
                f,
                "labelled {label:?} but travels {offset_deg:.0}° away from where it faces: \
                 its maps would be turned (is the facing 180° wrong?)"
            ),
        }
    }
}

/// The warnings `figure` raises for a clip labelled `labels` in `unit`.
#[must_use]
pub fn warnings<'a>(
    figure: &Figure,
    unit: LengthUnit,
    labels: impl IntoIterator<Item = &'a str>,
) -> Vec<ClipWarning> {
    let mut out = Vec::new();
    if let Some(why) = figure.implausibility(unit) {
        out.push(ClipWarning::Implausible(why));
    }
    if figure.facing.is_ambiguous() {
        out.push(ClipWarning::FacingAmbiguous(figure.facing));
    }
    if let Some(offset) = figure.travel_offset_rad
        && offset.abs().to_degrees() > MAX_TRAVEL_OFFSET_DEG
        && let Some(label) = labels.into_iter().find(|l| is_forward_locomotion(l))
    {
        let offset_deg = offset.abs().to_degrees();
        out.push(ClipWarning::FacingAgainstTravel { label: label.to_string(), offset_deg });
    }
    out
}
