//! The report on one PNG sheet: each behavior's reach map side by side
//! (the cost-map heat maps, one seconds scale), under them the speed and
//! turn-rate envelopes as bars on shared axes, each behavior's areas and
//! asymmetry, and the dropped clips listed, so one glance says whether a
//! capture covers the agent.

use std::io::Write;

use super::report::{ASYMMETRY_M, BehaviorReport, GraphReport};
use crate::costmap::render::canvas::Canvas;
use crate::costmap::render::scale::{ticks, unit};
use crate::costmap::render::{BACKGROUND, INK, MARKER, Panel, RenderError, panels_canvas};

const MARGIN: usize = 12;
const LINE_H: usize = 12;
/// Room left of a chart for the behavior names.
const NAME_W: usize = 88;
const ROW_H: usize = 14;
/// A chart's title above and tick labels below its rows.
const CHART_EXTRA_H: usize = 2 * LINE_H + 8;
const MIN_WIDTH: usize = 640;
const AXIS: [u8; 3] = [150, 150, 150];

/// A behavior's envelope on a chart: min, median, max.
type Bar = (String, Option<[f64; 3]>);

/// Draws `report` as a PNG sheet.
///
/// # Errors
/// A sheet over the picture limit, or a write failure.
pub fn render_sheet(report: &GraphReport, out: impl Write) -> Result<(), RenderError> {
    let titles: Vec<String> = report
        .behaviors
        .iter()
        .filter_map(|b| {
            let map = b.reach_map.as_ref()?;
            let side = map.grid.cell_size_m * map.grid.cells_x as f64;
            Some(format!("{} {side:.0} m", b.behavior))
        })
        .collect();
    let panels: Vec<Panel<'_>> = report
        .behaviors
        .iter()
        .filter_map(|b| b.reach_map.as_ref())
        .zip(&titles)
        .map(|(map, title)| Panel { title, map, obstacles: &[] })
        .collect();
    let speed: Vec<Bar> = bars(report, |b| b.envelopes.map(|e| e.speed_mps));
    let turn: Vec<Bar> = bars(report, |b| b.envelopes.map(|e| e.turn_rate_rad_per_s));
    let chart_h = |bars: &[Bar]| CHART_EXTRA_H + bars.len() * ROW_H;
    // Room for the text as the narrowest sheet wraps it; it is drawn
    // wrapped to the sheet's real width (no more lines).
    let text = text_lines(report);
    let columns = |width: usize| (width - 2 * MARGIN) / 8;
    let most_lines = wrap(&text, columns(MIN_WIDTH)).len();
    let extra = chart_h(&speed) + chart_h(&turn) + (most_lines + 1) * LINE_H;
    let (mut canvas, mut y) = if panels.is_empty() {
        (Canvas::new(MIN_WIDTH, extra + 2 * MARGIN, BACKGROUND)?, MARGIN)
    } else {
        panels_canvas(&panels, extra, MIN_WIDTH)?
    };
    let width = canvas.width;
    let lines = wrap(&text, columns(width));
    y = chart(&mut canvas, y, width, "root speed, m/s (0.5 s windows)", &speed, false);
    y = chart(&mut canvas, y, width, "turn rate, rad/s (left +, right -)", &turn, true);
    for line in &lines {
        canvas.text(MARGIN, y, line, 1, INK);
        y += LINE_H;
    }
    canvas.encode(out)
}

fn bars(
    report: &GraphReport,
    envelope: impl Fn(&BehaviorReport) -> Option<super::envelope::Envelope>,
) -> Vec<Bar> {
    let bar = |b: &BehaviorReport| envelope(b).map(|e| [e.min, e.median, e.max]);
    report.behaviors.iter().map(|b| (b.behavior.clone(), bar(b))).collect()
}

