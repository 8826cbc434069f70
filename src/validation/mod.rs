//! Validation of cost maps against held-out human motion (DESIGN.md §6,
//! the paper's open problem): does a map built without a clip bound what
//! the clip's performer actually did?
//!
//! Cross-validation over a class's clips, leave-one-clip-out or k-fold
//! (clips dealt round-robin to folds in the order given). For each fold
//! the graph is built from the other folds' clips, and the behavior's map
//! (exact, by default) and its grassfire baseline computed. Each held-out
//! clip's [`Track`] starts at its first frame labelled with the behavior,
//! in that pose's local frame; every cell the root first enters at least
//! [`SETTLE_S`] in is a [`Comparison`] of the human's time `t_h` with the
//! map's `t_m`. Per clip and pooled over all compared cells of all
//! validated clips: **violations**, the share of cells where
//! `t_h < 0.9 t_m` or the map says unreachable, and **tightness**, the
//! median of `t_h / t_m` ([`figures`]). The map under test is searched
//! only as deep as the held-out clips need ([`DEPTH_PER_TRACK`]).
//!
//! A clip that cannot be validated (no frame of the behavior, no cell
//! entered late enough, or a training graph without the behavior) is
//! [`Skipped`] with its reason and left out of the pooled figures; it is
//! not an error of the run.

pub mod figures;
pub mod picture;
pub mod track;

pub use figures::{Comparison, Figures, Tally, VIOLATION_SHARE, compare};
pub use track::{SETTLE_S, Track};

use crate::control::{Control, Interrupted};
use crate::costmap::unroll::validate_grid;
use crate::costmap::{
    Algorithm, CostMap, CostMapError, ExactParams, GridSpec, MapLimits, MapRequest, UnrollParams,
    compute_map,
};
use crate::graph::MotionGraph;
use crate::graph::build::{
    BuildError, BuildParams, GraphClip, ValidBuildParams, build, prepare, source_clip,
};
use crate::mocap::Clip;
use crate::mocap::labels::is_label;

/// The map's side a validation uses unless told: about the ground a clip
/// of the CMU database covers, with room on every side.
pub const DEFAULT_SIZE_M: f64 = 20.0;
/// The cell side a validation uses unless told: a stride.
pub const DEFAULT_CELL_M: f64 = 0.5;

/// The exact search a validation runs unless told: 16 headings on a
/// lattice as fine as the map. The map commands' default (32 headings) on
/// the 40 × 40 grid of a validation takes 2.5 times as long (30 s against
/// 12 s for a map of eight CMU walks). A lattice coarser than the map's
/// cells is no good here: on 0.5 m cells a 1 m lattice left the map of two
/// CMU walks at 2 cells around the start, where a 0.5 m one reached 30.
pub const EXACT: ExactParams = ExactParams { heading_bins: 16, subdivision: 1, min_lattice_m: 0.0 };

/// Each fold's map under test is searched this many times as deep as its
/// longest held-out track lasts. With `α = 0` a cost is its frames, so a
/// best-first search to a depth finds every cell within it at its exact
/// cost; a cell it leaves out has `t_m` over twice any `t_h`, a violation
/// either way. Only tightness loses those cells' ratios (each under 0.5).
pub const DEPTH_PER_TRACK: f64 = 2.0;

/// The square grid `size_m` across in cells of about `cell_m` (the side
/// rounded to whole cells), agent at the centre; `None` unless both are
/// positive and a cell fits. Counts past any limit are capped at a value
/// the map limits still refuse by name.
#[must_use]
pub fn square_grid(size_m: f64, cell_m: f64) -> Option<GridSpec> {
    let fits = size_m.is_finite() && cell_m.is_finite() && cell_m > 0.0 && cell_m <= size_m;
    fits.then(|| GridSpec::square(size_m, (size_m / cell_m).round().min(1e7) as usize))
}

