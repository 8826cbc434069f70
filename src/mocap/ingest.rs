//! From an upload's bytes to a clip ready for the motion graph: the parser
//! its format names, the length unit (given, from the ASF, or inferred),
//! forward kinematics, and the checks that make the result safe to build
//! from. Bytes come from any reader, so a server feeds uploads straight in;
//! only the command line knows about files.

use std::io::Read;

use super::fk::Rig;
use super::plausible::{ClipWarning, Figure, warnings};
use super::{Labels, Limits, Motion, ParseError, ParseErrorKind, Poses, Skeleton, amc, bvh};
use crate::limit::LimitExceeded;

/// Meters per inch.
const INCH: f64 = 0.0254;

/// What an uploaded file's bytes are: motion (BVH, AMC) or the skeleton an
/// AMC moves (ASF).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
pub enum ClipFormat {
    /// Biovision hierarchy: skeleton and motion in one file.
    #[default]
    Bvh,
    /// Acclaim skeleton: no motion of its own, read by [`asf::parse`](super::asf::parse).
    Asf,
    /// Acclaim motion: needs its ASF skeleton.
    Amc,
}

impl ClipFormat {
    /// The format of a file by its extension (`bvh`, `asf`, `amc`, any
    /// case).
    #[must_use]
    pub fn from_extension(extension: &str) -> Option<Self> {
        match extension.to_ascii_lowercase().as_str() {
            "bvh" => Some(ClipFormat::Bvh),
            "asf" => Some(ClipFormat::Asf),
            "amc" => Some(ClipFormat::Amc),
            _ => None,
        }
    }

    /// Its name as files and reports spell it: `bvh`, `asf`, `amc`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            ClipFormat::Bvh => "bvh",
            ClipFormat::Asf => "asf",
            ClipFormat::Amc => "amc",
        }
    }

    /// Whether the file is motion, not a skeleton.
    #[must_use]
    pub fn is_motion(self) -> bool {
        self != ClipFormat::Asf
    }
}

/// The length unit of a clip's numbers. BVH records none; ASF records its
/// own (`:units length`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum LengthUnit {
    Meters,
    Centimeters,
    Millimeters,
    Inches,
    /// The CMU database's unit, 1/0.45 inch (0.05644 m): what its ASF files
    /// say and what the public BVH conversions of it keep.
    Cmu,
    /// Any other unit, as meters per unit.
    MetersPerUnit(f64),
    /// Given by the file (ASF) or inferred from the standing height (BVH):
    /// see [`infer_unit`].
    #[default]
    Auto,
}

/// Typical standing height, used only to infer a unit.
pub const TYPICAL_HEIGHT_M: f64 = 1.7;

/// Meters per unit a plain number may give: from a micrometre to a
/// kilometre.
const PER_UNIT_RANGE: std::ops::RangeInclusive<f64> = 1e-6..=1e3;

impl LengthUnit {
    /// The named units, which AUTO chooses among.
    pub const INFERABLE: [LengthUnit; 5] = [
        LengthUnit::Meters,
        LengthUnit::Centimeters,
        LengthUnit::Millimeters,
        LengthUnit::Inches,
        LengthUnit::Cmu,
    ];

    /// Meters per unit; `None` for [`Auto`](LengthUnit::Auto).
    #[must_use]
    pub fn meters(self) -> Option<f64> {
        match self {
            LengthUnit::Meters => Some(1.0),
            LengthUnit::Centimeters => Some(0.01),
            LengthUnit::Millimeters => Some(0.001),
            LengthUnit::Inches => Some(INCH),
            LengthUnit::Cmu => Some(INCH / 0.45),
            LengthUnit::MetersPerUnit(m) => Some(m),
            LengthUnit::Auto => None,
        }
    }

    /// The named unit of exactly `meters` per unit, else
    /// [`MetersPerUnit`](LengthUnit::MetersPerUnit).
    #[must_use]
    pub fn from_meters(meters: f64) -> Self {
        Self::INFERABLE
            .into_iter()
            .find(|u| u.meters().is_some_and(|m| (m - meters).abs() <= 1e-12 * m))
            .unwrap_or(LengthUnit::MetersPerUnit(meters))
    }

