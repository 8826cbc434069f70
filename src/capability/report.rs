//! The capability report of one graph (a class's or a variant's), per
//! behavior: what the capture holds (frames kept per clip, clips
//! dropped), how it moves ([`envelope`](super::envelope)), how far it gets
//! (reachable area within 2, 5 and 10 s) and how lopsided it is (seconds
//! to 3 m behind over 3 m ahead). It answers, before anyone trusts a
//! class: is this capture enough to model this agent?
//!
//! A report is planned ([`plan`]: subgraphs, envelopes and the two map
//! requests per behavior, cheap) and then finished with the maps
//! ([`BehaviorPlan::finish`]), so that a server can send the maps through
//! its cache and pool; [`report`] does both here and now.
//!
//! The maps are exact ([`ExactParams::default`]): deterministic, so a
//! report is reproducible and its maps cache. The reach map is sized so
//! that 10 s at the behavior's top windowed speed (plus a margin) stays on
//! it, with [`CELLS_PER_RADIUS`] cells from the agent to the edge: the
//! exact search's states grow with the cells reached, and 15 keeps the
//! bundled samples' reports to seconds (see the README). Where the reach
//! does touch the edge anyway, the area is flagged `clipped`: a lower
//! bound, never silently short. The asymmetry map is the paper's grid
//! (15.24 m, 10 cells), fine enough that 3 m is two cells from the agent.

use super::envelope::{MotionEnvelopes, envelopes};
use crate::control::Control;
use crate::costmap::{
    Algorithm, CostMap, CostMapError, ExactParams, GridSpec, MapLimits, MapOutcome, MapRequest,
    MapStats, UnrollParams, behavior_by_name, compute_map,
};
use crate::graph::MotionGraph;
use crate::graph::build::MAX_BEHAVIORS;
use crate::graph::coverage::{Coverage, FramesKept};
use crate::graph::prune::{restrict_to_behavior, retain_edges};

/// The horizons the reachable area is measured at, seconds, increasing.
pub const HORIZONS_S: [f64; 3] = [2.0, 5.0, 10.0];

/// Distance behind and ahead the asymmetry compares, meters.
pub const ASYMMETRY_M: f64 = 3.0;

/// Cells from the agent to the reach map's edge.
pub const CELLS_PER_RADIUS: usize = 15;

/// The reach map's radius over 10 s at the top windowed speed: windows
/// average half a second, so a sprinkle of faster frames could still
/// carry a path a little farther.
pub const REACH_MARGIN: f64 = 1.2;

/// The asymmetry map: the paper's 50 ft at 10 cells.
const NEAR_SIZE_M: f64 = 15.24;
const NEAR_CELLS: usize = 10;

/// Reachable area within one horizon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReachArea {
    pub horizon_s: f64,
    /// Cells reached within the horizon, times the cell area, m².
    pub area_m2: f64,
    /// Some cell on the map's edge is reached within the horizon: the
    /// reach goes on past the map, so the area is a lower bound.
    pub clipped: bool,
}

/// A behavior's report before its maps: what its subgraph holds and the
/// maps to compute.
#[derive(Debug, Clone)]
pub struct BehaviorPlan {
    pub behavior: String,
    /// Frames of the behavior's largest strongly connected part: what its
    /// maps can play. 0 when it cannot loop.
    pub frames: u64,
    /// Per clip with frames of the behavior in the graph: those frames
    /// (clip edges), and how many lie in its strongly connected part.
    pub clips: Vec<FramesKept>,
    /// Clips with frames of the behavior in the graph, none of them usable.
    pub dropped_clips: Vec<String>,
    pub envelopes: Option<MotionEnvelopes>,
    /// The reach map and the asymmetry map; `None` when the behavior has
    /// no cycle to unroll.
    pub maps: Option<[MapRequest; 2]>,
}

