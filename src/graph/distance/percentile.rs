//! Percentile thresholds from a deterministic sample of window pairs,
//! each computed exactly with [`Windows::pair`]. Why not from the
//! distance pass: a threshold must be known before the pass so the
//! screen can apply it (one pass per block of a mixed class, each with
//! its own threshold), and a sample this size costs a fraction of a pass.

use rayon::prelude::*;

use super::candidates::PERCENTILE_SAMPLE;
use super::{DistanceError, Windows};
use crate::control::Control;

/// Rows of the pair matrix sampled between two checks of the control.
const ROWS_PER_CHECK: usize = 256;

/// A fixed pseudo-random hash of a pair, for the uniform sample.
fn pair_hash(a: usize, b: usize) -> u64 {
    let mut z = ((a as u64) << 32 ^ b as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Windows<'_> {
    /// The nearest-rank `p`-th percentile (`0 ≤ p ≤ 100`) of `D` over the
    /// allowed pairs `a < b`: exact when there are at most
    /// [`PERCENTILE_SAMPLE`] of them, else the exact percentile of every
    /// `step`-th allowed pair of each row (from a hashed per-row offset),
    /// about that many in all. 0 when there are no pairs.
    ///
    /// # Complexity
    /// `O(min(pairs, PERCENTILE_SAMPLE) · WS · J)`, in parallel over rows.
    ///
    /// # Errors
    /// [`DistanceError::Interrupted`] when `control` says stop.
    pub fn percentile(&self, p: f64, control: &Control) -> Result<f64, DistanceError> {
        let step = self.allowed_pairs().div_ceil(PERCENTILE_SAMPLE).max(1) as usize;
        let n = self.len();
        let clip_end = self.clip_ends();
        let chunks: Vec<Vec<f64>> = (0..n.div_ceil(ROWS_PER_CHECK))
            .into_par_iter()
            .map(|chunk| {
                control.check()?;
                let rows = chunk * ROWS_PER_CHECK..((chunk + 1) * ROWS_PER_CHECK).min(n);
                let mut values = Vec::new();
                for a in rows {
                    // The allowed b > a: all from one window on, or from
                    // the next clip if a's ends sooner.
                    let start = (a + self.window).min(clip_end[a]);
                    let offset = (pair_hash(a, 0) % step as u64) as usize;
                    let from = start + (step - (start + offset) % step) % step;
                    values.extend((from..n).step_by(step).map(|b| self.distance(a, b)));
                }
                Ok(values)
            })
            .collect::<Result<_, DistanceError>>()?;
        let mut values: Vec<f64> = chunks.into_iter().flatten().collect();
        if values.is_empty() {
            return Ok(0.0);
        }
        let rank = ((p / 100.0 * values.len() as f64).ceil() as usize).clamp(1, values.len());
        Ok(*values.select_nth_unstable_by(rank - 1, f64::total_cmp).1)
    }
}
