//! Queries over finished cost maps: embedding, reach first, behavior
//! selection, and the PNG pictures, all on maps small enough to check by
//! hand.

use std::f64::consts::{FRAC_PI_2, PI};

use motioncost::costmap::embed::{
    QueryError, cell_world_center, local_point, path_cost, world_point,
};
use motioncost::costmap::reach::{
    Actor, Arrival, ChanceMap, Noisy, ReachFirst, ReachParams, Rule, Scoring, difference_map,
    p_first, reach_first, reach_first_noisy,
};
use motioncost::costmap::render::{
    self, ChancePanel, DifferencePanel, HATCH, INK, MARKER, OBSTACLE, PANEL_GAP_PX, Panel,
    RenderError, UNREACHABLE, render_chance, render_difference, render_panels,
};
use motioncost::costmap::select::select_behavior;
use motioncost::costmap::{CostMap, GridSpec};
use motioncost::graph::GroundPose;

const INF: f64 = f64::INFINITY;

macro_rules! assert_close {
    ($a:expr, $b:expr) => {{
        let (a, b): ((f64, f64), (f64, f64)) = ($a, $b);
        let d = (a.0 - b.0).abs().max((a.1 - b.1).abs());
        assert!(d < 1e-9, "{a:?} vs {b:?} (diff {d:e})");
    }};
}

/// A 1 m grid with costs given in seconds (fps 1), rows by increasing y.
fn map(origin: [usize; 2], rows: &[&[f64]]) -> CostMap {
    let grid = GridSpec { cell_size_m: 1.0, cells_x: rows[0].len(), cells_y: rows.len(), origin };
    CostMap { grid, fps: 1.0, frames: rows.concat(), anchor: None }
}

/// A 1×n strip whose costs are given by the *world* x they land on for an
/// agent at `(start_x, 0)` facing −x: local cell k is world x = start_x − k.
fn strip_facing_back(by_world_x: &[f64]) -> CostMap {
    let reversed: Vec<f64> = by_world_x.iter().rev().copied().collect();
    map([0, 0], &[&reversed])
}

#[test]
fn local_point_inverts_compose() {
    let poses = [
        GroundPose::new(0.0, 0.0, 0.0),
        GroundPose::new(3.0, -2.0, 0.7),
        GroundPose::new(-11.5, 4.25, -2.9),
        GroundPose::new(100.0, 100.0, 7.0),
    ];
    for pose in poses {
        for local in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (-3.5, 2.25)] {
            let w = pose.compose(GroundPose::new(local.0, local.1, 0.0));
            assert_close!(local_point(pose, (w.x, w.y)), local);
            assert_close!(world_point(pose, local), (w.x, w.y));
        }
    }
}

#[test]
fn path_cost_reads_the_rotated_frame() {
    // 3×3 around the agent; cell (col, row) costs 10·row + col seconds.
    let m = map([1, 1], &[&[0.0, 1.0, 2.0], &[10.0, 11.0, 12.0], &[20.0, 21.0, INF]]);
    let facing_up = GroundPose::new(5.0, 5.0, FRAC_PI_2);
    // Facing world +y, the agent's left is world −x: the local +y cell.
    assert_eq!(path_cost(&m, facing_up, (4.0, 5.0)), Ok(Some(21.0)));
    assert_eq!(path_cost(&m, facing_up, (5.0, 6.0)), Ok(Some(12.0)), "ahead is local +x");
    assert_eq!(path_cost(&m, facing_up, (6.0, 5.0)), Ok(Some(1.0)), "right is local −y");
    assert_eq!(path_cost(&m, facing_up, (5.0, 5.0)), Ok(Some(11.0)));
    assert_eq!(path_cost(&m, facing_up, (4.0, 6.0)), Ok(None), "unreachable cell");
    assert_eq!(path_cost(&m, facing_up, (5.0, 7.0)), Ok(None), "off the grid");
    let facing_back = GroundPose::new(0.0, 0.0, PI);
    assert_eq!(path_cost(&m, facing_back, (-1.0, 0.0)), Ok(Some(12.0)));
    assert_eq!(path_cost(&m, facing_back, (0.0, -1.0)), Ok(Some(21.0)));
    assert_eq!(path_cost(&m, GroundPose::default(), (0.0, 1.0)), Ok(Some(21.0)));
}

