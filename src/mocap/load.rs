//! From files on disk to a clip ready for the motion graph: picks the parser
//! by extension, finds the ASF for an AMC, resolves the length unit, runs
//! forward kinematics and reads the labels sidecar.

use std::fs::File;
use std::path::{Path, PathBuf};

use super::fk::{forward_kinematics, rest_positions};
use super::{Labels, Limits, Motion, ParseError, ParseErrorKind, Poses, amc, asf, bvh, labels};

/// The length unit of a BVH file, which the format does not record.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LengthUnit {
    Meters,
    Centimeters,
    Millimeters,
    Inches,
    /// Infer from the rest-pose height: the unit that makes the skeleton
    /// closest to 1.7 m tall.
    #[default]
    Auto,
}

impl LengthUnit {
    #[must_use]
    pub fn meters(self) -> Option<f64> {
        match self {
            LengthUnit::Meters => Some(1.0),
            LengthUnit::Centimeters => Some(0.01),
            LengthUnit::Millimeters => Some(0.001),
            LengthUnit::Inches => Some(0.0254),
            LengthUnit::Auto => None,
        }
    }

    /// Parses `meters|centimeters|millimeters|inches|auto` (and `m`, `cm`,
    /// `mm`, `in`).
    pub fn parse(text: &str) -> Option<Self> {
        Some(match text.to_ascii_lowercase().as_str() {
            "meters" | "m" => LengthUnit::Meters,
            "centimeters" | "cm" => LengthUnit::Centimeters,
            "millimeters" | "mm" => LengthUnit::Millimeters,
            "inches" | "in" => LengthUnit::Inches,
            "auto" => LengthUnit::Auto,
            _ => return None,
        })
    }
}

/// Typical standing height, used only to infer a BVH unit.
const TYPICAL_HEIGHT_M: f64 = 1.7;

/// A loaded clip at its source rate.
#[derive(Debug, Clone)]
pub struct Clip {
    /// File name without directories, e.g. `16_35.amc`.
    pub name: String,
    pub motion: Motion,
    pub meters_per_unit: f64,
    /// Global positions and ground trajectory at the source rate.
    pub poses: Poses,
    pub labels: Labels,
}

impl Clip {
    /// Rest-pose height in meters (highest minus lowest joint).
    #[must_use]
    pub fn height_m(&self) -> f64 {
        rest_height(&self.motion) * self.meters_per_unit
    }
}

/// Loads a `.bvh` or `.amc` clip; an AMC needs its ASF: `skeleton`, or the
/// CMU sibling `SUBJECT.asf` (`16_35.amc` → `16.asf`), or the only `.asf`
/// in the folder. A `PATH.labels` sidecar, if present, adds labels.
pub fn load_clip(
    path: &Path,
    skeleton: Option<&Path>,
    unit: LengthUnit,
    limits: &Limits,
) -> Result<Clip, ParseError> {
    let at = |e: ParseError| e.in_file(path.display().to_string());
    let extension = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    let (motion, meters_per_unit) = match extension.as_deref() {
        Some("bvh") => {
            let motion = bvh::parse(open(path)?, limits).map_err(at)?;
            let scale = unit.meters().unwrap_or_else(|| infer_unit(&motion));
            (motion, scale)
        }
        Some("amc") => {
            let asf_path = match skeleton {
                Some(p) => p.to_path_buf(),
                None => find_skeleton(path).ok_or_else(|| {
                    at(ParseError::whole_file(ParseErrorKind::MissingSkeleton(
                        "no --skeleton given and no matching .asf beside the clip".into(),
                    )))
                })?,
            };
            let skeleton = asf::parse(open(&asf_path)?, limits)
                .map_err(|e| e.in_file(asf_path.display().to_string()))?;
            let motion = amc::parse(open(path)?, &skeleton, amc::CMU_FPS, limits).map_err(at)?;
            let scale = skeleton.meters_per_unit.unwrap_or(0.0254);
            (motion, scale)
        }
        _ => {
            return Err(at(ParseError::whole_file(ParseErrorKind::Invalid(
                "unknown clip format: expected a .bvh or .amc file".into(),
            ))));
        }
    };
    let poses = forward_kinematics(&motion, meters_per_unit);
    let mut sidecar = path.as_os_str().to_owned();
    sidecar.push(".labels");
    let sidecar = PathBuf::from(sidecar);
    let labels = if sidecar.exists() {
        labels::parse(open(&sidecar)?, motion.frame_count(), limits)
            .map_err(|e| e.in_file(sidecar.display().to_string()))?
    } else {
        Labels::default()
    };
    let name = path
        .file_name()
        .map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned());
    Ok(Clip { name, motion, meters_per_unit, poses, labels })
}

fn open(path: &Path) -> Result<File, ParseError> {
    File::open(path).map_err(|e| {
        ParseError::whole_file(ParseErrorKind::Io(e.to_string()))
            .in_file(path.display().to_string())
    })
}

fn find_skeleton(amc: &Path) -> Option<PathBuf> {
    let dir = amc.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let stem = amc.file_stem()?.to_str()?;
    let subject = stem.split('_').next()?;
    let sibling = dir.join(format!("{subject}.asf"));
    if sibling.is_file() {
        return Some(sibling);
    }
    let mut found =
        std::fs::read_dir(dir).ok()?.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| {
            p.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("asf"))
        });
    let first = found.next()?;
    found.next().is_none().then_some(first)
}

/// Rest-pose height in file units.
fn rest_height(motion: &Motion) -> f64 {
    let rest = rest_positions(&motion.skeleton);
    let (lo, hi) = rest
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p.y), hi.max(p.y)));
    if hi >= lo { hi - lo } else { 0.0 }
}

/// Meters per unit that make the rest pose closest to a typical height.
fn infer_unit(motion: &Motion) -> f64 {
    let height = rest_height(motion);
    if height <= 0.0 {
        return 1.0;
    }
    [1.0, 0.01, 0.001, 0.0254]
        .into_iter()
        .min_by(|a, b| {
            let off = |u: f64| (height * u / TYPICAL_HEIGHT_M).ln().abs();
            off(*a).total_cmp(&off(*b))
        })
        .unwrap_or(1.0)
}
