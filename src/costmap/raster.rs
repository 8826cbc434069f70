//! An occupancy raster as an obstacle: the grid of blocked cells a ROS
//! `map_server` map (or any other occupancy grid) describes, laid on the
//! world's ground plane, and the test of a walk's step against it.
//!
//! It lives here, beside the polygons, because the map search honours it
//! the same way: a step between consecutive root samples that touches an
//! occupied cell stops the walk. The test walks the raster cells the step
//! crosses (Amanatides & Woo's traversal, a handful of cells for a frame's
//! step), after rejecting a step whose box misses the raster altogether,
//! so it costs little in the inner loop of every guarded trace, and it
//! needs no memory beyond the raster itself, which every request of a
//! world shares (the bits sit behind an `Arc`).
//!
//! The exact search also asks whether a box is clear of the raster, so
//! that it may skip tracing an edge there ([`LocalRaster::clear`]): the
//! occupied cells are counted the first time it is asked, once for the
//! raster and every clone of it (so once per stored world), in a `u32` a
//! cell (4 MiB for a 1000 × 1000 map), and then each answer is O(1).
//!
//! Geometry (ROS conventions): cell `(col, row)` here counts rows from the
//! *bottom* (row 0 has the smallest y before rotation; an image's last
//! row). Its centre is `origin + R(yaw) · resolution · (col + ½, row + ½)`.

use std::fmt;
use std::sync::{Arc, OnceLock};

use serde::ser::SerializeStruct;
use serde::{Deserialize, Serialize};

use super::obstacles::{SquareCounts, clear_reach, squares_near};
use crate::graph::GroundPose;

/// Cells an occupancy raster may hold at most, whatever a caller's limits
/// say: 2^28 bits are 32 MiB. Callers bound it far lower (a world's
/// `max_raster_cells`); this keeps the type itself from ever being sized
/// by unchecked input.
pub const MAX_RASTER_CELLS: u64 = 1 << 28;

/// An occupancy raster on the ground: a bit per cell, set where occupied.
#[derive(Clone)]
pub struct Occupancy {
    cols: u32,
    rows: u32,
    resolution_m: f64,
    /// World position of the corner of cell (0, 0): the image's bottom
    /// left.
    origin: [f64; 2],
    /// Rotation of the raster about `origin`, radians counter-clockwise.
    yaw: f64,
    /// Row-major from the bottom row, least significant bit first.
    bits: Arc<[u8]>,
    /// The occupied cells counted, for [`LocalRaster::clear`]: made when
    /// first asked (most requests never ask), and shared by every clone,
    /// so a stored world's raster is counted once, not per request.
    counts: Arc<OnceLock<SquareCounts>>,
}

/// Rasters are equal by their content; whether one has been counted yet
/// does not matter.
impl PartialEq for Occupancy {
    fn eq(&self, other: &Self) -> bool {
        (self.cols, self.rows, self.resolution_m, self.origin, self.yaw)
            == (other.cols, other.rows, other.resolution_m, other.origin, other.yaw)
            && self.bits == other.bits
    }
}

/// Why a raster cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RasterError {
    #[error("{field}: {reason}")]
    Invalid { field: &'static str, reason: String },
}

fn invalid(field: &'static str, reason: impl Into<String>) -> RasterError {
    RasterError::Invalid { field, reason: reason.into() }
}

