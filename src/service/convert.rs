//! Requests in: protobuf messages into the library's types, checking what
//! the library cannot (a missing message, a zero that means "default").
//! Every error names the request field, as the client spelled it; field
//! names are `Display` values formatted only on error, since path-cost
//! queries pass through here millions of times a second.

use std::fmt::Display;

use super::engine::{ModelRef, Upload};
use super::error::{ServiceError, ServiceResult};
use super::pb;
use crate::costmap::motion::{DEFAULT_SPEED_TOLERANCE_MPS, DEFAULT_TURN_TOLERANCE_RAD_S};
use crate::costmap::reach::{DEFAULT_SPREAD_S, check_spread};
use crate::costmap::unroll::check_reserve;
use crate::costmap::{
    AlgorithmSpec, CostMapError, Environment, ExactParams, MapRequest, MapSpec, MotionState,
    Obstacle, Occupancy, Polygon, TerrainZone,
};
use crate::graph::{Endurance, GroundPose};
use crate::mocap::{ClipFormat, LengthUnit, Limits};
use crate::store::{
    BuildSettings, ClassClip, ClassDefinition, EditRecord, ThresholdSetting, VariantRecord,
};
use crate::world::{World, WorldError, WorldLimits};

/// The model a request names, checked: `field` is the message holding it
/// (`model`, `queries[3].model`), which errors name.
pub fn model(model: &pb::ModelRef, field: impl Display) -> ServiceResult<ModelRef> {
    named(&model.class_name, format_args!("{field}.class_name"))?;
    named(&model.behavior, format_args!("{field}.behavior"))?;
    Ok(ModelRef {
        class: model.class_name.clone(),
        variant: model.variant.clone(),
        behavior: model.behavior.clone(),
    })
}

/// An upload's header, checked: format, unit, labels, frame rate.
pub fn upload(header: &pb::UploadHeader, limits: &Limits) -> ServiceResult<Upload> {
    use pb::ClipFormat as Wire;
    let format = match Wire::try_from(header.format).unwrap_or(Wire::Unspecified) {
        Wire::Bvh => ClipFormat::Bvh,
        Wire::Asf => ClipFormat::Asf,
        Wire::Amc => ClipFormat::Amc,
        Wire::Unspecified => {
            return Err(ServiceError::invalid("header.format", "name the format: BVH, ASF or AMC"));
        }
    };
    labels(&header.labels, "header.labels")?;
    let unit_text = if header.unit.is_empty() { "auto" } else { header.unit.as_str() };
    let unit = LengthUnit::parse(unit_text).ok_or_else(|| {
        ServiceError::invalid("header.unit", format!("{unit_text:?} is not a length unit"))
    })?;
    if let Some(fps) = header.amc_fps
        && !(limits.min_fps..=limits.max_fps).contains(&fps)
    {
        return Err(ServiceError::invalid("header.amc_fps", format!("{fps} Hz is out of range")));
    }
    Ok(Upload {
        name: header.name.clone(),
        format,
        unit,
        unit_text: header.unit.clone(),
        skeleton_id: (!header.skeleton_id.is_empty()).then(|| header.skeleton_id.clone()),
        labels: header.labels.clone(),
        label_ranges: header.label_ranges.clone(),
        amc_fps: header.amc_fps,
        accept_implausible: header.accept_implausible,
    })
}

/// A required message field.
pub fn required<T>(value: &Option<T>, field: impl Display) -> ServiceResult<&T> {
    value.as_ref().ok_or_else(|| ServiceError::invalid(field.to_string(), "is required"))
}

/// A required non-empty string.
pub fn named(value: &str, field: impl Display) -> ServiceResult<&str> {
    if value.is_empty() {
        return Err(ServiceError::invalid(field.to_string(), "is required"));
    }
    Ok(value)
}

/// A finite pose; a missing one is the origin facing +x.
pub fn pose(pose: Option<&pb::Pose>, field: impl Display) -> ServiceResult<GroundPose> {
    let p = pose.copied().unwrap_or_default();
    for (name, v) in [("x_m", p.x_m), ("y_m", p.y_m), ("heading_rad", p.heading_rad)] {
        finite(v, || format!("{field}.{name}"))?;
    }
    Ok(GroundPose::new(p.x_m, p.y_m, p.heading_rad))
}

/// A finite point.
pub fn point(point: Option<&pb::Point>, field: impl Display) -> ServiceResult<(f64, f64)> {
    let p = point.ok_or_else(|| ServiceError::invalid(field.to_string(), "is required"))?;
    finite(p.x_m, || format!("{field}.x_m"))?;
    finite(p.y_m, || format!("{field}.y_m"))?;
    Ok((p.x_m, p.y_m))
}

