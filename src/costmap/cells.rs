//! Which grid cell each frame lands in, on maps with nothing to stop a
//! walk (no obstacles, zones or `α`): the inner loop of Monte Carlo, and
//! of the exact search on open maps.
//!
//! Three things make it fast:
//! - Cells come [`LANES`] frames at a time in one branch-free pass. The
//!   portable kernel clamps before converting to an integer, so it needs
//!   none of the NaN and saturation branches of `as`; the AVX2 kernel
//!   keeps each point's two axes in one vector and gets the cell index
//!   from one multiply-add of 16-bit coordinates.
//! - A pass may run past an edge's last frame: the compiled points end
//!   with [`OVERRUN`] padding points, and callers ignore or overwrite the
//!   cells past the end, so there is no scalar tail loop. Edges are short
//!   (the CMU graphs' are mostly 9 frames or 1): a pass or three each.
//! - Only frames that change cell are marked ([`mark_changes`]): costs
//!   rise by one frame per frame, so a frame in its predecessor's cell
//!   can never lower that cell's cost. On the paper's 1.5 m cells a walk
//!   changes cell every 10 (running) to 35 (walking) frames.
//!
//! Both kernels give exactly the cells of the plain formula
//! `(x as i32).wrapping_sub(1) as u32 < n` on shifted cell coordinates,
//! for every input including NaN, infinities and huge coordinates (the
//! tests check them against it), so maps do not depend on the CPU.

use super::grid::GridSpec;
use super::place::Pose;

/// A frame's cell when it is off the grid.
pub(crate) const OFF_GRID: u32 = u32::MAX;
/// Frames per kernel pass.
pub(crate) const LANES: usize = 4;
/// How far a pass may read and write past an edge's frames.
pub(crate) const OVERRUN: usize = LANES - 1;
/// Frames per test in [`mark_changes`].
pub(crate) const BLOCK: usize = 8;

/// The grid as the kernels see it. A point's shifted cell coordinates
/// are its meters times `inv` plus `shift`: the origin cell's centre,
/// moved one cell up so that truncating toward zero is floor on the grid
/// and everything left of or below it lands at index -1.
#[derive(Debug, Clone, Copy)]
pub(crate) struct CellGrid {
    inv: f64,
    shift: [f64; 2],
    n: [u32; 2],
}

impl CellGrid {
    pub(crate) fn new(g: &GridSpec) -> Self {
        Self {
            inv: 1.0 / g.cell_size_m,
            shift: [g.origin[0] as f64 + 1.5, g.origin[1] as f64 + 1.5],
            n: [g.cells_x as u32, g.cells_y as u32],
        }
    }

    /// `pose` scaled to cells: `[bx, by, c, s]`, so that local point `q`
    /// lands at `(bx + c·q₀ − s·q₁, by + s·q₀ + c·q₁)`.
    #[inline(always)]
    fn placement(&self, pose: &Pose) -> [f64; 4] {
        let inv = self.inv;
        [pose.x * inv + self.shift[0], pose.y * inv + self.shift[1], pose.c * inv, pose.s * inv]
    }
}

/// A way to compute cells: [`Portable`] anywhere, `Avx2` where the CPU
/// has it. Monte Carlo picks one per batch and is compiled for each.
pub(crate) trait Kernel: Copy {
    /// `out[i]` = the cell of local point `pts[i]` placed at `pose`, or
    /// [`OFF_GRID`]; lengths are whole multiples of [`LANES`] (a partial
    /// pass at the end is skipped).
    fn cells(self, grid: &CellGrid, pose: &Pose, pts: &[[f64; 2]], out: &mut [u32]);

    /// Bit `i` set where `now[i] != before[i]`.
    fn changes(self, now: &[u32; BLOCK], before: &[u32; BLOCK]) -> u32;
}

/// Plain Rust; the compiler vectorizes it for the target's baseline.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Portable;

impl Kernel for Portable {
    #[inline(always)]
    fn cells(self, grid: &CellGrid, pose: &Pose, pts: &[[f64; 2]], out: &mut [u32]) {
        let [bx, by, c, s] = grid.placement(pose);
        let [nx, ny] = grid.n;
        let whole = out.len().min(pts.len()) / LANES * LANES;
        for (cell, q) in out[..whole].iter_mut().zip(pts) {
            let col = shifted_index(bx + c * q[0] - s * q[1]).wrapping_sub(1);
            let row = shifted_index(by + s * q[0] + c * q[1]).wrapping_sub(1);
            *cell = if col < nx && row < ny { row * nx + col } else { OFF_GRID };
        }
    }

    #[inline(always)]
    fn changes(self, now: &[u32; BLOCK], before: &[u32; BLOCK]) -> u32 {
        if now == before {
            return 0;
        }
        (0..BLOCK).fold(0, |m, i| m | u32::from(now[i] != before[i]) << i)
    }
}

