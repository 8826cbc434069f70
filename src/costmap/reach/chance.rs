//! Reach first with noisy arrival times (issue 10): nobody runs exactly
//! their map's time, so each actor arrives at `τ + X`, with `τ` the map's
//! seconds to the cell and `X` logistic noise of spread σ (0.45 s by
//! default, the value of physics-based pitch control, Spearman 2017).
//! Per cell, `p_first` is the probability that the agent gets there and
//! acts with `ε` in hand before every opponent arrives:
//! `P(T_self + T_action + ε < T_j for every opponent j)`, the opponents
//! independent. An opponent who cannot reach the cell is no threat (factor
//! 1); a cell the agent cannot reach has no `p_first` at all.
//!
//! σ is the logistic's **standard deviation**, as in Spearman's paper; its
//! scale is `s = σ·√3/π`. Each actor has its own σ (its class's), and
//! σ = 0 is the deterministic rule of eq. 3 exactly.
//!
//! The integral `∫ f_self(t) · Π_j P(T_j > t + T_action + ε) dt` is taken
//! in the agent's probability space (`t = F_self⁻¹(u)`, `u` uniform on
//! `(0, 1)`) rather than on a time grid: a 0.02 s grid is coarser than a
//! small σ and would step over the whole distribution. Closed forms where
//! they are exact: an agent without noise gives the product of the
//! opponents' tails at `τ_self + T_action + ε`, and opponents without noise
//! are hard deadlines that cut `u`'s range at the agent's CDF. The rest is
//! 8-point Gauss–Legendre on each of 8 even panels of `u`, split again where
//! each of the (up to 8) sharpest noisy opponents is a coin flip, so a
//! near-step is never straddled by a panel: at most 128 points a cell,
//! whatever the input.

use std::cmp::Ordering;

use serde::{Deserialize, Serialize};

use super::{
    Actor, QueryError, ReachCell, ReachFirst, ReachParams, check_params, fastest, for_each_contest,
    rank,
};
use crate::costmap::embed::{Embedding, check_finite};
use crate::costmap::grid::GridSpec;
use crate::graph::GroundPose;

/// Spearman's σ for players' arrival times, seconds.
pub const DEFAULT_SPREAD_S: f64 = 0.45;
/// The widest spread accepted, seconds: ten times more uncertain than a
/// sprint across the paper's 15 m grid takes says nothing about the map.
pub const MAX_SPREAD_S: f64 = 10.0;

/// Even panels of the agent's probability space.
const PANELS: usize = 8;
/// Noisy opponents whose coin-flip point splits a panel (the sharpest).
const MAX_CUTS: usize = 8;
/// Gauss–Legendre, 8 points on [−1, 1]: (node, weight), nodes ± each.
const GAUSS_LEGENDRE: [(f64, f64); 4] = [
    (0.183_434_642_495_649_8, 0.362_683_783_378_362),
    (0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (0.796_666_477_413_626_7, 0.222_381_034_453_374_5),
    (0.960_289_856_497_536_3, 0.101_228_536_290_376_3),
];
/// `√3/π`: a logistic's scale per unit of standard deviation.
const SCALE_PER_SD: f64 = 0.551_328_895_421_792_1;

/// Someone on the field whose arrival times are noisy.
#[derive(Debug, Clone, Copy)]
pub struct Noisy<'a> {
    pub actor: Actor<'a>,
    /// σ: the standard deviation of their arrival times, seconds.
    pub spread_s: f64,
}

/// Which cells an answer lists, and how they are ranked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Rule {
    /// Eq. 3's qualifying cells, ranked by score then margin; `p_first`
    /// is reported for each.
    #[default]
    Deterministic,
    /// Every cell the agent reaches, ranked by `p_first × score`.
    Probabilistic,
}

/// One actor's arrival at one cell: `at_s + X`, `X` logistic with
/// standard deviation `spread_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arrival {
    pub at_s: f64,
    pub spread_s: f64,
}

impl Arrival {
    fn scale(self) -> f64 {
        self.spread_s * SCALE_PER_SD
    }