/// `field` of the `index`th element of a repeated field, e.g.
/// `queries[3].start`.
#[derive(Clone, Copy)]
pub struct Element<'a> {
    pub list: &'a str,
    pub index: usize,
    pub field: &'a str,
}

impl Display for Element<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}[{}].{}", self.list, self.index, self.field)
    }
}

fn finite(v: f64, field: impl FnOnce() -> String) -> ServiceResult<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(ServiceError::invalid(field(), format!("{v} is not finite")))
    }
}

/// The map a request describes for `behavior` (see [`map_spec`]).
pub fn map_request(
    behavior: &str,
    options: Option<&pb::MapOptions>,
    field: &str,
) -> ServiceResult<MapRequest> {
    map_spec(options, field)?.request(behavior).map_err(|e| in_message(field, e))
}

/// A request's map options spelled as the library's [`MapSpec`] (absent or
/// zero values are the spec's defaults), not yet checked: the spec checks
/// itself, its errors naming the field within `field` (`options`).
pub fn map_spec(options: Option<&pb::MapOptions>, field: &str) -> ServiceResult<MapSpec> {
    let options = options.cloned().unwrap_or_default();
    let defaults = MapSpec::default();
    let grid = options.grid.unwrap_or_default();
    let algorithm = match options.algorithm {
        None => AlgorithmSpec::default(),
        Some(pb::map_options::Algorithm::Exact(e)) => {
            let default = ExactParams::default();
            AlgorithmSpec::Exact(ExactParams {
                heading_bins: e.heading_bins.unwrap_or(default.heading_bins),
                subdivision: e.subdivision.unwrap_or(default.subdivision),
                min_lattice_m: e.min_lattice_m.unwrap_or(default.min_lattice_m),
            })
        }
        Some(pb::map_options::Algorithm::MonteCarlo(m)) => {
            let AlgorithmSpec::MonteCarlo { patience, max_walks, time_limit_s, .. } =
                AlgorithmSpec::monte_carlo()
            else {
                unreachable!("the Monte Carlo defaults")
            };
            AlgorithmSpec::MonteCarlo {
                seed: m.seed,
                patience: m.patience.unwrap_or(patience),
                max_walks: m.max_walks.unwrap_or(max_walks),
                time_limit_s: m.time_limit_s.unwrap_or(time_limit_s),
            }
        }
        Some(pb::map_options::Algorithm::Grassfire(_)) => AlgorithmSpec::Grassfire,
    };
    let environment =
        options.environment.as_ref().map(|e| environment(e, &format!("{field}.environment")));
    Ok(MapSpec {
        size_m: if grid.size_m == 0.0 { defaults.size_m } else { grid.size_m },
        cells: if grid.cells == 0 { defaults.cells } else { grid.cells as usize },
        algorithm,
        alpha: options.alpha,
        max_depth_frames: options.max_depth_frames,
        clearance_m: options.clearance_m.unwrap_or(defaults.clearance_m),
        environment: environment.transpose()?,
        motion: options.current.as_ref().map(motion_state),
        reserve_fraction: options.current.as_ref().and_then(|m| m.reserve_fraction).unwrap_or(1.0),
    })
}

/// A map-spec error, its field named within the request message `field`.
pub fn in_message(field: &str, e: CostMapError) -> ServiceError {
    match e {
        CostMapError::InvalidParameter { field: inner, reason } => {
            ServiceError::invalid(format!("{field}.{inner}"), reason)
        }
        other => ServiceError::from(crate::Error::from(other)),
    }
}

/// A current motion with its default tolerances.
fn motion_state(m: &pb::MotionState) -> MotionState {
    MotionState {
        speed_mps: m.speed_mps,
        speed_tolerance_mps: m.speed_tolerance_mps.unwrap_or(DEFAULT_SPEED_TOLERANCE_MPS),
        turn_rate_rad_s: m.turn_rate_rad_s,
        turn_tolerance_rad_s: m.turn_tolerance_rad_s.unwrap_or(DEFAULT_TURN_TOLERANCE_RAD_S),
    }
}

/// A current motion, checked; `within` is the message holding it
/// (`agent`, `opponents[2]`), which errors name.
pub fn motion(
    current: Option<&pb::MotionState>,
    within: &str,
) -> ServiceResult<Option<MotionState>> {
    let Some(m) = current else { return Ok(None) };
    let state = motion_state(m);
    state.validate().map_err(|e| in_message(within, e))?;
    Ok(Some(state))
}

/// The reserve a current motion gives, checked; `within` as for
/// [`motion`]. `None` when it gives none.
pub fn reserve(current: Option<&pb::MotionState>, within: &str) -> ServiceResult<Option<f64>> {
    let Some(fraction) = current.and_then(|m| m.reserve_fraction) else { return Ok(None) };
    check_reserve(fraction).map_err(|e| in_message(within, e))?;
    Ok(Some(fraction))
}

