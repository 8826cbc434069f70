//! The two figures a validation reports for a map against a human:
//! violations (the human did what the map calls impossible) and
//! tightness (how close the map's bound is to what the human did).

use crate::costmap::CostMap;
use crate::stats::median;

/// A human arrival counts as a violation when it beats this share of the
/// map's time: 10% slack for the map's discretization (cells, lattice,
/// heading bins) and the blend of transitions.
pub const VIOLATION_SHARE: f64 = 0.9;

/// One comparison of a human's first arrival in a cell with a map's time
/// there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Comparison {
    pub cell: usize,
    /// The human's first arrival, seconds.
    pub human_s: f64,
    /// The map's time, `None` where it calls the cell unreachable.
    pub map_s: Option<f64>,
}

impl Comparison {
    /// Whether the human beat the map: `t_h < 0.9 t_m`, or any arrival
    /// where the map says unreachable.
    #[must_use]
    pub fn is_violation(&self) -> bool {
        self.map_s.is_none_or(|m| self.human_s < VIOLATION_SHARE * m)
    }

    /// `t_h / t_m`, where the map reaches the cell in a positive time.
    #[must_use]
    pub fn ratio(&self) -> Option<f64> {
        self.map_s.filter(|m| *m > 0.0).map(|m| self.human_s / m)
    }

    /// `t_h − t_m` (seconds; negative where the human was faster),
    /// `-∞` where the map says unreachable.
    #[must_use]
    pub fn difference_s(&self) -> f64 {
        self.map_s.map_or(f64::NEG_INFINITY, |m| self.human_s - m)
    }
}

/// Compares first arrivals `(cell index, seconds)` with `map`.
#[must_use]
pub fn compare(arrivals: &[(usize, f64)], map: &CostMap) -> Vec<Comparison> {
    arrivals
        .iter()
        .map(|&(cell, human_s)| {
            let frames = map.frames.get(cell).copied().unwrap_or(f64::INFINITY);
            let map_s = frames.is_finite().then(|| frames / map.fps);
            Comparison { cell, human_s, map_s }
        })
        .collect()
}

/// Violations and ratios accumulated over cells, of one clip or pooled
/// over all of them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tally {
    pub cells: usize,
    pub violations: usize,
    /// `t_h / t_m` of every cell the map reaches.
    pub ratios: Vec<f64>,
}

impl Tally {
    #[must_use]
    pub fn of(comparisons: &[Comparison]) -> Self {
        let mut tally = Tally::default();
        tally.add(comparisons);
        tally
    }

    pub fn add(&mut self, comparisons: &[Comparison]) {
        self.cells += comparisons.len();
        self.violations += comparisons.iter().filter(|c| c.is_violation()).count();
        self.ratios.extend(comparisons.iter().filter_map(Comparison::ratio));
    }

    pub fn merge(&mut self, other: &Tally) {
        self.cells += other.cells;
        self.violations += other.violations;
        self.ratios.extend_from_slice(&other.ratios);
    }

    #[must_use]
    pub fn figures(&self) -> Figures {
        let violations =
            if self.cells == 0 { 0.0 } else { self.violations as f64 / self.cells as f64 };
        Figures { violations, tightness: median(self.ratios.iter().copied()) }
    }
}

/// What is reported for one map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Figures {
    /// Share of compared cells that are violations, in `[0, 1]`.
    pub violations: f64,
    /// Median `t_h / t_m` over the cells the map reaches; `None` if it
    /// reaches none of them. Above 1: the human took longer than the map's
    /// bound.
    pub tightness: Option<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unreachable_cells_violate_and_give_no_ratio() {
        let c = |human_s, map_s| Comparison { cell: 0, human_s, map_s };
        assert!(c(1.0, None).is_violation());
        assert!(c(0.89, Some(1.0)).is_violation());
        assert!(!c(0.9, Some(1.0)).is_violation());
        let tally =
            Tally::of(&[c(2.0, None), c(2.0, Some(1.0)), c(3.0, Some(2.0)), c(1.0, Some(2.0))]);
        assert_eq!((tally.cells, tally.violations), (4, 2));
        let figures = tally.figures();
        assert_eq!(figures.violations, 0.5);
        assert_eq!(figures.tightness, Some(1.5));
        assert_eq!(Tally::default().figures(), Figures { violations: 0.0, tightness: None });
    }
}
