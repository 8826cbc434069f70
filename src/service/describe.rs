//! Responses out: records, graphs, reports and maps as protobuf messages.

use super::cache::ServedMap;
use super::classes::BuiltClass;
use super::pb;
use crate::capability::{BehaviorReport, Envelope, GraphReport};
use crate::costmap::MapStats;
use crate::costmap::{Polygon, TerrainZone};
use crate::digest::Digest;
use crate::graph::build::BuildReport;
use crate::graph::coverage::{Coverage, FramesKept};
use crate::graph::incremental::Increment;
use crate::graph::{EdgeKind, Endurance, GroundPose, MotionGraph};
use crate::mocap::ClipFormat;
use crate::store::{ClassRecord, ClipRecord, EditRecord, ThresholdSetting, WorldRecord};
use crate::validation::Tally;

pub fn clip(r: &ClipRecord) -> pb::Clip {
    let format = match r.format {
        ClipFormat::Bvh => pb::ClipFormat::Bvh,
        ClipFormat::Asf => pb::ClipFormat::Asf,
        ClipFormat::Amc => pb::ClipFormat::Amc,
    };
    pb::Clip {
        id: r.id.clone(),
        name: r.name.clone(),
        format: format as i32,
        unit: r.unit.clone(),
        meters_per_unit: r.meters_per_unit,
        unit_inferred: r.unit_inferred,
        skeleton_id: r.skeleton.clone().unwrap_or_default(),
        labels: r.labels.clone(),
        label_ranges: r.label_ranges.clone(),
        frames: r.frames,
        fps: r.fps,
        duration_s: r.duration_s,
        joints: r.joints,
        height_m: r.height_m,
        size_bytes: r.size_bytes,
        mean_speed_mps: r.mean_speed_mps,
        top_speed_mps: r.top_speed_mps,
        facing_source: r.facing_source.clone(),
        facing_confidence: r.facing_confidence,
        warnings: r.warnings.clone(),
        accept_implausible: r.accept_implausible,
    }
}

pub fn class(r: &ClassRecord, built_version: u64) -> pb::AgentClass {
    let d = &r.definition;
    let threshold = Some(match d.build.threshold {
        ThresholdSetting::Percentile(p) => pb::build_settings::Threshold::ThresholdPercentile(p),
        ThresholdSetting::Absolute(m2) => pb::build_settings::Threshold::ThresholdM2(m2),
    });
    let edit = |e: &EditRecord| {
        use pb::graph_edit::Edit;
        let edit = match e {
            EditRecord::DisableBehavior(b) => Edit::DisableBehavior(b.clone()),
            EditRecord::MaxSpeed(v) => Edit::MaxSpeedMps(*v),
            EditRecord::MaxTurnRate(v) => Edit::MaxTurnRateRadPerS(*v),
            // Not offered by the API; shown as what it keeps out.
            EditRecord::DisableEdges(_) => return None,
        };
        Some(pb::GraphEdit { edit: Some(edit) })
    };
    pb::AgentClass {
        name: d.name.clone(),
        clips: d
            .clips
            .iter()
            .map(|c| pb::ClassClip { clip_id: c.clip_id.clone(), labels: c.labels.clone() })
            .collect(),
        build: Some(pb::BuildSettings {
            fps: Some(d.build.fps),
            window: Some(d.build.window),
            threshold,
            mirror: Some(d.build.mirror),
            endurance: d.build.endurance.as_ref().map(endurance),
        }),
        variants: d
            .variants
            .iter()
            .map(|v| pb::Variant {
                name: v.name.clone(),
                edits: v.edits.iter().filter_map(edit).collect(),
            })
            .collect(),
        version: r.version,
        built_version,
        arrival_spread_s: Some(d.arrival_spread_s),
    }
}

pub fn report(r: &BuildReport) -> pb::BuildReport {
    let Coverage { behaviors, clips, dropped_clips } = &r.coverage;
    pb::BuildReport {
        frames: r.frames as u64,
        windows: r.windows as u64,
        transitions_found: r.transitions as u64,
        transitions_kept: r.transitions_kept as u64,
        threshold_m2: r.threshold,
        thresholds: r
            .thresholds
            .iter()
            .map(|(group, t)| pb::GroupThreshold { group: group.clone(), threshold_m2: *t })
            .collect(),
        scc_fraction: r.scc_fraction,
        clips: clips
            .iter()
            .map(|c| pb::ClipCoverage { clip: c.name.clone(), frames: c.frames, kept: c.kept })
            .collect(),
        dropped_clips: dropped_clips.clone(),
        seconds: r
            .seconds
            .iter()
            .map(|(stage, s)| pb::StageSeconds { stage: stage.clone(), seconds: *s })
            .collect(),
        behaviors: behaviors
            .iter()
            .map(|b| pb::BehaviorCoverage {
                behavior: b.name.clone(),
                frames: b.frames,
                kept: b.kept,
            })
            .collect(),
        warnings: r.warnings.iter().map(ToString::to_string).collect(),
    }
}