/// One row per behavior: a line from min to max with the median as a
/// box, on an axis from 0 (or `-m` when `signed`) to the largest `m`.
/// Returns the row under the chart.
fn chart(
    canvas: &mut Canvas,
    top: usize,
    width: usize,
    title: &str,
    bars: &[Bar],
    signed: bool,
) -> usize {
    canvas.text(MARGIN, top, title, 1, INK);
    let extent = bars.iter().filter_map(|(_, b)| *b).flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    let hi = if extent > 0.0 { extent } else { 1.0 };
    let lo = if signed { -hi } else { 0.0 };
    let (x0, x1) = ((MARGIN + NAME_W) as f64, (width - MARGIN - 24) as f64);
    let px = |v: f64| x0 + unit(v, lo, hi) * (x1 - x0);
    let rows_top = top + LINE_H + 4;
    let rows_bottom = rows_top + bars.len() * ROW_H;
    let rect = (0.0, 0.0, width as f64, canvas.height as f64);
    let (vt, vb) = (rows_top as f64, rows_bottom as f64);
    canvas.line((x0, vb), (x1, vb), rect, AXIS);
    let (values, decimals) = ticks(lo, hi);
    let zero = std::iter::once(0.0).filter(|_| signed);
    for v in values.iter().copied().chain(zero) {
        let x = px(v);
        canvas.line((x, vt), (x, vb), rect, AXIS);
        let label = format!("{v:.decimals$}");
        let lx = (x as usize).saturating_sub(label.len() * 4);
        canvas.text(lx, rows_bottom + 4, &label, 1, INK);
    }
    for (i, (name, bar)) in bars.iter().enumerate() {
        let y = rows_top + i * ROW_H;
        let shown: String = name.chars().take(NAME_W / 8 - 1).collect();
        canvas.text(MARGIN, y + 3, &shown, 1, INK);
        let Some([min, median, max]) = *bar else {
            canvas.text(x0 as usize + 4, y + 3, "cannot loop", 1, MARKER);
            continue;
        };
        let mid = (y + ROW_H / 2) as f64 - 1.0;
        canvas.line((px(min), mid), (px(max), mid), rect, INK);
        for end in [min, max] {
            canvas.fill(px(end) as usize, y + 3, 2, ROW_H - 6, INK);
        }
        canvas.fill((px(median) as usize).saturating_sub(3), y + 2, 7, ROW_H - 4, MARKER);
    }
    rows_bottom + 2 * LINE_H
}

/// Each behavior's figures, then the dropped clips.
fn text_lines(report: &GraphReport) -> Vec<String> {
    let mut lines = vec![format!(
        "{}: {} clips, {} behaviors",
        report.class,
        report.clips.len(),
        report.behaviors.len()
    )];
    for b in &report.behaviors {
        lines.push(behavior_line(b));
    }
    let mut dropped: Vec<String> = report.dropped_clips.clone();
    for b in &report.behaviors {
        let own = b.dropped_clips.iter().filter(|c| !report.dropped_clips.contains(c));
        dropped.extend(own.map(|c| format!("{c} ({})", b.behavior)));
    }
    let dropped = if dropped.is_empty() { "none".to_string() } else { dropped.join(", ") };
    lines.push(format!("dropped clips: {dropped}"));
    lines
}

fn behavior_line(b: &BehaviorReport) -> String {
    if b.reach.is_empty() {
        return format!("{}: cannot loop, no map", b.behavior);
    }
    let areas: Vec<String> = b
        .reach
        .iter()
        .map(|r| format!("{:.0}{}", r.area_m2, if r.clipped { "+" } else { "" }))
        .collect();
    let seconds = |s: Option<f64>| s.map_or("unreachable".to_string(), |s| format!("{s:.2} s"));
    let ratio = b.asymmetry().map_or("n/a".to_string(), |r| format!("{r:.2}"));
    format!(
        "{}: reach 2/5/10 s {} m2{}; {ASYMMETRY_M:.0} m behind {} / ahead {} = {ratio}",
        b.behavior,
        areas.join(" / "),
        if b.reach.iter().any(|r| r.clipped) { " (+ clipped)" } else { "" },
        seconds(b.behind_s),
        seconds(b.ahead_s),
    )
}

/// Lines cut at spaces to at most `width` characters.
fn wrap(lines: &[String], width: usize) -> Vec<String> {
    let mut out = Vec::new();
    for line in lines {
        let mut current = String::new();
        for word in line.split(' ') {
            if !current.is_empty() && current.len() + 1 + word.len() > width {
                out.push(std::mem::take(&mut current));
                current.push_str("  ");
            } else if !current.is_empty() {
                current.push(' ');
            }
            current.push_str(word);
        }
        out.push(current);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::wrap;

    #[test]
    fn wrap_cuts_at_spaces_and_indents() {
        let lines = wrap(&["aaa bbb ccc".to_string()], 7);
        assert_eq!(lines, ["aaa bbb", "  ccc"]);
    }
}
