//! How fast the root moves and turns at one frame of an edge. A simulator
//! knows this much of an agent (a DIS entity carries its velocity), maps
//! conditioned on current motion start only from frames that match it, and
//! capability reports summarise it per behavior, all over one window width.
//! The two measures still differ in detail: a frame's motion here is path
//! length within its edge (all a map's start state knows), while the
//! report's envelopes take the straight-line displacement over windows that
//! span edge cuts, so near a cut or in a swaying gait the two can disagree
//! (over the same frames, path length is never the shorter).

use super::model::Edge;
use crate::mocap::wrap_angle;

pub use crate::mocap::{WINDOW_S, window_half_frames};

/// The root's ground motion at a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameMotion {
    /// Meters per second along the ground path.
    pub speed_mps: f64,
    /// Heading change, radians per second, counter-clockwise (left) positive.
    pub turn_rate_rad_s: f64,
}

impl Edge {
    /// The motion at `frame` (`0..frames`) of this edge played at `fps`:
    /// path length and heading change over the centred [`WINDOW_S`],
    /// clipped to the edge.
    #[must_use]
    pub fn motion_at(&self, frame: u32, fps: f64) -> FrameMotion {
        let half = window_half_frames(fps);
        let last = self.path.len().saturating_sub(1);
        let k = (frame as usize).min(last);
        let (a, b) = (k.saturating_sub(half), (k + half).min(last));
        if b == a {
            return FrameMotion { speed_mps: 0.0, turn_rate_rad_s: 0.0 };
        }
        let (mut length, mut turn) = (0.0, 0.0);
        for w in self.path[a..=b].windows(2) {
            length += (w[1].x - w[0].x).hypot(w[1].y - w[0].y);
            turn += wrap_angle(w[1].heading - w[0].heading);
        }
        let seconds = (b - a) as f64 / fps;
        FrameMotion { speed_mps: length / seconds, turn_rate_rad_s: turn / seconds }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::{EdgeKind, GroundPose};

    /// An edge along a circle: `speed` m/s, turning `rate` rad/s, at 30 fps.
    fn arc(speed: f64, rate: f64, frames: u32) -> Edge {
        let dt = 1.0 / 30.0;
        let mut pose = GroundPose::default();
        let mut path = vec![pose];
        for _ in 0..frames {
            let step = GroundPose::new(speed * dt, 0.0, rate * dt);
            pose = pose.compose(step);
            path.push(pose);
        }
        Edge {
            id: 0,
            from: 0,
            to: 0,
            kind: EdgeKind::Clip,
            frames,
            delta: pose,
            path,
            max_speed: speed,
            turn_rate: rate.abs(),
            labels: 1,
        }
    }

    #[test]
    fn steady_motion_reads_back_at_every_frame() {
        for (speed, rate) in [(4.0, 0.0), (1.4, -0.8), (0.0, 1.5), (2.0, 3.0)] {
            let e = arc(speed, rate, 20);
            for k in [0, 1, 10, 19] {
                let m = e.motion_at(k, 30.0);
                assert!((m.speed_mps - speed).abs() < 1e-9, "{speed} at {k}: {m:?}");
                assert!((m.turn_rate_rad_s - rate).abs() < 1e-9, "{rate} at {k}: {m:?}");
            }
        }
    }

    #[test]
    fn a_heading_across_pi_is_a_small_turn() {
        let mut e = arc(1.0, 0.0, 4);
        for (i, p) in e.path.iter_mut().enumerate() {
            p.heading = std::f64::consts::PI - 0.01 + 0.01 * i as f64;
            p.heading = wrap_angle(p.heading);
        }
        let m = e.motion_at(2, 30.0);
        assert!((m.turn_rate_rad_s - 0.3).abs() < 1e-9, "{m:?}");
    }
}
