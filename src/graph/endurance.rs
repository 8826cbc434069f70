//! Agents that tire (beyond the paper, whose agents can run forever at top
//! speed). The model is the critical-speed one of physiology (Monod &
//! Scherrer 1965; for running, D′ balance after Skiba et al. 2015): below
//! the critical speed `CS` effort is sustainable; above it a finite
//! reserve `D′` (meters) drains at `v − CS`, and below it the reserve
//! refills toward `D′`.
//!
//! # The rule, per edge
//! An edge plays at its root's mean ground speed `v = L / T` (path length
//! over duration).
//! - `v > CS`: the reserve falls by `(v − CS)·T = L − CS·T`. An edge that
//!   would take it below zero is not allowed.
//! - `v ≤ CS`: it refills, `r ← D′ − (D′ − r)·exp(−(1 − v/CS)·T/τ)`: the
//!   differential D′ balance of Skiba et al. 2015, `dr/dt = (CS − v)·(D′ −
//!   r)/(τ·CS)`, whose time constant `τ` is the one at rest. Recovery slows
//!   as the speed nears `CS`, so at `CS` the reserve neither drains nor
//!   refills: the model is continuous there, and a gait at `CS` is the
//!   fastest that can be held for ever. `τ` defaults to `D′/CS`, which is
//!   Skiba's model exactly (`dr/dt = (CS − v)·(D′ − r)/D′`).
//!
//! # Quantization
//! The exact search carries the reserve as a state dimension of
//! [`LEVELS`] levels, each `D′/LEVELS` wide: an arrival is dropped when a
//! state (node, cell, heading) was already expanded, at no greater cost,
//! with a reserve of at least its level. So a kept arrival can hold up to
//! one level's width less reserve than one dropped at a higher cost. On a
//! straight course a meter of reserve is worth `1/CS` seconds
//! (differentiate [`Endurance::straight_seconds`] by the reserve), so
//! each such merge may cost up to `D′/(LEVELS·CS)` seconds: 1.3 s for
//! the soldier preset, an upper bound that merges rarely reach, since the
//! arrival kept is the cheaper. Measured on the bundled runs (paper grid)
//! and a 400 m map of 4 m cells, 8, 32 and 255 levels give mean costs
//! within 0.06% of each other, and 255 levels expand up to 2.9 times the
//! states that 32 do. With 32, the search expands 1.0–1.3 times the
//! untiring search's states on the paper's grid, and up to 16 times on
//! 400 m maps where the reserve runs out and refills (a state is expanded
//! again each time a slower way brings it a higher level).

use serde::{Deserialize, Serialize};

/// Reserve levels of the exact search (see the module docs): at most 255,
/// so that a state's best level and "never expanded" share a byte.
pub const LEVELS: u32 = 32;

/// A class's endurance: how fast it can go for ever, and how far past
/// that it can push.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Endurance {
    /// The fastest sustainable root ground speed, m/s.
    pub critical_speed_mps: f64,
    /// The reserve D′: meters that can be run above the critical speed.
    pub reserve_m: f64,
    /// Recovery time constant at rest, seconds; `None` is `D′/CS`.
    pub recovery_tau_s: Option<f64>,
}

impl Endurance {
    /// The `soldier` preset (see the README's "Endurance" section for the
    /// sources): the low end of what fit young adults show, for a
    /// soldier under load.
    pub const SOLDIER: Self =
        Self { critical_speed_mps: 3.5, reserve_m: 150.0, recovery_tau_s: None };

    /// A preset by name.
    #[must_use]
    pub fn preset(name: &str) -> Option<Self> {
        (name == "soldier").then_some(Self::SOLDIER)
    }

    /// Positive, finite settings.
    ///
    /// # Errors
    /// The first setting at fault, by name.
    pub fn validate(&self) -> Result<(), BadEndurance> {
        let fields = [
            ("endurance.critical_speed_mps", Some(self.critical_speed_mps)),
            ("endurance.reserve_m", Some(self.reserve_m)),
            ("endurance.recovery_tau_s", self.recovery_tau_s),
        ];
        for (field, value) in fields {
            if value.is_some_and(|v| !(v.is_finite() && v > 0.0)) {
                return Err(BadEndurance { field });
            }
        }
        Ok(())
    }

    /// The recovery time constant at rest, seconds.
    #[must_use]
    pub fn tau_s(&self) -> f64 {
        self.recovery_tau_s.unwrap_or(self.reserve_m / self.critical_speed_mps)
    }

    /// What playing a stretch of `length_m` meters of root path over
    /// `seconds` does to the reserve (module docs).
    #[must_use]
    pub fn effort(&self, length_m: f64, seconds: f64) -> Effort {
        let above = length_m - self.critical_speed_mps * seconds;
        if above > 0.0 {
            return Effort { drain_m: above, keep: 1.0 };
        }
        let below =
            if seconds > 0.0 { 1.0 - length_m / seconds / self.critical_speed_mps } else { 0.0 };
        Effort { drain_m: 0.0, keep: (-below.max(0.0) * seconds / self.tau_s()).exp() }
    }