fn environment(env: &pb::Environment, field: &str) -> ServiceResult<Environment> {
    let start = pose(env.start.as_ref(), format!("{field}.start"))?;
    let obstacles = env.obstacles.iter().map(|p| Obstacle::Polygon(polygon(p))).collect();
    let zones = env.zones.iter().map(zone).collect();
    Ok(Environment { start, obstacles, zones })
}

fn zone(z: &pb::TerrainZone) -> TerrainZone {
    TerrainZone {
        polygon: z.polygon.as_ref().map(polygon).unwrap_or(Polygon { vertices: Vec::new() }),
        behaviors: z.behaviors.clone(),
    }
}

fn polygon(p: &pb::Polygon) -> Polygon {
    Polygon { vertices: p.vertices.iter().map(|v| [v.x_m, v.y_m]).collect() }
}

/// A class definition as the store keeps it, checked: names, clip ids,
/// finite settings, known edits.
pub fn class_definition(class: &pb::AgentClass) -> ServiceResult<ClassDefinition> {
    let name = stored_name(&class.name, "class.name")?;
    if class.clips.is_empty() {
        return Err(ServiceError::invalid("class.clips", "a class needs at least one clip"));
    }
    let clips = class
        .clips
        .iter()
        .enumerate()
        .map(|(i, c)| {
            named(&c.clip_id, format!("class.clips[{i}].clip_id"))?;
            labels(&c.labels, &format!("class.clips[{i}].labels"))?;
            Ok(ClassClip { clip_id: c.clip_id.clone(), labels: c.labels.clone() })
        })
        .collect::<ServiceResult<_>>()?;
    let build = class.build.unwrap_or_default();
    let threshold = match build.threshold {
        None => ThresholdSetting::Percentile(crate::graph::build::DEFAULT_PERCENTILE),
        Some(pb::build_settings::Threshold::ThresholdPercentile(p)) => {
            ThresholdSetting::Percentile(finite(p, || "class.build.threshold_percentile".into())?)
        }
        Some(pb::build_settings::Threshold::ThresholdM2(d)) => {
            ThresholdSetting::Absolute(finite(d, || "class.build.threshold_m2".into())?)
        }
    };
    let fps = finite(build.fps.unwrap_or(crate::mocap::resample::GRAPH_FPS), || {
        "class.build.fps".into()
    })?;
    let (window, mirror) = (build.window.unwrap_or(10), build.mirror.unwrap_or(false));
    let endurance = build.endurance.as_ref().map(endurance).transpose()?;
    let build = BuildSettings { fps, window, threshold, mirror, endurance };
    let mut variants: Vec<VariantRecord> = Vec::with_capacity(class.variants.len());
    for (i, v) in class.variants.iter().enumerate() {
        let field = format!("class.variants[{i}]");
        let vname = named(&v.name, format!("{field}.name"))?;
        if variants.iter().any(|other| other.name == vname) {
            return Err(ServiceError::invalid(
                format!("{field}.name"),
                format!("variant {vname:?} is defined twice"),
            ));
        }
        let edits = v
            .edits
            .iter()
            .enumerate()
            .map(|(j, e)| edit(e, &format!("{field}.edits[{j}]")))
            .collect::<ServiceResult<_>>()?;
        variants.push(VariantRecord { name: vname.to_string(), edits });
    }
    let spread = class.arrival_spread_s.unwrap_or(DEFAULT_SPREAD_S);
    let arrival_spread_s = arrival_spread(spread, "class.arrival_spread_s")?;
    Ok(ClassDefinition { name: name.to_string(), clips, build, variants, arrival_spread_s })
}

/// A class's endurance, checked as the build will check it (so a class
/// that could never build is not stored): each setting finite and
/// positive.
fn endurance(e: &pb::Endurance) -> ServiceResult<Endurance> {
    let endurance = Endurance {
        critical_speed_mps: e.critical_speed_mps,
        reserve_m: e.reserve_m,
        recovery_tau_s: e.recovery_tau_s,
    };
    endurance.validate().map_err(|bad| {
        ServiceError::invalid(format!("class.build.{}", bad.field), "must be finite and positive")
    })?;
    Ok(endurance)
}

/// A name things are stored under: 1–128 letters, digits, `_`, `-`, `.`.
pub fn stored_name<'a>(name: &'a str, field: &str) -> ServiceResult<&'a str> {
    let name = named(name, field)?;
    if name.len() > 128 || !name.chars().all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c)) {
        return Err(ServiceError::invalid(
            field,
            format!("{name:?} is not 1–128 letters, digits, '_', '-' or '.'"),
        ));
    }
    Ok(name)
}

