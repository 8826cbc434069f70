//! Maps conditioned on the agent's current motion. An agent is never "in
//! any state": a runner at 4 m/s cannot stop at once, a walker at 0.5 m/s
//! is not yet at full speed. A [`MotionState`] (what a simulator knows; a
//! DIS entity's linear and angular velocity map to it directly) keeps the
//! start states whose frames move like that, so the map answers from where
//! the agent is in its gait, not from its best frame. Fewer starts can only
//! make a minimum larger, so a conditioned map never undercuts the
//! unconditioned one; [`compute_map`](super::compute_map) holds it to that
//! where a search's discretization would let it slip by a few frames.

use serde::{Deserialize, Serialize};

use super::unroll::CostMapError;
use crate::graph::FrameMotion;

/// The speed tolerance when a caller gives none, m/s: about the speed a
/// root gains and loses within one stride.
pub const DEFAULT_SPEED_TOLERANCE_MPS: f64 = 0.3;
/// The turn-rate tolerance when a caller gives none, rad/s (20°/s).
pub const DEFAULT_TURN_TOLERANCE_RAD_S: f64 = 0.35;

/// The agent's current root motion, with how closely a start frame must
/// match it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MotionState {
    /// Ground speed, m/s.
    pub speed_mps: f64,
    pub speed_tolerance_mps: f64,
    /// Heading rate, rad/s, counter-clockwise (left) positive; `None`
    /// matches any.
    pub turn_rate_rad_s: Option<f64>,
    pub turn_tolerance_rad_s: f64,
}

impl MotionState {
    /// Moving at `speed_mps` at any turn rate, default tolerance.
    #[must_use]
    pub fn at_speed(speed_mps: f64) -> Self {
        Self {
            speed_mps,
            speed_tolerance_mps: DEFAULT_SPEED_TOLERANCE_MPS,
            turn_rate_rad_s: None,
            turn_tolerance_rad_s: DEFAULT_TURN_TOLERANCE_RAD_S,
        }
    }

    /// Whether a frame moving like `m` is a start state for this motion.
    #[must_use]
    pub fn matches(&self, m: FrameMotion) -> bool {
        (m.speed_mps - self.speed_mps).abs() <= self.speed_tolerance_mps
            && self
                .turn_rate_rad_s
                .is_none_or(|rate| (m.turn_rate_rad_s - rate).abs() <= self.turn_tolerance_rad_s)
    }

    /// Finite, non-negative speed and tolerances, finite turn rate.
    ///
    /// # Errors
    /// The first field at fault, named as the service spells it.
    pub fn validate(&self) -> Result<(), CostMapError> {
        let fields = [
            ("current.speed_mps", self.speed_mps),
            ("current.speed_tolerance_mps", self.speed_tolerance_mps),
            ("current.turn_tolerance_rad_s", self.turn_tolerance_rad_s),
        ];
        for (field, value) in fields {
            if !(value.is_finite() && value >= 0.0) {
                return Err(CostMapError::invalid(field, "must be finite and non-negative"));
            }
        }
        if self.turn_rate_rad_s.is_some_and(|r| !r.is_finite()) {
            return Err(CostMapError::invalid("current.turn_rate_rad_s", "must be finite"));
        }
        Ok(())
    }

    /// The error when no frame of `behavior` moves like this, with the
    /// range its frames do show, so the caller can tell what would match.
    pub(crate) fn unmatched(
        &self,
        behavior: &str,
        speeds: [f64; 2],
        turns: [f64; 2],
    ) -> CostMapError {
        let turning = self.turn_rate_rad_s.map_or(String::new(), |rate| {
            format!(" turning {rate:.2} ± {:.2} rad/s", self.turn_tolerance_rad_s)
        });
        CostMapError::invalid(
            "current",
            format!(
                "no frame of behavior `{behavior}` moves at {:.2} ± {:.2} m/s{turning}; \
                 its frames move at {:.2}–{:.2} m/s, turning {:.2}–{:.2} rad/s",
                self.speed_mps, self.speed_tolerance_mps, speeds[0], speeds[1], turns[0], turns[1],
            ),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(speed_mps: f64, turn_rate_rad_s: f64) -> FrameMotion {
        FrameMotion { speed_mps, turn_rate_rad_s }
    }

    #[test]
    fn matching_is_within_both_tolerances() {
        let run = MotionState { turn_rate_rad_s: Some(0.0), ..MotionState::at_speed(4.0) };
        assert!(run.matches(frame(4.2, 0.1)));
        assert!(run.matches(frame(3.7, -0.35)));
        assert!(!run.matches(frame(3.6, 0.0)));
        assert!(!run.matches(frame(4.0, 0.5)));
        assert!(MotionState::at_speed(4.0).matches(frame(4.0, 3.0)), "any turn rate");
    }

    #[test]
    fn absurd_states_name_their_field() {
        let bad = [
            (MotionState::at_speed(-1.0), "current.speed_mps"),
            (MotionState::at_speed(f64::NAN), "current.speed_mps"),
            (
                MotionState { speed_tolerance_mps: -0.1, ..MotionState::at_speed(1.0) },
                "current.speed_tolerance_mps",
            ),
            (
                MotionState { turn_rate_rad_s: Some(f64::INFINITY), ..MotionState::at_speed(1.0) },
                "current.turn_rate_rad_s",
            ),
            (
                MotionState { turn_tolerance_rad_s: f64::NAN, ..MotionState::at_speed(1.0) },
                "current.turn_tolerance_rad_s",
            ),
        ];
        for (state, field) in bad {
            match state.validate() {
                Err(CostMapError::InvalidParameter { field: f, .. }) => assert_eq!(f, field),
                other => panic!("{state:?}: {other:?}"),
            }
        }
        assert!(MotionState::at_speed(0.0).validate().is_ok());
    }
}