    /// `P(T > x)`; without noise, whether `at_s > x` (eq. 3 is strict).
    fn later_than(self, x: f64) -> f64 {
        let s = self.scale();
        if s == 0.0 {
            return if self.at_s > x { 1.0 } else { 0.0 };
        }
        1.0 / (1.0 + ((x - self.at_s) / s).exp())
    }

    /// `P(T < x)`; without noise, whether `at_s < x`.
    fn earlier_than(self, x: f64) -> f64 {
        let s = self.scale();
        if s == 0.0 {
            return if self.at_s < x { 1.0 } else { 0.0 };
        }
        1.0 / (1.0 + ((self.at_s - x) / s).exp())
    }

    /// The time at probability `u`, `F⁻¹(u)`: ±∞ at `u` = 0 and 1.
    fn quantile(self, u: f64) -> f64 {
        self.at_s + self.scale() * (u.ln() - (-u).ln_1p())
    }
}

/// Refuses a spread that is not a number of seconds in `[0, MAX_SPREAD_S]`.
///
/// # Errors
/// A non-finite, negative or too wide spread, naming `what`.
pub fn check_spread(what: &str, spread_s: f64) -> Result<f64, QueryError> {
    let value = check_finite(what, spread_s)?;
    if value < 0.0 {
        return Err(QueryError::Negative { what: what.to_owned(), value });
    }
    if value > MAX_SPREAD_S {
        return Err(QueryError::TooLong { what: what.to_owned(), value, max: MAX_SPREAD_S });
    }
    Ok(value)
}

/// `P(T_self + lead_s < T_j for every j)`, the opponents independent;
/// `opponents` are those who can reach the cell (none: 1). Inputs are
/// expected checked (finite, spreads in range); the answer is in `[0, 1]`.
///
/// # Complexity
/// At most 128 points × opponents logistic evaluations, no allocation.
#[must_use]
pub fn p_first(agent: Arrival, opponents: &[Arrival], lead_s: f64) -> f64 {
    if agent.scale() == 0.0 {
        let ready = agent.at_s + lead_s;
        return opponents.iter().map(|o| o.later_than(ready)).product();
    }
    let noisy = || opponents.iter().filter(|o| o.scale() > 0.0);
    let deadline = opponents
        .iter()
        .filter(|o| o.scale() == 0.0)
        .map(|o| o.at_s - lead_s)
        .min_by(f64::total_cmp);
    let u_end = deadline.map_or(1.0, |d| agent.earlier_than(d));
    if u_end <= 0.0 || noisy().next().is_none() {
        return u_end;
    }
    let mut cuts = [0.0; PANELS + 1 + MAX_CUTS];
    for (k, cut) in cuts.iter_mut().enumerate().take(PANELS + 1) {
        *cut = u_end * k as f64 / PANELS as f64;
    }
    let mut count = PANELS + 1;
    for o in sharpest(noisy()) {
        let u = agent.earlier_than(o.at_s - lead_s);
        if u > 0.0 && u < u_end {
            cuts[count] = u;
            count += 1;
        }
    }
    let cuts = &mut cuts[..count];
    cuts.sort_by(f64::total_cmp);
    let survives = |u: f64| {
        let t = agent.quantile(u) + lead_s;
        noisy().map(|o| o.later_than(t)).product::<f64>()
    };
    let mut total = 0.0;
    for pair in cuts.windows(2) {
        let (mid, half) = ((pair[0] + pair[1]) / 2.0, (pair[1] - pair[0]) / 2.0);
        if half > 0.0 {
            let sum: f64 = GAUSS_LEGENDRE
                .iter()
                .map(|&(x, w)| w * (survives(mid - half * x) + survives(mid + half * x)))
                .sum();
            total += half * sum;
        }
    }
    total.clamp(0.0, 1.0)
}

