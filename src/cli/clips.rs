//! Loading the clips a command line names: `PATH` or
//! `PATH=LABEL[,LABEL…]`. This is the only place that knows clips live in
//! files: it picks the format by extension, finds the ASF beside an AMC,
//! reads the `PATH.labels` sidecar, and hands bytes to the library.

use std::fs::File;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Args;

use motioncost::mocap::files::{find_skeleton, sidecar_path};
use motioncost::mocap::labels::{self, is_label};
use motioncost::mocap::{
    Clip, ClipFormat, ClipHeader, LengthUnit, Limits, ParseError, ParseErrorKind, asf, read_clip,
};

/// A clip argument: a path and the labels given for the whole clip.
#[derive(Debug, Clone)]
pub struct ClipArg {
    pub path: PathBuf,
    pub labels: Vec<String>,
}

impl ClipArg {
    /// Parses `PATH` or `PATH=LABEL[,LABEL…]`.
    pub fn parse(text: &str) -> anyhow::Result<Self> {
        let (path, labels) = split_labelled(text)?;
        Ok(Self { path: PathBuf::from(path), labels })
    }
}

/// Splits `CLIP` or `CLIP=LABEL[,LABEL…]` (a path here, a clip id for the
/// client) and checks the labels.
pub fn split_labelled(text: &str) -> anyhow::Result<(&str, Vec<String>)> {
    let (clip, labels) = match text.rsplit_once('=') {
        Some((clip, labels)) => (clip, labels.split(',').map(str::to_string).collect::<Vec<_>>()),
        None => (text, Vec::new()),
    };
    if let Some(bad) = labels.iter().find(|l| !is_label(l)) {
        bail!("clip argument {text:?}: {bad:?} is not a label (letters, digits, _ - /)");
    }
    Ok((clip, labels))
}

/// How clips are read: the flags of every command that reads capture.
#[derive(Debug, Clone, Args)]
pub struct ReadArgs {
    /// Length unit: meters, centimeters, millimeters, inches, cmu (1/0.45
    /// inch, the public CMU BVH conversions), a number of meters per unit,
    /// or auto (an ASF's own; for BVH, from the standing height).
    #[arg(long, default_value = "auto")]
    pub unit: String,
    /// Keep a clip no person could have made (standing height outside
    /// 1.2–2.2 m, a root faster than 11 m/s) instead of refusing it; it
    /// keeps a warning that says so.
    #[arg(long)]
    pub accept_implausible: bool,
}

/// [`ReadArgs`] checked.
#[derive(Debug, Clone, Copy, Default)]
pub struct Reading {
    pub unit: LengthUnit,
    pub accept_implausible: bool,
}

impl ReadArgs {
    pub fn reading(&self) -> anyhow::Result<Reading> {
        Ok(Reading { unit: parse_unit(&self.unit)?, accept_implausible: self.accept_implausible })
    }
}

/// Parses a `--unit` value.
pub fn parse_unit(text: &str) -> anyhow::Result<LengthUnit> {
    LengthUnit::parse(text).with_context(|| {
        format!(
            "--unit {text:?}: expected meters, centimeters, millimeters, inches, cmu, auto \
             or a number of meters per unit"
        )
    })
}

/// Loads a `.bvh` or `.amc` clip; an AMC needs its ASF: `skeleton`, or the
/// CMU sibling `SUBJECT.asf` (`16_35.amc` → `16.asf`), or the only `.asf`
/// in the folder. A `PATH.labels` sidecar, if present, adds labels.
pub fn load_clip(
    path: &Path,
    skeleton: Option<&Path>,
    reading: Reading,
    limits: &Limits,
) -> Result<Clip, ParseError> {
    let at = |e: ParseError| e.in_file(path.display().to_string());
    let format = path.extension().and_then(|e| e.to_str()).and_then(ClipFormat::from_extension);
    let Some(format) = format else {
        let why = "unknown clip format: expected a .bvh or .amc file".to_string();
        return Err(at(ParseError::whole_file(ParseErrorKind::Invalid(why))));
    };
    let asf_skeleton = match format {
        ClipFormat::Bvh | ClipFormat::Asf => None,
        ClipFormat::Amc => {
            let asf_path = match skeleton {
                Some(p) => p.to_path_buf(),
                None => find_skeleton(path).ok_or_else(|| {
                    at(ParseError::whole_file(ParseErrorKind::MissingSkeleton(
                        "no --skeleton given and no matching .asf beside the clip".into(),
                    )))
                })?,
            };
            let parsed = asf::parse(open(&asf_path)?, limits)
                .map_err(|e| e.in_file(asf_path.display().to_string()))?;
            Some(parsed)
        }
    };
    let name = path
        .file_name()
        .map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned());
    let header = ClipHeader {
        name,
        unit: reading.unit,
        skeleton: asf_skeleton.as_ref(),
        accept_implausible: reading.accept_implausible,
        ..ClipHeader::default()
    };
    let mut clip = read_clip(open(path)?, format, header, limits).map_err(at)?;
    let sidecar = sidecar_path(path);
    if sidecar.exists() {
        let in_sidecar = |e: ParseError| e.in_file(sidecar.display().to_string());
        let found = labels::parse(open(&sidecar)?, clip.motion.frame_count(), limits)
            .map_err(in_sidecar)?;
        clip.add_labels(found, limits).map_err(in_sidecar)?;
    }
    Ok(clip)
}

/// Loads every clip, in order, with its command-line labels.
pub fn load_all(
    args: &[ClipArg],
    skeleton: Option<&Path>,
    reading: Reading,
) -> anyhow::Result<Vec<(Clip, Vec<String>)>> {
    let limits = Limits::default();
    args.iter()
        .map(|arg| {
            let clip = load_clip(&arg.path, skeleton, reading, &limits)?;
            Ok((clip, arg.labels.clone()))
        })
        .collect()
}

fn open(path: &Path) -> Result<File, ParseError> {
    File::open(path).map_err(|e| {
        ParseError::whole_file(ParseErrorKind::Io(e.to_string()))
            .in_file(path.display().to_string())
    })
}