/// The GetGraph answer for a built class, given the class's current
/// version.
pub fn graph(built: &BuiltClass, class_version: u64) -> pb::Graph {
    pb::Graph {
        class_name: built.name.clone(),
        version: built.version,
        class_version,
        report: Some(report(&built.report)),
        graphs: built
            .graphs
            .iter()
            .map(|g| {
                let coverage: &[_] =
                    if g.variant.is_empty() { &built.report.coverage.behaviors } else { &[] };
                graph_summary(&g.variant, &g.graph, g.digest, coverage)
            })
            .collect(),
        increment: built.increment.as_ref().map(increment),
    }
}

fn increment(i: &Increment) -> pb::BuildIncrement {
    let count = |n: usize| u32::try_from(n).unwrap_or(u32::MAX);
    pb::BuildIncrement {
        incremental: i.incremental,
        full_reason: i.full_reason.clone().unwrap_or_default(),
        windows_added: i.windows_added,
        windows_removed: i.windows_removed,
        pairs_computed: i.pairs_computed,
        thresholds_reused: i.thresholds_reused,
        blocks_reused: count(i.blocks_reused),
        blocks_incremental: count(i.blocks_incremental),
        blocks_recomputed: count(i.blocks_recomputed),
    }
}

/// A graph's sizes and behaviors; `coverage` (the build's, for the class's
/// own graph; empty for a variant) adds the frames each behavior had in the clips and kept.
pub fn graph_summary(
    variant: &str,
    graph: &MotionGraph,
    digest: Digest,
    coverage: &[FramesKept],
) -> pb::GraphSummary {
    let transitions =
        graph.edges.iter().filter(|e| matches!(e.kind, EdgeKind::Transition { .. })).count();
    let behaviors = graph
        .behaviors
        .iter()
        .enumerate()
        .map(|(b, name)| {
            let edges = graph.edges.iter().filter(|e| e.has_label(b));
            let kept = coverage.iter().find(|k| &k.name == name);
            let frames = graph.frames_with(b);
            pb::BehaviorSummary {
                name: name.clone(),
                edges: edges.clone().count() as u64,
                frames,
                seconds: frames as f64 / graph.fps,
                top_speed_mps: edges.map(|e| e.max_speed).fold(0.0, f64::max),
                frames_in_clips: kept.map_or(0, |k| k.frames),
                frames_kept: kept.map_or(0, |k| k.kept),
            }
        })
        .collect();
    pb::GraphSummary {
        variant: variant.to_string(),
        digest: digest.hex(),
        fps: graph.fps,
        window: graph.window,
        clips: graph.clips.len() as u64,
        nodes: graph.nodes.len() as u64,
        edges: graph.edges.len() as u64,
        transitions: transitions as u64,
        behaviors,
        capability: None,
        mirror: graph.mirror,
        endurance: graph.endurance.as_ref().map(endurance),
    }
}

/// An endurance as classes and graphs show it: the recovery time
/// constant only when it was set, so a default reads as one.
fn endurance(e: &Endurance) -> pb::Endurance {
    pb::Endurance {
        critical_speed_mps: e.critical_speed_mps,
        reserve_m: e.reserve_m,
        recovery_tau_s: e.recovery_tau_s,
    }
}

fn clip_coverage(rows: &[FramesKept]) -> Vec<pb::ClipCoverage> {
    rows.iter()
        .map(|c| pb::ClipCoverage { clip: c.name.clone(), frames: c.frames, kept: c.kept })
        .collect()
}

fn envelope(e: &Envelope) -> pb::Envelope {
    pb::Envelope { min: e.min, median: e.median, max: e.max }
}

/// A graph's capability report, with its PNG sheet (empty if not asked).
pub fn capability(report: &GraphReport, png: Vec<u8>) -> pb::CapabilityReport {
    let behavior = |b: &BehaviorReport| {
        let grid = b.reach_map.as_ref().map(|m| m.grid);
        pb::BehaviorCapability {
            behavior: b.behavior.clone(),
            frames: b.frames,
            clips: clip_coverage(&b.clips),
            dropped_clips: b.dropped_clips.clone(),
            speed_mps: b.envelopes.map(|e| envelope(&e.speed_mps)),
            turn_rate_rad_per_s: b.envelopes.map(|e| envelope(&e.turn_rate_rad_per_s)),
            reach: b
                .reach
                .iter()
                .map(|r| pb::ReachArea {
                    seconds: r.horizon_s,
                    area_m2: r.area_m2,
                    clipped: r.clipped,
                })
                .collect(),
            reach_cell_m: grid.map_or(0.0, |g| g.cell_size_m),
            reach_side_m: grid.map_or(0.0, |g| g.cell_size_m * g.cells_x as f64),
            truncated: b.truncated,
            behind_s: b.behind_s,
            ahead_s: b.ahead_s,
            asymmetry: b.asymmetry(),
        }
    };
    pb::CapabilityReport {
        clips: clip_coverage(&report.clips),
        dropped_clips: report.dropped_clips.clone(),
        behaviors: report.behaviors.iter().map(behavior).collect(),
        envelope_window_s: crate::capability::envelope::WINDOW_S,
        asymmetry_m: crate::capability::report::ASYMMETRY_M,
        png,
    }
}

