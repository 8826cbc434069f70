//! The all-pairs window distance of Kovar et al. (2002), DESIGN.md §2:
//! how well the motion starting at one window can be continued from
//! another once the second is turned about the vertical and slid on the
//! ground to match the first. Everything later in the motion graph
//! (transitions, blends) starts from these numbers.
//!
//! # Definition
//! Frames are global joint positions in meters, mocap y-up, frame-major
//! (`joints` positions per frame). A window of `WS` frames starting at frame
//! `f` is the weighted point set `{p(f+i, j)}` (`i < WS`, weight `w_j`), and
//!
//! `D(a, b) = min_T Σ_i Σ_j w_j ‖p(f_a+i, j) − T p(f_b+i, j)‖²`
//!
//! where `T q = R_y(θ) q + (t_x, 0, t_z)`: window **b is moved onto window
//! a**. `R_y(θ)` is the right-handed rotation about mocap +y (glam's
//! `from_rotation_y`), so a positive θ turns the ground plane
//! `(x, y) = (x_m, −z_m)` counter-clockwise: a left turn. With `W = WS·Σw`,
//! window centroids `c_a, c_b` and centred coordinates,
//! `B = Σw(x x' + z z')`, `A = Σw(x z' − x' z)`, `θ = atan2(A, B)`,
//! `t = c_a − R_y(θ) c_b` and `D = S_a + S_b − 2Σw y y' − 2√(A² + B²)`,
//! `S` being each window's centred second moment (x and z about the
//! window's centroid; y about each joint's mean height over the set: the
//! alignment does not move vertically, so a per-joint constant cancels in
//! D, and it keeps S, and with it the f32 error bound, small: a person
//! standing still has a second moment of a few m² about that, not the tens
//! their height spread gives). `W` is folded into the centring. D is
//! symmetric; `D(a, a) = 0`.
//!
//! The exact f64 value (`exact`) is evaluated as
//! `D = S_xz,a + S_xz,b − 2√(A² + B²) + Σw (y − y')²`: the same number,
//! but with no term that depends on the set's mean heights, so a pair's
//! bits are those of its two windows whichever other clips share the set.
//! That is what lets an incremental build (`graph::incremental`) compute
//! only the new pairs and still equal a full build byte for byte.
//!
//! # Layout
//! - this file: [`Windows`] (the window set, clip-aware) and
//!   [`Alignment`].
//! - `exact`: the exact f64 per-pair [`Windows::pair`] and
//!   [`Windows::distance`], the definition every faster path answers to.
//! - `tile`: the f32 GEMM tiles of the all-pairs pass (frame-level Gram
//!   matrices summed along diagonals; see there for why).
//! - `candidates`: [`Windows::candidates`], the pass itself, keeping only
//!   transition candidates.
//! - `refine`: the exact f64 re-check of what the screen kept.
//! - `region`: [`Region`], the part of the pair matrix one pass covers
//!   (a triangle within one range of windows, or a rectangle between two),
//!   and its tiles.
//! - `percentile`: [`Windows::percentile`], thresholds from an exact
//!   sample of pairs.
//! - `bound`: a lower bound on `D` from each window's moments, which lets
//!   the pass skip tiles no pair of which can be under the threshold.
//! - `profile`: a pairwise tighter bound from each window's heights and
//!   ground radii (neither moves under the alignment), projected to a few
//!   principal directions.
//! - `sparse`: the index over boxes of short runs in that projection,
//!   which finds the tiles the pass computes without forming the others;
//!   near runs are tested window by window, and the few window pairs that
//!   pass get their exact distance before a tile is computed for them.
//! - `screen`: the vectorised f32 screen of one tile.

mod bound;
mod candidates;
mod exact;
mod percentile;
mod profile;
mod refine;
mod region;
mod screen;
mod sparse;
mod tile;

#[cfg(test)]
mod tests;

use std::ops::Range;

use glam::DVec3;
use rayon::prelude::*;

use crate::graph::GroundPose;

pub(crate) use bound::Span;
pub use candidates::{
    Candidate, CandidateParams, Candidates, DEFAULT_BLOCK, PERCENTILE_SAMPLE, PhaseSeconds,
    Threshold,
};
pub use region::Region;

