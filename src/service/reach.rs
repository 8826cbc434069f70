//! One `ReachFirst` situation answered: its maps found or computed, each
//! actor's arrival spread (its class's, or the request's override), the
//! contest run off the runtime's threads, and the answer bounded to the
//! message size.

use std::sync::Arc;

use prost::Message;

use super::cache::ServedMap;
use super::convert::{Element, arrival_spread, map_request, model, motion, point, pose, required};
use super::engine::{Engine, ModelRef};
use super::error::{ServiceError, ServiceResult};
use super::pb;
use crate::LimitExceeded;
use crate::costmap::reach::{
    Actor, ChanceMap, Noisy, ReachCell, ReachFirst, ReachParams, Rule, Scoring, difference_map,
    opponent_grid, reach_first_noisy,
};
use crate::costmap::render::{ChancePanel, DifferencePanel, render_chance, render_difference};
use crate::graph::GroundPose;

/// Someone in the situation: their map, pose and spread.
struct Placed {
    map: Arc<ServedMap>,
    pose: GroundPose,
    spread_s: f64,
}

impl Placed {
    fn noisy(&self) -> Noisy<'_> {
        Noisy {
            actor: Actor { map: &self.map.outcome.map, pose: self.pose },
            spread_s: self.spread_s,
        }
    }
}

/// Each class's spread, looked up once per situation.
struct Spreads<'a> {
    engine: &'a Engine,
    fixed: Option<f64>,
    seen: Vec<(String, f64)>,
}

impl Spreads<'_> {
    async fn of(&mut self, model: &ModelRef) -> ServiceResult<f64> {
        if let Some(s) = self.fixed {
            return Ok(s);
        }
        if let Some((_, s)) = self.seen.iter().find(|(name, _)| *name == model.class) {
            return Ok(*s);
        }
        let spread = self.engine.class(&model.class).await?.definition.arrival_spread_s;
        self.seen.push((model.class.clone(), spread));
        Ok(spread)
    }
}

/// The answer to one situation, at most `max_message_bytes` encoded.
pub async fn answer_reach(
    engine: &Engine,
    r: &pb::ReachFirstRequest,
    max_message_bytes: usize,
) -> ServiceResult<pb::ReachFirstAnswer> {
    let agent = required(&r.agent, "agent")?;
    let agent_model = model(required(&agent.model, "agent.model")?, "agent.model")?;
    let agent_pose = pose(agent.pose.as_ref(), "agent.pose")?;
    let fixed = r.arrival_spread_s.map(|s| arrival_spread(s, "arrival_spread_s")).transpose()?;
    let mut spreads = Spreads { engine, fixed, seen: Vec::new() };
    if r.options.as_ref().is_some_and(|o| o.current.is_some()) {
        return Err(ServiceError::invalid(
            "options.current",
            "in reach first each actor moves its own way: set agent.current and opponents[i].current",
        ));
    }
    let mut mine = map_request(&agent_model.behavior, r.options.as_ref(), "options")?;
    mine.motion = motion(agent.current.as_ref(), "agent")?;
    let max_cells = engine.map_limits().max_cells_per_side;
    let me = Placed {
        map: engine.map_now(&agent_model, &mine).await?.map,
        pose: agent_pose,
        spread_s: spreads.of(&agent_model).await?,
    };
    let mut opponents = Vec::with_capacity(r.opponents.len());
    for (i, o) in r.opponents.iter().enumerate() {
        let at = |field| Element { list: "opponents", index: i, field };
        let model = model(required(&o.model, at("model"))?, at("model"))?;
        let opponent_pose = pose(o.pose.as_ref(), at("pose"))?;
        let mut request = map_request(&model.behavior, r.options.as_ref(), "options")?;
        request.grid = opponent_grid(&mine.grid, agent_pose, opponent_pose, max_cells)?;
        request.motion = motion(o.current.as_ref(), &format!("opponents[{i}]"))?;
        let map = engine.map_now(&model, &request).await?.map;
        opponents.push(Placed { map, pose: opponent_pose, spread_s: spreads.of(&model).await? });
    }
    let scoring = match &r.target {
        Some(_) => {
            let (x, y) = point(r.target.as_ref(), "target")?;
            Scoring::NearTarget { x, y }
        }
        None => Scoring::Uniform,
    };
    let params = ReachParams { action_s: r.action_time_s, margin_s: r.margin_s, scoring };
    let rule = if r.probabilistic { Rule::Probabilistic } else { Rule::Deterministic };
    let (id, max_listed, png) = (r.id, r.max_cells as usize, r.png);
    // The contest is O(cells × opponents), up to 128 times that with noise,
    // and the picture O(cells): on the work pool, admitted and bounded like
    // the maps, off the runtime's threads.
    let answer = engine
        .pool()
        .run(move || {
            let them: Vec<Noisy<'_>> = opponents.iter().map(Placed::noisy).collect();
            let found = reach_first_noisy(me.noisy(), &them, &params, rule)
                .map_err(|e| ServiceError::from(crate::Error::from(e)))?;
            let png = if png { picture(&me, &opponents, &found, rule)? } else { Vec::new() };
            let best = found.best().map(reach_cell);
            let listed = if max_listed == 0 { found.cells.len() } else { max_listed };
            let cells = found.cells.iter().take(listed).map(reach_cell).collect();
            Ok::<_, ServiceError>(pb::ReachFirstAnswer { id, cells, best, png })
        })
        .await?;
    let bytes = answer.encoded_len();
    LimitExceeded::check(
        "max_message_bytes",
        "the reach-first answer's bytes (ask for fewer with max_cells)",
        bytes as f64,
        max_message_bytes as f64,
    )?;
    Ok(answer)
}