/// A world's summary, and with `content` its polygons, zones and raster.
pub fn world(r: &WorldRecord, content: bool) -> pb::World {
    let w = &r.world;
    let raster = w.raster.as_ref();
    let polygon = |p: &Polygon| pb::Polygon {
        vertices: p.vertices.iter().map(|&[x_m, y_m]| pb::Point { x_m, y_m }).collect(),
    };
    let zone = |z: &TerrainZone| pb::TerrainZone {
        polygon: Some(polygon(&z.polygon)),
        behaviors: z.behaviors.clone(),
    };
    let content = content.then(|| pb::WorldContent {
        obstacles: w.obstacles.iter().map(polygon).collect(),
        zones: w.zones.iter().map(zone).collect(),
        raster: raster.map(|o| pb::Occupancy {
            cols: o.cols(),
            rows: o.rows(),
            resolution_m: o.resolution_m(),
            origin: Some(pose(o.origin())),
            occupied: o.bits().to_vec(),
        }),
    });
    pb::World {
        name: r.name.clone(),
        version: r.version,
        id: r.id.clone(),
        obstacles: w.obstacles.len() as u32,
        zones: w.zones.len() as u32,
        raster_cells: raster.map_or(0, |o| o.cells()),
        occupied_cells: raster.map_or(0, |o| o.occupied_cells()),
        content,
    }
}

pub fn pose(p: GroundPose) -> pb::Pose {
    pb::Pose { x_m: p.x, y_m: p.y, heading_rad: p.heading }
}

/// A map as sent: f32 seconds (NaN where unreachable) and the reachable
/// bits.
pub fn cost_map(served: &ServedMap, key: Digest, cached: bool, png: Vec<u8>) -> pb::CostMap {
    let outcome = &served.outcome;
    let map = &outcome.map;
    let mut seconds = Vec::with_capacity(map.frames.len() * 4);
    let mut reachable = vec![0u8; map.frames.len().div_ceil(8)];
    for (i, &frames) in map.frames.iter().enumerate() {
        let s = if frames.is_finite() { (frames / map.fps) as f32 } else { f32::NAN };
        seconds.extend_from_slice(&s.to_le_bytes());
        if frames.is_finite() {
            reachable[i / 8] |= 1 << (i % 8);
        }
    }
    let mut stats = pb::MapStats {
        algorithm: String::new(),
        cells_reached: map.reached() as u64,
        depth_frames: outcome.depth_frames,
        start_states: outcome.start_states as u64,
        top_speed_mps: outcome.top_speed_mps,
        nominal_speed_mps: outcome.nominal_speed_mps,
        reproducible: outcome.reproducible,
        compute_s: served.compute_s,
        ..Default::default()
    };
    match &outcome.stats {
        MapStats::MonteCarlo(s) => {
            stats.algorithm = "monte-carlo".into();
            stats.walks = s.walks;
            stats.frames_walked = s.frames;
            stats.stop = s.stop.map(|r| format!("{r:?}").to_lowercase()).unwrap_or_default();
        }
        MapStats::Exact(s) => {
            stats.algorithm = "exact".into();
            stats.states = s.states as u64;
            stats.expansions = s.expansions;
            stats.truncated = s.truncated;
            stats.memory_bytes = s.memory_bytes;
        }
        MapStats::Grassfire { .. } => stats.algorithm = "grassfire".into(),
    }
    pb::CostMap {
        cells_x: map.grid.cells_x as u32,
        cells_y: map.grid.cells_y as u32,
        cell_size_m: map.grid.cell_size_m,
        origin_col: map.grid.origin[0] as u32,
        origin_row: map.grid.origin[1] as u32,
        seconds_f32: seconds,
        reachable,
        stats: Some(stats),
        cache_key: key.hex(),
        cached,
        anchor: map.anchor.map(pose),
        png,
    }
}

/// A validation's figures for the map under test and grassfire, over the
/// same cells.
pub fn validation_figures(map: &Tally, grassfire: &Tally) -> pb::ValidationFigures {
    let (m, g) = (map.figures(), grassfire.figures());
    pb::ValidationFigures {
        cells: map.cells as u64,
        violations: m.violations,
        tightness: m.tightness,
        grassfire_violations: g.violations,
        grassfire_tightness: g.tightness,
    }
}
