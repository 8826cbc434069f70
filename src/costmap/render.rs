//! PNG heat maps of cost maps, like the paper's figures 4 and 5, so people
//! can see asymmetry (a runner turns left faster than right) at a glance.
//!
//! Picture conventions: each cell is a square block; the map's +y is *up*
//! (row 0, the lowest y, is the bottom block row) and +x is right, so with
//! the agent facing right (+x) its left is up, as on a map. Seconds use a
//! viridis-like ramp with *fast = bright yellow* and slow = dark purple,
//! shared by all panels of one picture; unreachable cells are mid grey
//! with a light diagonal hatch; the start cell carries a crimson dot in a
//! white ring and a tick toward +x, the way it faces. Difference maps use
//! a diverging ramp: blue where the agent gets there first, red where an
//! opponent does, qualifying reach-first cells boxed in black, opponents
//! as black dots. Pictures of `p_first` (probabilistic reach first) run
//! the same viridis ramp from 0 (dark) to 1 (bright), the best cell
//! boxed; a path over a map ([`render_tracks`]) uses the seconds ramp.
//! Text is the public-domain 8×8 bitmap font of `font8x8`.

// The capability sheet draws beside the maps with these.
pub(crate) mod canvas;
mod chance;
pub(crate) mod scale;
mod situation;
mod track;

use std::io::Write;

use thiserror::Error;

use super::embed::{QueryError, check_map, local_point};
use super::grid::{CostMap, GridSpec};
use super::obstacles::{Environment, Obstacle};
use super::raster::LocalRaster;
use super::reach::DifferenceMap;
use canvas::Canvas;
pub use canvas::{MAX_SIDE_PX, Rgb};
pub use chance::{ChancePanel, render_chance};
use scale::{DIVERGING, VIRIDIS, ramp, ticks, unit};
pub use situation::reach_picture;
pub use track::{TrackPanel, render_tracks};

pub const BACKGROUND: Rgb = [255, 255, 255];
pub const INK: Rgb = [20, 20, 20];
pub const UNREACHABLE: Rgb = [128, 128, 128];
pub const HATCH: Rgb = [168, 168, 168];
pub const MARKER: Rgb = [220, 20, 60];
pub const OBSTACLE: Rgb = [0, 0, 0];
/// Gap between panels, pixels.
pub const PANEL_GAP_PX: usize = 16;

const MARGIN: usize = 12;
const TITLE_H: usize = 28;
const BAR_W: usize = 16;
const LABEL_W: usize = 64;
const FOOTER_H: usize = 28;
const TARGET_PX: usize = 320;

/// One cost map to draw, with its title and obstacle outlines (closed
/// polygons in the map's local frame, meters).
#[derive(Debug, Clone, Copy)]
pub struct Panel<'a> {
    pub title: &'a str,
    pub map: &'a CostMap,
    pub obstacles: &'a [Vec<(f64, f64)>],
}

/// A reach-first picture: who gets where first, and the qualifying cells
/// as `(col, row)` (e.g. from [`ReachCell`](super::reach::ReachCell)).
#[derive(Debug, Clone, Copy)]
pub struct DifferencePanel<'a> {
    pub title: &'a str,
    pub diff: &'a DifferenceMap,
    pub qualifying: &'a [(usize, usize)],
    pub obstacles: &'a [Vec<(f64, f64)>],
}

#[derive(Debug, Error)]
pub enum RenderError {
    #[error("nothing to draw: no panels")]
    NoPanels,
    #[error(transparent)]
    Map(#[from] QueryError),
    #[error("picture would be {width}×{height} px, over the {MAX_SIDE_PX} px limit")]
    TooLarge { width: usize, height: usize },
    #[error("{what}: {points} path points but {differences} differences")]
    PathShape { what: String, points: usize, differences: usize },
    #[error("PNG encoding: {0}")]
    Png(#[from] png::EncodingError),
}

/// Side of one cell's block in pixels for a picture of these grids: a
/// panel comes out about 320 px across (a 10×10 map gets 32 px cells).
#[must_use]
pub fn cell_px<'a>(grids: impl IntoIterator<Item = &'a GridSpec>) -> usize {
    let cells = grids.into_iter().map(|g| g.cells_x.max(g.cells_y)).max();
    TARGET_PX.div_ceil(cells.unwrap_or(1).max(1)).clamp(1, 64)
}

/// Draws cost maps side by side under one seconds scale and writes a PNG.
/// The picture is `2·12 + Σ(cells_x·cell) + panels·16 + 80` pixels wide.
///
/// # Errors
/// No panels, a malformed map, a picture over [`MAX_SIDE_PX`] a side, or
/// a write failure.
pub fn render_panels(panels: &[Panel<'_>], out: impl Write) -> Result<(), RenderError> {
    panels_canvas(panels, 0, 0)?.0.encode(out)
}

/// The picture of [`render_panels`] before encoding, at least `min_width`
/// pixels wide and `extra_height` taller, that room below the maps left
/// blank for the caller; returns the canvas and the room's top row.
///
/// # Errors
/// Seconds to the cell at `index` of `map`, `None` when unreached.
fn reached_seconds(map: &CostMap, index: usize) -> Option<f64> {
    map.frames.get(index).map(|f| f / map.fps).filter(|s| s.is_finite())
}

/// The lowest and highest reached seconds over `maps`, one scale for
/// panels drawn side by side; `(0, 0)` when none is reached.
fn seconds_range<'a>(maps: impl Iterator<Item = &'a CostMap>) -> (f64, f64) {
    let reached = maps.flat_map(|m| (0..m.frames.len()).filter_map(|i| reached_seconds(m, i)));
    let (lo, hi) =
        reached.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| (lo.min(s), hi.max(s)));
    if lo <= hi { (lo, hi) } else { (0.0, 0.0) }
}