/// What to validate and how.
#[derive(Debug, Clone)]
pub struct ValidationParams {
    pub behavior: String,
    /// Folds, in `2..=clips`; `None` holds out one clip at a time.
    pub folds: Option<usize>,
    /// The map's grid, agent at its origin cell.
    pub grid: GridSpec,
    /// How each fold's graph is built (the class's settings).
    pub build: BuildParams,
    /// The algorithm of the map under test; grassfire is computed beside
    /// it whatever this is.
    pub algorithm: Algorithm,
    pub limits: MapLimits,
}

impl ValidationParams {
    /// Leave-one-clip-out of `behavior` on `grid` with the default build,
    /// the exact map ([`EXACT`]) and the default limits.
    #[must_use]
    pub fn new(behavior: impl Into<String>, grid: GridSpec) -> Self {
        Self {
            behavior: behavior.into(),
            folds: None,
            grid,
            build: BuildParams::default(),
            algorithm: Algorithm::Exact(EXACT),
            limits: MapLimits::default(),
        }
    }
}

/// Why a validation could not run at all.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ValidationError {
    #[error("invalid parameter {field}: {reason}")]
    InvalidParameter { field: &'static str, reason: String },
    #[error(transparent)]
    Build(BuildError),
    #[error(transparent)]
    CostMap(CostMapError),
    #[error("validation {0}")]
    Interrupted(#[from] Interrupted),
}

impl From<BuildError> for ValidationError {
    fn from(e: BuildError) -> Self {
        match e {
            BuildError::Interrupted(i) => Self::Interrupted(i),
            e => Self::Build(e),
        }
    }
}

impl From<CostMapError> for ValidationError {
    fn from(e: CostMapError) -> Self {
        match e {
            CostMapError::Interrupted(i) => Self::Interrupted(i),
            e => Self::CostMap(e),
        }
    }
}

/// One held-out clip, validated: its track, both maps and every cell's
/// comparison, for figures and pictures.
#[derive(Debug, Clone)]
pub struct ClipResult {
    pub clip: String,
    /// Its place in the clips given.
    pub index: usize,
    pub fold: usize,
    pub track: Track,
    /// The map under test and the grassfire map, from the fold's graph.
    pub map: CostMap,
    pub grassfire: CostMap,
    pub comparisons: Vec<Comparison>,
    pub grassfire_comparisons: Vec<Comparison>,
}

impl ClipResult {
    /// Cells compared.
    #[must_use]
    pub fn cells(&self) -> usize {
        self.comparisons.len()
    }

    #[must_use]
    pub fn summary(&self) -> ClipSummary {
        ClipSummary {
            clip: self.clip.clone(),
            index: self.index,
            fold: self.fold,
            cells: self.cells(),
            map: Tally::of(&self.comparisons),
            grassfire: Tally::of(&self.grassfire_comparisons),
        }
    }
}

/// A clip left out of the figures, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Skipped {
    pub clip: String,
    pub index: usize,
    pub reason: String,
}

/// The figures of one validated clip.
#[derive(Debug, Clone, PartialEq)]
pub struct ClipSummary {
    pub clip: String,
    pub index: usize,
    pub fold: usize,
    pub cells: usize,
    pub map: Tally,
    pub grassfire: Tally,
}

/// What a run heard as it went, in order: each fold as it starts, then
/// each of its held-out clips as validated or skipped.
#[derive(Debug, Clone, Copy)]
pub enum Event<'a> {
    Fold { fold: usize, folds: usize, held_out: usize },
    Validated(&'a ClipResult),
    Skipped(&'a Skipped),
}

/// A whole run: per clip (in the order given), skipped clips, and the
/// figures pooled over every compared cell of every validated clip.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    pub folds: usize,
    pub clips: Vec<ClipSummary>,
    pub skipped: Vec<Skipped>,
    pub map: Tally,
    pub grassfire: Tally,
}