/// The 3×3 neighbourhood of a pair, without the pair itself, in the
/// order both the pass and the f64 re-check use.
const NEIGHBOURS: [(i8, i8); 8] =
    [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)];

/// Why a window set or a candidate request was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DistanceError {
    #[error("a frame needs at least one joint")]
    NoJoints,
    #[error("{positions} positions are not a whole number of {joints}-joint frames")]
    Shape { positions: usize, joints: usize },
    #[error("{weights} weights for {joints} joints")]
    WeightCount { weights: usize, joints: usize },
    #[error("weight of joint {joint} is {value}; weights must be finite and >= 0")]
    BadWeight { joint: usize, value: f64 },
    #[error("all joint weights are zero")]
    ZeroWeights,
    #[error("the window must be at least one frame")]
    ZeroWindow,
    #[error("clip {clip} spans frames {start}..{end} but there are {frames} frames")]
    ClipRange { clip: usize, start: usize, end: usize, frames: usize },
    #[error("too many clips ({0})")]
    TooManyClips(usize),
    #[error("position of joint {joint} in frame {frame} is not finite")]
    NotFinite { frame: usize, joint: usize },
    #[error("invalid candidate parameter: {0}")]
    Params(String),
    #[error("distance pass {0}")]
    Interrupted(#[from] crate::control::Interrupted),
}

/// The rigid ground motion that best puts window b onto window a, and the
/// distance left after it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Alignment {
    /// `D(a, b)`, in m² summed over the weighted window points.
    pub distance: f64,
    /// Rotation about mocap +y, radians; positive is a left turn.
    pub theta: f64,
    /// Ground translation `(t_x, t_z)` in mocap meters, applied after the
    /// rotation.
    pub translation: (f64, f64),
}

impl Alignment {
    /// Moves a point of window b's clip into window a's frame:
    /// `R_y(θ) p + (t_x, 0, t_z)`. Blending a transition a → b plays b's
    /// frames through this.
    #[inline]
    #[must_use]
    pub fn apply(&self, p: DVec3) -> DVec3 {
        let (s, c) = self.theta.sin_cos();
        let (tx, tz) = self.translation;
        DVec3::new(c * p.x + s * p.z + tx, p.y, -s * p.x + c * p.z + tz)
    }

    /// The same motion on the ground plane `(x_m, −z_m)`:
    /// `ground_pose().compose(q)` is where [`apply`](Self::apply) puts a
    /// ground pose `q` of window b.
    #[inline]
    #[must_use]
    pub fn ground_pose(&self) -> GroundPose {
        GroundPose::new(self.translation.0, -self.translation.1, self.theta)
    }
}

/// All windows of a set of clips, ready for window distances.
///
/// Window `k` starts at global frame `starts[k]` and covers `window`
/// frames of one clip; windows never cross a clip boundary, and windows of
/// one clip are numbered consecutively in frame order, clip by clip.
#[derive(Debug, Clone)]
pub struct Windows<'a> {
    positions: &'a [DVec3],
    joints: usize,
    weights: &'a [f64],
    window: usize,
    starts: Vec<usize>,
    clip_of: Vec<u32>,
    /// Weighted ground centroid `(x, z)` of each window, mocap meters.
    centroids: Vec<(f64, f64)>,
    /// Centred second moment `S` of each window (x, z about its centroid,
    /// y about each joint's entry in `heights`).
    moments: Vec<f64>,
    /// The ground part `S_xz` of each window's moment (x, z about its own
    /// centroid), summed directly: what the exact distance takes, since
    /// unlike `S_y` it does not depend on which clips share the set.
    ground_moments: Vec<f64>,
    /// Per window, `2J` norms: of each joint's centred ground coordinates
    /// over the window, then of its centred heights (`Σ` of their squares
    /// is `S`), for the lower bound of `bound`.
    norms: Vec<f64>,
    /// Mean height of each joint over all frames: subtracting it is exact
    /// (D only sees height differences of the same joint) and keeps the
    /// moments, and so the f32 error bound, small.
    heights: Vec<f64>,
    /// `√w_j` per joint, for the profiles of `profile`.
    root_weights: Vec<f64>,
    /// `w_j` of every point of a window, frame by frame.
    point_weights: Vec<f64>,
    /// `Σ_j w_j`.
    weight_sum: f64,
}