#[test]
fn cell_world_centres_read_their_own_cell() {
    let m = map([1, 1], &[&[0.0, 1.0, 2.0], &[10.0, 11.0, 12.0], &[20.0, 21.0, 22.0]]);
    let pose = GroundPose::new(-7.0, 2.5, 2.2);
    for row in 0..3 {
        for col in 0..3 {
            let world = cell_world_center(&m.grid, pose, col, row);
            assert_eq!(path_cost(&m, pose, world), Ok(m.seconds(col, row)), "cell {col},{row}");
        }
    }
}

/// World x:   0    1    2    3    4    5
/// agent:     0    1    2    3    4    ∞    (at x = 0 facing +x)
/// opp. A:    9    8    3    ∞    5    ∞    (at x = 5 facing −x)
/// opp. B:    –    2    6    ∞    –    –    (at x = 1 facing +x; – = off its grid)
/// fastest:   9    2    3    ∞    5    ∞
struct Scene {
    agent: CostMap,
    a: CostMap,
    b: CostMap,
}

impl Scene {
    fn new() -> Self {
        Self {
            agent: map([0, 0], &[&[0.0, 1.0, 2.0, 3.0, 4.0, INF]]),
            a: strip_facing_back(&[9.0, 8.0, 3.0, INF, 5.0, INF]),
            b: map([0, 0], &[&[2.0, 6.0, INF]]),
        }
    }

    fn agent(&self) -> Actor<'_> {
        Actor { map: &self.agent, pose: GroundPose::new(0.0, 0.0, 0.0) }
    }

    fn opponents(&self) -> [Actor<'_>; 2] {
        [
            Actor { map: &self.a, pose: GroundPose::new(5.0, 0.0, PI) },
            Actor { map: &self.b, pose: GroundPose::new(1.0, 0.0, 0.0) },
        ]
    }

    /// Reach first with spreads for the agent, A and B.
    fn noisy(&self, spreads: [f64; 3], params: &ReachParams, rule: Rule) -> ReachFirst {
        let [me, a, b] = spreads;
        let [oa, ob] = self.opponents();
        let opponents = [Noisy { actor: oa, spread_s: a }, Noisy { actor: ob, spread_s: b }];
        let agent = Noisy { actor: self.agent(), spread_s: me };
        reach_first_noisy(agent, &opponents, params, rule).expect("valid")
    }

    fn qualifying(&self, action_s: f64, margin_s: f64) -> Vec<usize> {
        let params = ReachParams { action_s, margin_s, scoring: Scoring::Uniform };
        let found = reach_first(self.agent(), &self.opponents(), &params).expect("valid");
        let mut cols: Vec<usize> = found.cells.iter().map(|c| c.col).collect();
        cols.sort_unstable();
        cols
    }
}

#[test]
fn reach_first_qualifying_set_shifts_exactly_with_t_and_epsilon() {
    let s = Scene::new();
    assert_eq!(s.qualifying(0.0, 0.0), [0, 1, 2, 3, 4]);
    assert_eq!(s.qualifying(0.0, 0.5), [0, 1, 2, 3, 4]);
    // C_opp > C_self + T + ε is strict: a 1 s lead with T + ε = 1 s is not enough.
    assert_eq!(s.qualifying(1.0, 0.0), [0, 3]);
    assert_eq!(s.qualifying(0.5, 0.5), [0, 3]);
    assert_eq!(s.qualifying(0.0, 1.0), [0, 3]);
    assert_eq!(s.qualifying(0.75, 0.0), [0, 1, 2, 3, 4]);
    assert_eq!(s.qualifying(8.5, 0.5), [3], "only where no opponent can go");
}

#[test]
fn reach_first_counts_the_fastest_opponent() {
    let s = Scene::new();
    let params = ReachParams { action_s: 1.0, margin_s: 0.0, scoring: Scoring::Uniform };
    let [a, b] = s.opponents();
    let cols = |opps: &[Actor<'_>]| -> Vec<usize> {
        let found = reach_first(s.agent(), opps, &params).expect("valid");
        let mut cols: Vec<usize> = found.cells.iter().map(|c| c.col).collect();
        cols.sort_unstable();
        cols
    };
    assert_eq!(cols(&[a]), [0, 1, 3], "A alone is slow at x = 1");
    assert_eq!(cols(&[b]), [0, 2, 3, 4], "B alone: off its grid counts as never");
    assert_eq!(cols(&[a, b]), [0, 3]);
    assert_eq!(cols(&[]), [0, 1, 2, 3, 4], "no opponents: every reachable cell");
}

