//! `ValidateClass`'s request turned into the library's validation
//! parameters for a class; the engine reads the class's clips and
//! cross-validates them on the work pool.

use super::classes::params as build_params;
use super::error::{ServiceError, ServiceResult};
use super::pb;
use crate::costmap::{Algorithm, ExactParams, GridSpec, MapLimits};
use crate::store::ClassRecord;
use crate::validation::{DEFAULT_CELL_M, DEFAULT_SIZE_M, EXACT, ValidationParams, square_grid};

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
