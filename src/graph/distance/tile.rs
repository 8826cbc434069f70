//! The f32 GEMM tiles of the all-pairs pass: `D` for a block of window
//! rows × window columns, from frame-level matrix products.
//!
//! Why frames and not windows: every window sum in the closed form is
//! `Σ_i G(f_a + i, f_b + i)` for a frame-level Gram matrix `G`, so one
//! GEMM over frames (depth `2J` or `J`) plus `WS` shifted row additions
//! gives what a GEMM over `N × (WS·J)` window matrices would, with `WS`
//! times fewer flops.
//!
//! Why frame-centred coordinates: f32 cannot afford `Σ x x'` on
//! coordinates meters away from the origin. Each frame's ground coordinates
//! are taken about that frame's weighted centroid `c(f)`, which makes the
//! cross terms with `c` vanish exactly; what remains of `c` is the
//! covariance of the two windows' centroid tracks, a small window-level
//! GEMM of depth `2·WS` (the `u` rows below). All values stay body-sized.

use std::ops::Range;

use gemm::Parallelism;

use super::Windows;

/// The per-frame and per-window f32 rows the tiles multiply.
pub(super) struct Packed {
    /// Per frame: `√w_j (x − c_x)` then `√w_j (z − c_z)`, `2J` values.
    xz: Vec<f32>,
    /// Per frame: `√w_j (y − h_j)`, `h_j` joint j's mean height; `J` values.
    y: Vec<f32>,
    /// Per window: `√Σw (c_x(f+i) − c̄_x)` then the same for z, `2·WS`.
    u: Vec<f32>,
    /// Per window: `u` turned a quarter: z part, then minus the x part.
    uq: Vec<f32>,
    /// Per window: its moment `S` in f32.
    pub moment: Vec<f32>,
    /// Per window: a bound on its share of the f32 error of any `D(a, ·)`;
    /// `|D₃₂(a, b) − D(a, b)| ≤ slack[a] + slack[b]`.
    pub slack: Vec<f32>,
    /// Per window: whether `k − 1` / `k + 1` is in the same clip.
    pub prev: Vec<bool>,
    pub next: Vec<bool>,
    /// Per window: one past the last window of its clip.
    pub clip_end: Vec<usize>,
}

impl Packed {
    pub fn new(set: &Windows<'_>) -> Self {
        let j = set.joints;
        let frames = set.positions.len() / j;
        let roots: Vec<f64> = set.weights.iter().map(|w| w.sqrt()).collect();
        let mut xz = vec![0.0f32; frames * 2 * j];
        let mut y = vec![0.0f32; frames * j];
        let mut centre = Vec::with_capacity(frames);
        let frame_rows = set.positions.chunks_exact(j).zip(xz.chunks_exact_mut(2 * j));
        for ((frame, xz_row), y_row) in frame_rows.zip(y.chunks_exact_mut(j)) {
            let (cx, cz) = frame
                .iter()
                .zip(set.weights)
                .fold((0.0, 0.0), |(x, z), (p, w)| (x + w * p.x, z + w * p.z));
            let (cx, cz) = (cx / set.weight_sum, cz / set.weight_sum);
            centre.push((cx, cz));
            for (k, ((p, r), h)) in frame.iter().zip(&roots).zip(&set.heights).enumerate() {
                xz_row[k] = (r * (p.x - cx)) as f32;
                xz_row[j + k] = (r * (p.z - cz)) as f32;
                y_row[k] = (r * (p.y - h)) as f32;
            }
        }
        let ws = set.window;
        let root_sum = set.weight_sum.sqrt();
        let mut u = vec![0.0f32; set.len() * 2 * ws];
        let mut uq = vec![0.0f32; set.len() * 2 * ws];
        let rows = u.chunks_exact_mut(2 * ws).zip(uq.chunks_exact_mut(2 * ws));
        for (&start, (u_row, uq_row)) in set.starts.iter().zip(rows) {
            let track = &centre[start..start + ws];
            let (mx, mz) = track.iter().fold((0.0, 0.0), |(x, z), c| (x + c.0, z + c.1));
            let (mx, mz) = (mx / ws as f64, mz / ws as f64);
            for (i, c) in track.iter().enumerate() {
                let (dx, dz) = (root_sum * (c.0 - mx), root_sum * (c.1 - mz));
                (u_row[i], u_row[ws + i]) = (dx as f32, dz as f32);
                (uq_row[i], uq_row[ws + i]) = (dz as f32, -dx as f32);
            }
        }
        // A rigorous f32 error bound. B and A are sums of products of
        // ground coordinates (frame-centred, then the centroid tracks)
        // whose absolute values add up to at most (X_a + X_b)/2, X = S_xz
        // the ground part of the moment (Cauchy–Schwarz on the centred
        // coordinates); the height term's add up to (Y_a + Y_b)/2, Y = S_y.
        // Each goes through at most `depth` roundings: the inputs (2), the
        // frame GEMM (2J), the window sum (WS), the window GEMM (2·WS + 1).
        // D takes 2·(|Δ√(A² + B²)| + |Δy|) ≤ 2·(√(ΔA² + ΔB²) + |Δy|), so
        // γ·(√2·(X_a + X_b) + Y_a + Y_b), plus a few roundings of the
        // moments and of the final combination (8·ε·(S_a + S_b)). The
        // slack of window k is its half: γ·(√2·X_k + Y_k) + 8·ε·S_k.
        let eps = f64::from(f32::EPSILON);
        let gamma = (2 * j + 2 + 3 * ws + 1) as f64 * eps;
        let moment = set.moments.iter().map(|&s| s as f32).collect();
        let slack = (0..set.len())
            .map(|k| {
                let (ground, height) = set.moment_parts(k);
                let bound = gamma * (std::f64::consts::SQRT_2 * ground + height)
                    + 8.0 * eps * set.moments[k];
                // Rounding of the parts and of this sum: well inside 1e-9.
                (bound * (1.0 + 1e-9)) as f32 + f32::MIN_POSITIVE
            })
            .collect();
        let prev = (0..set.len()).map(|k| set.has_prev(k)).collect();
        let next = (0..set.len()).map(|k| set.has_next(k)).collect();
        let clip_end = set.clip_ends();
        Packed { xz, y, u, uq, moment, slack, prev, next, clip_end }
    }
}

