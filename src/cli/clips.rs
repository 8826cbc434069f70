//! Loading the clips a command line names: `PATH` or `PATH=LABEL[,LABEL…]`.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};

use motioncost::mocap::Limits;
use motioncost::mocap::labels::is_label;
use motioncost::mocap::load::{Clip, LengthUnit, load_clip};

/// A clip argument: a path and the labels given for the whole clip.
#[derive(Debug, Clone)]
pub struct ClipArg {
    pub path: PathBuf,
    pub labels: Vec<String>,
}

impl ClipArg {
    /// Parses `PATH` or `PATH=LABEL[,LABEL…]`.
    pub fn parse(text: &str) -> anyhow::Result<Self> {
        let (path, labels) = match text.rsplit_once('=') {
            Some((path, labels)) => {
                (path, labels.split(',').map(str::to_string).collect::<Vec<_>>())
            }
            None => (text, Vec::new()),
        };
        if let Some(bad) = labels.iter().find(|l| !is_label(l)) {
            bail!("clip argument {text:?}: {bad:?} is not a label (letters, digits, _ - /)");
        }
        Ok(Self { path: PathBuf::from(path), labels })
    }
}

/// Parses a `--unit` value.
pub fn parse_unit(text: &str) -> anyhow::Result<LengthUnit> {
    LengthUnit::parse(text).with_context(|| {
        format!("--unit {text:?}: expected meters, centimeters, millimeters, inches or auto")
    })
}

/// Loads every clip, in order.
pub fn load_all(
    args: &[ClipArg],
    skeleton: Option<&Path>,
    unit: LengthUnit,
) -> anyhow::Result<Vec<(Clip, Vec<String>)>> {
    let limits = Limits::default();
    args.iter()
        .map(|arg| {
            let clip = load_clip(&arg.path, skeleton, unit, &limits)?;
            Ok((clip, arg.labels.clone()))
        })
        .collect()
}
