//! Heat maps with a path drawn over them: where someone actually went, each
//! stretch coloured by how their time there compares with the map's (a
//! validation's held-out human). Maps use the seconds ramp of
//! [`render_panels`](super::render_panels); the path uses the diverging
//! ramp, red where the walker beat the map (negative differences, and
//! cells the map calls unreachable), blue where the map was faster, and
//! ink where nothing was compared.

use std::io::Write;

use super::canvas::Rgb;
use super::scale::{DIVERGING, VIRIDIS, ramp, unit};
use super::{FOOTER_H, INK, MARGIN, RenderError, Sheet, reached_seconds, seconds_range};
use crate::costmap::embed::check_map;
use crate::costmap::grid::CostMap;

/// One map with a path over it. `path` is in the map's local frame,
/// meters; `difference_s[i]` is the signed difference at `path[i]`
/// (`-∞` where the map calls the place unreachable), `None` where none
/// was taken.
#[derive(Debug, Clone, Copy)]
pub struct TrackPanel<'a> {
    pub title: &'a str,
    pub map: &'a CostMap,
    pub path: &'a [(f64, f64)],
    pub difference_s: &'a [Option<f64>],
}

/// Draws the panels side by side under one seconds scale, each with its
/// path, and a footer with the path's diverging scale (symmetric about 0,
/// spanning the largest finite difference) and `legend` (what the path's
/// colours mean), and writes a PNG.
///
/// # Errors
/// As [`render_panels`](super::render_panels); a path and differences of
/// different lengths are a malformed panel.
pub fn render_tracks(
    panels: &[TrackPanel<'_>],
    legend: &str,
    out: impl Write,
) -> Result<(), RenderError> {
    for p in panels {
        check_map(p.title, p.map)?;
        if p.path.len() != p.difference_s.len() {
            return Err(RenderError::PathShape {
                what: p.title.to_owned(),
                points: p.path.len(),
                differences: p.difference_s.len(),
            });
        }
    }
    let (lo, hi) = seconds_range(panels.iter().map(|p| p.map));
    let colour = |s: f64| ramp(&VIRIDIS, 1.0 - unit(s, lo, hi));
    let finite = panels.iter().flat_map(|p| p.difference_s.iter().flatten());
    let span = finite.filter(|d| d.is_finite()).fold(0.0_f64, |m, d| m.max(d.abs()));
    let span = if span > 0.0 { span } else { 1.0 };
    let path_colour = |d: Option<f64>| d.map_or(INK, |d| ramp(&DIVERGING, unit(d, -span, span)));

    let grids: Vec<_> = panels.iter().map(|p| p.map.grid).collect();
    let mut sheet = Sheet::new(&grids, FOOTER_H, 0)?;
    for (i, p) in panels.iter().enumerate() {
        let at = sheet.panel_origin(i);
        let g = p.map.grid;
        sheet.draw_cells(at, &g, |index| reached_seconds(p.map, index).map(colour));
        let (w, h) = ((g.cells_x * sheet.cell) as f64, (g.cells_y * sheet.cell) as f64);
        let rect = (at.0 as f64, at.1 as f64, at.0 as f64 + w - 2.0, at.1 as f64 + h - 2.0);
        let pixels: Vec<(f64, f64)> =
            p.path.iter().map(|&(x, y)| sheet.to_pixel(at, &g, x, y)).collect();
        // A dark casing first, so the path reads on any colour of the ramp.
        for w in pixels.windows(2) {
            for (dx, dy) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
                let shift = |q: (f64, f64)| (q.0 + dx, q.1 + dy);
                sheet.canvas.line(shift(w[0]), shift(w[1]), rect, INK);
            }
        }
        for (k, w) in pixels.windows(2).enumerate() {
            sheet.canvas.line(w[0], w[1], rect, path_colour(p.difference_s[k + 1]));
        }
        sheet.draw_start(at, &g);
        sheet.draw_title(at, g.cells_x, p.title);
    }
    sheet.draw_bar(lo, hi, "sec", false, colour);
    draw_path_scale(&mut sheet, span, legend, |d| path_colour(Some(d)));
    sheet.canvas.encode(out)
}

/// The footer: a horizontal diverging bar from `-span` to `+span` seconds
/// with its ends labelled, then `legend`.
fn draw_path_scale(sheet: &mut Sheet, span: f64, legend: &str, colour: impl Fn(f64) -> Rgb) {
    const BAR_PX: usize = 120;
    let y = sheet.canvas.height - MARGIN - FOOTER_H + 4;
    let low = format!("path -{span:.1}");
    sheet.canvas.text(MARGIN, y + 1, &low, 1, INK);
    let x = MARGIN + 8 * low.len() + 4;
    for dx in 0..BAR_PX {
        let d = -span + 2.0 * span * dx as f64 / (BAR_PX - 1) as f64;
        sheet.canvas.fill(x + dx, y, 1, 10, colour(d));
    }
    sheet.canvas.frame(x - 1, y - 1, BAR_PX + 2, 12, 1, INK);
    sheet.canvas.text(x + BAR_PX + 4, y + 1, &format!("+{span:.1} s"), 1, INK);
    sheet.canvas.text(MARGIN, y + 15, legend, 1, INK);
}