/// Reused buffers of one worker.
#[derive(Default)]
pub(super) struct Scratch {
    row_xz: Vec<f32>,
    row_y: Vec<f32>,
    col_xzq: Vec<f32>,
    col_y: Vec<f32>,
    gram_ba: Vec<f32>,
    gram_y: Vec<f32>,
    cross_a: Vec<f32>,
    cross_y: Vec<f32>,
    /// `D₃₂` of the last tile, row-major over its rows × columns.
    pub d: Vec<f32>,
}

/// A run of consecutive windows of one clip inside a tile, and where its
/// frames start in the tile's frame rows.
struct Segment {
    windows: Range<usize>,
    frame_row: usize,
}

/// Splits a window range at clip boundaries; returns the segments and the
/// number of frame rows they need.
fn segments(set: &Windows<'_>, windows: Range<usize>) -> (Vec<Segment>, usize) {
    let mut out = Vec::new();
    let mut rows = 0;
    let mut k = windows.start;
    while k < windows.end {
        let mut end = k + 1;
        while end < windows.end && set.has_prev(end) {
            end += 1;
        }
        out.push(Segment { windows: k..end, frame_row: rows });
        rows += end - k + set.window - 1;
        k = end;
    }
    (out, rows)
}

/// Copies the frames of `segs` into `xz` (`2J` per frame) and `y` (`J`).
fn gather(
    set: &Windows<'_>,
    p: &Packed,
    segs: &[Segment],
    rows: usize,
    xz: &mut Vec<f32>,
    y: &mut Vec<f32>,
) {
    let j = set.joints;
    xz.clear();
    y.clear();
    for s in segs {
        let first = set.starts[s.windows.start];
        let frames = first..first + s.windows.len() + set.window - 1;
        xz.extend_from_slice(&p.xz[frames.start * 2 * j..frames.end * 2 * j]);
        y.extend_from_slice(&p.y[frames.start * j..frames.end * j]);
    }
    debug_assert_eq!(y.len(), rows * j);
}

/// `dst (m×n) = [dst +] lhs (m×k) · rhs (n×k)ᵀ`, all row-major; returns the
/// flops of the product.
fn gemm_nt(
    dst: &mut [f32],
    lhs: &[f32],
    rhs: &[f32],
    (m, n, k): (usize, usize, usize),
    accumulate: bool,
) -> u64 {
    assert!(dst.len() >= m * n && lhs.len() >= m * k && rhs.len() >= n * k);
    if m == 0 || n == 0 || k == 0 {
        return 0;
    }
    // SAFETY: the assert above keeps every strided access of an m×n dst,
    // m×k lhs and k×n rhs (the transpose of a row-major n×k) in bounds, and
    // the three slices cannot alias (one is &mut).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            lhs.as_ptr(),
            1,
            k as isize,
            rhs.as_ptr(),
            k as isize,
            1,
            1.0,
            1.0,
            false,
            false,
            false,
            Parallelism::None,
        );
    }
    2 * (m * n * k) as u64
}