/// `v as i32 as u32` without the NaN and saturation branches `as` needs:
/// NaN and negatives become 0 (which callers reject like any negative),
/// and huge values saturate as `as` would.
#[inline(always)]
fn shifted_index(v: f64) -> u32 {
    let v = if v > 0.0 { v } else { 0.0 };
    let v = if v < 2147483647.0 { v } else { 2147483647.0 };
    // SAFETY: `v` is in `[0, i32::MAX]` (NaN failed the first test).
    unsafe { v.to_int_unchecked::<i32>() as u32 }
}

/// Proof that the CPU has AVX2: only [`Avx2::detect`] makes one.
#[cfg(target_arch = "x86_64")]
#[derive(Debug, Clone, Copy)]
pub(crate) struct Avx2(());

#[cfg(target_arch = "x86_64")]
impl Avx2 {
    pub(crate) fn detect() -> Option<Self> {
        std::arch::is_x86_feature_detected!("avx2").then_some(Self(()))
    }
}

#[cfg(target_arch = "x86_64")]
impl Kernel for Avx2 {
    #[inline(always)]
    fn cells(self, grid: &CellGrid, pose: &Pose, pts: &[[f64; 2]], out: &mut [u32]) {
        // 16-bit cell coordinates; the limit is far above any valid grid.
        if grid.n.iter().any(|&n| n >= i16::MAX as u32) {
            return Portable.cells(grid, pose, pts, out);
        }
        // SAFETY: an `Avx2` exists only where the CPU has AVX2.
        unsafe { cells_avx2(grid, pose, pts, out) }
    }

    #[inline(always)]
    fn changes(self, now: &[u32; BLOCK], before: &[u32; BLOCK]) -> u32 {
        // SAFETY: as in `cells`.
        unsafe { changes_avx2(now, before) }
    }
}

/// [`Portable::changes`] in one compare.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn changes_avx2(now: &[u32; BLOCK], before: &[u32; BLOCK]) -> u32 {
    use std::arch::x86_64::*;
    // SAFETY: each array is 8 u32s, 32 bytes, what each load reads.
    let (a, b) = unsafe {
        (_mm256_loadu_si256(now.as_ptr().cast()), _mm256_loadu_si256(before.as_ptr().cast()))
    };
    let same = _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpeq_epi32(a, b)));
    !(same as u32) & 0xff
}

/// [`Portable`]'s cells, two points per vector, both axes side by side.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn cells_avx2(grid: &CellGrid, pose: &Pose, pts: &[[f64; 2]], out: &mut [u32]) {
    use std::arch::x86_64::*;
    let [bx, by, c, s] = grid.placement(pose);
    // Lane by lane `base + a·x + b·y` is `bx + c·x − s·y` and
    // `by + s·x + c·y` to the bit: adding `(−s)·y` is subtracting `s·y`.
    let twice = |v: __m128d| _mm256_set_m128d(v, v);
    let base = twice(_mm_setr_pd(bx, by));
    let a = twice(_mm_setr_pd(c, s));
    let b = twice(_mm_setr_pd(-s, c));
    // Exact: `Avx2::cells` takes wider grids elsewhere.
    let [nx, ny] = grid.n.map(|n| n as i16);
    let one = _mm_set1_epi16(1);
    let limit = _mm_setr_epi16(nx, ny, nx, ny, nx, ny, nx, ny);
    let weights = _mm_setr_epi16(1, nx, 1, nx, 1, nx, 1, nx);
    let offset = _mm_set1_epi32(1 + i32::from(nx));
    let all = _mm_set1_epi32(-1);
    // Two points `[x0, y0, x1, y1]` → `[gx0, gy0, gx1, gy1]`. Truncation
    // gives i32::MIN for NaN and anything out of i32 range.
    let place = |v: __m256d| {
        let (x, y) = (_mm256_movedup_pd(v), _mm256_permute_pd::<0b1111>(v));
        let g = _mm256_add_pd(_mm256_add_pd(base, _mm256_mul_pd(a, x)), _mm256_mul_pd(b, y));
        _mm256_cvttpd_epi32(g)
    };
    for (q, cells) in pts.chunks_exact(LANES).zip(out.chunks_exact_mut(LANES)) {
        let p = q.as_ptr().cast::<f64>();
        // SAFETY: `q` is 4 points, 8 f64s; each load reads 4 of them.
        let (lo, hi) = unsafe { (_mm256_loadu_pd(p), _mm256_loadu_pd(p.add(4))) };
        // Saturated to i16 a coordinate stays in `1..=n` exactly when it
        // was, so on the grid means that for both axes.
        let g = _mm_packs_epi32(place(lo), place(hi));
        let off = _mm_or_si128(_mm_cmpgt_epi16(one, g), _mm_cmpgt_epi16(g, limit));
        let on = _mm_cmpeq_epi32(off, _mm_setzero_si128());
        // `gx + gy·nx − (1 + nx)` is `(gx − 1) + (gy − 1)·nx`.
        let index = _mm_sub_epi32(_mm_madd_epi16(g, weights), offset);
        let cell = _mm_or_si128(index, _mm_andnot_si128(on, all));
        // SAFETY: `cells` is 4 u32s, 16 bytes.
        unsafe { _mm_storeu_si128(cells.as_mut_ptr().cast(), cell) };
    }
}

