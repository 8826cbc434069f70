//! The picture of probabilistic reach first: `p_first` per cell on a fixed
//! 0..1 scale (so pictures of different situations compare), the cells the
//! agent cannot reach hatched, the best cell boxed, opponents as dots.

use std::io::Write;

use super::scale::{VIRIDIS, ramp};
use super::{FOOTER_H, RenderError, Sheet};
use crate::costmap::embed::QueryError;
use crate::costmap::reach::ChanceMap;

/// A `p_first` picture, with obstacle outlines in the agent's local frame.
#[derive(Debug, Clone, Copy)]
pub struct ChancePanel<'a> {
    pub title: &'a str,
    pub chance: &'a ChanceMap,
    pub obstacles: &'a [Vec<(f64, f64)>],
}

/// Draws a [`ChanceMap`] with its 0..1 scale and legend and writes a PNG.
///
/// # Errors
/// A `p_first` vector that does not fill its grid, a picture over
/// [`MAX_SIDE_PX`](super::MAX_SIDE_PX) a side, or a write failure.
pub fn render_chance(panel: &ChancePanel<'_>, out: impl Write) -> Result<(), RenderError> {
    let c = panel.chance;
    let g = &c.grid;
    let cells = g.cells_x.checked_mul(g.cells_y);
    if cells != Some(c.p_first.len()) {
        let (what, costs) = (panel.title.to_owned(), c.p_first.len());
        return Err(QueryError::MapShape { what, cells, costs }.into());
    }
    let colour = |p: f64| ramp(&VIRIDIS, p);
    let mut sheet = Sheet::new(std::slice::from_ref(g), FOOTER_H, 0)?;
    let at = sheet.panel_origin(0);
    sheet.draw_cells(at, g, |index| c.p_first.get(index).copied().flatten().map(colour));
    if let Some((col, row)) = c.best {
        sheet.draw_box(at, g, col, row);
    }
    sheet.draw_obstacles(at, g, panel.obstacles);
    sheet.draw_dots(at, g, &c.opponents);
    sheet.draw_start(at, g);
    sheet.draw_title(at, g.cells_x, panel.title);
    sheet.draw_bar(0.0, 1.0, "p_first", false, colour);
    sheet.draw_footer([
        "bright: agent surely first   grey: agent cannot reach",
        "box: best (p_first x score)   dots: opponents",
    ]);
    sheet.canvas.encode(out)
}