impl Occupancy {
    /// A raster of `cols × rows` cells of `resolution_m` with its corner at
    /// `origin` and rotated by `yaw`, occupied where `bits` (row-major
    /// from the bottom row, least significant bit first) is set.
    ///
    /// # Errors
    /// A non-positive or non-finite resolution, non-finite origin or yaw,
    /// zero or more than [`MAX_RASTER_CELLS`] cells, or `bits` of another
    /// length than `⌈cols·rows/8⌉`.
    pub fn new(
        cols: u32,
        rows: u32,
        resolution_m: f64,
        origin: [f64; 2],
        yaw: f64,
        bits: Vec<u8>,
    ) -> Result<Self, RasterError> {
        if !(resolution_m.is_finite() && resolution_m > 0.0) {
            return Err(invalid("resolution", format!("{resolution_m} is not a positive size")));
        }
        if !(origin.iter().all(|v| v.is_finite()) && yaw.is_finite()) {
            return Err(invalid("origin", "must be finite"));
        }
        let cells = Self::cells_of(cols, rows)?;
        let expected = cells.div_ceil(8);
        if bits.len() as u64 != expected {
            return Err(invalid(
                "occupied",
                format!("{cols} × {rows} cells need {expected} bytes of bits, not {}", bits.len()),
            ));
        }
        let mut bits = bits;
        // Bits past the last cell are not content: clear them, so that equal
        // rasters encode (and hash) equally.
        let spare = (expected * 8 - cells) as u32;
        if let Some(last) = bits.last_mut()
            && spare > 0
        {
            *last &= 0xff >> spare;
        }
        let zero = |v: f64| v + 0.0;
        Ok(Self {
            cols,
            rows,
            resolution_m,
            origin: [zero(origin[0]), zero(origin[1])],
            yaw: zero(yaw),
            bits: bits.into(),
            counts: Arc::default(),
        })
    }

    /// `cols × rows` if it is a number of cells a raster may have.
    ///
    /// # Errors
    /// No cells, or more than [`MAX_RASTER_CELLS`].
    pub fn cells_of(cols: u32, rows: u32) -> Result<u64, RasterError> {
        let cells = u64::from(cols) * u64::from(rows);
        if cells == 0 {
            return Err(invalid("size", "a raster needs at least one cell"));
        }
        if cells > MAX_RASTER_CELLS {
            return Err(invalid(
                "size",
                format!(
                    "{cols} × {rows} cells is over the most any raster holds, {MAX_RASTER_CELLS}"
                ),
            ));
        }
        Ok(cells)
    }

    #[must_use]
    pub fn cols(&self) -> u32 {
        self.cols
    }

    #[must_use]
    pub fn rows(&self) -> u32 {
        self.rows
    }

    #[must_use]
    pub fn resolution_m(&self) -> f64 {
        self.resolution_m
    }

    /// The corner of cell (0, 0) and the raster's rotation: ROS's
    /// `origin: [x, y, yaw]`.
    #[must_use]
    pub fn origin(&self) -> GroundPose {
        GroundPose::new(self.origin[0], self.origin[1], self.yaw)
    }

    /// The bits, row-major from the bottom row, least significant first.
    #[must_use]
    pub fn bits(&self) -> &[u8] {
        &self.bits
    }

    /// Every cell, occupied or not.
    #[must_use]
    pub fn cells(&self) -> u64 {
        u64::from(self.cols) * u64::from(self.rows)
    }

    /// Cells that are occupied.
    #[must_use]
    pub fn occupied_cells(&self) -> u64 {
        self.bits.iter().map(|b| u64::from(b.count_ones())).sum()
    }

    /// Whether cell `(col, row)` (row from the bottom) is occupied; false
    /// off the raster.
    #[must_use]
    #[inline]
    pub fn occupied(&self, col: i64, row: i64) -> bool {
        if col < 0 || row < 0 || col >= i64::from(self.cols) || row >= i64::from(self.rows) {
            return false;
        }
        let i = row as usize * self.cols as usize + col as usize;
        self.bits[i >> 3] >> (i & 7) & 1 == 1
    }

    /// The world corners of cell `(col, row)`, counter-clockwise.
    #[must_use]
    pub fn cell_corners(&self, col: u32, row: u32) -> [[f64; 2]; 4] {
        let o = self.origin();
        let r = self.resolution_m;
        let at = |i: f64, j: f64| {
            let p = o.compose(GroundPose::new(i * r, j * r, 0.0));
            [p.x, p.y]
        };
        let (i, j) = (f64::from(col), f64::from(row));
        [at(i, j), at(i + 1.0, j), at(i + 1.0, j + 1.0), at(i, j + 1.0)]
    }
}

impl fmt::Debug for Occupancy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Occupancy")
            .field("cols", &self.cols)
            .field("rows", &self.rows)
            .field("resolution_m", &self.resolution_m)
            .field("origin", &self.origin)
            .field("yaw", &self.yaw)
            .field("occupied", &self.occupied_cells())
            .finish()
    }
}

