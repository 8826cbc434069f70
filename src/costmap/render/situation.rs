//! The picture of a reach-first answer, for the command line and the
//! service alike: `p_first` per cell under the probabilistic rule, who
//! gets there first (the qualifying cells boxed) otherwise.

use super::{ChancePanel, DifferencePanel, RenderError, render_chance, render_difference};
use crate::costmap::grid::CostMap;
use crate::costmap::reach::{ChanceMap, ReachFirst, Rule, Situation, difference_map};
use crate::graph::GroundPose;

/// The PNG of `found`, the answer to `situation` on `maps` (the plan's,
/// in its order).
///
/// # Errors
/// Not one map per contestant, a malformed map, or the picture's own.
pub fn reach_picture<M>(
    situation: &Situation<M>,
    maps: &[&CostMap],
    found: &ReachFirst,
) -> Result<Vec<u8>, RenderError> {
    let (agent, opponents) = situation.noisy(maps)?;
    let mut bytes = Vec::new();
    let n = situation.opponents.len();
    match situation.rule {
        Rule::Probabilistic => {
            let title = format!("p_first of {} against {n} opponent(s)", situation.agent.behavior);
            let poses: Vec<GroundPose> = situation.opponents.iter().map(|o| o.pose).collect();
            let chance = ChanceMap::new(agent.actor, &poses, found);
            render_chance(
                &ChancePanel { title: &title, chance: &chance, obstacles: &[] },
                &mut bytes,
            )?;
        }
        Rule::Deterministic => {
            let title = format!("{} first against {n} opponent(s)", situation.agent.behavior);
            let actors: Vec<_> = opponents.iter().map(|o| o.actor).collect();
            let diff = difference_map(agent.actor, &actors)?;
            let qualifying: Vec<(usize, usize)> =
                found.cells.iter().map(|c| (c.col, c.row)).collect();
            let panel = DifferencePanel {
                title: &title,
                diff: &diff,
                qualifying: &qualifying,
                obstacles: &[],
            };
            render_difference(&panel, &mut bytes)?;
        }
    }
    Ok(bytes)
}
