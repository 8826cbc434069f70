//! Bounds every parser and the ingest path enforce, so no input can make us
//! allocate, loop or compute without limit. Each has a default sized for
//! real capture and can be changed by whoever hosts the library; going past
//! one is a [`LimitExceeded`] naming it.

use crate::limit::LimitExceeded;

/// Upper bounds on what a clip or skeleton file may contain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Bytes read from one file.
    pub max_bytes: u64,
    /// Frames in one clip.
    pub max_frames: usize,
    /// Joints (bones, end sites included) in one skeleton.
    pub max_joints: usize,
    /// Nesting depth of the joint hierarchy.
    pub max_depth: usize,
    /// Bytes on one line.
    pub max_line_bytes: usize,
    /// Frames × joints of one clip: what forward kinematics stores (24 bytes
    /// each). Each factor alone being in bounds is not enough.
    pub max_samples: usize,
    /// Lowest source frame rate, Hz (BVH `Frame Time`, the rate given for AMC).
    pub min_fps: f64,
    /// Highest source frame rate, Hz.
    pub max_fps: f64,
    /// Largest distance of any joint from the origin, meters, once the unit
    /// is applied: capture volumes are tens of meters, and the graph's f32
    /// arithmetic needs coordinates far from overflow.
    pub max_coordinate_m: f64,
    /// Frame-range labels of one clip.
    pub max_label_ranges: usize,
}

impl Default for Limits {
    /// Generous for real capture (a CMU clip is < 1 MB, < 10k frames,
    /// 31 bones; an hour at 120 Hz of a 31-joint rig is 13M samples) and
    /// small enough that a hostile file cannot hurt the server.
    fn default() -> Self {
        Self {
            max_bytes: 256 << 20,
            max_frames: 1_000_000,
            max_joints: 1024,
            max_depth: 128,
            max_line_bytes: 1 << 20,
            max_samples: 1 << 24,
            min_fps: 1.0,
            max_fps: 1000.0,
            max_coordinate_m: 1e5,
            max_label_ranges: 10_000,
        }
    }
}

impl Limits {
    /// `frames × joints` within [`max_samples`](Self::max_samples).
    ///
    /// # Errors
    /// `max_samples`, with the product.
    pub fn check_samples(&self, frames: usize, joints: usize) -> Result<(), LimitExceeded> {
        let samples = frames as f64 * joints as f64;
        LimitExceeded::check("max_samples", "frames × joints", samples, self.max_samples as f64)
    }

    /// A source frame rate within [`min_fps`](Self::min_fps) and
    /// [`max_fps`](Self::max_fps).
    ///
    /// # Errors
    /// The limit the rate is past (a NaN rate is under `min_fps`).
    pub fn check_fps(&self, fps: f64) -> Result<(), LimitExceeded> {
        LimitExceeded::check_min("min_fps", "the frame rate (Hz)", fps, self.min_fps)?;
        LimitExceeded::check("max_fps", "the frame rate (Hz)", fps, self.max_fps)
    }
}