/// The bits as one byte string, not a sequence of numbers, so that
/// postcard writes them as they are.
struct Bytes<'a>(&'a [u8]);

impl Serialize for Bytes<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(self.0)
    }
}

impl Serialize for Occupancy {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut st = s.serialize_struct("Occupancy", 6)?;
        st.serialize_field("cols", &self.cols)?;
        st.serialize_field("rows", &self.rows)?;
        st.serialize_field("resolution_m", &self.resolution_m)?;
        st.serialize_field("origin", &self.origin)?;
        st.serialize_field("yaw", &self.yaw)?;
        st.serialize_field("occupied", &Bytes(&self.bits))?;
        st.end()
    }
}

/// What [`Occupancy`] serializes as: postcard reads a byte string as a
/// sequence of bytes, JSON as an array of numbers.
#[derive(Deserialize)]
struct Repr {
    cols: u32,
    rows: u32,
    resolution_m: f64,
    origin: [f64; 2],
    yaw: f64,
    occupied: Vec<u8>,
}

impl<'de> Deserialize<'de> for Occupancy {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let r = Repr::deserialize(d)?;
        Occupancy::new(r.cols, r.rows, r.resolution_m, r.origin, r.yaw, r.occupied)
            .map_err(serde::de::Error::custom)
    }
}

/// Meters a box's corners are widened by before the raster judges whether
/// it holds the box ([`LocalRaster::holds`]).
const HOLD_MARGIN_M: f64 = 1e-6;

/// Most raster cells one [`LocalRaster::holds`] looks at.
const MAX_HELD_CELLS: usize = 1 << 16;

/// A raster seen from an agent's local frame: the affine map from local
/// meters to raster cell coordinates, computed once per request.
#[derive(Debug, Clone)]
pub(crate) struct LocalRaster {
    raster: Occupancy,
    /// `[u, v] = m · [x, y] + t`, in cells.
    m: [[f64; 2]; 2],
    t: [f64; 2],
}

impl LocalRaster {
    pub(crate) fn new(raster: &Occupancy, start: GroundPose) -> Self {
        // local → world: start ∘ p; world → raster: origin⁻¹, then / r.
        let o = raster.origin();
        let r = raster.resolution_m;
        let to_raster = |x: f64, y: f64| {
            let w = start.compose(GroundPose::new(x, y, 0.0));
            let q = o.relative(w);
            [q.x / r, q.y / r]
        };
        let t = to_raster(0.0, 0.0);
        let ex = to_raster(1.0, 0.0);
        let ey = to_raster(0.0, 1.0);
        let m = [[ex[0] - t[0], ey[0] - t[0]], [ex[1] - t[1], ey[1] - t[1]]];
        Self { raster: raster.clone(), m, t }
    }

    #[inline]
    fn uv(&self, p: [f64; 2]) -> [f64; 2] {
        [
            self.m[0][0] * p[0] + self.m[0][1] * p[1] + self.t[0],
            self.m[1][0] * p[0] + self.m[1][1] * p[1] + self.t[1],
        ]
    }

    /// Whether the step from `a` to `b` (local meters) comes within
    /// `clearance` meters of an occupied cell: with none, every cell the
    /// segment passes through is tested; with some, every cell in the box
    /// of its capsule.
    ///
    /// # Complexity
    /// O(1) for a step whose box misses the raster, else one test per
    /// raster cell crossed, or per cell of the capsule's box within the
    /// raster: never more than the raster's cells.
    #[inline]
    pub(crate) fn hit_by(&self, a: [f64; 2], b: [f64; 2], clearance: f64) -> bool {
        let (p, q) = (self.uv(a), self.uv(b));
        // `uv` is a rotation and a scaling by 1 / resolution.
        let k = clearance / self.raster.resolution_m;
        let (w, h) = (f64::from(self.raster.cols), f64::from(self.raster.rows));
        if p[0].max(q[0]) + k < 0.0
            || p[0].min(q[0]) - k >= w
            || p[1].max(q[1]) + k < 0.0
            || p[1].min(q[1]) - k >= h
        {
            return false;
        }
        // A step longer than the raster is across (no frame's is) goes by
        // its capsule's box, which the raster bounds, not cell by cell
        // along a line whose far end may lie any distance off.
        let long = (q[0] - p[0]).abs() + (q[1] - p[1]).abs() > w + h;
        if k > 0.0 || long {
            let size = [i64::from(self.raster.cols), i64::from(self.raster.rows)];
            return squares_near(p, q, k, size, |i, j| self.raster.occupied(i, j));
        }
        self.traverse(p, q)
    }

