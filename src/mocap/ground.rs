//! A pose on the ground plane, the one 2D type every layer shares, and the
//! window its rates are measured over.

use serde::{Deserialize, Serialize};

/// A root pose on the ground: meters and radians, heading counter-clockwise
/// from +x.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct GroundPose {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
}

impl GroundPose {
    #[must_use]
    pub const fn new(x: f64, y: f64, heading: f64) -> Self {
        Self { x, y, heading }
    }

    /// `local` (given in this pose's frame) expressed in this pose's parent
    /// frame: the composition `self ∘ local`.
    #[must_use]
    pub fn compose(self, local: GroundPose) -> GroundPose {
        self.frame().compose(local)
    }

    /// `other` expressed in this pose's local frame: the inverse of
    /// [`compose`](Self::compose).
    #[must_use]
    pub fn relative(self, other: GroundPose) -> GroundPose {
        self.frame().relative(other)
    }

    /// This pose with its heading's sine and cosine, for moving many poses
    /// through it at the price of one `sin_cos`.
    #[must_use]
    pub fn frame(self) -> PoseFrame {
        let (sin, cos) = self.heading.sin_cos();
        PoseFrame { pose: self, sin, cos }
    }
}

/// A [`GroundPose`] with its heading's sine and cosine worked out: what a
/// path of many frames is moved through. Its answers are those of
/// [`GroundPose::compose`] and [`GroundPose::relative`] to the bit, since
/// those are these.
#[derive(Debug, Clone, Copy)]
pub struct PoseFrame {
    pose: GroundPose,
    sin: f64,
    cos: f64,
}

impl PoseFrame {
    /// [`GroundPose::compose`].
    #[must_use]
    pub fn compose(&self, local: GroundPose) -> GroundPose {
        let (p, s, c) = (self.pose, self.sin, self.cos);
        GroundPose {
            x: p.x + c * local.x - s * local.y,
            y: p.y + s * local.x + c * local.y,
            heading: p.heading + local.heading,
        }
    }

    /// [`GroundPose::relative`].
    #[must_use]
    pub fn relative(&self, other: GroundPose) -> GroundPose {
        let (p, s, c) = (self.pose, self.sin, self.cos);
        let (dx, dy) = (other.x - p.x, other.y - p.y);
        GroundPose { x: c * dx + s * dy, y: -s * dx + c * dy, heading: other.heading - p.heading }
    }
}

/// `angle` wrapped into `(-π, π]`.
#[must_use]
pub fn wrap_angle(angle: f64) -> f64 {
    let wrapped = angle.rem_euclid(std::f64::consts::TAU);
    if wrapped > std::f64::consts::PI { wrapped - std::f64::consts::TAU } else { wrapped }
}

/// Width of the centred window a frame's motion is measured over,
/// seconds: about one walking step, so the sway and yaw of the gait
/// average out (a pelvis sways and yaws within each step) while a 90° turn,
/// a second or two, does not. A clip's top speed, a map's start states and
/// a capability report's envelopes all use it.
pub const WINDOW_S: f64 = 0.5;

/// Frames either side of a window's centre at `fps`: the window is the
/// even frame count at or under [`WINDOW_S`], at least 2.
#[must_use]
pub fn window_half_frames(fps: f64) -> usize {
    ((WINDOW_S * fps / 2.0).floor() as usize).max(1)
}