/// One behavior's finished report.
#[derive(Debug, Clone)]
pub struct BehaviorReport {
    pub behavior: String,
    pub frames: u64,
    pub clips: Vec<FramesKept>,
    pub dropped_clips: Vec<String>,
    pub envelopes: Option<MotionEnvelopes>,
    /// One per [`HORIZONS_S`]; empty when the behavior cannot loop.
    pub reach: Vec<ReachArea>,
    /// The map the areas come from.
    pub reach_map: Option<CostMap>,
    /// The exact search hit its memory budget: the maps are upper bounds
    /// on cost, so the areas are lower bounds.
    pub truncated: bool,
    /// Seconds to [`ASYMMETRY_M`] behind and ahead; `None` where
    /// unreachable within the last horizon.
    pub behind_s: Option<f64>,
    pub ahead_s: Option<f64>,
}

impl BehaviorReport {
    /// Seconds behind over seconds ahead: above 1 for an agent that moves
    /// forward more easily. `None` unless both are reachable.
    #[must_use]
    pub fn asymmetry(&self) -> Option<f64> {
        match (self.behind_s, self.ahead_s) {
            (Some(b), Some(a)) if a > 0.0 => Some(b / a),
            _ => None,
        }
    }
}

/// The report of one graph.
#[derive(Debug, Clone)]
pub struct GraphReport {
    /// The graph's class, e.g. `soldier` or `soldier/wounded`.
    pub class: String,
    pub fps: f64,
    /// Every clip of the graph: its frames and how many the graph kept.
    pub clips: Vec<FramesKept>,
    /// Clips none of whose frames the graph kept.
    pub dropped_clips: Vec<String>,
    pub behaviors: Vec<BehaviorReport>,
}

impl GraphReport {
    /// The graph's part of the report, around its behaviors' reports.
    #[must_use]
    pub fn new(graph: &MotionGraph, behaviors: Vec<BehaviorReport>) -> Self {
        let Coverage { clips, dropped_clips, .. } = Coverage::of_built(graph);
        Self { class: graph.class.clone(), fps: graph.fps, clips, dropped_clips, behaviors }
    }
}

/// The behaviors a report covers: `names`, or when empty every behavior
/// of the graph (one pruning or an edit emptied included: it shows as
/// unable to loop), as indices.
///
/// # Errors
/// A name the graph does not have ([`CostMapError::UnknownBehavior`]).
pub fn behaviors(graph: &MotionGraph, names: &[String]) -> Result<Vec<usize>, CostMapError> {
    if names.is_empty() {
        return Ok((0..graph.behaviors.len().min(MAX_BEHAVIORS)).collect());
    }
    let mut chosen = Vec::with_capacity(names.len().min(graph.behaviors.len()));
    for name in names {
        let b = behavior_by_name(graph, name)?;
        // Named twice is reported once: its maps cost seconds.
        if !chosen.contains(&b) {
            chosen.push(b);
        }
    }
    Ok(chosen)
}

/// Plans one behavior's report on `graph`, its maps within `limits`.
///
/// # Complexity
/// `O(V + E + F · W)`: two subgraphs and the envelopes' windows.
#[must_use]
pub fn plan(graph: &MotionGraph, behavior: usize, limits: &MapLimits) -> BehaviorPlan {
    let name = graph.behaviors.get(behavior).cloned().unwrap_or_default();
    let labelled: Vec<bool> = graph.edges.iter().map(|e| e.has_label(behavior)).collect();
    let shown = Coverage::of_built(&retain_edges(graph.clone(), &labelled)).clips;
    let own = restrict_to_behavior(graph, behavior);
    let usable = Coverage::of_built(&own).clips;
    let clips: Vec<FramesKept> = shown
        .into_iter()
        .zip(usable)
        .filter(|(s, _)| s.kept > 0)
        .map(|(s, u)| FramesKept { name: s.name, frames: s.kept, kept: u.kept })
        .collect();
    let dropped_clips = clips.iter().filter(|c| c.kept == 0).map(|c| c.name.clone()).collect();
    let frames = own.edges.iter().map(|e| u64::from(e.frames)).sum();
    let envelopes = envelopes(&own);
    let maps = (frames > 0).then(|| {
        let top_speed = envelopes.map_or(0.0, |e| e.speed_mps.max);
        [reach_request(&name, graph.fps, top_speed, limits), near_request(&name, graph.fps)]
    });
    BehaviorPlan { behavior: name, frames, clips, dropped_clips, envelopes, maps }
}