    /// Amanatides & Woo: the cells from `p`'s to `q`'s, in order.
    fn traverse(&self, p: [f64; 2], q: [f64; 2]) -> bool {
        if !(p.iter().chain(&q).all(|v| v.is_finite())) {
            return false;
        }
        let (mut i, mut j) = (p[0].floor() as i64, p[1].floor() as i64);
        let (ei, ej) = (q[0].floor() as i64, q[1].floor() as i64);
        let (du, dv) = (q[0] - p[0], q[1] - p[1]);
        let step_i = if du > 0.0 { 1 } else { -1 };
        let step_j = if dv > 0.0 { 1 } else { -1 };
        let next = |x: f64, d: f64, cell: i64| {
            if d > 0.0 {
                (cell as f64 + 1.0 - x) / d
            } else if d < 0.0 {
                (x - cell as f64) / -d
            } else {
                f64::INFINITY
            }
        };
        let mut t_i = next(p[0], du, i);
        let mut t_j = next(p[1], dv, j);
        let d_i = if du == 0.0 { f64::INFINITY } else { 1.0 / du.abs() };
        let d_j = if dv == 0.0 { f64::INFINITY } else { 1.0 / dv.abs() };
        // Never more cells than the Manhattan distance between the ends.
        let steps = (ei - i).unsigned_abs() + (ej - j).unsigned_abs();
        if self.raster.occupied(i, j) {
            return true;
        }
        for _ in 0..steps {
            if t_i < t_j {
                i += step_i;
                t_i += d_i;
            } else {
                j += step_j;
                t_j += d_j;
            }
            if self.raster.occupied(i, j) {
                return true;
            }
        }
        false
    }

    /// The box in raster cell coordinates that holds the local box
    /// `lo`–`hi`: its corners' least and greatest `u` and `v` (`uv` is
    /// affine, so the image of the box lies between them). `None` if a
    /// corner is not finite there (`min` and `max` would drop a NaN).
    fn uv_bounds(&self, lo: [f64; 2], hi: [f64; 2]) -> Option<([f64; 2], [f64; 2])> {
        let corners = [lo, [hi[0], lo[1]], hi, [lo[0], hi[1]]].map(|c| self.uv(c));
        if !corners.iter().flatten().all(|v| v.is_finite()) {
            return None;
        }
        let (mut low, mut high) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for c in corners {
            for k in 0..2 {
                (low[k], high[k]) = (low[k].min(c[k]), high[k].max(c[k]));
            }
        }
        Some((low, high))
    }

    /// Whether no step with both ends in the local box `lo`–`hi` can be
    /// [`hit_by`](Self::hit_by) this raster at `clearance`: no occupied
    /// cell lies within the clearance, a cell and a micrometre of the
    /// box's extent in raster cells ([`clear_reach`]), which holds every
    /// cell the traversal or the capsule's box may test (`uv` scales by
    /// 1 / resolution alike on both axes). False if a corner is not
    /// finite.
    ///
    /// # Complexity
    /// O(1), after the raster's cells are first counted (once for it and
    /// all its clones).
    pub(crate) fn clear(&self, lo: [f64; 2], hi: [f64; 2], clearance: f64) -> bool {
        let Some((low, high)) = self.uv_bounds(lo, hi) else { return false };
        let r = &self.raster;
        let counts = r.counts.get_or_init(|| {
            let cols = r.cols as usize;
            SquareCounts::new([cols, r.rows as usize], |i, j| r.occupied(i as i64, j as i64))
        });
        counts.none_near(low, high, clear_reach(clearance, r.resolution_m))
    }

