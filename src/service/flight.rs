//! Single flight: identical work requested while it runs is done once,
//! and everyone who asked shares its progress and its result.
//!
//! The work belongs to no one caller. Each caller holds a [`Ticket`]; when
//! the last ticket is dropped (every client went away or passed its
//! deadline) the work is cancelled through its [`Control`], so a client
//! that leaves stops work nobody else wants, and never stops work someone
//! else still waits for.

use std::collections::HashMap;
use std::hash::Hash;
use std::sync::{Arc, Mutex};

use tokio::sync::watch;

use super::error::{ServiceError, ServiceResult};
use super::pool::Pool;
use crate::control::{Control, Progress};

type Outcome<V> = Option<Result<V, Arc<ServiceError>>>;

struct Flight<V> {
    control: Control,
    progress: watch::Receiver<Option<Progress>>,
    outcome: watch::Receiver<Outcome<V>>,
    tickets: Mutex<usize>,
}

/// Work in the air, by key.
pub struct Flights<K, V> {
    inflight: Arc<Mutex<HashMap<K, Arc<Flight<V>>>>>,
}

impl<K, V> Default for Flights<K, V> {
    fn default() -> Self {
        Self { inflight: Arc::default() }
    }
}

impl<K, V> Flights<K, V>
where
    K: Eq + Hash + Clone + Send + 'static,
    V: Clone + Send + Sync + 'static,
{
    /// Joins the work for `key`, starting `work` on `pool` when none is in
    /// the air (or the one in the air was already cancelled).
    pub fn join(
        &self,
        key: K,
        pool: &Pool,
        work: impl FnOnce(Control) -> ServiceResult<V> + Send + 'static,
    ) -> Ticket<V> {
        let mut inflight = self.inflight.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(flight) = inflight.get(&key)
            && !flight.control.is_cancelled()
        {
            return Ticket::new(Arc::clone(flight));
        }
        let (progress_tx, progress) = watch::channel(None);
        let (outcome_tx, outcome) = watch::channel(None);
        let control = Control::new().with_progress(move |p| {
            progress_tx.send_replace(Some(p));
        });
        let flight = Arc::new(Flight {
            control: control.clone(),
            progress,
            outcome,
            tickets: Mutex::new(0),
        });
        inflight.insert(key.clone(), Arc::clone(&flight));
        let ticket = Ticket::new(Arc::clone(&flight));
        let (pool, map, mine) = (pool.clone(), Arc::clone(&self.inflight), flight);
        tokio::spawn(async move {
            let result = pool.run(move || work(control)).await.map_err(Arc::new);
            let mut inflight = map.lock().unwrap_or_else(|e| e.into_inner());
            if inflight.get(&key).is_some_and(|f| Arc::ptr_eq(f, &mine)) {
                inflight.remove(&key);
            }
            drop(inflight);
            outcome_tx.send_replace(Some(result));
        });
        ticket
    }
}

/// One caller's share of a flight.
pub struct Ticket<V> {
    flight: Arc<Flight<V>>,
}

impl<V: Clone> Ticket<V> {
    fn new(flight: Arc<Flight<V>>) -> Self {
        *flight.tickets.lock().unwrap_or_else(|e| e.into_inner()) += 1;
        Self { flight }
    }

    /// The latest progress of the work.
    pub fn progress(&self) -> watch::Receiver<Option<Progress>> {
        self.flight.progress.clone()
    }

    /// The work's result, once it is done.
    pub async fn result(&self) -> ServiceResult<V> {
        let mut outcome = self.flight.outcome.clone();
        let done = outcome
            .wait_for(Option::is_some)
            .await
            .map_err(|_| ServiceError::Unavailable("the work was dropped".into()))?;
        match done.as_ref() {
            Some(Ok(v)) => Ok(v.clone()),
            Some(Err(e)) => Err(ServiceError::Shared(Arc::clone(e))),
            None => Err(ServiceError::Unavailable("the work ended without a result".into())),
        }
    }
}

impl<V> Drop for Ticket<V> {
    fn drop(&mut self) {
        let mut tickets = self.flight.tickets.lock().unwrap_or_else(|e| e.into_inner());
        *tickets -= 1;
        if *tickets == 0 {
            self.flight.control.cancel();
        }
    }
}