/// Frames the maps search: the last horizon, so every cost they hold is
/// one the areas count.
fn depth_frames(fps: f64) -> u32 {
    (HORIZONS_S[HORIZONS_S.len() - 1] * fps).ceil().clamp(1.0, f64::from(u32::MAX)) as u32
}

fn exact_request(behavior: &str, fps: f64, grid: GridSpec) -> MapRequest {
    MapRequest {
        behavior: behavior.to_string(),
        grid,
        params: UnrollParams {
            max_depth_frames: Some(depth_frames(fps)),
            ..UnrollParams::default()
        },
        algorithm: Algorithm::Exact(ExactParams::default()),
        environment: None,
        motion: None,
    }
}

/// The reach map: the agent at the centre of `2n + 1` cells a side, the
/// edge [`REACH_MARGIN`] × 10 s × `top_speed` away (at least
/// [`ASYMMETRY_M`]), shrunk to fit `limits` (and then likely clipped,
/// which the areas say).
fn reach_request(behavior: &str, fps: f64, top_speed: f64, limits: &MapLimits) -> MapRequest {
    let horizon = HORIZONS_S[HORIZONS_S.len() - 1];
    let wanted = (REACH_MARGIN * horizon * top_speed).max(ASYMMETRY_M);
    let radius = if wanted.is_finite() { wanted } else { ASYMMETRY_M };
    let per_radius = CELLS_PER_RADIUS.min(limits.max_cells_per_side.saturating_sub(1) / 2).max(1);
    let cells = 2 * per_radius + 1;
    // A hair under the widest cell, so rounding cannot push the side over.
    let widest_cell_m = limits.max_side_m / cells as f64 * (1.0 - 1e-12);
    let cell_size_m = (radius / per_radius as f64).max(limits.min_cell_m).min(widest_cell_m);
    let grid = GridSpec { cell_size_m, cells_x: cells, cells_y: cells, origin: [per_radius; 2] };
    exact_request(behavior, fps, grid)
}

fn near_request(behavior: &str, fps: f64) -> MapRequest {
    exact_request(behavior, fps, GridSpec::square(NEAR_SIZE_M, NEAR_CELLS))
}

impl BehaviorPlan {
    /// The report, given the plan's two maps (reach, then asymmetry; both
    /// ignored when the plan has none).
    #[must_use]
    pub fn finish(self, maps: Option<[&MapOutcome; 2]>) -> BehaviorReport {
        let mut report = BehaviorReport {
            behavior: self.behavior,
            frames: self.frames,
            clips: self.clips,
            dropped_clips: self.dropped_clips,
            envelopes: self.envelopes,
            reach: Vec::new(),
            reach_map: None,
            truncated: false,
            behind_s: None,
            ahead_s: None,
        };
        let (Some([reach, near]), Some(_)) = (maps, self.maps) else { return report };
        let truncated = |o: &MapOutcome| matches!(&o.stats, MapStats::Exact(s) if s.truncated);
        report.truncated = truncated(reach) || truncated(near);
        report.reach = HORIZONS_S.iter().map(|&h| reach_area(&reach.map, h)).collect();
        report.reach_map = Some(reach.map.clone());
        report.behind_s = near.map.seconds_at(-ASYMMETRY_M, 0.0);
        report.ahead_s = near.map.seconds_at(ASYMMETRY_M, 0.0);
        report
    }
}