/// The CLI's picture of the answer: `p_first` under the probabilistic
/// rule, who-gets-there-first with the qualifying cells boxed otherwise.
fn picture(
    me: &Placed,
    opponents: &[Placed],
    found: &ReachFirst,
    rule: Rule,
) -> ServiceResult<Vec<u8>> {
    let mut bytes = Vec::new();
    let title = format!("reach first, {} opponent(s)", opponents.len());
    let rendered = match rule {
        Rule::Probabilistic => {
            let poses: Vec<GroundPose> = opponents.iter().map(|o| o.pose).collect();
            let chance = ChanceMap::new(me.noisy().actor, &poses, found);
            let panel = ChancePanel { title: &title, chance: &chance, obstacles: &[] };
            render_chance(&panel, &mut bytes)
        }
        Rule::Deterministic => {
            let actors: Vec<Actor<'_>> = opponents.iter().map(|o| o.noisy().actor).collect();
            let diff = difference_map(me.noisy().actor, &actors)
                .map_err(|e| ServiceError::from(crate::Error::from(e)))?;
            let qualifying: Vec<(usize, usize)> =
                found.cells.iter().map(|c| (c.col, c.row)).collect();
            let panel = DifferencePanel {
                title: &title,
                diff: &diff,
                qualifying: &qualifying,
                obstacles: &[],
            };
            render_difference(&panel, &mut bytes)
        }
    };
    rendered.map_err(|e| ServiceError::from(crate::Error::from(e)))?;
    Ok(bytes)
}

fn reach_cell(c: &ReachCell) -> pb::ReachCell {
    pb::ReachCell {
        col: c.col as u32,
        row: c.row as u32,
        x_m: c.x,
        y_m: c.y,
        self_s: c.self_s,
        opponent_s: c.opponent_s.unwrap_or(0.0),
        opponent_reachable: c.opponent_s.is_some(),
        margin_s: if c.margin_s.is_finite() { c.margin_s } else { 0.0 },
        score: c.score,
        p_first: c.p_first,
    }
}