    /// The reserve after an [`Effort`] from `reserve` meters, or `None` if
    /// it would fall below zero. Reserves are `f32`: every search rounds
    /// alike, so they keep the same states.
    #[inline]
    #[must_use]
    pub fn after(&self, reserve: f32, effort: &Effort) -> Option<f32> {
        let r = f64::from(reserve);
        let next = if effort.drain_m > 0.0 {
            r - effort.drain_m
        } else {
            self.reserve_m - (self.reserve_m - r) * effort.keep
        };
        (next >= 0.0).then_some(next as f32)
    }

    /// The reserve's level in the exact search, `0..LEVELS`.
    #[inline]
    #[must_use]
    pub fn level(&self, reserve: f32) -> u8 {
        let level = (f64::from(reserve) / self.reserve_m * f64::from(LEVELS)) as u32;
        level.min(LEVELS - 1) as u8
    }

    /// Seconds to cover `distance_m` in a straight line by an agent whose
    /// fastest gait is `speed_mps`, with `reserve_m` of its reserve left,
    /// at its best: `speed_mps` while the reserve lasts, then `CS`. The
    /// closed form the maps are held to, and the CS-aware grassfire.
    #[must_use]
    pub fn straight_seconds(&self, distance_m: f64, speed_mps: f64, reserve_m: f64) -> f64 {
        let cs = self.critical_speed_mps;
        if speed_mps <= cs {
            return distance_m / speed_mps;
        }
        let sprint = reserve_m.max(0.0) / (speed_mps - cs);
        if distance_m <= speed_mps * sprint {
            distance_m / speed_mps
        } else {
            sprint + (distance_m - speed_mps * sprint) / cs
        }
    }
}

/// An endurance setting that is not finite and positive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("invalid parameter `{field}`: must be finite and positive")]
pub struct BadEndurance {
    /// The setting, as the class settings spell it (`endurance.reserve_m`).
    pub field: &'static str,
}

/// What one stretch of motion does to the reserve: drains `drain_m`, or
/// (when that is zero) keeps the fraction `keep` of what is missing.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Effort {
    pub drain_m: f64,
    pub keep: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    const E: Endurance =
        Endurance { critical_speed_mps: 4.0, reserve_m: 200.0, recovery_tau_s: None };

    #[test]
    fn above_cs_drains_and_refuses_an_overdraft() {
        // 6 m/s for 10 s: 20 m above CS.
        let run = E.effort(60.0, 10.0);
        assert_eq!(run.drain_m, 20.0);
        assert_eq!(E.after(200.0, &run), Some(180.0));
        assert_eq!(E.after(20.0, &run), Some(0.0));
        assert_eq!(E.after(19.0, &run), None);
    }

    #[test]
    fn below_cs_refills_toward_the_reserve_and_at_cs_holds() {
        let rest = E.effort(0.0, 50.0); // τ = D′/CS = 50 s at rest
        let r = E.after(0.0, &rest).unwrap();
        assert!((f64::from(r) - 200.0 * (1.0 - (-1.0f64).exp())).abs() < 1e-3, "{r}");
        let at_cs = E.effort(40.0, 10.0);
        assert_eq!(E.after(80.0, &at_cs), Some(80.0));
        // Slower refills faster.
        let walk = E.effort(15.0, 10.0);
        assert!(E.after(80.0, &walk).unwrap() > 80.0);
        assert!(E.after(80.0, &walk).unwrap() < E.after(80.0, &E.effort(0.0, 10.0)).unwrap());
        assert!(E.after(200.0, &walk).unwrap() == 200.0);
    }

    #[test]
    fn levels_span_the_reserve() {
        assert_eq!(E.level(0.0), 0);
        assert_eq!(E.level(200.0), (LEVELS - 1) as u8);
        assert!(E.level(100.0) > E.level(99.0));
    }

    #[test]
    fn the_closed_form_sprints_then_holds_cs() {
        // 6 m/s: 200 m of reserve lasts 100 s, 600 m.
        assert_eq!(E.straight_seconds(300.0, 6.0, 200.0), 50.0);
        assert_eq!(E.straight_seconds(1000.0, 6.0, 200.0), 100.0 + 400.0 / 4.0);
        assert_eq!(E.straight_seconds(100.0, 3.0, 0.0), 100.0 / 3.0);
    }

    #[test]
    fn settings_must_be_positive() {
        assert!(E.validate().is_ok());
        let bad = Endurance { reserve_m: 0.0, ..E };
        assert!(bad.validate().unwrap_err().to_string().contains("endurance.reserve_m"));
        let bad = Endurance { recovery_tau_s: Some(f64::NAN), ..E };
        assert!(bad.validate().unwrap_err().to_string().contains("recovery_tau_s"));
    }
}
