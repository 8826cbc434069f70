//! Which of a world's polygons a step can touch, found without testing
//! every one. In a world of a hundred boxes, every frame of every walk
//! was tested against all hundred, and a map there took ten times as long
//! as on open ground for the same states.
//!
//! Each polygon's box (its bounding box, widened by how near a step may
//! come: the clearance for walls, nothing for zones) is dealt to the
//! squares of a coarse grid it overlaps. A step's own box covers a square
//! or two, and only the polygons listed there are tested.
//!
//! The answers are those of testing them all. A polygon listed in none of
//! the squares a step's box overlaps has a box that step's box does not
//! meet, and the exact tests reject such a polygon before anything else
//! (see `LocalPolygon::hit_by`). Squares are found by the floor of
//! monotone arithmetic, so two closed intervals that meet have square
//! ranges that meet. A query that is not finite tests every polygon.
//!
//! A polygon whose box spans more than [`MAX_SQUARES`] squares is tested
//! by every query instead, so the lists hold at most that many entries a
//! polygon.

use crate::costmap::grid::floor_i32;

/// Most squares a side.
const MAX_SIDE: usize = 256;
/// Squares are at least this wide, meters: a step spans one or two.
const MIN_SQUARE_M: f64 = 0.5;
/// Most squares one polygon is listed in.
const MAX_SQUARES: usize = 1024;

/// Polygons by the squares their boxes overlap.
#[derive(Debug, Clone, Default)]
pub(crate) struct Nearby {
    origin: [f64; 2],
    inv: f64,
    dims: [i32; 2],
    /// Square `s`'s polygons are `listed[starts[s]..starts[s + 1]]`.
    starts: Vec<u32>,
    listed: Vec<u32>,
    /// Polygons too large to list: every query tests them.
    everywhere: Vec<u32>,
    polygons: usize,
}

impl Nearby {
    /// The index of polygons whose boxes are `boxes` (`[lo, hi]`, finite).
    pub(crate) fn new(boxes: &[[[f64; 2]; 2]]) -> Self {
        let polygons = boxes.len();
        let Some(&[first_lo, first_hi]) = boxes.first() else { return Self::default() };
        let (mut lo, mut hi) = (first_lo, first_hi);
        for [a, b] in boxes {
            for k in 0..2 {
                lo[k] = lo[k].min(a[k]);
                hi[k] = hi[k].max(b[k]);
            }
        }
        let extent = (hi[0] - lo[0]).max(hi[1] - lo[1]);
        let side = (extent / MAX_SIDE as f64).max(MIN_SQUARE_M);
        let inv = 1.0 / side;
        // The same arithmetic as `span`'s, so every box's squares lie
        // within the grid unclamped (at most MAX_SIDE + 1 a side).
        let dims = [0, 1].map(|k| floor_i32((hi[k] - lo[k]) * inv).max(0) + 1);
        let mut index = Self { origin: lo, inv, dims, polygons, ..Self::default() };
        let squares = (index.dims[0] * index.dims[1]) as usize;
        let mut counts = vec![0u32; squares + 1];
        let spans: Vec<_> = boxes.iter().map(|&[a, b]| index.span(a, b)).collect();
        for (i, span) in spans.iter().enumerate() {
            match span {
                Some(s) if s.len() <= MAX_SQUARES => s.each(|q| counts[q + 1] += 1),
                _ => index.everywhere.push(i as u32),
            }
        }
        for q in 0..squares {
            counts[q + 1] += counts[q];
        }
        let mut next = counts.clone();
        index.listed = vec![0; counts[squares] as usize];
        for (i, span) in spans.iter().enumerate() {
            if let Some(s) = span.filter(|s| s.len() <= MAX_SQUARES) {
                s.each(|q| {
                    index.listed[next[q] as usize] = i as u32;
                    next[q] += 1;
                });
            }
        }
        index.starts = counts;
        index
    }

    /// Whether `test` holds for some polygon whose box may meet the box
    /// `lo`–`hi`. It is asked at least of every such polygon, maybe of
    /// others, maybe more than once.
    #[inline]
    pub(crate) fn any(
        &self,
        lo: [f64; 2],
        hi: [f64; 2],
        mut test: impl FnMut(usize) -> bool,
    ) -> bool {
        if self.polygons == 0 {
            return false;
        }
        if !lo.iter().chain(&hi).all(|v| v.is_finite()) {
            return (0..self.polygons).any(test);
        }
        if self.everywhere.iter().any(|&i| test(i as usize)) {
            return true;
        }
        let Some(span) = self.span(lo, hi) else { return false };
        let mut hit = false;
        span.each_until(|q| {
            let (a, b) = (self.starts[q] as usize, self.starts[q + 1] as usize);
            hit = self.listed[a..b].iter().any(|&i| test(i as usize));
            hit
        });
        hit
    }

