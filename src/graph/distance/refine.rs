//! The exact f64 re-check of the pairs the f32 screen passed: each is
//! recomputed with [`Windows::distance`], thresholded, and kept only if no
//! exact neighbour is lower. The screen's error bound guarantees that no
//! true candidate was dropped before this; this makes the result exact.

use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;

use super::candidates::{Candidate, Kept, Screened};
use super::tile::Packed;
use super::{NEIGHBOURS, Windows};
use crate::control::{Control, Interrupted, Phase};

/// Screened pairs re-checked in f64 between two checks of the control.
const REFINE_CHUNK: usize = 4096;

impl Windows<'_> {
    /// The f64 verdict on every screened pair, in parallel chunks.
    pub(super) fn refine(
        &self,
        kept: &[Kept],
        packed: &Packed,
        threshold: f64,
        control: &Control,
    ) -> Result<Vec<Candidate>, Interrupted> {
        let slack = |s: &Screened| packed.slack[s.a as usize] + packed.slack[s.b as usize];
        let chunks = kept.len().div_ceil(REFINE_CHUNK).max(1) as f64;
        let done = AtomicUsize::new(0);
        control.report(Phase::Refine, 0.0);
        let found: Vec<Vec<Candidate>> = kept
            .par_chunks(REFINE_CHUNK)
            .map(|chunk| {
                control.check()?;
                let out = chunk
                    .iter()
                    .filter(|k| f64::from(k.pair.d - slack(&k.pair)) <= threshold)
                    .filter_map(|k| self.confirm(k, threshold))
                    .collect();
                let finished = done.fetch_add(1, Ordering::Relaxed) + 1;
                control.report(Phase::Refine, finished as f64 / chunks);
                Ok(out)
            })
            .collect::<Result<_, Interrupted>>()?;
        Ok(found.into_iter().flatten().collect())
    }

    /// The f64 verdict on a screened pair: within the threshold and a
    /// local minimum among its exact neighbours. Neighbours go lowest f32
    /// bound first: for a pair that is no minimum, that one is almost
    /// always lower, and one exact neighbour settles it. The alignment is
    /// computed for the pairs that pass only, from the sums their distance
    /// came from.
    fn confirm(&self, kept: &Kept, threshold: f64) -> Option<Candidate> {
        let (a, b) = (kept.pair.a as usize, kept.pair.b as usize);
        let (d, sums) = self.distance_and_sums(a, b);
        if d > threshold {
            return None;
        }
        let mut order: [usize; 8] = std::array::from_fn(|i| i);
        order.sort_unstable_by(|&i, &j| kept.floors[i].total_cmp(&kept.floors[j]));
        let lower = |&i: &usize| {
            f64::from(kept.floors[i]) < d
                && self
                    .neighbour(a, b, NEIGHBOURS[i])
                    .is_some_and(|(x, y)| self.distance(x.min(y), x.max(y)) < d)
        };
        if order.iter().any(lower) {
            return None;
        }
        Some(Candidate { a, b, alignment: self.aligned(a, b, sums) })
    }
}