impl<'a> Windows<'a> {
    /// Windows of `window` frames at every start inside each clip; `clips`
    /// are global frame ranges into `positions`.
    ///
    /// # Errors
    /// Shapes that do not match, negative or non-finite weights, all-zero
    /// weights, a zero window, clip ranges outside the frames, non-finite
    /// positions inside a clip.
    pub fn new(
        positions: &'a [DVec3],
        joints: usize,
        weights: &'a [f64],
        window: usize,
        clips: &[Range<usize>],
    ) -> Result<Self, DistanceError> {
        if joints == 0 {
            return Err(DistanceError::NoJoints);
        }
        if !positions.len().is_multiple_of(joints) {
            return Err(DistanceError::Shape { positions: positions.len(), joints });
        }
        if weights.len() != joints {
            return Err(DistanceError::WeightCount { weights: weights.len(), joints });
        }
        if let Some((joint, &value)) =
            weights.iter().enumerate().find(|(_, w)| !(w.is_finite() && **w >= 0.0))
        {
            return Err(DistanceError::BadWeight { joint, value });
        }
        let weight_sum: f64 = weights.iter().sum();
        if weight_sum <= 0.0 {
            return Err(DistanceError::ZeroWeights);
        }
        if window == 0 {
            return Err(DistanceError::ZeroWindow);
        }
        if u32::try_from(clips.len()).is_err() {
            return Err(DistanceError::TooManyClips(clips.len()));
        }
        let frames = positions.len() / joints;
        let mut starts = Vec::new();
        let mut clip_of = Vec::new();
        for (clip, r) in clips.iter().enumerate() {
            if r.start > r.end || r.end > frames {
                let (start, end) = (r.start, r.end);
                return Err(DistanceError::ClipRange { clip, start, end, frames });
            }
            let flat = &positions[r.start * joints..r.end * joints];
            if let Some(k) = flat.iter().position(|p| !p.is_finite()) {
                let (frame, joint) = (r.start + k / joints, k % joints);
                return Err(DistanceError::NotFinite { frame, joint });
            }
            if r.end - r.start >= window {
                starts.extend(r.start..=r.end - window);
                // Cannot truncate: clips.len() fits u32 (checked above).
                clip_of.resize(starts.len(), clip as u32);
            }
        }
        let mut heights = vec![0.0; joints];
        let mut count = 0usize;
        for r in clips {
            for frame in positions[r.start * joints..r.end * joints].chunks_exact(joints) {
                heights.iter_mut().zip(frame).for_each(|(h, p)| *h += p.y);
                count += 1;
            }
        }
        if count > 0 {
            heights.iter_mut().for_each(|h| *h /= count as f64);
        }
        // Sized by the window only when a window fits in some clip, so
        // never by more than the frames given.
        let point_weights = (0..if starts.is_empty() { 0 } else { window })
            .flat_map(|_| weights.iter().copied())
            .collect();
        let mut set = Windows {
            positions,
            joints,
            weights,
            window,
            starts,
            clip_of,
            centroids: Vec::new(),
            moments: Vec::new(),
            ground_moments: Vec::new(),
            norms: Vec::new(),
            point_weights,
            heights,
            root_weights: weights.iter().map(|w| w.sqrt()).collect(),
            weight_sum,
        };
        // Each window's figures are its own: work them out in parallel.
        let mut norms = vec![0.0; set.len() * 2 * joints];
        let figures: Vec<((f64, f64), f64, f64)> = norms
            .par_chunks_mut(2 * joints)
            .enumerate()
            .map(|(k, out)| {
                let centroid = set.centroid(k);
                let (moment, ground) = set.moment_and_norms(k, centroid, out);
                (centroid, moment, ground)
            })
            .collect();
        set.centroids = figures.iter().map(|f| f.0).collect();
        set.moments = figures.iter().map(|f| f.1).collect();
        set.ground_moments = figures.iter().map(|f| f.2).collect();
        set.norms = norms;
        Ok(set)
    }

    /// Number of windows.
    #[must_use]
    pub fn len(&self) -> usize {
        self.starts.len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.starts.is_empty()
    }

    /// Frames per window (`WS`).
    #[must_use]
    pub fn window(&self) -> usize {
        self.window
    }

