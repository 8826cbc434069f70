//! The f32 screen of one tile: which pairs might be transition
//! candidates, judged on `D₃₂` with a rigorous error slack so that none is
//! lost, vectorised because it runs on every pair of the pass.

use std::ops::Range;

use super::candidates::{Acc, Kept, Screened};
use super::tile::{self, Packed};
use super::{NEIGHBOURS, Windows};

/// What every tile of one pass shares.
pub(super) struct Screen<'s, 'a> {
    pub set: &'s Windows<'a>,
    pub packed: &'s Packed,
    /// The threshold, in m².
    pub limit: f64,
}

impl Screen<'_, '_> {
    /// The first column of `cols` row `a` may pair with: `b > a`, and not
    /// within one window of `a` in its clip (that run comes right after
    /// `a`).
    fn first_col(&self, a: usize, cols: &Range<usize>) -> usize {
        cols.start.max((a + self.set.window).min(self.packed.clip_end[a]))
    }

    /// Allowed pairs `a < b` of the tile `rows × cols`.
    pub fn allowed(&self, rows: Range<usize>, cols: &Range<usize>) -> u64 {
        rows.map(|a| cols.end.saturating_sub(self.first_col(a, cols)) as u64).sum()
    }

    /// Computes the tile `rows × cols` with a one-window halo and screens
    /// its allowed pairs `a < b`.
    pub fn tile(&self, rows: Range<usize>, cols: Range<usize>, acc: &mut Acc) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, all `tile_avx2` is compiled for.
            return unsafe { self.tile_avx2(rows, cols, acc) };
        }
        self.tile_body(rows, cols, acc);
    }

    /// The same code with 256-bit vectors; the results are bitwise the
    /// same (no reassociation, no fused multiply-adds).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn tile_avx2(&self, rows: Range<usize>, cols: Range<usize>, acc: &mut Acc) {
        self.tile_body(rows, cols, acc);
    }

    #[inline(always)]
    fn tile_body(&self, rows: Range<usize>, cols: Range<usize>, acc: &mut Acc) {
        let (set, p) = (self.set, self.packed);
        let n = set.len();
        let halo_rows = rows.start.saturating_sub(1)..(rows.end + 1).min(n);
        let halo_cols = cols.start.saturating_sub(1)..(cols.end + 1).min(n);
        acc.flops +=
            tile::distances(set, p, halo_rows.clone(), halo_cols.clone(), &mut acc.scratch);
        let (d, nc, width) = (&acc.scratch.d, halo_cols.len(), cols.len());
        let skip = cols.start - halo_cols.start;

        // The 3×3 minimum of D₃₂ + slack, separably: along each row over
        // the column neighbours of the same clip (a neighbour outside the
        // clip is pushed away by +∞), then over the row neighbours. A pair
        // is screened in when D₃₂ − slack is at most that minimum;
        // including the pair itself in the minimum changes nothing.
        let col_slack = &p.slack[halo_cols.clone()];
        let away = |near: bool| if near { 0.0 } else { f32::INFINITY };
        acc.left.clear();
        acc.left.extend(halo_cols.clone().enumerate().map(|(c, b)| away(c > 0 && p.prev[b])));
        acc.right.clear();
        acc.right.extend(halo_cols.clone().enumerate().map(|(c, b)| away(c + 1 < nc && p.next[b])));
        acc.upper.resize(nc, 0.0);
        acc.across.resize(halo_rows.len() * nc, 0.0);
        for (r, (row, out)) in d.chunks_exact(nc).zip(acc.across.chunks_exact_mut(nc)).enumerate() {
            let row_slack = p.slack[halo_rows.start + r];
            for ((u, &v), &c) in acc.upper.iter_mut().zip(row).zip(col_slack) {
                *u = v + row_slack + c;
            }
            min3(&acc.upper, &acc.left, &acc.right, out);
        }
        acc.bound.resize(width, 0.0);
        let limit = (self.limit as f32).next_up();
        for a in rows {
            let start = self.first_col(a, &cols);
            if start >= cols.end {
                continue;
            }
            acc.evaluated += (cols.end - start) as u64;
            let r = a - halo_rows.start;
            let line = |r: usize| &acc.across[r * nc + skip..r * nc + skip + width];
            let (up, here, down) = (
                line(if p.prev[a] { r - 1 } else { r }),
                line(r),
                line(if p.next[a] { r + 1 } else { r }),
            );
            let slack_a = p.slack[a];
            let lows = up.iter().zip(here).zip(down).zip(&p.slack[cols.clone()]);
            for (o, (((&u, &h), &w), &slack_b)) in acc.bound.iter_mut().zip(lows) {
                let lowest = min(min(min(u, h), w), limit);
                *o = min(lowest + (slack_a + slack_b), acc.cutoff);
            }
            let row = &d[r * nc + skip..r * nc + skip + width];
            let first = start - cols.start;
            let chunks = row[first..].chunks(16).zip(acc.bound[first..].chunks(16));
            for (i, (values, bounds)) in chunks.enumerate() {
                let pairs = values.iter().zip(bounds);
                if !pairs.clone().fold(false, |hit, (v, b)| hit | (v <= b)) {
                    continue;
                }
                for (j, (&v, &b)) in pairs.enumerate() {
                    if v <= b {
                        let col = cols.start + first + 16 * i + j;
                        let floor = |(da, db): (i8, i8)| {
                            let near = |k: usize, d: i8| match d {
                                -1 => p.prev[k].then(|| k - 1),
                                1 => p.next[k].then(|| k + 1),
                                _ => Some(k),
                            };
                            let (Some(x), Some(y)) = (near(a, da), near(col, db)) else {
                                return f32::INFINITY;
                            };
                            d[(x - halo_rows.start) * nc + y - halo_cols.start]
                                - (p.slack[x] + p.slack[y])
                        };
                        let pair = Screened { d: v, a: a as u32, b: col as u32 };
                        acc.kept.push(Kept { pair, floors: NEIGHBOURS.map(floor) });
                    }
                }
            }
        }
    }
}

/// `x.min(y)` for values known not to be NaN, in one vector instruction.
#[inline(always)]
fn min(x: f32, y: f32) -> f32 {
    if x < y { x } else { y }
}

/// `out[c] = min(v[c], v[c−1] + left[c], v[c+1] + right[c])`, where the
/// penalties are 0 or +∞ and +∞ at the ends.
#[inline(always)]
fn min3(v: &[f32], left: &[f32], right: &[f32], out: &mut [f32]) {
    let n = v.len();
    if n < 3 {
        for c in 0..n {
            let l = if c > 0 { v[c - 1] + left[c] } else { f32::INFINITY };
            let r = if c + 1 < n { v[c + 1] + right[c] } else { f32::INFINITY };
            out[c] = min(min(v[c], l), r);
        }
        return;
    }
    out[0] = min(v[0], v[1] + right[0]);
    out[n - 1] = min(v[n - 1], v[n - 2] + left[n - 1]);
    let mid = v[1..n - 1].iter().zip(&v[..n - 2]).zip(&v[2..]);
    let pens = left[1..n - 1].iter().zip(&right[1..n - 1]);
    for (o, (((&m, &l), &r), (&pl, &pr))) in out[1..n - 1].iter_mut().zip(mid.zip(pens)) {
        *o = min(min(m, l + pl), r + pr);
    }
}
