//! The picture of one validated clip: the map under test and the
//! grassfire map side by side, each with the held-out path drawn over it
//! and coloured by `t_h − t_m` of the cell it crosses (red where the human
//! beat the map).

use std::io::Write;

use super::{ClipResult, Comparison};
use crate::costmap::CostMap;
use crate::costmap::render::{RenderError, TrackPanel, render_tracks};

/// What the path's colours mean, under the picture.
const LEGEND: &str = "red: human beat map   black: first 1 s";

/// Writes `result`'s picture as PNG; `algorithm` names the map under test
/// in its panel's title.
///
/// # Errors
/// As [`render_tracks`].
pub fn render(
    result: &ClipResult,
    behavior: &str,
    algorithm: &str,
    out: impl Write,
) -> Result<(), RenderError> {
    let path: Vec<(f64, f64)> = result.track.points.iter().map(|&(x, y, _)| (x, y)).collect();
    let differences = |map: &CostMap, comparisons: &[Comparison]| -> Vec<Option<f64>> {
        let mut by_cell = vec![None; map.grid.len()];
        for c in comparisons {
            if let Some(slot) = by_cell.get_mut(c.cell) {
                *slot = Some(c.difference_s());
            }
        }
        path.iter()
            .map(|&(x, y)| {
                let (col, row) = map.grid.cell_of(x, y)?;
                by_cell[map.grid.index(col, row)]
            })
            .collect()
    };
    let map_differences = differences(&result.map, &result.comparisons);
    let grassfire_differences = differences(&result.grassfire, &result.grassfire_comparisons);
    let title = format!("{} {behavior} {algorithm}", result.clip);
    let baseline = format!("{} grassfire", result.clip);
    let panels = [
        TrackPanel { title: &title, map: &result.map, path: &path, difference_s: &map_differences },
        TrackPanel {
            title: &baseline,
            map: &result.grassfire,
            path: &path,
            difference_s: &grassfire_differences,
        },
    ];
    render_tracks(&panels, LEGEND, out)
}