    /// Whether every point of the local box `lo`–`hi` lies in an occupied
    /// cell, judged on every cell of the raster box that holds its corners
    /// widened by [`HOLD_MARGIN_M`] (for the rounding of the steps'
    /// traversal), so that every step ending there is stopped
    /// ([`hit_by`](Self::hit_by)). A box over more than [`MAX_HELD_CELLS`]
    /// cells is not judged (false).
    pub(crate) fn holds(&self, lo: [f64; 2], hi: [f64; 2]) -> bool {
        let Some((low, high)) = self.uv_bounds(lo, hi) else { return false };
        let margin = HOLD_MARGIN_M / self.raster.resolution_m;
        let span = |k: usize| ((low[k] - margin).floor(), (high[k] + margin).floor());
        let ((i0, i1), (j0, j1)) = (span(0), span(1));
        let (w, h) = (f64::from(self.raster.cols), f64::from(self.raster.rows));
        if i0 < 0.0 || j0 < 0.0 || i1 >= w || j1 >= h {
            return false;
        }
        if (i1 - i0 + 1.0) * (j1 - j0 + 1.0) > MAX_HELD_CELLS as f64 {
            return false;
        }
        let (i0, i1, j0, j1) = (i0 as i64, i1 as i64, j0 as i64, j1 as i64);
        (j0..=j1).all(|j| (i0..=i1).all(|i| self.raster.occupied(i, j)))
    }

    /// Whether any occupied cell overlaps the local axis-aligned box
    /// `lo`–`hi` (conservatively: every cell of the raster box that holds
    /// the local box's corners).
    pub(crate) fn overlaps_rect(&self, lo: [f64; 2], hi: [f64; 2]) -> bool {
        let corners = [lo, [hi[0], lo[1]], hi, [lo[0], hi[1]]].map(|c| self.uv(c));
        let (mut umin, mut vmin) = (f64::INFINITY, f64::INFINITY);
        let (mut umax, mut vmax) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        for [u, v] in corners {
            (umin, umax, vmin, vmax) = (umin.min(u), umax.max(u), vmin.min(v), vmax.max(v));
        }
        let (w, h) = (i64::from(self.raster.cols), i64::from(self.raster.rows));
        let clamp = |x: f64, n: i64| (x.floor() as i64).clamp(0, n - 1);
        if umax < 0.0 || vmax < 0.0 || umin >= w as f64 || vmin >= h as f64 {
            return false;
        }
        let (i0, i1, j0, j1) = (clamp(umin, w), clamp(umax, w), clamp(vmin, h), clamp(vmax, h));
        (j0..=j1).any(|j| (i0..=i1).any(|i| self.raster.occupied(i, j)))
    }