#[test]
fn reach_first_ranks_by_score_then_margin_then_position() {
    let s = Scene::new();
    let near_basket = ReachParams {
        action_s: 0.0,
        margin_s: 0.0,
        scoring: Scoring::NearTarget { x: 3.0, y: 0.0 },
    };
    let found = reach_first(s.agent(), &s.opponents(), &near_basket).expect("valid");
    let order: Vec<usize> = found.cells.iter().map(|c| c.col).collect();
    // Scores 1, ½, ½, ⅓, ¼; x = 2 and x = 4 tie on score and margin (1 s).
    assert_eq!(order, [3, 2, 4, 1, 0]);
    let best = found.best().expect("some cell qualifies");
    assert_eq!((best.x, best.y, best.self_s), (3.0, 0.0, 3.0));
    assert_eq!((best.opponent_s, best.margin_s, best.score), (None, INF, 1.0));
    let x1 = &found.cells[3];
    assert_eq!((x1.opponent_s, x1.margin_s, x1.score), (Some(2.0), 1.0, 1.0 / 3.0));

    let uniform = ReachParams { scoring: Scoring::Uniform, ..near_basket };
    let found = reach_first(s.agent(), &s.opponents(), &uniform).expect("valid");
    let order: Vec<usize> = found.cells.iter().map(|c| c.col).collect();
    assert_eq!(order, [3, 0, 1, 2, 4], "widest margin first, then position");
}

