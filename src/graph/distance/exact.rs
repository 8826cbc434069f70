//! The exact f64 distance of one pair of windows, from direct sums over
//! their points: the definition (see the parent module) that the f32 pass
//! screens for and every candidate is re-checked against.

use glam::DVec3;

use super::{Alignment, Windows};

/// Interleaved partial sums of the exact cross sums.
const LANES: usize = 4;

// What `cross_sums_avx2` reads a point as.
const _: () = assert!(size_of::<DVec3>() == 3 * size_of::<f64>());

/// A pair's cross sums `B`, `A` and height term (see
/// [`Windows::cross_sums`]).
pub(super) type CrossSums = (f64, f64, f64);

impl Windows<'_> {
    /// The exact f64 distance and alignment of windows `a` and `b` (b moved
    /// onto a), from direct sums over the points. Bitwise symmetric in the
    /// distance; `pair(b, a)` is the inverse motion.
    ///
    /// # Complexity
    /// `O(WS · J)`.
    ///
    /// # Panics
    /// If `a` or `b` is not below [`len`](Self::len).
    #[must_use]
    pub fn pair(&self, a: usize, b: usize) -> Alignment {
        self.aligned(a, b, self.cross_sums(a, b))
    }

    /// [`pair`](Self::pair) from the pair's [`cross_sums`](Self::cross_sums).
    pub(super) fn aligned(&self, a: usize, b: usize, sums: CrossSums) -> Alignment {
        let distance = self.distance_from(a, b, sums);
        let (cross_b, cross_a, _) = sums;
        let ((ax, az), (bx, bz)) = (self.centroids[a], self.centroids[b]);
        let theta = cross_a.atan2(cross_b);
        let (s, c) = theta.sin_cos();
        let translation = (ax - (c * bx + s * bz), az - (-s * bx + c * bz));
        Alignment { distance, theta, translation }
    }

    /// `pair(a, b).distance` (bitwise), without the alignment: what
    /// thresholds and neighbour checks need.
    ///
    /// # Complexity
    /// `O(WS · J)`.
    ///
    /// # Panics
    /// If `a` or `b` is not below [`len`](Self::len).
    #[must_use]
    pub fn distance(&self, a: usize, b: usize) -> f64 {
        self.distance_from(a, b, self.cross_sums(a, b))
    }

    /// `distance(a, b)` and the sums it came from, which
    /// [`aligned`](Self::aligned) turns into the pair's alignment.
    pub(super) fn distance_and_sums(&self, a: usize, b: usize) -> (f64, CrossSums) {
        let sums = self.cross_sums(a, b);
        (self.distance_from(a, b, sums), sums)
    }

    /// The cross sums `B`, `A` and the height term `Σw (y − y')²` of
    /// windows `a` and `b` (the last needs no centring, so it is the same
    /// in any window set), each
    /// summed in [`LANES`] interleaved partial sums (point `k` into lane
    /// `k % LANES`), which keeps independent additions in flight: this is
    /// the inner loop of every exact re-check and percentile sample.
    pub(super) fn cross_sums(&self, a: usize, b: usize) -> CrossSums {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, all `cross_sums_avx2` is compiled for.
            return unsafe { self.cross_sums_avx2(a, b) };
        }
        self.cross_sums_portable(a, b)
    }

    /// [`cross_sums`](Self::cross_sums) on any CPU.
    pub(super) fn cross_sums_portable(&self, a: usize, b: usize) -> CrossSums {
        let mut sums = [[0.0f64; LANES]; 3];
        let (pa, pb, wh) = (self.span(a), self.span(b), &self.point_weights);
        let ((ca, ta), (cb, tb), (cw, tw)) =
            (pa.as_chunks::<LANES>(), pb.as_chunks::<LANES>(), wh.as_chunks::<LANES>());
        for ((p, q), w) in ca.iter().zip(cb).zip(cw) {
            for lane in 0..LANES {
                self.add_point(a, b, &mut sums, lane, (p[lane], q[lane], w[lane]));
            }
        }
        self.finish(a, b, sums, (ta, tb, tw))
    }

    /// Point `(p, q, w)` of windows a and b into the partial sums' `lane`.
    #[inline(always)]
    fn add_point(
        &self,
        a: usize,
        b: usize,
        sums: &mut [[f64; LANES]; 3],
        lane: usize,
        (p, q, w): (DVec3, DVec3, f64),
    ) {
        let ((ax, az), (bx, bz)) = (self.centroids[a], self.centroids[b]);
        let (px, pz, qx, qz) = (p.x - ax, p.z - az, q.x - bx, q.z - bz);
        sums[0][lane] += w * (px * qx + pz * qz);
        sums[1][lane] += w * (px * qz - qx * pz);
        let dy = p.y - q.y;
        sums[2][lane] += w * dy * dy;
    }

    /// The points past the last whole group of [`LANES`] into the first
    /// lanes, then each sum's lanes added in order.
    #[inline(always)]
    fn finish(
        &self,
        a: usize,
        b: usize,
        mut sums: [[f64; LANES]; 3],
        (p, q, w): (&[DVec3], &[DVec3], &[f64]),
    ) -> CrossSums {
        for (lane, ((&p, &q), &w)) in p.iter().zip(q).zip(w).enumerate() {
            self.add_point(a, b, &mut sums, lane, (p, q, w));
        }
        let total = |lanes: &[f64; LANES]| lanes.iter().sum::<f64>();
        (total(&sums[0]), total(&sums[1]), total(&sums[2]))
    }

    /// [`cross_sums`](Self::cross_sums) with the four lanes in one 256-bit
    /// vector: each lane sees the same operations in the same order (no
    /// fused multiply-adds), so the sums are bitwise the same.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn cross_sums_avx2(&self, a: usize, b: usize) -> CrossSums {
        use std::arch::x86_64::{
            __m256d, _mm256_add_pd, _mm256_blend_pd, _mm256_loadu_pd, _mm256_mul_pd,
            _mm256_permute2f128_pd, _mm256_set1_pd, _mm256_setzero_pd, _mm256_shuffle_pd,
            _mm256_storeu_pd, _mm256_sub_pd,
        };
        /// Four points' coordinates as x, y and z vectors, from the 12
        /// values at `p` (x₀ y₀ z₀ x₁ | y₁ z₁ x₂ y₂ | z₂ x₃ y₃ z₃).
        #[target_feature(enable = "avx2")]
        fn gather(p: &[DVec3; LANES]) -> [__m256d; 3] {
            let values: *const f64 = p.as_ptr().cast();
            // SAFETY: DVec3 is `repr(C)` of three f64 (glam), so the four
            // points are 12 f64 in a row, and each load reads 4 of them.
            let [v0, v1, v2] = [0, 4, 8].map(|k| unsafe { _mm256_loadu_pd(values.add(k)) });
            let xy = _mm256_blend_pd::<0b1100>(v0, v1); // x₀ y₀ x₂ y₂
            let zx = _mm256_permute2f128_pd::<0x21>(v0, v2); // z₀ x₁ z₂ x₃
            let yz = _mm256_blend_pd::<0b1100>(v1, v2); // y₁ z₁ y₃ z₃
            [
                _mm256_shuffle_pd::<0b1010>(xy, zx),
                _mm256_shuffle_pd::<0b0101>(xy, yz),
                _mm256_shuffle_pd::<0b1010>(zx, yz),
            ]
        }
        let ((ax, az), (bx, bz)) = (self.centroids[a], self.centroids[b]);
        let [ax4, az4, bx4, bz4] = [ax, az, bx, bz].map(|v| _mm256_set1_pd(v));
        let (mut s0, mut s1, mut s2) =
            (_mm256_setzero_pd(), _mm256_setzero_pd(), _mm256_setzero_pd());
        let (pa, pb, wh) = (self.span(a), self.span(b), &self.point_weights);
        let ((ca, ta), (cb, tb), (cw, tw)) =
            (pa.as_chunks::<LANES>(), pb.as_chunks::<LANES>(), wh.as_chunks::<LANES>());
        for ((p, q), w) in ca.iter().zip(cb).zip(cw) {
            let ([px, py, pz], [qx, qy, qz]) = (gather(p), gather(q));
            // SAFETY: `w` is LANES = 4 f64.
            let w = unsafe { _mm256_loadu_pd(w.as_ptr()) };
            let (px, pz) = (_mm256_sub_pd(px, ax4), _mm256_sub_pd(pz, az4));
            let (qx, qz) = (_mm256_sub_pd(qx, bx4), _mm256_sub_pd(qz, bz4));
            let along = _mm256_add_pd(_mm256_mul_pd(px, qx), _mm256_mul_pd(pz, qz));
            s0 = _mm256_add_pd(s0, _mm256_mul_pd(w, along));
            let across = _mm256_sub_pd(_mm256_mul_pd(px, qz), _mm256_mul_pd(qx, pz));
            s1 = _mm256_add_pd(s1, _mm256_mul_pd(w, across));
            let dy = _mm256_sub_pd(py, qy);
            s2 = _mm256_add_pd(s2, _mm256_mul_pd(_mm256_mul_pd(w, dy), dy));
        }
        let mut sums = [[0.0f64; LANES]; 3];
        for (out, v) in sums.iter_mut().zip([s0, s1, s2]) {
            // SAFETY: `out` holds LANES = 4 f64.
            unsafe { _mm256_storeu_pd(out.as_mut_ptr(), v) };
        }
        self.finish(a, b, sums, (ta, tb, tw))
    }

    fn distance_from(&self, a: usize, b: usize, (cross_b, cross_a, heights): CrossSums) -> f64 {
        let rotation = cross_a.hypot(cross_b);
        let ground = self.ground_moments[a] + self.ground_moments[b] - 2.0 * rotation;
        (ground + heights).max(0.0)
    }

    /// The full `len × len` matrix of [`pair`](Self::pair) distances,
    /// row-major. For tests and small sets only.
    ///
    /// # Complexity
    /// `O(N² · WS · J)` time and `O(N²)` memory.
    #[must_use]
    pub fn distance_matrix_f64(&self) -> Vec<f64> {
        let n = self.len();
        let mut m = vec![0.0; n * n];
        for a in 0..n {
            for b in a..n {
                let d = self.pair(a, b).distance;
                m[a * n + b] = d;
                m[b * n + a] = d;
            }
        }
        m
    }
}