/// Cross-validates `params.behavior`'s maps over `clips` (each with labels
/// for the whole clip beside its own), calling `on_event` as folds start
/// and clips finish. `control` is checked between and inside the builds
/// and maps, and hears their progress.
///
/// # Errors
/// A parameter at fault (fewer than two clips, folds out of range, a grid
/// past the limits, a behavior no clip has), a build or map error that is
/// not about the held-out fold (limits, invalid parameters), or
/// [`ValidationError::Interrupted`].
pub fn cross_validate(
    clips: &[(Clip, Vec<String>)],
    params: &ValidationParams,
    control: &Control,
    mut on_event: impl FnMut(Event<'_>),
) -> Result<Report, ValidationError> {
    let folds = check(clips, params)?;
    let build_params = params.build.validate()?;
    let tracks: Vec<Option<Track>> =
        clips.iter().map(|(clip, extra)| Track::of(clip, extra, &params.behavior)).collect();
    let (prepared, behaviors) = prepare(clips, &build_params)?;
    let mut report = Report {
        folds,
        clips: Vec::new(),
        skipped: Vec::new(),
        map: Tally::default(),
        grassfire: Tally::default(),
    };
    for fold in 0..folds {
        control.check()?;
        let held: Vec<usize> = (fold..clips.len()).step_by(folds).collect();
        on_event(Event::Fold { fold, folds, held_out: held.len() });
        let mut skip = |report: &mut Report, index: usize, reason: String| {
            let skipped = Skipped { clip: clips[index].0.name.clone(), index, reason };
            on_event(Event::Skipped(&skipped));
            report.skipped.push(skipped);
        };
        let mut testable = Vec::new();
        for &index in &held {
            let Some(track) = &tracks[index] else {
                let reason = format!("no frame is labelled {:?}", params.behavior);
                skip(&mut report, index, reason);
                continue;
            };
            let arrivals = track.first_arrivals(&params.grid);
            if arrivals.is_empty() {
                let reason = format!(
                    "its {} enters no cell of the grid {SETTLE_S} s or more in ({:.1} s long)",
                    params.behavior,
                    track.duration_s()
                );
                skip(&mut report, index, reason);
                continue;
            }
            testable.push((index, arrivals));
        }
        if testable.is_empty() {
            continue;
        }
        let longest_s = testable
            .iter()
            .filter_map(|(index, _)| tracks[*index].as_ref().map(Track::duration_s))
            .fold(0.0, f64::max);
        let depth = (DEPTH_PER_TRACK * longest_s * params.build.fps).ceil().max(1.0);
        let depth = depth.min(f64::from(params.limits.max_depth_frames)) as u32;
        let fold_of = Fold { index: fold, folds, depth, inputs: clips.len() };
        let maps = match fold_maps(&prepared, &behaviors, fold_of, &build_params, params, control)?
        {
            Ok(maps) => maps,
            Err(reason) => {
                for (index, _) in testable {
                    skip(&mut report, index, reason.clone());
                }
                continue;
            }
        };
        for (index, arrivals) in testable {
            let Some(track) = tracks[index].clone() else { continue };
            let result = ClipResult {
                clip: clips[index].0.name.clone(),
                index,
                fold,
                track,
                comparisons: compare(&arrivals, &maps.0),
                grassfire_comparisons: compare(&arrivals, &maps.1),
                map: maps.0.clone(),
                grassfire: maps.1.clone(),
            };
            on_event(Event::Validated(&result));
            let summary = result.summary();
            report.map.merge(&summary.map);
            report.grassfire.merge(&summary.grassfire);
            report.clips.push(summary);
        }
    }
    report.clips.sort_by_key(|c| c.index);
    report.skipped.sort_by_key(|s| s.index);
    Ok(report)
}

/// One fold of a validation: which, of how many, how deep its maps
/// search, and how many clips were given (a mirror is held out with the
/// clip it mirrors: see [`source_clip`]).
#[derive(Clone, Copy)]
struct Fold {
    index: usize,
    folds: usize,
    depth: u32,
    inputs: usize,
}

/// The number of folds, after checking every parameter before any work.
fn check(
    clips: &[(Clip, Vec<String>)],
    params: &ValidationParams,
) -> Result<usize, ValidationError> {
    let folds = check_params(params, clips.len())?;
    let has = |(clip, extra): &(Clip, Vec<String>)| {
        extra.contains(&params.behavior) || clip.labels.names().contains(&params.behavior.as_str())
    };
    if !clips.iter().any(has) {
        let reason = format!("no clip is labelled {:?}", params.behavior);
        return Err(ValidationError::InvalidParameter { field: "behavior", reason });
    }
    Ok(folds)
}

/// Checks `params` for a validation over `n` clips before any clip is
/// read: the behavior's name, the folds, the grid within its limits, the
/// build and search settings. Returns the number of folds.
///
/// # Errors
/// [`ValidationError::InvalidParameter`] naming the field, or the build's
/// or the map's own parameter error.
pub fn check_params(params: &ValidationParams, n: usize) -> Result<usize, ValidationError> {
    let invalid = |field, reason: String| Err(ValidationError::InvalidParameter { field, reason });
    if !is_label(&params.behavior) {
        return invalid("behavior", format!("{:?} is not a label name", params.behavior));
    }
    if n < 2 {
        return invalid("clips", format!("{n} given; one to hold out and one to build from"));
    }
    let folds = params.folds.unwrap_or(n);
    if !(2..=n).contains(&folds) {
        return invalid("folds", format!("{folds} is not in 2..={n} (the number of clips)"));
    }
    validate_grid(&params.grid, &params.limits)?;
    params.build.validate()?;
    match &params.algorithm {
        Algorithm::Exact(exact) => exact.validate()?,
        Algorithm::MonteCarlo(walks) => walks.validate()?,
        Algorithm::Grassfire => {}
    }
    Ok(folds)
}

/// The map under test (searched `depth` frames deep) and the grassfire map
/// of the graph built without fold `fold`; `Ok(Err(reason))` when that
/// graph cannot give them for reasons of the data (no transitions, the
/// behavior left in no other fold).
fn fold_maps(
    prepared: &[GraphClip],
    behaviors: &[String],
    Fold { index: fold, folds, depth, inputs }: Fold,
    build_params: &ValidBuildParams,
    params: &ValidationParams,
    control: &Control,
) -> Result<Result<(CostMap, CostMap), String>, ValidationError> {
    let training: Vec<GraphClip> = prepared
        .iter()
        .enumerate()
        .filter(|(i, _)| source_clip(*i, inputs) % folds != fold)
        .map(|(_, c)| c.clone())
        .collect();
    let graph = match build(&training, behaviors.to_vec(), build_params, control) {
        Ok((graph, _)) => graph,
        Err(
            e @ (BuildError::Interrupted(_)
            | BuildError::Limit(_)
            | BuildError::InvalidParameter { .. }),
        ) => return Err(e.into()),
        Err(e) => return Ok(Err(format!("no graph of the other clips: {e}"))),
    };
    drop(training);
    let map = match map_of(&graph, params, params.algorithm, Some(depth), control) {
        Ok(map) => map,
        Err(ValidationError::CostMap(
            CostMapError::UnknownBehavior { .. } | CostMapError::EmptyBehavior(_),
        )) => {
            let reason = format!("the other clips' graph keeps no {:?} to unroll", params.behavior);
            return Ok(Err(reason));
        }
        Err(e) => return Err(e),
    };
    let grassfire = map_of(&graph, params, Algorithm::Grassfire, None, control)?;
    Ok(Ok((map, grassfire)))
}

fn map_of(
    graph: &MotionGraph,
    params: &ValidationParams,
    algorithm: Algorithm,
    max_depth_frames: Option<u32>,
    control: &Control,
) -> Result<CostMap, ValidationError> {
    let request = MapRequest {
        behavior: params.behavior.clone(),
        grid: params.grid,
        params: UnrollParams { max_depth_frames, ..UnrollParams::default() },
        algorithm,
        environment: None,
        motion: None,
    };
    let valid = request.validate(graph, graph.digest(), &params.limits)?;
    Ok(compute_map(graph, &valid, control)?.map)
}
