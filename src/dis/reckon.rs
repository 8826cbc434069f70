//! Dead reckoning (IEEE 1278.1 Annex E): where an entity is between two
//! Entity State PDUs. A simulator sends an update only when its entity
//! strays from what the last one predicts (or every few seconds as a
//! heartbeat), so a receiver that does not extrapolate answers from
//! stale positions.
//!
//! Time runs from the update's arrival at the gateway, not from the PDU's
//! timestamp: simulators' clocks are seldom synchronised, and a relative
//! timestamp means nothing to a receiver.
//!
//! The world-frame algorithms are exact (F: fixed orientation, R:
//! rotating; P: constant velocity, V: constant acceleration). The body-frame
//! ones (xxB) move along the body axes as they were at the update, which
//! is exact for FPB and FVB and first order in the turn for RPB and RVB.

use glam::{DMat3, DVec3};

use super::geodesy::{LocalFrame, body_axes};

/// The PDU's dead-reckoning algorithm field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Algorithm {
    /// 1: does not move. Also what "other" (0) and unknown values get: a
    /// receiver cannot extrapolate by an algorithm it does not know.
    Static,
    Fpw,
    Rpw,
    Rvw,
    Fvw,
    Fpb,
    Rpb,
    Rvb,
    Fvb,
}

impl Algorithm {
    /// The algorithm a PDU's field names.
    #[must_use]
    pub fn from_field(value: u8) -> Self {
        match value {
            2 => Self::Fpw,
            3 => Self::Rpw,
            4 => Self::Rvw,
            5 => Self::Fvw,
            6 => Self::Fpb,
            7 => Self::Rpb,
            8 => Self::Rvb,
            9 => Self::Fvb,
            _ => Self::Static,
        }
    }

    /// The PDU field's value.
    #[must_use]
    pub fn field(self) -> u8 {
        match self {
            Self::Static => 1,
            Self::Fpw => 2,
            Self::Rpw => 3,
            Self::Rvw => 4,
            Self::Fvw => 5,
            Self::Fpb => 6,
            Self::Rpb => 7,
            Self::Rvb => 8,
            Self::Fvb => 9,
        }
    }

    fn rotates(self) -> bool {
        matches!(self, Self::Rpw | Self::Rvw | Self::Rpb | Self::Rvb)
    }

    fn accelerates(self) -> bool {
        matches!(self, Self::Rvw | Self::Fvw | Self::Rvb | Self::Fvb)
    }

    fn in_body(self) -> bool {
        matches!(self, Self::Fpb | Self::Rpb | Self::Rvb | Self::Fvb)
    }
}

/// An entity's state as its last update gave it, in ECEF (velocity and
/// acceleration as the PDU has them: world axes, or body axes for the
/// body-frame algorithms).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    pub algorithm: Algorithm,
    pub position: DVec3,
    pub velocity: DVec3,
    pub acceleration: DVec3,
    /// Euler angles ψ, θ, φ, radians.
    pub euler: [f64; 3],
    /// Angular velocity about the body axes, rad/s.
    pub angular_velocity: DVec3,
}

/// Where an entity is on the site's ground, how it faces and moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundState {
    /// Metres east and north of the origin, and up.
    pub x_m: f64,
    pub y_m: f64,
    pub z_m: f64,
    /// Counter-clockwise from east, radians; the last known one when the
    /// body faces straight up or down.
    pub heading_rad: f64,
    /// Horizontal speed, m/s.
    pub speed_mps: f64,
    /// Heading rate, rad/s, counter-clockwise (left) positive.
    pub turn_rate_rad_s: f64,
}

impl Kinematics {
    /// The state `dt` seconds after the update: position, world velocity
    /// and the rows of the world-to-body rotation (forward, right, down).
    #[must_use]
    pub fn at(&self, dt: f64) -> (DVec3, DVec3, DMat3) {
        let axes = body_axes(self.euler);
        let start = DMat3::from_cols(axes[0], axes[1], axes[2]).transpose();
        let dt = if dt.is_finite() { dt.max(0.0) } else { 0.0 };
        let a = if self.algorithm.accelerates() { self.acceleration } else { DVec3::ZERO };
        // Body-frame vectors into world axes, as the body was at the update.
        let to_world = |v: DVec3| if self.algorithm.in_body() { start.transpose() * v } else { v };
        let (v0, a) = (to_world(self.velocity), to_world(a));
        let (position, velocity) = match self.algorithm {
            Algorithm::Static => (self.position, v0),
            _ => (self.position + v0 * dt + 0.5 * a * dt * dt, v0 + a * dt),
        };
        let rotation = if self.algorithm.rotates() {
            rotated(start, self.angular_velocity, dt)
        } else {
            start
        };
        (position, velocity, rotation)
    }

    /// The state `dt` seconds after the update in `frame`'s ground plane.
    /// `last_heading` stands in when the body faces straight up or down.
    #[must_use]
    pub fn ground(&self, frame: &LocalFrame, dt: f64, last_heading: f64) -> GroundState {
        let (position, velocity, rotation) = self.at(dt);
        let p = frame.point(position);
        let v = frame.vector(velocity);
        let forward_ecef = rotation.row(0);
        let heading = frame.heading(forward_ecef).unwrap_or(last_heading);
        // The forward axis turns at ω_world × f; its heading at
        // (f_e ḟ_n − f_n ḟ_e) / (f_e² + f_n²).
        let omega = frame.vector(rotation.transpose() * self.angular_velocity);
        let f = frame.vector(forward_ecef);
        let df = omega.cross(f);
        let ground = f.x * f.x + f.y * f.y;
        let turn = if ground > 1e-12 { (f.x * df.y - f.y * df.x) / ground } else { 0.0 };
        GroundState {
            x_m: p.x,
            y_m: p.y,
            z_m: p.z,
            heading_rad: heading,
            speed_mps: v.x.hypot(v.y),
            turn_rate_rad_s: turn,
        }
    }
}