/// Calls `mark(cell, t0 + i + 1)` for each frame `i` on the grid whose
/// cell differs from frame `i − 1`'s (and for frame 0). Most frames stay
/// in their predecessor's cell, so the test runs [`BLOCK`] frames at a
/// time and yields a bit mask of the changes.
#[inline(always)]
pub(crate) fn mark_changes<F: FnMut(usize, f64)>(
    kernel: impl Kernel,
    cells: &[u32],
    t0: u32,
    mark: &mut F,
) {
    let Some(&first) = cells.first() else {
        return;
    };
    let mut mark_at = |i: usize, cell: u32| {
        if cell != OFF_GRID {
            mark(cell as usize, f64::from(t0 + i as u32 + 1));
        }
    };
    mark_at(0, first);
    // Frame `i + 1` against frame `i`.
    let (now, now_rest) = cells[1..].as_chunks::<BLOCK>();
    let (before, before_rest) = cells[..cells.len() - 1].as_chunks::<BLOCK>();
    for (k, (a, b)) in now.iter().zip(before).enumerate() {
        let mut changed = kernel.changes(a, b);
        while changed != 0 {
            let i = changed.trailing_zeros() as usize;
            changed &= changed - 1;
            mark_at(k * BLOCK + i + 1, a[i]);
        }
    }
    let done = now.len() * BLOCK;
    for (i, (&a, &b)) in now_rest.iter().zip(before_rest).enumerate() {
        if a != b {
            mark_at(done + i + 1, a);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::GroundPose;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The formula the kernels replace, `as` and all.
    fn reference(grid: &CellGrid, pose: &Pose, q: [f64; 2]) -> u32 {
        let [bx, by, c, s] = grid.placement(pose);
        let [nx, ny] = grid.n;
        let col = ((bx + c * q[0] - s * q[1]) as i32).wrapping_sub(1) as u32;
        let row = ((by + s * q[0] + c * q[1]) as i32).wrapping_sub(1) as u32;
        if col < nx && row < ny { row * nx + col } else { OFF_GRID }
    }

    fn check(kernel: impl Kernel, grid: &CellGrid, pose: &Pose, pts: &[[f64; 2]]) {
        let mut out = vec![0; pts.len()];
        kernel.cells(grid, pose, pts, &mut out);
        for (q, &cell) in pts.iter().zip(&out) {
            assert_eq!(cell, reference(grid, pose, *q), "{q:?} at {pose:?} on {grid:?}");
        }
    }

    #[test]
    fn kernels_match_the_plain_conversion_for_any_input() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let odd = [f64::NAN, f64::INFINITY, -f64::INFINITY, 1e300, -1e300, 3e9, -3e9, 0.0, -0.0];
        let grids = [
            GridSpec::square(15.24, 10),
            GridSpec::square(15.24, 100),
            GridSpec { cell_size_m: 0.01, cells_x: 1024, cells_y: 3, origin: [1000, 0] },
            GridSpec::square(2.0, 1),
        ];
        for spec in grids {
            let grid = CellGrid::new(&spec);
            let h = spec.cell_size_m;
            for _ in 0..200 {
                let pose = Pose::from_ground(GroundPose::new(
                    rng.random_range(-20.0..20.0),
                    rng.random_range(-20.0..20.0),
                    rng.random_range(-4.0..4.0),
                ));
                let mut pts: Vec<[f64; 2]> = (0..64)
                    .map(|_| [rng.random_range(-12.0..12.0), rng.random_range(-12.0..12.0)])
                    .collect();
                // Points on cell boundaries, where rounding decides.
                pts.extend((0..32).map(|i| [f64::from(i - 16) * h * 0.5, f64::from(i) * h]));
                pts.extend(odd.iter().flat_map(|&v| [[v, 0.0], [0.0, v], [v, v]]));
                pts.truncate(pts.len() / LANES * LANES);
                check(Portable, &grid, &pose, &pts);
                #[cfg(target_arch = "x86_64")]
                if let Some(avx2) = Avx2::detect() {
                    check(avx2, &grid, &pose, &pts);
                }
            }
        }
    }

    #[test]
    fn only_cell_changes_are_marked() {
        let cells = [3, 3, OFF_GRID, 3, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 5, 5, 6, 6];
        let mut marks = Vec::new();
        let expected = [(3, 11.0), (3, 14.0), (4, 15.0), (5, 25.0), (6, 27.0)];
        mark_changes(Portable, &cells, 10, &mut |i, c| marks.push((i, c)));
        assert_eq!(marks, expected);
        #[cfg(target_arch = "x86_64")]
        if let Some(avx2) = Avx2::detect() {
            marks.clear();
            mark_changes(avx2, &cells, 10, &mut |i, c| marks.push((i, c)));
            assert_eq!(marks, expected);
        }
    }
}
