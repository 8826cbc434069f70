//! Capability reports for `GetGraph`: each behavior's report planned on
//! the pool, its maps found or computed through the engine (cache, store,
//! single flight, pool, the request's one work budget) like any other map,
//! so a repeated report costs lookups, and the sheet drawn on the pool
//! too.

use std::sync::Arc;

use super::account::Account;
use super::classes::BuiltClass;
use super::describe;
use super::engine::{Engine, FoundMap};
use super::error::ServiceResult;
use super::flight::Ticket;
use super::pb;
use crate::capability::report::{behaviors, plan};
use crate::capability::{GraphReport, render_sheet};

/// The report of graph `index` of `class`, with its sheet if `png`.
pub async fn report(
    engine: &Engine,
    account: &Account,
    class: &Arc<BuiltClass>,
    index: usize,
    png: bool,
) -> ServiceResult<pb::CapabilityReport> {
    let limits = *engine.map_limits();
    let planned = Arc::clone(class);
    let plans = engine
        .pool()
        .run(&account.caller, move || {
            let graph = &planned.graphs[index].graph;
            let all = behaviors(graph, &[]).map_err(crate::Error::from)?;
            Ok(all.into_iter().map(|b| plan(graph, b, &limits)).collect::<Vec<_>>())
        })
        .await?;
    // Every map is started before any is awaited, so they share the pool.
    let mut jobs = Vec::with_capacity(plans.len());
    for p in &plans {
        let mut started = Vec::new();
        for request in p.maps.iter().flatten() {
            started.push(engine.map_on(account, Arc::clone(class), index, request).await?);
        }
        jobs.push(started);
    }
    let mut reports = Vec::with_capacity(plans.len());
    for (p, started) in plans.into_iter().zip(jobs) {
        let mut found: Vec<FoundMap> = Vec::with_capacity(started.len());
        for (job, request) in started.into_iter().zip(p.maps.iter().flatten()) {
            let wait = |ticket: Ticket<FoundMap>| async move { ticket.result().await };
            found.push(engine.map_finished(account, class, index, request, job, wait).await?);
        }
        let maps = match found.as_slice() {
            [reach, near] => Some([&reach.map.outcome, &near.map.outcome]),
            _ => None,
        };
        reports.push(p.finish(maps));
    }
    let finished = Arc::clone(class);
    engine
        .pool()
        .run(&account.caller, move || {
            let report = GraphReport::new(&finished.graphs[index].graph, reports);
            let mut sheet = Vec::new();
            if png {
                render_sheet(&report, &mut sheet).map_err(crate::Error::from)?;
            }
            Ok(describe::capability(&report, sheet))
        })
        .await
}
