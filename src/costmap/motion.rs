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

    /// For a caller that cannot choose its motion (a simulator's entity):
    /// `None` when some frame of `shown` (a behavior's start frames, see
    /// [`start_motions`](super::compute::start_motions)) matches, else this
    /// motion at the speed of the frame nearest to it, so that the map
    /// starts from the frames closest to how the agent moves. A turn rate
    /// no frame near that speed shows is dropped too (any turn rate).
    /// `None` also when `shown` is empty: there is nothing to fall back to.
    ///
    /// # Complexity
    /// O(frames).
    #[must_use]
    pub fn or_nearest(&self, shown: &[FrameMotion]) -> Option<Self> {
        if shown.is_empty() || shown.iter().any(|m| self.matches(*m)) {
            return None;
        }
        let by_speed = |m: &&FrameMotion| (m.speed_mps - self.speed_mps).abs();
        let nearest = |frames: &mut dyn Iterator<Item = &FrameMotion>| {
            frames.min_by(|a, b| by_speed(a).total_cmp(&by_speed(b))).map(|m| m.speed_mps)
        };
        let turning = |m: &&FrameMotion| {
            self.turn_rate_rad_s
                .is_none_or(|r| (m.turn_rate_rad_s - r).abs() <= self.turn_tolerance_rad_s)
        };
        if let Some(speed_mps) = nearest(&mut shown.iter().filter(turning)) {
            let at = Self { speed_mps, ..*self };
            if shown.iter().any(|m| at.matches(*m)) {
                return Some(at);
            }
        }
        let any_turn = Self { turn_rate_rad_s: None, ..*self };
        Some(Self { speed_mps: nearest(&mut shown.iter())?, ..any_turn })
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
    fn an_unmatched_speed_falls_back_to_the_nearest_frames() {
        let shown = [frame(1.2, 0.0), frame(1.5, 0.1), frame(3.9, 0.0), frame(4.4, 1.0)];
        assert_eq!(MotionState::at_speed(1.3).or_nearest(&shown), None, "1.2 matches");
        let still = MotionState::at_speed(0.0).or_nearest(&shown).unwrap();
        assert_eq!(still.speed_mps, 1.2, "standing still: the slowest frames");
        let between = MotionState::at_speed(2.9).or_nearest(&shown).unwrap();
        assert_eq!(between.speed_mps, 3.9);
        let turning = MotionState { turn_rate_rad_s: Some(1.1), ..MotionState::at_speed(0.0) };
        let fell = turning.or_nearest(&shown).unwrap();
        assert_eq!((fell.speed_mps, fell.turn_rate_rad_s), (4.4, Some(1.1)), "the turn kept");
        let spin = MotionState { turn_rate_rad_s: Some(9.0), ..MotionState::at_speed(1.0) };
        let fell = spin.or_nearest(&shown).unwrap();
        assert_eq!((fell.speed_mps, fell.turn_rate_rad_s), (1.2, None), "no frame turns so");
        assert_eq!(MotionState::at_speed(9.0).or_nearest(&[]), None);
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
