//! The one error every bound in the crate raises. Each layer keeps its
//! limits in a struct with defaults a caller can change ([`mocap::Limits`],
//! [`graph::build::BuildParams`], [`costmap::MapLimits`]); when input goes
//! past one, this names the limit and the value, so an operator knows
//! what to raise and a client knows what it sent.
//!
//! [`mocap::Limits`]: crate::mocap::Limits
//! [`graph::build::BuildParams`]: crate::graph::build::BuildParams
//! [`costmap::MapLimits`]: crate::costmap::MapLimits

/// Input went past a configured bound.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "{what} is {}, {} the limit {limit} = {}",
    number(*.value),
    if .value < .max { "under" } else { "over" },
    number(*.max)
)]
pub struct LimitExceeded {
    /// The limit's field name, e.g. `max_frames`.
    pub limit: &'static str,
    /// What was measured, e.g. `Frames:` or `frames × joints`.
    pub what: String,
    /// The value found (or asked for).
    pub value: f64,
    /// The limit's value: a maximum, or for a `min_…` limit a minimum.
    pub max: f64,
}

impl LimitExceeded {
    /// `what` of `value` over `limit` = `max`.
    pub fn new(limit: &'static str, what: impl Into<String>, value: f64, max: f64) -> Self {
        Self { limit, what: what.into(), value, max }
    }

    /// `Err` when `value > max`.
    ///
    /// # Errors
    /// This limit, exceeded.
    pub fn check(limit: &'static str, what: &str, value: f64, max: f64) -> Result<(), Self> {
        if value > max { Err(Self::new(limit, what, value, max)) } else { Ok(()) }
    }

    /// `Err` when `value < min` (or is NaN).
    ///
    /// # Errors
    /// This lower limit, undercut.
    pub fn check_min(limit: &'static str, what: &str, value: f64, min: f64) -> Result<(), Self> {
        if value >= min { Ok(()) } else { Err(Self::new(limit, what, value, min)) }
    }
}

/// A value as people read it: whole numbers in full up to 10^15, others
/// shortest, huge ones in exponent form (`1e300`, not 300 digits).
fn number(v: f64) -> String {
    if v.abs() >= 1e15 { format!("{v:e}") } else { format!("{v}") }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn message_names_limit_and_value() {
        let e = LimitExceeded::check("max_frames", "Frames:", 1e12, 1e6).unwrap_err();
        assert_eq!(e.to_string(), "Frames: is 1000000000000, over the limit max_frames = 1000000");
        let e = LimitExceeded::new("max_fps", "frame rate (Hz)", 1e20, 1000.0);
        assert_eq!(e.to_string(), "frame rate (Hz) is 1e20, over the limit max_fps = 1000");
        assert!(LimitExceeded::check("x", "y", 3.0, 3.0).is_ok());
        let e = LimitExceeded::check_min("min_fps", "frame rate (Hz)", 1e-7, 1.0).unwrap_err();
        assert_eq!(e.to_string(), "frame rate (Hz) is 0.0000001, under the limit min_fps = 1");
    }
}
