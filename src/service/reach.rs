//! One `ReachFirst` situation answered: the request spelled as the core's
//! [`Situation`] (each actor's arrival spread its class's, or the
//! request's override), the maps the core plans found or computed through
//! the engine (all of them within the situation's one work budget), and
//! the core's finish and picture run on the work pool, the answer bounded
//! to the message size. The command line's `reach` is
//! the same core over graph files.

use prost::Message;

use super::account::Account;
use super::convert::{
    arrival_spread, in_message, map_spec, model, motion, point, pose, required, reserve,
};
use super::engine::{Engine, ModelRef};
use super::entities::EntityLookup;
use super::error::{Places, ServiceError, ServiceResult};
use super::pb;
use super::worlds::named_world;
use crate::LimitExceeded;
use crate::costmap::CostMap;
use crate::costmap::reach::{Contestant, ReachCell, ReachParams, Rule, Scoring, Situation};
use crate::costmap::render::reach_picture;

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

/// Where the situation's actors come from: the request, and the entities
/// it names by id (read once each, at the moment of the query).
struct Actors<'a> {
    engine: &'a Engine,
    account: &'a Account,
    lookup: &'a EntityLookup,
    spreads: Spreads<'a>,
    resolved: Vec<pb::ResolvedEntity>,
}

impl Actors<'_> {
    /// The actor `a` (the message `within`: `agent`, `opponents[2]`).
    async fn contestant(
        &mut self,
        a: &pb::Actor,
        within: &str,
    ) -> ServiceResult<Contestant<ModelRef>> {
        if !a.entity_id.is_empty() {
            if a.pose.is_some() || a.current.is_some() {
                let reason = "give an entity_id or a pose and current, not both";
                return Err(ServiceError::invalid(format!("{within}.entity_id"), reason));
            }
            let id = (a.entity_id.as_str(), &*format!("{within}.entity_id"));
            let found = self
                .lookup
                .resolve(self.engine, self.account, id, a.model.as_ref(), within)
                .await?;
            self.resolved.push(found.wire);
            return Ok(Contestant {
                behavior: found.model.behavior.clone(),
                pose: found.pose,
                motion: Some(found.motion),
                // DIS says nothing of how tired an entity is: fresh.
                reserve_fraction: Some(1.0),
                spread_s: self.spreads.of(&found.model).await?,
                model: found.model,
            });
        }
        let field = format!("{within}.model");
        let model = model(required(&a.model, &field)?, &field)?;
        Ok(Contestant {
            behavior: model.behavior.clone(),
            pose: pose(a.pose.as_ref(), format!("{within}.pose"))?,
            motion: motion(a.current.as_ref(), within)?,
            reserve_fraction: reserve(a.current.as_ref(), within)?,
            spread_s: self.spreads.of(&model).await?,
            model,
        })
    }
}

/// The request as the core's situation, and the entities it named as
/// they were read.
async fn situation(
    engine: &Engine,
    account: &Account,
    lookup: &EntityLookup,
    r: &pb::ReachFirstRequest,
) -> ServiceResult<(Situation<ModelRef>, Vec<pb::ResolvedEntity>)> {
    let fixed = r.arrival_spread_s.map(|s| arrival_spread(s, "arrival_spread_s")).transpose()?;
    let spreads = Spreads { engine, fixed, seen: Vec::new() };
    let mut actors = Actors { engine, account, lookup, spreads, resolved: Vec::new() };
    let agent = actors.contestant(required(&r.agent, "agent")?, "agent").await?;
    let mut opponents = Vec::with_capacity(r.opponents.len());
    for (i, o) in r.opponents.iter().enumerate() {
        opponents.push(actors.contestant(o, &format!("opponents[{i}]")).await?);
    }
    let scoring = match &r.target {
        Some(_) => {
            let (x, y) = point(r.target.as_ref(), "target")?;
            Scoring::NearTarget { x, y }
        }
        None => Scoring::Uniform,
    };
    let situation = Situation {
        agent,
        opponents,
        spec: map_spec(r.options.as_ref(), "options")?,
        params: ReachParams { action_s: r.action_time_s, margin_s: r.margin_s, scoring },
        rule: if r.probabilistic { Rule::Probabilistic } else { Rule::Deterministic },
    };
    Ok((situation, actors.resolved))
}

/// The answer to one situation, at most `max_message_bytes` encoded.
pub async fn answer_reach(
    engine: &Engine,
    account: &Account,
    lookup: &EntityLookup,
    r: &pb::ReachFirstRequest,
    max_message_bytes: usize,
) -> ServiceResult<pb::ReachFirstAnswer> {
    let world = named_world(engine, r.options.as_ref()).await?;
    let (situation, entities) = situation(engine, account, lookup, r).await?;
    let max_cells = engine.map_limits().max_cells_per_side;
    let planned = match world {
        Some(_) => situation.plan_in_world(max_cells),
        None => situation.plan(max_cells),
    };
    let mut plan = planned.map_err(|e| in_message("options", e))?;
    // In a world every actor's map is the one at its own pose there (cached
    // by the world's content and that pose, so a still opponent's serves
    // every tick).
    if let Some(world) = &world {
        let poses = std::iter::once(&situation.agent).chain(&situation.opponents).map(|c| c.pose);
        for ((_, request), pose) in plan.iter_mut().zip(poses) {
            request.environment = Some(world.world.environment(pose));
        }
    }
    let mut maps = Vec::with_capacity(plan.len());
    for (i, (model, request)) in plan.iter().enumerate() {
        let actor = match i {
            0 => "agent".to_string(),
            _ => format!("opponents[{}]", i - 1),
        };
        let spelled = r.agent.iter().chain(&r.opponents).nth(i);
        let from_entity = spelled.is_some_and(|a| !a.entity_id.is_empty());
        let (behavior, current) = (
            format!("{actor}.model.behavior"),
            format!("{actor}.{}", if from_entity { "entity_id" } else { "current" }),
        );
        let places = Places { behavior: &behavior, current: &current, options: "options" };
        let found = engine.map_now(account, model, request).await;
        maps.push(found.map_err(|e| e.placed(&places))?.map);
    }
    let (id, max_listed, png) = (r.id, r.max_cells as usize, r.png);
    // The contest is O(cells × opponents), up to 128 times that with noise,
    // and the picture O(cells): on the work pool, admitted and bounded like
    // the maps, off the runtime's threads.
    let answer = engine
        .pool()
        .run(&account.caller, move || {
            let maps: Vec<&CostMap> = maps.iter().map(|m| &m.outcome.map).collect();
            let core = |e| ServiceError::from(crate::Error::from(e));
            let found = situation.finish(&maps).map_err(core)?;
            let png = if png {
                reach_picture(&situation, &maps, &found).map_err(crate::Error::from)?
            } else {
                Vec::new()
            };
            let best = found.best().map(reach_cell);
            let listed = if max_listed == 0 { found.cells.len() } else { max_listed };
            let cells = found.cells.iter().take(listed).map(reach_cell).collect();
            Ok::<_, ServiceError>(pb::ReachFirstAnswer { id, cells, best, png, entities })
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