    /// Parses `meters|centimeters|millimeters|inches|cmu|auto` (and `m`,
    /// `cm`, `mm`, `in`), or a plain number of meters per unit
    /// (`0.0564444`, between 1e-6 and 1e3).
    #[must_use]
    pub fn parse(text: &str) -> Option<Self> {
        Some(match text.to_ascii_lowercase().as_str() {
            "meters" | "m" => LengthUnit::Meters,
            "centimeters" | "cm" => LengthUnit::Centimeters,
            "millimeters" | "mm" => LengthUnit::Millimeters,
            "inches" | "in" => LengthUnit::Inches,
            "cmu" => LengthUnit::Cmu,
            "auto" => LengthUnit::Auto,
            number => {
                let m: f64 = number.parse().ok()?;
                if !PER_UNIT_RANGE.contains(&m) {
                    return None;
                }
                LengthUnit::from_meters(m)
            }
        })
    }

    /// The unit's name as [`parse`](Self::parse) reads it (`cmu`, or the
    /// number of meters for another unit).
    #[must_use]
    pub fn name(self) -> String {
        match self {
            LengthUnit::Meters => "meters".into(),
            LengthUnit::Centimeters => "centimeters".into(),
            LengthUnit::Millimeters => "millimeters".into(),
            LengthUnit::Inches => "inches".into(),
            LengthUnit::Cmu => "cmu".into(),
            LengthUnit::MetersPerUnit(m) => format!("{m}"),
            LengthUnit::Auto => "auto".into(),
        }
    }
}

/// The unit among meters, centimeters, millimeters, inches and CMU units
/// that makes a standing height of `height` file units (see
/// [`Body`](super::Body)) nearest [`TYPICAL_HEIGHT_M`] in log ratio. Meters
/// for a clip with no height.
#[must_use]
pub fn infer_unit(height: f64) -> LengthUnit {
    if !(height.is_finite() && height > 0.0) {
        return LengthUnit::Meters;
    }
    let off = |u: &LengthUnit| (height * u.meters().unwrap_or(1.0) / TYPICAL_HEIGHT_M).ln().abs();
    LengthUnit::INFERABLE
        .into_iter()
        .min_by(|a, b| off(a).total_cmp(&off(b)))
        .unwrap_or(LengthUnit::Meters)
}

/// What an uploader says about a clip besides its bytes.
#[derive(Debug, Clone, Default)]
pub struct ClipHeader<'a> {
    /// A name for people and reports, e.g. `16_35.amc`.
    pub name: String,
    /// The length unit; [`LengthUnit::Auto`] takes an ASF's own or infers
    /// a BVH's. A given unit overrides an ASF's.
    pub unit: LengthUnit,
    /// Labels for the clip and frame ranges of it (source frames).
    pub labels: Labels,
    /// The ASF skeleton an AMC clip moves; unused for BVH.
    pub skeleton: Option<&'a Skeleton>,
    /// Source frame rate of an AMC clip, which the format does not record;
    /// `None` is the CMU database's 120 Hz. Unused for BVH.
    pub amc_fps: Option<f64>,
    /// Keep a clip no person could have made (see
    /// [`Figure::is_plausible`]) instead of refusing it; it then carries a
    /// warning that says so.
    pub accept_implausible: bool,
}

/// A clip at its source rate, parsed, in meters.
#[derive(Debug, Clone)]
pub struct Clip {
    pub name: String,
    pub motion: Motion,
    /// The unit applied: never [`LengthUnit::Auto`].
    pub unit: LengthUnit,
    /// Whether [`infer_unit`] chose the unit (nothing said it).
    pub unit_inferred: bool,
    pub meters_per_unit: f64,
    /// Global positions and ground trajectory at the source rate.
    pub poses: Poses,
    /// Height, speeds and facing: what makes the clip a person's.
    pub figure: Figure,
    pub labels: Labels,
}

impl Clip {
    /// Standing height in meters (see [`Body`](super::Body)).
    #[must_use]
    pub fn height_m(&self) -> f64 {
        self.figure.height_m
    }

    /// What is doubtful about the clip: an implausible figure it was
    /// accepted with, a facing that is a guess or that its forward
    /// locomotion contradicts.
    #[must_use]
    pub fn warnings(&self) -> Vec<ClipWarning> {
        warnings(&self.figure, self.unit, self.labels.names())
    }