/// Computes `D₃₂` for every pair in `rows × cols` into `scratch.d`
/// (row-major, `cols.len()` per row); returns the GEMM flops run.
#[inline(always)]
pub(super) fn distances(
    set: &Windows<'_>,
    p: &Packed,
    rows: Range<usize>,
    cols: Range<usize>,
    s: &mut Scratch,
) -> u64 {
    let (j, ws) = (set.joints, set.window);
    let (nr, nc) = (rows.len(), cols.len());
    let (row_segs, fr) = segments(set, rows.clone());
    let (col_segs, fc) = segments(set, cols.clone());
    gather(set, p, &row_segs, fr, &mut s.row_xz, &mut s.row_y);
    gather(set, p, &col_segs, fc, &mut s.col_xzq, &mut s.col_y);
    // Columns fc..2fc of the first product give A: rows [z̃, −x̃].
    s.col_xzq.extend_from_within(..);
    let (plain, turned) = s.col_xzq.split_at_mut(fc * 2 * j);
    for (q, xz) in turned.chunks_exact_mut(2 * j).zip(plain.chunks_exact(2 * j)) {
        let (x, z) = xz.split_at(j);
        q[..j].copy_from_slice(z);
        q[j..].iter_mut().zip(x).for_each(|(q, x)| *q = -x);
    }
    s.gram_ba.resize(fr * 2 * fc, 0.0);
    s.gram_y.resize(fr * fc, 0.0);
    let mut flops = gemm_nt(&mut s.gram_ba, &s.row_xz, &s.col_xzq, (fr, 2 * fc, 2 * j), false);
    flops += gemm_nt(&mut s.gram_y, &s.row_y, &s.col_y, (fr, fc, j), false);

    // Window sums: the diagonal of WS frame pairs, as shifted row slices.
    for buf in [&mut s.d, &mut s.cross_a, &mut s.cross_y] {
        buf.resize(nr * nc, 0.0);
    }
    for rs in &row_segs {
        for (ai, a) in rs.windows.clone().enumerate() {
            let (fa, out) = (rs.frame_row + ai, (a - rows.start) * nc);
            for cs in &col_segs {
                let out = out + cs.windows.start - cols.start..out + cs.windows.end - cols.start;
                let g = fa * 2 * fc + cs.frame_row;
                shifted_sum(&mut s.d[out.clone()], &s.gram_ba, g, 2 * fc + 1, ws);
                shifted_sum(&mut s.cross_a[out.clone()], &s.gram_ba, g + fc, 2 * fc + 1, ws);
                shifted_sum(&mut s.cross_y[out], &s.gram_y, fa * fc + cs.frame_row, fc + 1, ws);
            }
        }
    }
    let (u_rows, u_cols) =
        (&p.u[rows.start * 2 * ws..rows.end * 2 * ws], cols.start * 2 * ws..cols.end * 2 * ws);
    flops += gemm_nt(&mut s.d, u_rows, &p.u[u_cols.clone()], (nr, nc, 2 * ws), true);
    flops += gemm_nt(&mut s.cross_a, u_rows, &p.uq[u_cols], (nr, nc, 2 * ws), true);

    for (ai, a) in rows.enumerate() {
        let sa = p.moment[a];
        let range = ai * nc..(ai + 1) * nc;
        let moments = &p.moment[cols.clone()];
        let d = &mut s.d[range.clone()];
        for (((d, &ca), &cy), &sb) in
            d.iter_mut().zip(&s.cross_a[range.clone()]).zip(&s.cross_y[range.clone()]).zip(moments)
        {
            *d = sa + sb - 2.0 * (cy + (ca * ca + *d * *d).sqrt());
        }
    }
    flops
}

/// `out[k] = Σ_{i < terms} g[base + i·step + k]`: one diagonal window sum
/// per output, added one shifted row at a time in `i` order (the order the
/// error bound of [`Packed::slack`] counts). Whole rows of slices keep the
/// additions vectorised at any optimisation level, tails included.
#[inline(always)]
fn shifted_sum(out: &mut [f32], g: &[f32], base: usize, step: usize, terms: usize) {
    let width = out.len();
    out.fill(0.0);
    for i in 0..terms {
        let start = base + i * step;
        for (o, s) in out.iter_mut().zip(&g[start..start + width]) {
            *o += s;
        }
    }
}