    /// The squares the box `lo`–`hi` overlaps, `None` if none.
    #[inline]
    fn span(&self, lo: [f64; 2], hi: [f64; 2]) -> Option<Span> {
        let range = |k: usize| {
            let at = |v: f64| floor_i32((v - self.origin[k]) * self.inv);
            let (a, b) = (at(lo[k]).max(0), at(hi[k]).min(self.dims[k] - 1));
            (a <= b).then_some((a as usize, b as usize))
        };
        let (x, y) = (range(0)?, range(1)?);
        Some(Span { x, y, row: self.dims[0] as usize })
    }
}

/// A rectangle of squares, inclusive.
#[derive(Debug, Clone, Copy)]
struct Span {
    x: (usize, usize),
    y: (usize, usize),
    row: usize,
}

impl Span {
    fn len(&self) -> usize {
        (self.x.1 - self.x.0 + 1) * (self.y.1 - self.y.0 + 1)
    }

    fn each(&self, mut visit: impl FnMut(usize)) {
        self.each_until(|q| {
            visit(q);
            false
        });
    }

    /// Visits the squares in order until `visit` says stop.
    #[inline]
    fn each_until(&self, mut visit: impl FnMut(usize) -> bool) {
        for r in self.y.0..=self.y.1 {
            for c in self.x.0..=self.x.1 {
                if visit(r * self.row + c) {
                    return;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    fn meets(a: [[f64; 2]; 2], b: [[f64; 2]; 2]) -> bool {
        (0..2).all(|k| a[1][k] >= b[0][k] && a[0][k] <= b[1][k])
    }

    #[test]
    fn every_box_a_query_meets_is_asked_of() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for case in 0..200 {
            // Small worlds and large ones, and a few boxes that span much
            // of them (listed everywhere).
            let scale = [1.0, 30.0, 4000.0][case % 3];
            let boxes: Vec<[[f64; 2]; 2]> = (0..rng.random_range(1..40))
                .map(|_| {
                    let p = [0, 1].map(|_| rng.random_range(-scale..scale));
                    let big = rng.random_bool(0.05);
                    let w =
                        [0, 1].map(|_| rng.random_range(0.0..scale * if big { 2.0 } else { 0.1 }));
                    [p, [p[0] + w[0], p[1] + w[1]]]
                })
                .collect();
            let index = Nearby::new(&boxes);
            for _ in 0..200 {
                let p = [0, 1].map(|_| rng.random_range(-1.5 * scale..1.5 * scale));
                let w = [0, 1].map(|_| rng.random_range(0.0..scale * 0.05));
                let query = [p, [p[0] + w[0], p[1] + w[1]]];
                let mut asked = vec![false; boxes.len()];
                index.any(query[0], query[1], |i| {
                    asked[i] = true;
                    false
                });
                for (i, b) in boxes.iter().enumerate() {
                    assert!(!meets(*b, query) || asked[i], "case {case}: box {i} {b:?}, {query:?}");
                }
                // A hit stops the search, and says so.
                let wanted = boxes.iter().position(|b| meets(*b, query));
                let found = index.any(query[0], query[1], |i| meets(boxes[i], query));
                assert_eq!(found, wanted.is_some());
            }
        }
    }

    #[test]
    fn boxes_touching_at_an_edge_meet_and_odd_queries_ask_everything() {
        let index = Nearby::new(&[[[0.0, 0.0], [1.0, 1.0]], [[5.0, 5.0], [6.0, 6.0]]]);
        let mut asked = Vec::new();
        index.any([1.0, 1.0], [1.0, 1.0], |i| {
            asked.push(i);
            false
        });
        assert!(asked.contains(&0));
        let mut asked = Vec::new();
        index.any([f64::NAN, 0.0], [1.0, 1.0], |i| {
            asked.push(i);
            false
        });
        assert_eq!(asked, [0, 1]);
        assert!(!index.any([-9.0, -9.0], [-8.0, -8.0], |_| true), "nothing out there");
        assert!(!Nearby::new(&[]).any([0.0; 2], [1.0; 2], |_| true));
    }
}