    /// Adds `labels` (e.g. from a sidecar), after checking them against
    /// this clip's frames.
    ///
    /// # Errors
    /// As [`Labels::check`], for the labels the clip would then have.
    pub fn add_labels(&mut self, labels: Labels, limits: &Limits) -> Result<(), ParseError> {
        let mut all = self.labels.clone();
        all.merge(labels);
        all.check(self.motion.frame_count(), limits)?;
        self.labels = all;
        Ok(())
    }
}

/// Reads a clip of `format` from `reader`.
///
/// # Errors
/// A [`ParseError`] saying what and where: the parser's own, a missing
/// skeleton for AMC, labels that do not fit the clip, more frames × joints
/// than [`Limits::max_samples`], or a joint farther from the origin than
/// [`Limits::max_coordinate_m`] once the unit is applied.
pub fn read_clip(
    reader: impl Read,
    format: ClipFormat,
    header: ClipHeader<'_>,
    limits: &Limits,
) -> Result<Clip, ParseError> {
    let (motion, file_unit) = match format {
        ClipFormat::Asf => {
            let why = "an ASF file is a skeleton, not motion: upload it for its AMC clips".into();
            return Err(ParseError::whole_file(ParseErrorKind::Invalid(why)));
        }
        ClipFormat::Bvh => (bvh::parse(reader, limits)?, None),
        ClipFormat::Amc => {
            let Some(skeleton) = header.skeleton else {
                let why = "an AMC clip needs its ASF skeleton".to_string();
                return Err(ParseError::whole_file(ParseErrorKind::MissingSkeleton(why)));
            };
            let fps = header.amc_fps.unwrap_or(amc::CMU_FPS);
            let motion = amc::parse(reader, skeleton, fps, limits)?;
            (motion, skeleton.meters_per_unit)
        }
    };
    let whole = |e: LimitExceeded| ParseError::whole_file(ParseErrorKind::Limit(e));
    limits.check_samples(motion.frame_count(), motion.skeleton.joints.len()).map_err(whole)?;
    header.labels.check(motion.frame_count(), limits)?;
    let rig = Rig::of(&motion);
    let (unit, unit_inferred) = match (header.unit, file_unit) {
        (LengthUnit::Auto, Some(m)) => (LengthUnit::from_meters(m), false),
        (LengthUnit::Auto, None) => (infer_unit(rig.body().height), true),
        (given, _) => (given, false),
    };
    let meters_per_unit = unit.meters().unwrap_or(1.0);
    if !(meters_per_unit.is_finite() && meters_per_unit > 0.0) {
        let why = format!("length unit of {meters_per_unit} m is not positive");
        return Err(ParseError::whole_file(ParseErrorKind::Invalid(why)));
    }
    let poses = rig.pose(&motion, meters_per_unit);
    check_coordinates(&poses, limits)?;
    let figure = Figure::of(&rig, &poses.trajectory, poses.fps, meters_per_unit);
    if let Some(why) = figure.implausibility(unit)
        && !header.accept_implausible
    {
        let why = format!("{why}; name the unit, or accept the clip as it is (accept_implausible)");
        return Err(ParseError::whole_file(ParseErrorKind::Implausible(why)));
    }
    Ok(Clip {
        name: header.name,
        motion,
        unit,
        unit_inferred,
        meters_per_unit,
        poses,
        figure,
        labels: header.labels,
    })
}

/// Every joint within [`Limits::max_coordinate_m`] of the origin.
fn check_coordinates(poses: &Poses, limits: &Limits) -> Result<(), ParseError> {
    let max = limits.max_coordinate_m;
    let far = |p: &glam::DVec3| !p.is_finite() || p.abs().max_element() > max;
    let Some(k) = poses.positions.iter().position(far) else {
        return Ok(());
    };
    let joints = poses.joints().max(1);
    let (frame, joint) = (k / joints, k % joints);
    let name = poses.joint_names.get(joint).map_or("?", String::as_str);
    let what = format!("the distance (m) of joint {name:?} from the origin in frame {frame}");
    let value = poses.positions[k].abs().max_element();
    let limit = LimitExceeded::new("max_coordinate_m", what, value, max);
    Err(ParseError::whole_file(ParseErrorKind::Limit(limit)))
}