/// The world a PutWorld sends, checked against `limits`: its polygons and
/// zones, and its raster decoded (a ROS map's YAML and image, or the bits
/// as sent). Sizes are checked from counts and headers before anything is
/// allocated for them. CPU work for a large raster: call it on the pool.
pub fn world(request: &pb::PutWorldRequest, limits: &WorldLimits) -> ServiceResult<World> {
    let in_content = |e: WorldError| match e {
        WorldError::Invalid { field, reason } => {
            ServiceError::invalid(format!("content.{field}"), reason)
        }
        WorldError::Limit { field, source } => {
            ServiceError::from(crate::Error::from(WorldError::Limit {
                field: format!("content.{field}"),
                source,
            }))
        }
        other => ServiceError::from(crate::Error::from(other)),
    };
    let content = request.content.clone().unwrap_or_default();
    let raster = match (&content.raster, &request.ros_map) {
        (Some(_), Some(_)) => {
            let reason = "send the raster as content.raster or as ros_map, not both";
            return Err(ServiceError::invalid("ros_map", reason));
        }
        (Some(o), None) => Some(occupancy(o, limits).map_err(in_content)?),
        (None, Some(ros)) => Some(
            crate::world::ros::ros_map(&ros.yaml, &ros.image, limits)
                .map_err(|e| in_message_world("ros_map", e))?,
        ),
        (None, None) => None,
    };
    let world = World {
        obstacles: content.obstacles.iter().map(polygon).collect(),
        zones: content.zones.iter().map(zone).collect(),
        raster,
    };
    world.check(limits).map_err(in_content)?;
    Ok(world)
}

/// A world error, its field named within the request message `field`.
fn in_message_world(field: &str, e: WorldError) -> ServiceError {
    let e = match e {
        WorldError::Invalid { field: inner, reason } => {
            WorldError::Invalid { field: format!("{field}.{inner}"), reason }
        }
        WorldError::Limit { field: inner, source } => {
            WorldError::Limit { field: format!("{field}.{inner}"), source }
        }
        other => other,
    };
    ServiceError::from(crate::Error::from(e))
}

/// A decoded raster as sent, its size checked before its bits are read.
fn occupancy(o: &pb::Occupancy, limits: &WorldLimits) -> Result<Occupancy, WorldError> {
    let cells = u64::from(o.cols) * u64::from(o.rows);
    let what = format!("raster cells ({} × {})", o.cols, o.rows);
    WorldError::check("max_raster_cells", "raster", &what, cells, limits.max_raster_cells)?;
    let origin = o.origin.unwrap_or_default();
    Occupancy::new(
        o.cols,
        o.rows,
        o.resolution_m,
        [origin.x_m, origin.y_m],
        origin.heading_rad,
        o.occupied.clone(),
    )
    .map_err(|e| WorldError::invalid("raster", e.to_string()))
}

/// A world reference: its name and, if given, its version.
pub fn world_ref(r: &pb::WorldRef, field: &str) -> ServiceResult<(String, Option<u64>)> {
    let name = named(&r.name, format_args!("{field}.name"))?;
    if r.version == Some(0) {
        return Err(ServiceError::invalid(format!("{field}.version"), "versions start at 1"));
    }
    Ok((name.to_string(), r.version))
}

/// A spread of arrival times, seconds, in `[0, MAX_SPREAD_S]`.
pub fn arrival_spread(spread_s: f64, field: &str) -> ServiceResult<f64> {
    check_spread("the arrival spread", spread_s)
        .map_err(|e| ServiceError::invalid(field, e.to_string()))
}

fn edit(edit: &pb::GraphEdit, field: &str) -> ServiceResult<EditRecord> {
    use pb::graph_edit::Edit;
    let positive = |v: f64, name: &str| {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(ServiceError::invalid(format!("{field}.{name}"), format!("{v} is not positive")))
        }
    };
    match &edit.edit {
        None => Err(ServiceError::invalid(field, "names no edit")),
        Some(Edit::DisableBehavior(b)) => {
            Ok(EditRecord::DisableBehavior(named(b, format!("{field}.disable_behavior"))?.into()))
        }
        Some(Edit::MaxSpeedMps(v)) => Ok(EditRecord::MaxSpeed(positive(*v, "max_speed_mps")?)),
        Some(Edit::MaxTurnRateRadPerS(v)) => {
            Ok(EditRecord::MaxTurnRate(positive(*v, "max_turn_rate_rad_per_s")?))
        }
    }
}

/// Labels must be names the label files accept.
pub fn labels(labels: &[String], field: &str) -> ServiceResult<()> {
    match labels.iter().find(|l| !crate::mocap::labels::is_label(l)) {
        Some(bad) => Err(ServiceError::invalid(field, format!("{bad:?} is not a label name"))),
        None => Ok(()),
    }
}