/// The (up to [`MAX_CUTS`]) opponents with the smallest spread: the ones
/// whose tail is steep enough to need a panel edge at its midpoint.
fn sharpest<'a>(noisy: impl Iterator<Item = &'a Arrival>) -> impl Iterator<Item = Arrival> {
    let mut kept: [Option<Arrival>; MAX_CUTS] = [None; MAX_CUTS];
    for o in noisy {
        let widest = kept
            .iter()
            .enumerate()
            .max_by(|a, b| match (a.1, b.1) {
                (None, None) => Ordering::Equal,
                (None, Some(_)) => Ordering::Greater,
                (Some(_), None) => Ordering::Less,
                (Some(x), Some(y)) => x.spread_s.total_cmp(&y.spread_s),
            })
            .map(|(i, _)| i);
        if let Some(i) = widest
            && kept[i].is_none_or(|k| o.spread_s < k.spread_s)
        {
            kept[i] = Some(*o);
        }
    }
    kept.into_iter().flatten()
}

/// Reach first with each actor's arrival noise: every listed cell carries
/// `p_first`; `rule` says which cells are listed and how they rank (see
/// [`Rule`]). With every spread 0 and [`Rule::Deterministic`] this is
/// [`reach_first`](super::reach_first).
///
/// # Errors
/// As [`reach_first`](super::reach_first), and a spread outside
/// `[0, MAX_SPREAD_S]`.
///
/// # Complexity
/// O(cells × (opponents + 128 × noisy opponents)), then O(q log q) for the
/// q listed cells.
pub fn reach_first_noisy(
    agent: Noisy<'_>,
    opponents: &[Noisy<'_>],
    params: &ReachParams,
    rule: Rule,
) -> Result<ReachFirst, QueryError> {
    check_params(params)?;
    check_spread("the agent's arrival spread", agent.spread_s)?;
    for (i, o) in opponents.iter().enumerate() {
        check_spread(&format!("opponent {i}'s arrival spread"), o.spread_s)?;
    }
    let actors: Vec<Actor<'_>> = opponents.iter().map(|o| o.actor).collect();
    let lead_s = params.action_s + params.margin_s;
    let mut cells = Vec::new();
    let mut arrivals = Vec::with_capacity(opponents.len());
    for_each_contest(agent.actor, &actors, |col, row, world, self_s, opp_s| {
        let Some(self_s) = self_s else { return };
        let opponent_s = fastest(opp_s);
        let opp = opponent_s.unwrap_or(f64::INFINITY);
        // `self + lead`, as `p_first` adds it, so σ = 0 agrees exactly.
        if rule == Rule::Deterministic && opp <= self_s + lead_s {
            return;
        }
        arrivals.clear();
        let reaching = opp_s.iter().zip(opponents);
        arrivals.extend(
            reaching.filter_map(|(t, o)| t.map(|at_s| Arrival { at_s, spread_s: o.spread_s })),
        );
        let me = Arrival { at_s: self_s, spread_s: agent.spread_s };
        cells.push(ReachCell {
            col,
            row,
            x: world.0,
            y: world.1,
            self_s,
            opponent_s,
            margin_s: opp - (self_s + params.action_s),
            score: params.scoring.score(world),
            p_first: p_first(me, &arrivals, lead_s),
        });
    })?;
    match rule {
        Rule::Deterministic => cells.sort_by(rank),
        Rule::Probabilistic => cells.sort_by(rank_by_chance),
    }
    Ok(ReachFirst { cells })
}

fn rank_by_chance(a: &ReachCell, b: &ReachCell) -> Ordering {
    (b.p_first * b.score)
        .total_cmp(&(a.p_first * a.score))
        .then(b.p_first.total_cmp(&a.p_first))
        .then_with(|| rank(a, b))
}

/// `p_first` on the agent's grid, for pictures of a probabilistic answer.
#[derive(Debug, Clone, PartialEq)]
pub struct ChanceMap {
    pub grid: GridSpec,
    /// Row-major like the agent's map; `None` where the answer lists no
    /// cell (under [`Rule::Probabilistic`]: the agent cannot get there).
    pub p_first: Vec<Option<f64>>,
    /// The opponents' positions in the agent's local frame, meters.
    pub opponents: Vec<(f64, f64)>,
    /// The answer's best cell, `(col, row)`.
    pub best: Option<(usize, usize)>,
}

impl ChanceMap {
    /// The answer's cells laid back on the agent's map (whose shape sizes
    /// the picture, not the answer).
    #[must_use]
    pub fn new(agent: Actor<'_>, opponents: &[GroundPose], found: &ReachFirst) -> Self {
        let grid = agent.map.grid;
        let mut p_first = vec![None; agent.map.frames.len()];
        for c in &found.cells {
            let index = c.row.checked_mul(grid.cells_x).and_then(|i| i.checked_add(c.col));
            if c.col < grid.cells_x
                && let Some(slot) = index.and_then(|i| p_first.get_mut(i))
            {
                *slot = Some(c.p_first);
            }
        }
        let me = Embedding::new(agent.pose);
        let opponents = opponents.iter().map(|o| me.to_local((o.x, o.y))).collect();
        let best = found.best().map(|c| (c.col, c.row));
        Self { grid, p_first, opponents, best }
    }
}

#[cfg(test)]
mod tests {
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    fn at(at_s: f64, spread_s: f64) -> Arrival {
        Arrival { at_s, spread_s }
    }

    /// `p_first` by sampling every arrival `samples` times.
    fn sampled(agent: Arrival, opponents: &[Arrival], lead_s: f64, samples: usize) -> f64 {
        let mut rng = ChaCha8Rng::seed_from_u64(2017);
        let mut draw = |a: Arrival| {
            let u: f64 = rng.random_range(f64::EPSILON..1.0);
            a.quantile(u)
        };
        let wins = (0..samples)
            .filter(|_| {
                let ready = draw(agent) + lead_s;
                opponents.iter().all(|&o| draw(o) > ready)
            })
            .count();
        wins as f64 / samples as f64
    }

    #[test]
    fn zero_spread_is_the_deterministic_rule() {
        let still = |t| at(t, 0.0);
        assert_eq!(p_first(still(2.0), &[still(3.0)], 0.5), 1.0);
        assert_eq!(p_first(still(2.0), &[still(2.5)], 0.5), 0.0, "a tie is not first");
        assert_eq!(p_first(still(2.0), &[still(4.0), still(2.4)], 0.5), 0.0);
        assert_eq!(p_first(still(2.0), &[], 0.5), 1.0, "nobody else arrives");
        for tiny in [1e-300, 1e-12, 1e-6] {
            let noisy = |t| at(t, tiny);
            assert_eq!(p_first(noisy(2.0), &[noisy(3.0)], 0.5), 1.0, "σ = {tiny}");
            assert!(p_first(noisy(2.0), &[noisy(2.4)], 0.5) < 1e-9, "σ = {tiny}");
            assert_eq!(p_first(noisy(2.0), &[still(3.0)], 0.5), 1.0, "σ = {tiny}");
            assert!(p_first(still(2.0), &[noisy(2.4)], 0.5) < 1e-9, "σ = {tiny}");
        }
    }

    #[test]
    fn more_margin_never_helps() {
        let cases: [(Arrival, Vec<Arrival>); 4] = [
            (at(2.0, 0.45), vec![at(2.8, 0.45)]),
            (at(2.0, 0.3), vec![at(2.8, 0.0), at(3.5, 1.2)]),
            (at(2.0, 0.0), vec![at(2.1, 0.45), at(2.6, 0.01)]),
            (at(1.0, 2.0), vec![at(1.5, 0.001), at(4.0, 0.6), at(2.0, 0.2)]),
        ];
        for (agent, opponents) in &cases {
            let mut last = 1.0;
            for step in 0..=300 {
                let p = p_first(*agent, opponents, step as f64 * 0.01);
                assert!((0.0..=1.0).contains(&p));
                assert!(p <= last + 1e-9, "{agent:?} {opponents:?} lead {step}: {p} > {last}");
                last = p;
            }
            assert!(last < 0.2, "three seconds of lead is a long wait: {last}");
        }
    }

    #[test]
    fn the_integral_agrees_with_sampling() {
        let cases: [(Arrival, Vec<Arrival>, f64); 6] = [
            (at(2.0, 0.45), vec![at(2.5, 0.45)], 0.2),
            (at(2.0, 0.45), vec![at(2.5, 0.45), at(3.0, 0.45), at(2.2, 0.45)], 0.0),
            (at(3.0, 0.1), vec![at(3.4, 1.0)], 0.3),
            (at(3.0, 1.5), vec![at(3.4, 0.05), at(5.0, 0.6)], 0.1),
            (at(3.0, 0.7), vec![at(3.9, 0.0), at(4.5, 0.3)], 0.2),
            (at(3.0, 0.0), vec![at(3.9, 0.45), at(4.5, 0.3)], 0.5),
        ];
        for (agent, opponents, lead) in &cases {
            let exact = p_first(*agent, opponents, *lead);
            let mc = sampled(*agent, opponents, *lead, 200_000);
            assert!((exact - mc).abs() < 0.01, "{agent:?} {opponents:?}: {exact} vs {mc}");
        }
    }

    /// The midpoint rule on a million points of the agent's probability
    /// space: slow, but its error is at most 1e-6 for any input.
    fn dense(agent: Arrival, opponents: &[Arrival], lead_s: f64) -> f64 {
        let n = 1_000_000;
        let sum: f64 = (0..n)
            .map(|i| {
                let t = agent.quantile((i as f64 + 0.5) / n as f64) + lead_s;
                opponents.iter().map(|o| o.later_than(t)).product::<f64>()
            })
            .sum();
        sum / n as f64
    }

    #[test]
    fn the_quadrature_matches_a_dense_integral_on_random_scenes() {
        let mut rng = ChaCha8Rng::seed_from_u64(45);
        let spread = |rng: &mut ChaCha8Rng| match rng.random_range(0..4) {
            0 => 0.0,
            1 => 10f64.powf(rng.random_range(-6.0..-2.0)),
            _ => rng.random_range(0.01..2.0),
        };
        let mut worst: f64 = 0.0;
        for _ in 0..60 {
            let agent = at(rng.random_range(0.0..5.0), spread(&mut rng));
            let opponents: Vec<Arrival> = (0..rng.random_range(1..5))
                .map(|_| at(rng.random_range(0.0..6.0), spread(&mut rng)))
                .collect();
            let lead = rng.random_range(0.0..1.0);
            let (fast, slow) = (p_first(agent, &opponents, lead), dense(agent, &opponents, lead));
            worst = worst.max((fast - slow).abs());
            assert!((fast - slow).abs() < 5e-4, "{agent:?} {opponents:?} {lead}: {fast} vs {slow}");
        }
        eprintln!("worst quadrature error over random scenes: {worst:e}");
    }

    #[test]
    fn each_actor_has_its_own_spread() {
        // Half a second ahead: a sure-footed agent against a wild opponent
        // is not the same bet as the other way round, but both are likely.
        let steady_me = p_first(at(2.0, 0.05), &[at(2.5, 0.9)], 0.0);
        let wild_me = p_first(at(2.0, 0.9), &[at(2.5, 0.05)], 0.0);
        let mc_steady = sampled(at(2.0, 0.05), &[at(2.5, 0.9)], 0.0, 200_000);
        assert!((steady_me - mc_steady).abs() < 0.01, "{steady_me} vs {mc_steady}");
        assert!(steady_me > 0.5 && wild_me > 0.5);
        // With one side's noise gone the answer is a logistic CDF.
        let one_sided = p_first(at(2.0, 0.0), &[at(2.5, 0.9)], 0.0);
        let s = 0.9 * SCALE_PER_SD;
        assert!((one_sided - 1.0 / (1.0 + (-0.5 / s).exp())).abs() < 1e-12);
        let other_side = p_first(at(2.0, 0.9), &[at(2.5, 0.0)], 0.0);
        assert!((other_side - one_sided).abs() < 1e-12, "symmetric logistic");
    }

    #[test]
    fn spreads_are_checked() {
        assert_eq!(check_spread("σ", 0.45), Ok(0.45));
        assert_eq!(check_spread("σ", 0.0), Ok(0.0));
        for bad in [f64::NAN, f64::INFINITY, -0.1, MAX_SPREAD_S * 1.01] {
            let err = check_spread("the agent's arrival spread", bad).unwrap_err();
            assert!(err.to_string().contains("the agent's arrival spread"), "{err}");
        }
    }
}