    /// The occupied cells within `radius` meters of the agent, as local
    /// outlines (for pictures), at most `max` of them.
    pub(crate) fn outlines(
        &self,
        start: GroundPose,
        radius: f64,
        max: usize,
    ) -> Vec<Vec<(f64, f64)>> {
        let r = &self.raster;
        let c = self.uv([0.0, 0.0]);
        let span = (radius / r.resolution_m).ceil();
        let (w, h) = (i64::from(r.cols), i64::from(r.rows));
        let range = |x: f64, n: i64| {
            let lo = ((x - span).floor() as i64).clamp(0, n);
            let hi = ((x + span).ceil() as i64).clamp(0, n);
            lo..hi
        };
        let mut out = Vec::new();
        for j in range(c[1], h) {
            for i in range(c[0], w) {
                if !r.occupied(i, j) {
                    continue;
                }
                if out.len() >= max {
                    return out;
                }
                let corners = r.cell_corners(i as u32, j as u32);
                out.push(
                    corners
                        .iter()
                        .map(|&[x, y]| {
                            let l = start.relative(GroundPose::new(x, y, 0.0));
                            (l.x, l.y)
                        })
                        .collect(),
                );
            }
        }
        out
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A 10 × 10 raster of 0.5 m cells from (0, 0), occupied in column 4.
    fn wall() -> Occupancy {
        let mut bits = vec![0u8; 13];
        for row in 0..10 {
            let i = row * 10 + 4;
            bits[i / 8] |= 1 << (i % 8);
        }
        Occupancy::new(10, 10, 0.5, [0.0, 0.0], 0.0, bits).unwrap()
    }

    #[test]
    fn a_step_over_an_occupied_column_is_stopped() {
        let local = LocalRaster::new(&wall(), GroundPose::default());
        // Column 4 spans x in [2, 2.5).
        assert!(local.hit_by([1.9, 1.0], [2.6, 1.0], 0.0));
        assert!(local.hit_by([2.2, 1.0], [2.2, 1.1], 0.0));
        assert!(!local.hit_by([1.0, 1.0], [1.9, 1.3], 0.0));
        assert!(!local.hit_by([-5.0, -5.0], [-4.0, -4.0], 0.0));
        // Off the raster's top: free.
        assert!(!local.hit_by([1.9, 5.5], [2.6, 5.5], 0.0));
        assert!(local.hit_by([2.25, 4.9], [2.25, 4.9], 0.0));
    }

    #[test]
    fn the_agent_frame_and_the_raster_yaw_compose() {
        // Agent at (0, 1) facing +y: its right (-y) is world +x.
        let start = GroundPose::new(0.0, 1.0, std::f64::consts::FRAC_PI_2);
        let local = LocalRaster::new(&wall(), start);
        // World (2.25, 1) is 2.25 m to the agent's right.
        assert!(local.hit_by([0.0, -2.25], [0.0, -2.25], 0.0));
        assert!(!local.hit_by([0.0, 2.25], [0.0, 2.25], 0.0));
        // The raster rotated a quarter turn about its origin: column 4 now
        // spans y in [2, 2.5), at negative x.
        let bits = wall().bits().to_vec();
        let turned =
            Occupancy::new(10, 10, 0.5, [0.0, 0.0], std::f64::consts::FRAC_PI_2, bits).unwrap();
        let local = LocalRaster::new(&turned, GroundPose::default());
        assert!(local.hit_by([-1.0, 2.25], [-1.0, 2.25], 0.0));
        assert!(!local.hit_by([2.25, 1.0], [2.25, 1.0], 0.0));
    }

    #[test]
    fn bad_rasters_are_refused_and_spare_bits_cleared() {
        assert!(Occupancy::new(3, 3, 0.0, [0.0, 0.0], 0.0, vec![0, 0]).is_err());
        assert!(Occupancy::new(3, 3, 1.0, [f64::NAN, 0.0], 0.0, vec![0, 0]).is_err());
        assert!(Occupancy::new(3, 3, 1.0, [0.0, 0.0], 0.0, vec![0]).is_err());
        assert!(Occupancy::new(0, 3, 1.0, [0.0, 0.0], 0.0, vec![]).is_err());
        assert!(Occupancy::cells_of(1 << 16, 1 << 16).is_err());
        let a = Occupancy::new(3, 3, 1.0, [0.0, 0.0], 0.0, vec![0xff, 0xff]).unwrap();
        let b = Occupancy::new(3, 3, 1.0, [-0.0, 0.0], 0.0, vec![0xff, 0x01]).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.occupied_cells(), 9);
        let bytes = postcard::to_allocvec(&a).unwrap();
        assert_eq!(postcard::from_bytes::<Occupancy>(&bytes).unwrap(), a);
        let json = serde_json::to_string(&a).unwrap();
        assert_eq!(serde_json::from_str::<Occupancy>(&json).unwrap(), a);
    }

    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A raster of 5 to 59 cells a side, occupied in `blobs` discs of up to
    /// `radius` cells, of random resolution, origin and yaw.
    fn blobs(rng: &mut ChaCha8Rng, blobs: usize, radius: f64) -> Occupancy {
        let (cols, rows) = (rng.random_range(5..60u32), rng.random_range(5..60u32));
        let mut bits = vec![0u8; (cols * rows).div_ceil(8) as usize];
        let blobs: Vec<[f64; 3]> = (0..blobs)
            .map(|_| {
                let c = [
                    rng.random_range(0.0..f64::from(cols)),
                    rng.random_range(0.0..f64::from(rows)),
                ];
                [c[0], c[1], rng.random_range(1.0..radius)]
            })
            .collect();
        for j in 0..rows {
            for i in 0..cols {
                let (u, v) = (f64::from(i) + 0.5, f64::from(j) + 0.5);
                if blobs.iter().any(|b| (u - b[0]).hypot(v - b[1]) < b[2]) {
                    let k = (j * cols + i) as usize;
                    bits[k / 8] |= 1 << (k % 8);
                }
            }
        }
        let resolution = rng.random_range(0.05..0.5);
        let origin = [rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0)];
        Occupancy::new(cols, rows, resolution, origin, rng.random_range(-3.0..3.0), bits)
            .expect("a raster")
    }

    #[test]
    fn a_box_the_raster_holds_has_no_point_a_step_may_end_on() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for case in 0..40 {
            // Blobs of occupied cells, so that whole boxes fall inside some.
            let raster = blobs(&mut rng, 6, 12.0);
            let (cols, rows, resolution) = (raster.cols, raster.rows, raster.resolution_m);
            let start =
                GroundPose::new(rng.random_range(-5.0..5.0), 0.0, rng.random_range(-3.0..3.0));
            let local = LocalRaster::new(&raster, start);
            let reach = resolution * f64::from(cols.max(rows)) * 1.5 + 10.0;
            let mut held = 0;
            for _ in 0..3000 {
                let lo = [rng.random_range(-reach..reach), rng.random_range(-reach..reach)];
                let side = rng.random_range(0.01..1.0) * resolution * 4.0;
                let hi = [lo[0] + side, lo[1] + side];
                if !local.holds(lo, hi) {
                    continue;
                }
                held += 1;
                for _ in 0..20 {
                    let q = [rng.random_range(lo[0]..=hi[0]), rng.random_range(lo[1]..=hi[1])];
                    let from =
                        [q[0] + rng.random_range(-0.3..0.3), q[1] + rng.random_range(-0.3..0.3)];
                    for clearance in [0.0, 0.25] {
                        assert!(
                            local.hit_by(from, q, clearance),
                            "case {case}: {q:?} in {lo:?}-{hi:?}"
                        );
                    }
                }
            }
            assert!(held > 0, "case {case}: no box held");
        }
    }

    /// A point of the box `lo`–`hi`: a corner, a point of a side or one
    /// inside, the first two where rounding is nearest to tell.
    pub(crate) fn in_box(rng: &mut ChaCha8Rng, lo: [f64; 2], hi: [f64; 2]) -> [f64; 2] {
        let mut p = [rng.random_range(lo[0]..=hi[0]), rng.random_range(lo[1]..=hi[1])];
        for k in 0..2 {
            match rng.random_range(0..4) {
                0 => p[k] = lo[k],
                1 => p[k] = hi[k],
                _ => {}
            }
        }
        p
    }

    #[test]
    fn a_step_from_far_off_is_judged_by_the_raster_alone() {
        // 20 × 20 cells of 0.5 m from the origin, column 10 (x in 5–5.5 m)
        // occupied; the map's frame is the world's.
        let mut bits = vec![0u8; 400 / 8];
        for j in 0..20 {
            let k = j * 20 + 10;
            bits[k / 8] |= 1 << (k % 8);
        }
        let raster = Occupancy::new(20, 20, 0.5, [0.0, 0.0], 0.0, bits).expect("a raster");
        let local = LocalRaster::new(&raster, GroundPose::default());
        for far in [1e3, 1e12, f64::MAX / 4.0] {
            assert!(!local.hit_by([-far, 2.0], [4.0, 2.0], 0.0), "stops short of the wall");
            assert!(local.hit_by([-far, 2.0], [7.0, 2.0], 0.0), "crosses the wall");
            assert!(local.hit_by([far, far], [5.2, 3.0], 0.0), "ends in it");
            assert!(!local.hit_by([-far, -far], [-far, far], 0.0), "passes beside the raster");
        }
    }

    #[test]
    fn no_step_in_a_box_clear_of_the_raster_is_stopped() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        for case in 0..60 {
            // Sparse blobs, so that many boxes are far from all of them.
            let count = rng.random_range(0..5);
            let raster = blobs(&mut rng, count, 6.0);
            let start = GroundPose::new(
                rng.random_range(-5.0..5.0),
                rng.random_range(-5.0..5.0),
                rng.random_range(-3.0..3.0),
            );
            let local = LocalRaster::new(&raster, start);
            let res = raster.resolution_m;
            let occupied: Vec<[f64; 2]> = (0..raster.rows)
                .flat_map(|j| (0..raster.cols).map(move |i| (i, j)))
                .filter(|&(i, j)| raster.occupied(i.into(), j.into()))
                .map(|(i, j)| {
                    let c = raster.cell_corners(i, j);
                    let w =
                        GroundPose::new((c[0][0] + c[2][0]) / 2.0, (c[0][1] + c[2][1]) / 2.0, 0.0);
                    let l = start.relative(w);
                    [l.x, l.y]
                })
                .collect();
            let reach = res * f64::from(raster.cols.max(raster.rows)) * 1.5 + 8.0;
            for clearance in [0.0, 0.25] {
                let (mut clear, mut far, mut far_clear) = (0, 0, 0);
                for _ in 0..1500 {
                    let scale = [0.3, 2.0, 8.0, 40.0][rng.random_range(0..4)] * res;
                    let lo = [rng.random_range(-reach..reach), rng.random_range(-reach..reach)];
                    let hi = [
                        lo[0] + rng.random_range(0.0..scale),
                        lo[1] + rng.random_range(0.0..scale),
                    ];
                    let yes = local.clear(lo, hi, clearance);
                    // Far: no occupied cell's centre near enough for the
                    // box's extent on the raster's axes (within √2 of its
                    // half diagonal of the centre), widened by the
                    // clearance and a cell, to reach its cell.
                    let centre = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
                    let half = (hi[0] - lo[0]).hypot(hi[1] - lo[1]) / 2.0;
                    let gap = 1.5 * (half + clearance) + 2.5 * res + 1e-3;
                    if occupied.iter().all(|c| (c[0] - centre[0]).hypot(c[1] - centre[1]) > gap) {
                        far += 1;
                        far_clear += usize::from(yes);
                    }
                    if !yes {
                        continue;
                    }
                    clear += 1;
                    for _ in 0..30 {
                        let (a, b) = (in_box(&mut rng, lo, hi), in_box(&mut rng, lo, hi));
                        assert!(
                            !local.hit_by(a, b, clearance),
                            "case {case}, clearance {clearance}: {a:?} to {b:?} stopped in \
                             {lo:?}-{hi:?}, which is clear"
                        );
                    }
                }
                assert_eq!(
                    far_clear, far,
                    "case {case}, clearance {clearance}: far boxes not clear"
                );
                assert!(far > 100, "case {case}: only {far} boxes far from the raster");
                assert!(occupied.is_empty() || clear < 1500, "case {case}: every box clear");
            }
        }
    }

    #[test]
    fn clear_refuses_what_it_cannot_judge() {
        let local = LocalRaster::new(&wall(), GroundPose::default());
        // Column 4 spans x in [2, 2.5]: a cell and 1.5 m reach it from 0.5.
        assert!(local.clear([-3.0, -3.0], [0.5, 6.0], 0.0));
        assert!(!local.clear([-3.0, -3.0], [0.5, 6.0], 1.5), "the clearance reaches column 4");
        assert!(!local.clear([1.0, 1.0], [1.4, 1.4], 0.25));
        assert!(local.clear([1e300, 1e300], [2e300, 2e300], 0.25), "far off the raster");
        assert!(!local.clear([-1e300, -1e300], [1e300, 1e300], 0.25), "over all of it");
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, f64::MAX] {
            assert!(!local.clear([bad, 0.0], [1.0, 1.0], 0.0), "{bad}");
            assert!(!local.clear([-bad, -bad], [bad, bad], 0.0), "{bad}");
        }
    }
}
