//! `ValidateClass` off the runtime: a request turned into the library's
//! validation parameters for a class, and the class's clips read back
//! from the store and cross-validated on the work pool. The graphs built
//! for it are throwaway: nothing here writes the store.

use super::classes::{params as build_params, read_clip};
use super::error::{ServiceError, ServiceResult};
use super::pb;
use crate::control::Control;
use crate::costmap::{Algorithm, ExactParams, GridSpec, MapLimits};
use crate::mocap::{Clip, Limits};
use crate::store::{ClassRecord, Store};
use crate::validation::{
    DEFAULT_CELL_M, DEFAULT_SIZE_M, EXACT, Event, Report, ValidationParams, cross_validate,
    square_grid,
};

/// The validation `request` asks of `record` (its base graph's clips and
/// build settings), within `limits`.
///
/// # Errors
/// INVALID_ARGUMENT naming the field: a behavior that is no label, a grid
/// size that is not a positive number of meters, folds not in 2..=clips;
/// a grid over the map limits.
pub fn params(
    record: &ClassRecord,
    request: &pb::ValidateClassRequest,
    limits: &MapLimits,
) -> ServiceResult<ValidationParams> {
    super::convert::labels(std::slice::from_ref(&request.behavior), "behavior")?;
    let grid = request.grid.unwrap_or_default();
    let size_m = if grid.size_m == 0.0 { DEFAULT_SIZE_M } else { grid.size_m };
    let grid = match grid.cells {
        0 => square_grid(size_m, DEFAULT_CELL_M.min(size_m)),
        cells => {
            (size_m.is_finite() && size_m > 0.0).then(|| GridSpec::square(size_m, cells as usize))
        }
    };
    let Some(grid) = grid else {
        let reason = format!("{size_m} is not a positive size in meters");
        return Err(ServiceError::invalid("grid.size_m", reason));
    };
    let exact = request.exact.unwrap_or_default();
    let mut params = ValidationParams::new(&request.behavior, grid);
    params.folds = (request.folds != 0).then_some(request.folds as usize);
    params.build = build_params(record);
    params.algorithm = Algorithm::Exact(ExactParams {
        heading_bins: exact.heading_bins.unwrap_or(EXACT.heading_bins),
        subdivision: exact.subdivision.unwrap_or(EXACT.subdivision),
        min_lattice_m: exact.min_lattice_m.unwrap_or(EXACT.min_lattice_m),
    });
    params.limits = *limits;
    // Refused before the class's clips are read from the store.
    crate::validation::check_params(&params, record.definition.clips.len())
        .map_err(crate::Error::from)?;
    Ok(params)
}

/// Reads `record`'s clips from `store` and cross-validates them, checking
/// `control` between clips and throughout the builds and maps. Runs on the
/// work pool's thread: `on_event` is called there.
///
/// # Errors
/// A clip missing from the store or no longer parsing, or the
/// validation's own error (parameters, limits, interruption).
pub fn validate_class(
    store: &dyn Store,
    record: &ClassRecord,
    params: &ValidationParams,
    limits: &Limits,
    control: &Control,
    on_event: impl FnMut(Event<'_>),
) -> ServiceResult<Report> {
    let mut clips: Vec<(Clip, Vec<String>)> = Vec::with_capacity(record.definition.clips.len());
    for class_clip in &record.definition.clips {
        control.check().map_err(crate::Error::from)?;
        clips.push((read_clip(store, &class_clip.clip_id, limits)?, class_clip.labels.clone()));
    }
    Ok(cross_validate(&clips, params, control, on_event).map_err(crate::Error::from)?)
}