    /// Joints per frame (`J`).
    #[must_use]
    pub fn joints(&self) -> usize {
        self.joints
    }

    /// Global start frame of every window.
    #[must_use]
    pub fn starts(&self) -> &[usize] {
        &self.starts
    }

    /// Clip index of every window.
    #[must_use]
    pub fn clip_of(&self) -> &[u32] {
        &self.clip_of
    }

    /// Whether `(a, b)` may ever be a transition: not the same clip closer
    /// than one window.
    #[must_use]
    pub fn allowed(&self, a: usize, b: usize) -> bool {
        self.clip_of[a] != self.clip_of[b] || self.starts[a].abs_diff(self.starts[b]) >= self.window
    }

    /// The windows next to `k` in its own clip (`k − 1`, `k + 1`), which
    /// make up the local-minimum neighbourhood.
    fn has_prev(&self, k: usize) -> bool {
        k > 0 && self.clip_of[k - 1] == self.clip_of[k]
    }

    fn has_next(&self, k: usize) -> bool {
        k + 1 < self.len() && self.clip_of[k + 1] == self.clip_of[k]
    }

    /// Per window: one past the last window of its clip.
    fn clip_ends(&self) -> Vec<usize> {
        let mut clip_end = vec![0; self.len()];
        for k in (0..self.len()).rev() {
            clip_end[k] = if self.has_next(k) { clip_end[k + 1] } else { k + 1 };
        }
        clip_end
    }

    /// The neighbour of `(a, b)` at `step` (from [`NEIGHBOURS`]), when
    /// both moved windows stay in their clips.
    fn neighbour(&self, a: usize, b: usize, (da, db): (i8, i8)) -> Option<(usize, usize)> {
        let step = |k: usize, d: i8| match d {
            -1 => self.has_prev(k).then(|| k - 1),
            1 => self.has_next(k).then(|| k + 1),
            _ => Some(k),
        };
        Some((step(a, da)?, step(b, db)?))
    }

    /// The positions of window `k`, frame-major.
    fn span(&self, k: usize) -> &[DVec3] {
        let start = self.starts[k] * self.joints;
        &self.positions[start..start + self.window * self.joints]
    }

    /// The points of window `k`, frame by frame, with their weights.
    fn points(&self, k: usize) -> impl Iterator<Item = (f64, DVec3)> + '_ {
        let frames = self.span(k).chunks_exact(self.joints);
        frames.flat_map(|f| self.weights.iter().zip(f).map(|(&w, &p)| (w, p)))
    }

    /// The weighted ground centroid of window `k`.
    fn centroid(&self, k: usize) -> (f64, f64) {
        let total = self.weight_sum * self.window as f64;
        let (sx, sz) = self.points(k).fold((0.0, 0.0), |(x, z), (w, p)| (x + w * p.x, z + w * p.z));
        (sx / total, sz / total)
    }

    /// The centred second moment `S` of window `k` and its ground part
    /// `S_xz`; writes its `2J` norms (see `norms`) into `parts`, zeroed.
    fn moment_and_norms(&self, k: usize, (cx, cz): (f64, f64), parts: &mut [f64]) -> (f64, f64) {
        let j = self.joints;
        let mut ground = 0.0;
        for frame in self.span(k).chunks_exact(j) {
            for (i, ((p, w), h)) in frame.iter().zip(self.weights).zip(&self.heights).enumerate() {
                let (x, y, z) = (p.x - cx, p.y - h, p.z - cz);
                let g = w * (x * x + z * z);
                parts[i] += g;
                parts[j + i] += w * y * y;
                ground += g;
            }
        }
        let moment = parts.iter().sum();
        parts.iter_mut().for_each(|v| *v = v.sqrt());
        (moment, ground)
    }

    /// Window `k`'s second moment in its ground and height parts
    /// (`S_xz + S_y = S`, up to rounding).
    fn moment_parts(&self, k: usize) -> (f64, f64) {
        let norms = &self.norms[2 * self.joints * k..2 * self.joints * (k + 1)];
        let (ground, height) = norms.split_at(self.joints);
        let squares = |v: &[f64]| v.iter().map(|n| n * n).sum();
        (squares(ground), squares(height))
    }
}
