//! The exact f64 distance of one pair of windows, from direct sums over
//! their points: the definition (see the parent module) that the f32 pass
//! screens for and every candidate is re-checked against.

use glam::DVec3;

use super::{Alignment, Windows};

/// Interleaved partial sums of the exact cross sums.
const LANES: usize = 4;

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
        let sums = self.cross_sums(a, b);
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

    /// The cross sums `B`, `A` and the height term `Σw (y − y')²` of
    /// windows `a` and `b` (the last needs no centring, so it is the same
    /// in any window set), each
    /// summed in [`LANES`] interleaved partial sums (point `k` into lane
    /// `k % LANES`), which keeps independent additions in flight: this is
    /// the inner loop of every exact re-check and percentile sample.
    fn cross_sums(&self, a: usize, b: usize) -> (f64, f64, f64) {
        let ((ax, az), (bx, bz)) = (self.centroids[a], self.centroids[b]);
        let mut sums = [[0.0f64; LANES]; 3];
        let mut add = |lane: usize, p: &DVec3, q: &DVec3, &(w, _): &(f64, f64)| {
            let (px, pz, qx, qz) = (p.x - ax, p.z - az, q.x - bx, q.z - bz);
            sums[0][lane] += w * (px * qx + pz * qz);
            sums[1][lane] += w * (px * qz - qx * pz);
            let dy = p.y - q.y;
            sums[2][lane] += w * dy * dy;
        };
        let (pa, pb, wh) = (self.span(a), self.span(b), &self.point_weights);
        let (ca, cb, cw) = (pa.chunks_exact(LANES), pb.chunks_exact(LANES), wh.chunks_exact(LANES));
        let tail = (ca.remainder(), cb.remainder(), cw.remainder());
        for ((p, q), w) in ca.zip(cb).zip(cw) {
            for lane in 0..LANES {
                add(lane, &p[lane], &q[lane], &w[lane]);
            }
        }
        for (lane, ((p, q), w)) in tail.0.iter().zip(tail.1).zip(tail.2).enumerate() {
            add(lane, p, q, w);
        }
        let total = |lanes: &[f64; LANES]| lanes.iter().sum::<f64>();
        (total(&sums[0]), total(&sums[1]), total(&sums[2]))
    }

    fn distance_from(
        &self,
        a: usize,
        b: usize,
        (cross_b, cross_a, heights): (f64, f64, f64),
    ) -> f64 {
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