/// As [`render_panels`], but for writing.
pub(crate) fn panels_canvas(
    panels: &[Panel<'_>],
    extra_height: usize,
    min_width: usize,
) -> Result<(Canvas, usize), RenderError> {
    for p in panels {
        check_map(p.title, p.map)?;
    }
    let (lo, hi) = seconds_range(panels.iter().map(|p| p.map));
    let colour = |s: f64| ramp(&VIRIDIS, 1.0 - unit(s, lo, hi));
    let grids: Vec<GridSpec> = panels.iter().map(|p| p.map.grid).collect();
    let mut sheet = Sheet::new(&grids, extra_height, min_width)?;
    for (i, p) in panels.iter().enumerate() {
        let at = sheet.panel_origin(i);
        let g = &p.map.grid;
        sheet.draw_cells(at, g, |index| reached_seconds(p.map, index).map(colour));
        sheet.draw_obstacles(at, g, p.obstacles);
        sheet.draw_start(at, g);
        sheet.draw_title(at, g.cells_x, p.title);
    }
    sheet.draw_bar(lo, hi, "sec", false, colour);
    let room = MARGIN + TITLE_H + sheet.map_h + MARGIN;
    Ok((sheet.canvas, room))
}

/// Draws a reach-first difference map (see [`DifferenceMap`]) with its
/// diverging scale (symmetric about 0 s, ±∞ at the ends) and writes a PNG.
///
/// # Errors
/// A difference vector that does not fill its grid, a picture over
/// [`MAX_SIDE_PX`] a side, or a write failure.
pub fn render_difference(panel: &DifferencePanel<'_>, out: impl Write) -> Result<(), RenderError> {
    let d = panel.diff;
    let cells = d.grid.cells_x.checked_mul(d.grid.cells_y);
    if cells != Some(d.diff_s.len()) {
        let (what, costs) = (panel.title.to_owned(), d.diff_s.len());
        return Err(QueryError::MapShape { what, cells, costs }.into());
    }
    let finite = d.diff_s.iter().flatten().filter(|v| v.is_finite());
    let span = finite.fold(0.0_f64, |m, v| m.max(v.abs()));
    let span = if span > 0.0 { span } else { 1.0 };
    let colour = |v: f64| ramp(&DIVERGING, unit(v, -span, span));
    let mut sheet = Sheet::new(std::slice::from_ref(&d.grid), FOOTER_H, 0)?;
    let at = sheet.panel_origin(0);
    let g = &d.grid;
    sheet.draw_cells(at, g, |index| d.diff_s.get(index).copied().flatten().map(colour));
    for &(col, row) in panel.qualifying {
        sheet.draw_box(at, g, col, row);
    }
    sheet.draw_obstacles(at, g, panel.obstacles);
    sheet.draw_dots(at, g, &d.opponents);
    sheet.draw_start(at, g);
    sheet.draw_title(at, g.cells_x, panel.title);
    sheet.draw_bar(-span, span, "sec", true, colour);
    sheet.draw_footer([
        "blue: agent first   red: opponent first",
        "box: reach first   dots: opponents",
    ]);
    sheet.canvas.encode(out)
}

/// The canvas laid out as panels in a row with a scale bar on the right.
struct Sheet {
    canvas: Canvas,
    cell: usize,
    map_h: usize,
    /// Left edge of each panel's map.
    lefts: Vec<usize>,
}

impl Sheet {
    /// Panels for `grids`, `extra_height` pixels of room below them, at
    /// least `min_width` wide.
    fn new(grids: &[GridSpec], extra_height: usize, min_width: usize) -> Result<Self, RenderError> {
        if grids.is_empty() {
            return Err(RenderError::NoPanels);
        }
        let cell = cell_px(grids);
        let mut lefts = Vec::with_capacity(grids.len());
        let mut x = MARGIN;
        for g in grids {
            lefts.push(x);
            x = x.saturating_add(g.cells_x.saturating_mul(cell)).saturating_add(PANEL_GAP_PX);
        }
        let width = x.saturating_add(BAR_W + LABEL_W + MARGIN).max(min_width);
        let map_h = grids.iter().map(|g| g.cells_y.saturating_mul(cell)).max().unwrap_or(0);
        let extra = (2 * MARGIN + TITLE_H).saturating_add(extra_height);
        let canvas = Canvas::new(width, map_h.saturating_add(extra), BACKGROUND)?;
        Ok(Self { canvas, cell, map_h, lefts })
    }

    fn panel_origin(&self, i: usize) -> (usize, usize) {
        (self.lefts.get(i).copied().unwrap_or(MARGIN), MARGIN + TITLE_H)
    }

    /// Top-left pixel of a cell: rows grow upward in the picture.
    fn cell_corner(
        &self,
        at: (usize, usize),
        g: &GridSpec,
        col: usize,
        row: usize,
    ) -> (usize, usize) {
        (at.0 + col * self.cell, at.1 + (g.cells_y - 1 - row) * self.cell)
    }

    /// A thick box just inside a cell (one off the grid draws nothing).
    fn draw_box(&mut self, at: (usize, usize), g: &GridSpec, col: usize, row: usize) {
        if col < g.cells_x && row < g.cells_y {
            let (x, y) = self.cell_corner(at, g, col, row);
            let inner = self.cell.saturating_sub(2);
            self.canvas.frame(x + 1, y + 1, inner, inner, 2, INK);
        }
    }

    /// Local points (meters) as black dots, those inside the panel only.
    fn draw_dots(&mut self, at: (usize, usize), g: &GridSpec, points: &[(f64, f64)]) {
        let cell = self.cell;
        let (w, h) = ((g.cells_x * cell) as f64, (g.cells_y * cell) as f64);
        for &(x, y) in points {
            let (px, py) = self.to_pixel(at, g, x, y);
            if (0.0..w).contains(&(px - at.0 as f64)) && (0.0..h).contains(&(py - at.1 as f64)) {
                self.canvas.disc((px, py), (cell as f64 / 4.0).max(2.0), INK, BACKGROUND);
            }
        }
    }

    /// Two legend lines under the map (the sheet was made with a footer).
    fn draw_footer(&mut self, lines: [&str; 2]) {
        let y = self.canvas.height - MARGIN - FOOTER_H + 8;
        self.canvas.text(MARGIN, y, lines[0], 1, INK);
        self.canvas.text(MARGIN, y + 11, lines[1], 1, INK);
    }

    /// A local point (meters) as a pixel position.
    fn to_pixel(&self, at: (usize, usize), g: &GridSpec, x: f64, y: f64) -> (f64, f64) {
        let cell = self.cell as f64;
        let col = x / g.cell_size_m + g.origin[0] as f64 + 0.5;
        let row = y / g.cell_size_m + g.origin[1] as f64 + 0.5;
        (at.0 as f64 + col * cell, at.1 as f64 + (g.cells_y as f64 - row) * cell)
    }

    /// Every cell as a block of `colour(index)`, hatched grey where `None`.
    fn draw_cells(
        &mut self,
        at: (usize, usize),
        g: &GridSpec,
        colour: impl Fn(usize) -> Option<Rgb>,
    ) {
        let cell = self.cell;
        for row in 0..g.cells_y {
            for col in 0..g.cells_x {
                let (x, y) = self.cell_corner(at, g, col, row);
                if let Some(c) = colour(g.index(col, row)) {
                    self.canvas.fill(x, y, cell, cell, c);
                    continue;
                }
                for yy in y..y + cell {
                    for xx in x..x + cell {
                        let c = if (xx + yy) % 6 == 0 { HATCH } else { UNREACHABLE };
                        self.canvas.put(xx, yy, c);
                    }
                }
            }
        }
        let (w, h) = (g.cells_x * cell + 2, g.cells_y * cell + 2);
        self.canvas.frame(at.0 - 1, at.1 - 1, w, h, 1, INK);
    }

    fn draw_start(&mut self, at: (usize, usize), g: &GridSpec) {
        let [col, row] = g.origin;
        if col < g.cells_x && row < g.cells_y {
            let (x, y) = self.cell_corner(at, g, col, row);
            let half = self.cell as f64 / 2.0;
            let centre = (x as f64 + half, y as f64 + half);
            // A tick toward +x: the way the agent faces.
            let cell = self.cell as f64;
            let rect = (x as f64, y as f64, x as f64 + cell, y as f64 + cell);
            self.canvas.line(centre, (x as f64 + cell - 2.0, centre.1), rect, MARKER);
            self.canvas.disc(centre, (half / 2.0).max(2.0), MARKER, BACKGROUND);
        }
    }

    /// Closed polygons (local meters) as lines clipped to the panel.
    fn draw_obstacles(&mut self, at: (usize, usize), g: &GridSpec, polygons: &[Vec<(f64, f64)>]) {
        let (w, h) = ((g.cells_x * self.cell) as f64, (g.cells_y * self.cell) as f64);
        let rect = (at.0 as f64, at.1 as f64, at.0 as f64 + w - 2.0, at.1 as f64 + h - 2.0);
        for poly in polygons {
            let next = poly.iter().cycle().skip(1);
            for (&a, &b) in poly.iter().zip(next) {
                let (a, b) = (self.to_pixel(at, g, a.0, a.1), self.to_pixel(at, g, b.0, b.1));
                self.canvas.line(a, b, rect, OBSTACLE);
            }
        }
    }

    /// The title centred over the panel, shrunk then cut to fit.
    fn draw_title(&mut self, at: (usize, usize), cells_x: usize, title: &str) {
        let room = cells_x * self.cell;
        let scale = if title.chars().count() * 16 <= room { 2 } else { 1 };
        let shown: String = title.chars().take(room / (8 * scale)).collect();
        let x = at.0 + (room - shown.chars().count() * 8 * scale) / 2;
        self.canvas.text(x, MARGIN + (TITLE_H - 8 * scale) / 2 - 2, &shown, scale, INK);
    }

    /// A vertical colour bar right of the panels, `hi` at the top, with
    /// labelled ticks in the bar's `label` unit (`signed`: positive ones with a `+`).
    fn draw_bar(
        &mut self,
        lo: f64,
        hi: f64,
        label: &str,
        signed: bool,
        colour: impl Fn(f64) -> Rgb,
    ) {
        let x = self.canvas.width - MARGIN - LABEL_W - BAR_W;
        let (top, h) = (MARGIN + TITLE_H, self.map_h.max(2));
        for dy in 0..h {
            let v = hi - (hi - lo) * dy as f64 / (h - 1) as f64;
            self.canvas.fill(x, top + dy, BAR_W, 1, colour(v));
        }
        self.canvas.frame(x - 1, top - 1, BAR_W + 2, h + 2, 1, INK);
        let (values, decimals) = ticks(lo, hi);
        for v in values {
            let y = top + ((1.0 - unit(v, lo, hi)) * (h - 1) as f64).round() as usize;
            self.canvas.fill(x + BAR_W, y, 4, 1, INK);
            let label = if signed && v > 0.0 {
                format!("+{v:.decimals$}")
            } else {
                format!("{v:.decimals$}")
            };
            self.canvas.text(x + BAR_W + 6, y.saturating_sub(4), &label, 1, INK);
        }
        self.canvas.text(x, MARGIN + (TITLE_H - 8) / 2 - 2, label, 1, INK);
    }
}

/// Most occupied raster cells a picture outlines: a wall of a ROS map is
/// drawn cell by cell, and a picture needs no more than fill its panel.
const MAX_RASTER_OUTLINES: usize = 40_000;

/// Obstacle and terrain-zone outlines in the agent's local frame, for
/// pictures of maps on `grid`: polygons, zones, and the occupied cells of
/// any raster that lie on the grid (or near it).
#[must_use]
pub fn outlines(environment: Option<&Environment>, grid: &GridSpec) -> Vec<Vec<(f64, f64)>> {
    let Some(env) = environment else { return Vec::new() };
    let local = |p: &[f64; 2]| local_point(env.start, (p[0], p[1]));
    let obstacles = env.obstacles.iter().filter_map(|o| match o {
        Obstacle::Polygon(poly) => Some(poly),
        Obstacle::Cells(_) | Obstacle::Raster(_) => None,
    });
    let mut out: Vec<Vec<(f64, f64)>> = obstacles
        .chain(env.zones.iter().map(|z| &z.polygon))
        .map(|poly| poly.vertices.iter().map(local).collect())
        .collect();
    // The farthest a grid corner is from the agent, whatever its cell.
    let side = grid.cells_x.max(grid.cells_y) as f64 * grid.cell_size_m;
    for o in &env.obstacles {
        if let Obstacle::Raster(raster) = o {
            let room = MAX_RASTER_OUTLINES.saturating_sub(out.len());
            let near = LocalRaster::new(raster, env.start).outlines(env.start, side * 1.5, room);
            out.extend(near);
        }
    }
    out
}
