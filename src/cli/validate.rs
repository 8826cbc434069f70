//! `motioncost validate`: cross-validation of a behavior's cost maps
//! against held-out clips, as a table or JSON, with a picture per clip.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Args;

use super::clips::{ClipArg, ReadArgs, load_all};
use super::output::{Output, emit};
use super::validate_report::{Summary, summary_json, table};
use motioncost::Control;
use motioncost::costmap::{Algorithm, ExactParams, GridSpec};
use motioncost::validation::{
    DEFAULT_CELL_M, DEFAULT_SIZE_M, EXACT, Event, ValidationParams, check_params, cross_validate,
    picture, square_grid,
};

#[derive(Debug, Args)]
pub struct ValidateArgs {
    /// Clips: PATH or PATH=LABEL[,LABEL…]; a PATH.labels sidecar adds labels.
    #[arg(required = true, value_name = "CLIP")]
    pub clips: Vec<String>,
    /// The behavior whose maps are validated.
    #[arg(long)]
    pub behavior: String,
    /// ASF skeleton for AMC clips (default: SUBJECT.asf beside each clip).
    #[arg(long)]
    pub skeleton: Option<PathBuf>,
    #[command(flatten)]
    pub read: ReadArgs,
    #[command(flatten)]
    pub validation: ValidationFlags,
    /// Each training clip also enters the graphs reflected left ↔ right
    /// (a held-out clip's mirror is held out with it).
    #[arg(long)]
    pub mirror: bool,
    /// How the graphs' class tires (their maps are a fresh agent's).
    #[command(flatten)]
    pub endurance: super::graph::EnduranceArgs,
    #[arg(long)]
    pub json: bool,
}

/// How a validation runs and what it draws, for `validate` and `client
/// validate` alike.
#[derive(Debug, Clone, Args)]
pub struct ValidationFlags {
    /// Folds, clips dealt round-robin in order (default: one clip per
    /// fold, leave-one-clip-out).
    #[arg(long)]
    pub folds: Option<usize>,
    /// Side of the square map, meters.
    #[arg(long, default_value_t = DEFAULT_SIZE_M, allow_hyphen_values = true)]
    pub size_m: f64,
    /// Side of one cell, meters (the side is rounded to whole cells).
    #[arg(long, default_value_t = DEFAULT_CELL_M, allow_hyphen_values = true)]
    pub cell_m: f64,
    /// Exact search: heading bins per turn.
    #[arg(long, default_value_t = EXACT.heading_bins)]
    pub heading_bins: u32,
    /// Exact search: smallest search lattice cell, meters.
    #[arg(long, default_value_t = EXACT.min_lattice_m)]
    pub lattice_m: f64,
    /// Write one PNG per validated clip here (`STEM.png`).
    #[arg(long)]
    pub png_dir: Option<PathBuf>,
}

impl ValidationFlags {
    /// The square map `--size-m` and `--cell-m` describe.
    pub fn grid(&self) -> anyhow::Result<GridSpec> {
        let (size, cell) = (self.size_m, self.cell_m);
        let Some(grid) = square_grid(size, cell) else {
            bail!(
                "--size-m {size} --cell-m {cell}: the map needs positive sizes, a cell within the map"
            );
        };
        Ok(grid)
    }

    /// The exact search of the map under test.
    #[must_use]
    pub fn exact(&self) -> ExactParams {
        ExactParams { heading_bins: self.heading_bins, min_lattice_m: self.lattice_m, ..EXACT }
    }

    /// Creates `--png-dir`, if given.
    pub fn create_png_dir(&self) -> anyhow::Result<()> {
        let Some(dir) = &self.png_dir else { return Ok(()) };
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))
    }
}

pub fn run(args: &ValidateArgs) -> anyhow::Result<()> {
    let params = params(args)?;
    let reading = args.read.reading()?;
    let clip_args =
        args.clips.iter().map(|c| ClipArg::parse(c)).collect::<anyhow::Result<Vec<_>>>()?;
    // Refused before the clips are parsed, which can take a while.
    check_params(&params, clip_args.len())?;
    let flags = &args.validation;
    if flags.png_dir.is_some() {
        let mut stems = BTreeSet::new();
        if let Some(dup) =
            clip_args.iter().map(|c| stem(&c.path)).find(|s| !stems.insert(s.clone()))
        {
            bail!("two clips are named {dup:?}: their pictures would overwrite each other");
        }
    }
    flags.create_png_dir()?;
    let clips = load_all(&clip_args, args.skeleton.as_deref(), reading)?;
    let mut pictures: Vec<(usize, PathBuf)> = Vec::new();
    let mut failure: Option<anyhow::Error> = None;
    let report = cross_validate(&clips, &params, &Control::new(), |event| match event {
        Event::Fold { fold, folds, held_out } => {
            eprintln!("fold {}/{folds}: {held_out} clip(s) held out", fold + 1);
        }
        Event::Validated(result) => {
            let Some(dir) = &flags.png_dir else { return };
            let path = dir.join(format!("{}.png", stem(&clip_args[result.index].path)));
            let written = std::fs::File::create(&path)
                .with_context(|| format!("creating {}", path.display()))
                .and_then(|file| {
                    let out = std::io::BufWriter::new(file);
                    picture::render(result, &args.behavior, "exact", out)
                        .with_context(|| format!("rendering {}", path.display()))
                });
            match written {
                Ok(()) => pictures.push((result.index, path)),
                Err(e) => {
                    failure.get_or_insert(e);
                }
            }
        }
        Event::Skipped(skipped) => eprintln!("skipped {}: {}", skipped.clip, skipped.reason),
    })
    .with_context(|| format!("validating {:?}", args.behavior))?;
    if let Some(e) = failure {
        return Err(e);
    }
    let summary = Summary::of(&args.behavior, &report, &pictures);
    if args.json { Output::Json.print(&summary_json(&summary)) } else { emit(&table(&summary)) }
}

/// The validation these flags describe.
fn params(args: &ValidateArgs) -> anyhow::Result<ValidationParams> {
    let flags = &args.validation;
    let mut params = ValidationParams::new(&args.behavior, flags.grid()?);
    params.folds = flags.folds;
    params.build.class = "validate".into();
    params.build.mirror = args.mirror;
    params.build.endurance = args.endurance.endurance()?;
    params.algorithm = Algorithm::Exact(flags.exact());
    Ok(params)
}

/// A clip's picture's name: its file name without the extension.
pub fn stem(path: &Path) -> String {
    path.file_stem().map_or_else(|| "clip".into(), |s| s.to_string_lossy().into_owned())
}