/// `start` (world-to-body rows) after turning at `omega` (body axes,
/// rad/s) for `dt` seconds: the standard's DR matrix
/// `(1 − cos ωt)/ω² ωωᵀ + cos ωt I − sin ωt/ω Ω` times `start`.
fn rotated(start: DMat3, omega: DVec3, dt: f64) -> DMat3 {
    let w = omega.length();
    if !(w * dt).is_finite() || w * dt < 1e-12 {
        return start;
    }
    let angle = w * dt;
    let (s, c) = angle.sin_cos();
    let outer = DMat3::from_cols(omega * omega.x, omega * omega.y, omega * omega.z);
    let skew = DMat3::from_cols(
        DVec3::new(0.0, omega.z, -omega.y),
        DVec3::new(-omega.z, 0.0, omega.x),
        DVec3::new(omega.y, -omega.x, 0.0),
    );
    let dr = outer * ((1.0 - c) / (w * w)) + DMat3::IDENTITY * c - skew * (s / w);
    dr * start
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dis::geodesy::{Geodetic, euler_facing};

    fn site() -> (Geodetic, LocalFrame) {
        let origin = Geodetic::try_new(40.0, -75.0, 50.0).unwrap();
        (origin, LocalFrame::new(origin))
    }

    /// A level entity at the origin facing `heading`, moving at `v`
    /// (east, north) m/s, turning at `yaw_rate` about its body z (down).
    fn entity(algorithm: Algorithm, heading: f64, v: [f64; 2], yaw_rate: f64) -> Kinematics {
        let (origin, frame) = site();
        Kinematics {
            algorithm,
            position: origin.to_ecef(),
            velocity: frame.ecef_vector(DVec3::new(v[0], v[1], 0.0)),
            acceleration: DVec3::ZERO,
            euler: euler_facing(origin, heading),
            angular_velocity: DVec3::new(0.0, 0.0, yaw_rate),
        }
    }

    #[test]
    fn static_entities_stay_put_but_keep_their_speed() {
        let (_, frame) = site();
        let k = entity(Algorithm::Static, 0.5, [3.0, 4.0], 0.0);
        let g = k.ground(&frame, 5.0, 0.0);
        assert!(g.x_m.abs() < 1e-6 && g.y_m.abs() < 1e-6, "{g:?}");
        assert!((g.speed_mps - 5.0).abs() < 1e-9);
        assert!((g.heading_rad - 0.5).abs() < 1e-9);
    }

    #[test]
    fn fpw_moves_in_a_straight_line() {
        let (_, frame) = site();
        let k = entity(Algorithm::Fpw, 1.0, [3.0, 4.0], 0.4);
        let g = k.ground(&frame, 2.0, 0.0);
        // The tangent plane: straight in ECEF is straight in ENU.
        assert!((g.x_m - 6.0).abs() < 1e-6 && (g.y_m - 8.0).abs() < 1e-6, "{g:?}");
        assert!((g.heading_rad - 1.0).abs() < 1e-9, "F: the orientation is fixed");
    }

    #[test]
    fn rvw_accelerates_and_turns() {
        let (_, frame) = site();
        let mut k = entity(Algorithm::Rvw, 0.0, [2.0, 0.0], -0.5);
        k.acceleration = frame.ecef_vector(DVec3::new(1.0, 0.0, 0.0));
        let g = k.ground(&frame, 2.0, 0.0);
        // x = 2·2 + ½·1·4 = 6; v = 4.
        assert!((g.x_m - 6.0).abs() < 1e-6 && g.y_m.abs() < 1e-6, "{g:?}");
        assert!((g.speed_mps - 4.0).abs() < 1e-6);
        // A negative yaw about a down axis turns left: +0.5 rad/s, 1 rad.
        assert!((g.turn_rate_rad_s - 0.5).abs() < 1e-9, "{g:?}");
        assert!((g.heading_rad - 1.0).abs() < 1e-9, "{g:?}");
    }

    #[test]
    fn body_velocity_goes_along_the_heading() {
        let (origin, frame) = site();
        let mut k = entity(Algorithm::Fpb, std::f64::consts::FRAC_PI_2, [0.0, 0.0], 0.0);
        k.velocity = DVec3::new(2.0, 0.0, 0.0); // forward, body axes
        k.position = origin.to_ecef();
        let g = k.ground(&frame, 3.0, 0.0);
        assert!(g.x_m.abs() < 1e-6 && (g.y_m - 6.0).abs() < 1e-6, "north: {g:?}");
    }

    #[test]
    fn unknown_algorithms_do_not_move() {
        assert_eq!(Algorithm::from_field(0), Algorithm::Static);
        assert_eq!(Algorithm::from_field(200), Algorithm::Static);
        for v in 1..=9 {
            assert_eq!(Algorithm::from_field(v).field(), v);
        }
        let (_, frame) = site();
        let k = entity(Algorithm::Fpw, 0.0, [1.0, 0.0], 0.0);
        let g = k.ground(&frame, f64::NAN, 0.0);
        assert!(g.x_m.abs() < 1e-6, "a non-finite age is no time at all");
    }
}