/// The area of the cells reached within `horizon_s`, and whether the
/// map's edge is among them.
#[must_use]
pub fn reach_area(map: &CostMap, horizon_s: f64) -> ReachArea {
    let g = &map.grid;
    // Costs are whole frames: a hair of slack keeps `10 s` at 300 frames.
    let within =
        |col: usize, row: usize| map.seconds(col, row).is_some_and(|s| s <= horizon_s + 1e-9);
    let mut cells = 0usize;
    let mut clipped = false;
    for row in 0..g.cells_y {
        for col in 0..g.cells_x {
            if within(col, row) {
                cells += 1;
                let edge = col == 0 || row == 0 || col + 1 == g.cells_x || row + 1 == g.cells_y;
                clipped |= edge;
            }
        }
    }
    ReachArea { horizon_s, area_m2: cells as f64 * g.cell_size_m * g.cell_size_m, clipped }
}

/// The report of `graph` for `behaviors` (see [`behaviors`]), its maps
/// computed here within `limits`, checking `control`.
///
/// # Errors
/// An unknown behavior, a map request over `limits`, or `control`
/// stopping the maps.
pub fn report(
    graph: &MotionGraph,
    names: &[String],
    limits: &MapLimits,
    control: &Control,
) -> Result<GraphReport, CostMapError> {
    let digest = graph.digest();
    let mut reports = Vec::new();
    for b in behaviors(graph, names)? {
        let plan = plan(graph, b, limits);
        let outcomes = match &plan.maps {
            Some(requests) => {
                let mut outcomes = Vec::with_capacity(2);
                for request in requests {
                    let valid = request.validate(graph, digest, limits)?;
                    outcomes.push(compute_map(graph, &valid, control)?);
                }
                Some(outcomes)
            }
            None => None,
        };
        let maps = outcomes.as_ref().map(|o| [&o[0], &o[1]]);
        reports.push(plan.finish(maps));
    }
    Ok(GraphReport::new(graph, reports))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::costmap::unroll::validate_grid;

    #[test]
    fn areas_grow_with_the_horizon_and_clipping_means_an_edge_cell() {
        let grid = GridSpec::square(10.0, 5);
        // Frames by cell: a ramp from the agent, one edge cell at 60.
        let mut map = CostMap::unreachable(grid, 30.0);
        for (i, f) in map.frames.iter_mut().enumerate() {
            if i % 3 != 0 {
                *f = (i * 7 % 50) as f64;
            }
        }
        map.frames[grid.index(4, 2)] = 60.0;
        let areas: Vec<ReachArea> =
            (0..=8).map(|h| reach_area(&map, f64::from(h) * 0.25)).collect();
        for pair in areas.windows(2) {
            assert!(pair[0].area_m2 <= pair[1].area_m2 && (pair[1].clipped || !pair[0].clipped));
        }
        // Reachable cells only, 4 m² each; unreachable cells never count.
        let all = reach_area(&map, 1e9);
        assert_eq!(all.area_m2, map.reached() as f64 * 4.0);
        assert!(all.clipped);
        let inner = CostMap::unreachable(grid, 30.0);
        assert_eq!(reach_area(&inner, 10.0).area_m2, 0.0);
    }

    #[test]
    fn the_reach_map_fits_the_limits_for_any_speed() {
        let tight = MapLimits { max_cells_per_side: 9, max_side_m: 20.0, ..MapLimits::default() };
        for limits in [MapLimits::default(), tight] {
            for speed in [0.0, 0.3, 5.0, 1e9, f64::NAN, f64::INFINITY] {
                let request = reach_request("walk", 30.0, speed, &limits);
                assert!(validate_grid(&request.grid, &limits).is_ok(), "{speed}: {request:?}");
                assert_eq!(request.params.max_depth_frames, Some(300));
            }
        }
    }
}
