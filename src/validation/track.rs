//! The held-out human's side of a validation: where the performer's root
//! went while doing the behavior, in the frame of the pose they started
//! it from, and when they first entered each cell of the map's grid.

use crate::costmap::GridSpec;
use crate::mocap::Clip;

/// Cells the human entered before this many seconds are not compared:
/// around the start both times are fractions of a second, so their ratio
/// is noise, and the map starts from any state of the behavior while the
/// human starts from one.
pub const SETTLE_S: f64 = 1.0;

/// The root's ground path over the first segment of a clip labelled with
/// the behavior, in the local frame of its first pose (agent at the
/// origin facing +x, +y to its left), with seconds from that pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// Source frame the segment starts at.
    pub start_frame: usize,
    /// `(x, y, seconds)` per source frame of the segment.
    pub points: Vec<(f64, f64, f64)>,
}

impl Track {
    /// The track of `behavior` in `clip`, labelled by its own labels plus
    /// `extra` (labels for the whole clip); `None` if no frame has it.
    ///
    /// The segment is the first run of consecutive frames labelled with
    /// the behavior: what follows it is some other motion.
    #[must_use]
    pub fn of(clip: &Clip, extra: &[String], behavior: &str) -> Option<Track> {
        let poses = &clip.poses.trajectory.poses;
        let whole = extra.iter().any(|l| l == behavior);
        let bits = clip.labels.frame_bits(poses.len(), |l| u64::from(l == behavior));
        let labelled = |f: &usize| whole || bits[*f] != 0;
        let start = (0..poses.len()).find(labelled)?;
        let end = (start..poses.len()).find(|f| !labelled(f)).unwrap_or(poses.len());
        let origin = poses[start];
        let fps = clip.poses.fps;
        let points = (start..end)
            .map(|f| {
                let local = origin.relative(poses[f]);
                (local.x, local.y, (f - start) as f64 / fps)
            })
            .collect();
        Some(Track { start_frame: start, points })
    }

    /// Seconds from the start to the last point.
    #[must_use]
    pub fn duration_s(&self) -> f64 {
        self.points.last().map_or(0.0, |p| p.2)
    }

    /// The first time the root entered each cell of `grid` it reached at
    /// least [`SETTLE_S`] in, as `(cell index, seconds)` by cell index;
    /// points off the grid are ignored.
    ///
    /// # Complexity
    /// O(points + cells): one pass and one slot per cell (the grid is
    /// bounded by the map limits before it gets here).
    #[must_use]
    pub fn first_arrivals(&self, grid: &GridSpec) -> Vec<(usize, f64)> {
        let mut first = vec![f64::INFINITY; grid.len()];
        for &(x, y, t) in &self.points {
            if let Some((col, row)) = grid.cell_of(x, y) {
                let slot = &mut first[grid.index(col, row)];
                *slot = slot.min(t);
            }
        }
        first.into_iter().enumerate().filter(|(_, t)| t.is_finite() && *t >= SETTLE_S).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_straight_line_enters_each_cell_once_and_settles_after_a_second() {
        let track = Track {
            start_frame: 0,
            points: (0..=40).map(|k| (k as f64 * 0.1, 0.0, k as f64 * 0.1)).collect(),
        };
        let grid = GridSpec::square(5.0, 5);
        let arrivals = track.first_arrivals(&grid);
        // Cells centred on x = 1, 2 are entered at 0.5 s and 1.5 s; only
        // the second settles. Past x = 2.5 the path leaves the grid.
        assert_eq!(arrivals.len(), 1, "{arrivals:?}");
        let (index, t) = arrivals[0];
        assert_eq!(index, grid.index(4, 2));
        assert!((t - 1.5).abs() < 1e-9, "{t}");
    }
}