#[test]
fn reach_first_is_invariant_under_moving_the_whole_scene() {
    let s = Scene::new();
    let params = ReachParams {
        action_s: 0.25,
        margin_s: 0.25,
        scoring: Scoring::NearTarget { x: 2.6, y: 0.0 },
    };
    let here = reach_first(s.agent(), &s.opponents(), &params).expect("valid");
    let moved = GroundPose::new(-4.0, 9.0, 1.1);
    fn shift(moved: GroundPose, a: Actor<'_>) -> Actor<'_> {
        Actor { pose: moved.compose(a.pose), ..a }
    }
    let target = world_point(moved, (2.6, 0.0));
    let params =
        ReachParams { scoring: Scoring::NearTarget { x: target.0, y: target.1 }, ..params };
    let opponents = s.opponents().map(|a| shift(moved, a));
    let there = reach_first(shift(moved, s.agent()), &opponents, &params).expect("valid");
    assert_eq!(here.cells.len(), there.cells.len());
    for (h, t) in here.cells.iter().zip(&there.cells) {
        assert_eq!(
            (h.col, h.row, h.opponent_s, h.margin_s),
            (t.col, t.row, t.opponent_s, t.margin_s)
        );
        assert_close!(world_point(moved, (h.x, h.y)), (t.x, t.y));
        assert!((h.score - t.score).abs() < 1e-12);
    }
}

#[test]
fn reach_cells_carry_infinite_margin_as_json_null() {
    let s = Scene::new();
    let found = reach_first(s.agent(), &s.opponents(), &ReachParams::default()).expect("valid");
    let json = serde_json::to_string(&found).expect("serializes");
    assert!(json.contains(r#""opponent_s":null,"margin_s":null"#), "{json}");
    let back: motioncost::costmap::reach::ReachFirst = serde_json::from_str(&json).expect("parses");
    assert_eq!(back, found);
}

#[test]
fn reach_first_refuses_bad_inputs() {
    let s = Scene::new();
    let negative = ReachParams { action_s: -1.0, ..ReachParams::default() };
    assert!(matches!(
        reach_first(s.agent(), &s.opponents(), &negative),
        Err(QueryError::Negative { .. })
    ));
    let nan_margin = ReachParams { margin_s: f64::NAN, ..ReachParams::default() };
    assert!(matches!(
        reach_first(s.agent(), &s.opponents(), &nan_margin),
        Err(QueryError::NonFinite { .. })
    ));
    let lost = Actor { map: &s.a, pose: GroundPose::new(f64::NAN, 0.0, 0.0) };
    assert!(matches!(
        reach_first(s.agent(), &[lost], &ReachParams::default()),
        Err(QueryError::NonFinite { .. })
    ));
    let mut short = s.b.clone();
    short.frames.pop();
    let broken = Actor { map: &short, pose: GroundPose::default() };
    assert!(matches!(
        difference_map(s.agent(), &[broken]),
        Err(QueryError::MapShape { costs: 2, .. })
    ));
}

#[test]
fn difference_map_signs_who_is_first() {
    let s = Scene::new();
    let d = difference_map(s.agent(), &s.opponents()).expect("valid");
    assert_eq!(d.diff_s, [Some(9.0), Some(1.0), Some(1.0), Some(INF), Some(1.0), None]);
    assert_close!(d.opponents[0], (5.0, 0.0));
    assert_close!(d.opponents[1], (1.0, 0.0));
    let only_them = strip_facing_back(&[1.0, 1.0, 1.0, 1.0, 1.0, 0.0]);
    let them = Actor { map: &only_them, pose: GroundPose::new(5.0, 0.0, PI) };
    let d = difference_map(s.agent(), &[them]).expect("valid");
    assert_eq!(d.diff_s[0], Some(1.0));
    assert_eq!(d.diff_s[2], Some(-1.0));
    assert_eq!(d.diff_s[5], Some(f64::NEG_INFINITY));
}

#[test]
fn select_picks_the_cheapest_and_reports_the_rest() {
    // Goal one cell to the agent's left: local (0, 1), the top middle cell.
    let at_left = |s: f64| map([1, 1], &[&[9.0; 3], &[0.0, 0.0, 9.0], &[9.0, s, 9.0]]);
    let (run, walk, sneak, crawl) = (at_left(2.0), at_left(2.0), at_left(5.0), at_left(INF));
    let start = GroundPose::new(10.0, 0.0, FRAC_PI_2);
    let goal = (9.0, 0.0);
    let maps = [("sneak", &sneak), ("run", &run), ("crawl", &crawl), ("walk", &walk)];
    let sel = select_behavior(&maps, start, goal).expect("valid");
    let seconds: Vec<Option<f64>> = sel.costs.iter().map(|c| c.seconds).collect();
    assert_eq!(seconds, [Some(5.0), Some(2.0), None, Some(2.0)]);
    assert_eq!(sel.costs[2].behavior, "crawl");
    assert!(!sel.costs[2].reachable && sel.costs[0].reachable);
    assert_eq!(sel.best, Some(1), "run ties walk and was given first");
    assert_eq!(sel.best_behavior().map(|b| b.behavior.as_str()), Some("run"));

    let none = select_behavior(&[("crawl", &crawl)], start, goal).expect("valid");
    assert_eq!((none.best, none.costs.len()), (None, 1));
    let far = select_behavior(&maps, start, (50.0, 0.0)).expect("valid");
    assert!(far.best.is_none() && far.costs.iter().all(|c| !c.reachable));
    assert!(select_behavior(&maps, start, (f64::NAN, 0.0)).is_err());
}

fn decode(bytes: &[u8]) -> (usize, usize, Vec<u8>) {
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = decoder.read_info().expect("PNG header");
    let mut buf = vec![0; reader.output_buffer_size().expect("buffer size")];
    let info = reader.next_frame(&mut buf).expect("PNG frame");
    assert_eq!(info.color_type, png::ColorType::Rgb);
    buf.truncate(info.buffer_size());
    (info.width as usize, info.height as usize, buf)
}

fn pixel(image: &(usize, usize, Vec<u8>), x: usize, y: usize) -> [u8; 3] {
    let i = 3 * (y * image.0 + x);
    [image.2[i], image.2[i + 1], image.2[i + 2]]
}

/// 10×10 at 1 m, agent at (5, 5); cost = distance in cells; the top-middle
/// cell (col 5, row 9: +y, the agent's far left) unreachable.
fn test_map() -> CostMap {
    let mut m = CostMap::unreachable(GridSpec::square(10.0, 10), 30.0);
    for row in 0..10 {
        for col in 0..10 {
            let (x, y) = m.grid.cell_center(col, row);
            m.frames[m.grid.index(col, row)] = 30.0 * x.hypot(y);
        }
    }
    let top = m.grid.index(5, 9);
    m.frames[top] = INF;
    m
}

/// Centre pixel of a cell of panel 0, given the layout constants of
/// `render` (12 px margin, 28 px title strip).
fn cell_pixel(cell: usize, col: usize, row: usize, rows: usize) -> (usize, usize) {
    (12 + col * cell + cell / 2, 12 + 28 + (rows - 1 - row) * cell + cell / 2)
}

#[test]
fn panels_render_as_a_proper_figure() {
    let m = test_map();
    let cell = render::cell_px([&m.grid]);
    let box_around = vec![vec![(2.0, -3.0), (3.0, -3.0), (3.0, -2.0), (2.0, -2.0)]];
    let panel = Panel { title: "run", map: &m, obstacles: &box_around };
    let mut bytes = Vec::new();
    render_panels(&[panel], &mut bytes).expect("renders");
    let image = decode(&bytes);
    assert!(10 * cell >= 300, "a 10×10 map is at least 300 px across");
    assert_eq!((image.0, image.1), (24 + 10 * cell + PANEL_GAP_PX + 80, 24 + 28 + 10 * cell));

    let (sx, sy) = cell_pixel(cell, 5, 5, 10);
    assert_eq!(pixel(&image, sx, sy), MARKER);
    let (ux, uy) = cell_pixel(cell, 5, 9, 10);
    let grey = [UNREACHABLE, HATCH];
    for (dx, dy) in [(0, 0), (1, 0), (0, 1), (5, 3), (cell / 3, cell / 3)] {
        assert!(grey.contains(&pixel(&image, ux - cell / 2 + 2 + dx, uy - cell / 2 + 2 + dy)));
    }
    assert!(uy < sy, "+y is up: the unreachable row-9 cell is above the agent");
    let (cheap, dear) = (cell_pixel(cell, 6, 5, 10), cell_pixel(cell, 0, 0, 10));
    let (cheap, dear) = (pixel(&image, cheap.0, cheap.1), pixel(&image, dear.0, dear.1));
    assert_ne!(cheap, dear);
    assert!(!grey.contains(&cheap) && !grey.contains(&dear));
    let bright = |c: [u8; 3]| c.iter().map(|&v| u32::from(v)).sum::<u32>();
    assert!(bright(cheap) > bright(dear), "fast is bright");
    // The obstacle's left edge is local x = 2 m, through the centre of
    // column 7; its middle, y = −2.5 m, is the boundary of rows 2 and 3.
    let (ox, oy) = (12 + 7 * cell + cell / 2, 12 + 28 + 7 * cell);
    assert!([pixel(&image, ox, oy), pixel(&image, ox - 1, oy)].contains(&OBSTACLE));
}

#[test]
fn side_by_side_panels_share_the_width_formula() {
    let m = test_map();
    let cell = render::cell_px([&m.grid]);
    let panel = |title| Panel { title, map: &m, obstacles: &[] };
    let size = |panels: &[Panel<'_>]| {
        let mut bytes = Vec::new();
        render_panels(panels, &mut bytes).expect("renders");
        let (w, h, _) = decode(&bytes);
        (w, h)
    };
    let one = size(&[panel("grassfire")]);
    let three = size(&[panel("grassfire"), panel("run"), panel("sneak")]);
    assert_eq!(three.0 - one.0, 2 * (10 * cell + PANEL_GAP_PX));
    assert_eq!(three.1, one.1);
    assert!(matches!(render_panels(&[], &mut Vec::new()), Err(RenderError::NoPanels)));
    let mut broken = m.clone();
    broken.fps = 0.0;
    let bad = Panel { title: "bad", map: &broken, obstacles: &[] };
    assert!(matches!(render_panels(&[bad], &mut Vec::new()), Err(RenderError::Map(_))));
}

#[test]
fn difference_render_marks_sides_and_qualifying_cells() {
    let s = Scene::new();
    let d = difference_map(s.agent(), &s.opponents()).expect("valid");
    let params = ReachParams { action_s: 1.0, ..ReachParams::default() };
    let found = reach_first(s.agent(), &s.opponents(), &params).expect("valid");
    let qualifying: Vec<(usize, usize)> = found.cells.iter().map(|c| (c.col, c.row)).collect();
    let panel =
        DifferencePanel { title: "reach first", diff: &d, qualifying: &qualifying, obstacles: &[] };
    let mut bytes = Vec::new();
    render_difference(&panel, &mut bytes).expect("renders");
    let image = decode(&bytes);
    let cell = render::cell_px([&d.grid]);
    assert_eq!((image.0, image.1), (24 + 6 * cell + PANEL_GAP_PX + 80, 24 + 28 + cell + 28));
    let (sx, sy) = cell_pixel(cell, 0, 0, 1);
    assert_eq!(pixel(&image, sx, sy), MARKER);
    let blue = pixel(&image, sx - cell / 2 + 6, sy);
    assert!(blue[2] > blue[0], "agent first is blue: {blue:?}");
    let corner = |col: usize| (12 + col * cell + 1, 12 + 28 + 1);
    let (qx, qy) = corner(3);
    assert_eq!(pixel(&image, qx, qy), INK, "x = 3 qualifies");
    let (nx, ny) = corner(1);
    assert_ne!(pixel(&image, nx, ny), INK, "x = 1 does not");
    // Nobody reaches x = 5 (opponent A's dot sits at its centre).
    let (gx, gy) = (12 + 5 * cell + 3, 12 + 28 + 3);
    assert!([UNREACHABLE, HATCH].contains(&pixel(&image, gx, gy)));
    let (ax, ay) = cell_pixel(cell, 5, 0, 1);
    assert_eq!(pixel(&image, ax, ay), INK, "opponent A is drawn where it stands");
}

/// `(col, p_first)` of each listed cell, in the answer's order.
fn chances(found: &ReachFirst) -> Vec<(usize, f64)> {
    found.cells.iter().map(|c| (c.col, c.p_first)).collect()
}

#[test]
fn probabilistic_reach_first_lists_every_reached_cell_with_its_chance() {
    let s = Scene::new();
    // Ready at 1, 2, 3, 4, 5 s against 9, 2, 3, ∞, 5: ties at x = 1, 2, 4.
    let params = ReachParams { action_s: 1.0, ..ReachParams::default() };
    let found = s.noisy([0.45; 3], &params, Rule::Probabilistic);
    let mut cols: Vec<usize> = found.cells.iter().map(|c| c.col).collect();
    cols.sort_unstable();
    assert_eq!(cols, [0, 1, 2, 3, 4], "x = 5 is out of the agent's reach");
    let p = |col: usize| found.cells.iter().find(|c| c.col == col).unwrap().p_first;
    assert_eq!(p(3), 1.0, "nobody else gets to x = 3");
    assert_eq!(found.best().map(|c| c.col), Some(3));
    assert!(p(0) > 0.999_999, "eight seconds ahead: {}", p(0));
    let me = Arrival { at_s: 1.0, spread_s: 0.45 };
    let both = [Arrival { at_s: 8.0, spread_s: 0.45 }, Arrival { at_s: 2.0, spread_s: 0.45 }];
    assert_eq!(p(1), p_first(me, &both, 1.0));
    for col in [1, 2, 4] {
        assert!((p(col) - 0.5).abs() < 1e-3, "a tie is a coin flip: x = {col}, {}", p(col));
    }
    let ranked: Vec<f64> = found.cells.iter().map(|c| c.p_first * c.score).collect();
    assert!(ranked.windows(2).all(|w| w[0] >= w[1]), "{ranked:?}");
    // The deterministic rule keeps its cells and reports their chance.
    let kept = s.noisy([0.45; 3], &params, Rule::Deterministic);
    assert_eq!(kept.cells.iter().map(|c| c.col).collect::<Vec<_>>(), [3, 0]);
    for c in &kept.cells {
        assert_eq!(c.p_first, p(c.col), "x = {}", c.col);
    }
}

#[test]
fn zero_spread_is_eq_3() {
    let s = Scene::new();
    for (action_s, margin_s) in [(0.0, 0.0), (0.5, 0.0), (1.0, 0.0), (1.0, 0.5), (2.0, 0.99)] {
        let params = ReachParams { action_s, margin_s, scoring: Scoring::Uniform };
        let plain = reach_first(s.agent(), &s.opponents(), &params).expect("valid");
        assert!(plain.cells.iter().all(|c| c.p_first == 1.0));
        assert_eq!(s.noisy([0.0; 3], &params, Rule::Deterministic), plain);
        let all = s.noisy([0.0; 3], &params, Rule::Probabilistic);
        let sure: Vec<usize> =
            all.cells.iter().filter(|c| c.p_first == 1.0).map(|c| c.col).collect();
        let plain_cols: Vec<usize> = plain.cells.iter().map(|c| c.col).collect();
        assert_eq!(sure, plain_cols, "T {action_s} ε {margin_s}: same cells, same order");
        assert!(all.cells.iter().all(|c| c.p_first == 1.0 || c.p_first == 0.0));
        // Almost no noise: the same answer up to the tiniest of doubts.
        let faint = s.noisy([1e-9; 3], &params, Rule::Probabilistic);
        for (c, d) in faint.cells.iter().zip(&all.cells) {
            let exact_tie = (c.margin_s - margin_s).abs() < 1e-12;
            assert!(exact_tie || (c.p_first - d.p_first).abs() < 1e-9, "{c:?} vs {d:?}");
        }
    }
}

#[test]
fn each_opponent_counts_with_its_own_spread_where_it_arrives() {
    let s = Scene::new();
    let params = ReachParams { action_s: 0.5, ..ReachParams::default() };
    let at = |found: &ReachFirst, col: usize| {
        found.cells.iter().find(|c| c.col == col).map(|c| c.p_first).unwrap()
    };
    let calm_b = s.noisy([0.45, 0.45, 0.05], &params, Rule::Probabilistic);
    let wild_b = s.noisy([0.45, 0.45, 2.0], &params, Rule::Probabilistic);
    assert!(at(&calm_b, 1) != at(&wild_b, 1), "B is the threat at x = 1");
    // B's map does not cover x = 0 or x = 4, and it cannot reach x = 3.
    for col in [0, 3, 4] {
        assert_eq!(at(&calm_b, col), at(&wild_b, col), "x = {col}");
    }
    let mut chances = chances(&calm_b);
    chances.sort_by_key(|&(col, _)| col);
    assert!(chances.iter().all(|&(_, p)| (0.0..=1.0).contains(&p)));
    let err = reach_first_noisy(
        Noisy { actor: s.agent(), spread_s: 0.45 },
        &[Noisy { actor: s.opponents()[0], spread_s: f64::NAN }],
        &params,
        Rule::Probabilistic,
    )
    .unwrap_err();
    assert!(matches!(&err, QueryError::NonFinite { what, .. } if what.contains("opponent 0")));
    let err = reach_first_noisy(
        Noisy { actor: s.agent(), spread_s: 11.0 },
        &[],
        &params,
        Rule::Probabilistic,
    )
    .unwrap_err();
    assert!(matches!(err, QueryError::TooLong { .. }), "{err}");
}

#[test]
fn chance_render_shows_p_first_and_the_best_cell() {
    let s = Scene::new();
    let params = ReachParams { action_s: 1.0, ..ReachParams::default() };
    let found = s.noisy([0.45; 3], &params, Rule::Probabilistic);
    let poses: Vec<GroundPose> = s.opponents().iter().map(|o| o.pose).collect();
    let chance = ChanceMap::new(s.agent(), &poses, &found);
    assert_eq!(chance.p_first[5], None, "the agent cannot get to x = 5");
    assert_eq!((chance.p_first[3], chance.best), (Some(1.0), Some((3, 0))));
    let panel = ChancePanel { title: "p_first", chance: &chance, obstacles: &[] };
    let mut bytes = Vec::new();
    render_chance(&panel, &mut bytes).expect("renders");
    let image = decode(&bytes);
    let cell = render::cell_px([&chance.grid]);
    assert_eq!((image.0, image.1), (24 + 6 * cell + PANEL_GAP_PX + 80, 24 + 28 + cell + 28));
    let bright = |c: [u8; 3]| c.iter().map(|&v| u32::from(v)).sum::<u32>();
    let inside = |col: usize| pixel(&image, 12 + col * cell + cell / 2, 12 + 28 + 6);
    assert!(bright(inside(3)) > bright(inside(2)), "sure is brighter than a coin flip");
    assert_eq!(pixel(&image, 12 + 3 * cell + 1, 12 + 28 + 1), INK, "the best cell is boxed");
    assert_ne!(pixel(&image, 12 + 2 * cell + 1, 12 + 28 + 1), INK);
    assert!([UNREACHABLE, HATCH].contains(&pixel(&image, 12 + 5 * cell + 3, 12 + 28 + 3)));
    let short = ChanceMap { p_first: vec![None; 2], ..chance.clone() };
    let bad = ChancePanel { chance: &short, ..panel };
    assert!(matches!(render_chance(&bad, &mut Vec::new()), Err(RenderError::Map(_))));
}
