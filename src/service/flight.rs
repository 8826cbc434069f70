//! Single flight: identical work requested while it runs is done once,
//! and everyone who asked shares its progress and its result.
//!
//! The work belongs to no one caller. Each caller holds a [`Ticket`]; when
//! the last ticket is dropped (every client went away or passed its
//! deadline) the work is cancelled through its [`Control`], so a client
//! that leaves stops work nobody else wants, and never stops work someone
//! else still waits for.
//!
//! Its place in the pool and its work are charged to the caller that
//! started it, and to that request's budget; those who join pay nothing.
//! When the starter's budget runs out, the work stops and is kept nowhere;
//! a waiter whose own budget has room then [asks again](ask_again), and
//! computes (or joins) the work anew under its own, so that nobody fails
//! for another request's budget.

use std::collections::HashMap;
use std::hash::Hash;
use std::sync::{Arc, Mutex};

use tokio::sync::watch;

use super::account::CallerId;
use super::error::{ServiceError, ServiceResult};
use super::pool::{Admission, Pool};
use crate::control::{Control, Interrupted, Progress, WorkBudget};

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
    /// the air (or the one in the air was already cancelled), in a place of
    /// `caller`'s and charged to `budget`. Joining takes no place in the
    /// pool and costs nothing; new work is refused when the pool (or the
    /// caller's share of it) is full.
    pub fn join(
        &self,
        key: K,
        pool: &Pool,
        caller: &CallerId,
        budget: Option<WorkBudget>,
        work: impl FnOnce(Control) -> ServiceResult<V> + Send + 'static,
    ) -> ServiceResult<Ticket<V>> {
        let runner = pool.clone();
        self.start(key, pool, caller, budget, move |control, admission| async move {
            runner.run_admitted(admission, move || work(control)).await
        })
    }

    /// Like [`Flights::join`], for work that waits on something before
    /// (or instead of) running on the pool: it gets the place taken for
    /// it, to run with [`Pool::run_admitted`] when its turn comes.
    pub fn start<F>(
        &self,
        key: K,
        pool: &Pool,
        caller: &CallerId,
        budget: Option<WorkBudget>,
        work: impl FnOnce(Control, Admission) -> F + Send + 'static,
    ) -> ServiceResult<Ticket<V>>
    where
        F: Future<Output = ServiceResult<V>> + Send + 'static,
    {
        let mut inflight = self.inflight.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(ticket) = inflight.get(&key).and_then(|f| Ticket::join(Arc::clone(f))) {
            return Ok(ticket);
        }
        let admission = pool.admit(caller)?;
        let (progress_tx, progress) = watch::channel(None);
        let (outcome_tx, outcome) = watch::channel(None);
        let mut control = Control::new().with_progress(move |p| {
            progress_tx.send_replace(Some(p));
        });
        if let Some(budget) = budget {
            control = control.with_budget(budget);
        }
        let flight = Arc::new(Flight {
            control: control.clone(),
            progress,
            outcome,
            tickets: Mutex::new(0),
        });
        inflight.insert(key.clone(), Arc::clone(&flight));
        let ticket = Ticket::first(Arc::clone(&flight));
        let (map, mine) = (Arc::clone(&self.inflight), flight);
        tokio::spawn(async move {
            let result = work(control, admission).await.map_err(Arc::new);
            let mut inflight = map.lock().unwrap_or_else(|e| e.into_inner());
            if inflight.get(&key).is_some_and(|f| Arc::ptr_eq(f, &mine)) {
                inflight.remove(&key);
            }
            drop(inflight);
            outcome_tx.send_replace(Some(result));
        });
        Ok(ticket)
    }

    /// Cancels all work in the air (at shutdown).
    pub fn cancel_all(&self) {
        let inflight = self.inflight.lock().unwrap_or_else(|e| e.into_inner());
        for flight in inflight.values() {
            flight.control.cancel();
        }
    }

    /// Pieces of work in the air.
    pub fn len(&self) -> usize {
        self.inflight.lock().unwrap_or_else(|e| e.into_inner()).len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Whether a waiter should ask again for work whose flight ended with
/// `result`: the work stopped for the budget of the request that started
/// it, and the waiter's own `budget` is not spent.
pub fn ask_again<V>(result: &ServiceResult<V>, budget: &WorkBudget) -> bool {
    let over = |e: &ServiceError| e.interruption() == Some(Interrupted::OverBudget);
    result.as_ref().is_err_and(over) && !budget.is_spent()
}

/// One caller's share of a flight.
pub struct Ticket<V> {
    flight: Arc<Flight<V>>,
}

impl<V> Ticket<V> {
    fn first(flight: Arc<Flight<V>>) -> Self {
        *flight.tickets.lock().unwrap_or_else(|e| e.into_inner()) = 1;
        Self { flight }
    }

    /// A share of `flight`, unless its last caller left and cancelled it
    /// (checked under the same lock the leaving caller cancels under).
    fn join(flight: Arc<Flight<V>>) -> Option<Self> {
        let mut tickets = flight.tickets.lock().unwrap_or_else(|e| e.into_inner());
        if *tickets == 0 || flight.control.is_cancelled() {
            return None;
        }
        *tickets += 1;
        drop(tickets);
        Some(Self { flight })
    }
}

impl<V: Clone> Ticket<V> {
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

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::time::Duration;

    use super::*;

    /// Work that runs until cancelled or released, counting its starts.
    fn work(
        started: &Arc<AtomicUsize>,
        release: &Arc<std::sync::atomic::AtomicBool>,
    ) -> impl FnOnce(Control) -> ServiceResult<u32> + Send + 'static {
        let (started, release) = (Arc::clone(started), Arc::clone(release));
        move |control| {
            started.fetch_add(1, Ordering::SeqCst);
            while !release.load(Ordering::SeqCst) {
                control.check().map_err(crate::Error::from)?;
                std::thread::sleep(Duration::from_millis(1));
            }
            Ok(7)
        }
    }

    fn join(
        flights: &Flights<u8, u32>,
        key: u8,
        pool: &Pool,
        work: impl FnOnce(Control) -> ServiceResult<u32> + Send + 'static,
    ) -> Ticket<u32> {
        flights.join(key, pool, &CallerId::Unknown, None, work).unwrap()
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn callers_share_one_run_and_the_last_to_leave_cancels_it() {
        let (pool, flights) = (Pool::new(2, 8, 8), Flights::<u8, u32>::default());
        let started = Arc::new(AtomicUsize::new(0));
        let release = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let tickets: Vec<_> =
            (0..5).map(|_| join(&flights, 1, &pool, work(&started, &release))).collect();
        release.store(true, Ordering::SeqCst);
        for t in &tickets {
            assert_eq!(t.result().await.unwrap(), 7);
        }
        assert_eq!(started.load(Ordering::SeqCst), 1, "five callers, one run");

        let release = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let a = join(&flights, 2, &pool, work(&started, &release));
        let b = join(&flights, 2, &pool, work(&started, &release));
        drop(a);
        tokio::time::sleep(Duration::from_millis(20)).await;
        assert!(!b.flight.control.is_cancelled(), "someone still waits");
        drop(b);
        let c = join(&flights, 2, &pool, work(&started, &release));
        release.store(true, Ordering::SeqCst);
        assert_eq!(c.result().await.unwrap(), 7, "a newcomer starts afresh");
        assert_eq!(started.load(Ordering::SeqCst), 3);
    }

    /// Work that, once `go` is set, spends 100 units at a time until done
    /// at 1000 units.
    fn thousand_units(
        go: &Arc<std::sync::atomic::AtomicBool>,
    ) -> impl FnOnce(Control) -> ServiceResult<u32> + Send + 'static {
        let go = Arc::clone(go);
        move |control| {
            while !go.load(Ordering::SeqCst) {
                std::thread::sleep(Duration::from_millis(1));
            }
            for _ in 0..10 {
                control.spend(100).map_err(crate::Error::from)?;
            }
            Ok(1000)
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn shared_work_is_charged_to_its_starter_and_a_waiter_with_budget_asks_again() {
        let (pool, flights) = (Pool::new(2, 8, 8), Flights::<u8, u32>::default());
        let (poor, rich) = (WorkBudget::new(500), WorkBudget::new(1000));
        let (caller, go) = (CallerId::Unknown, Arc::new(std::sync::atomic::AtomicBool::new(false)));
        let started = flights.join(1, &pool, &caller, Some(poor.clone()), thousand_units(&go));
        let joined = flights.join(1, &pool, &caller, Some(rich.clone()), thousand_units(&go));
        let (started, joined) = (started.unwrap(), joined.unwrap());
        go.store(true, Ordering::SeqCst);
        let (theirs, mine) = (started.result().await, joined.result().await);
        assert!(theirs.is_err() && !ask_again(&theirs, &poor), "the starter's own budget ran out");
        assert!(poor.is_spent());
        assert_eq!(rich.spent(), 0, "joining cost nothing");
        assert!(ask_again(&mine, &rich), "another's budget, and mine has room: {:?}", mine.err());
        drop((started, joined));

        let again = flights.join(1, &pool, &caller, Some(rich.clone()), thousand_units(&go));
        let again = again.unwrap();
        assert_eq!(again.result().await.unwrap(), 1000, "computed anew under its own budget");
        assert_eq!(rich.spent(), 1000, "which it paid, all of it and no more");
        assert!(!ask_again(&Ok(1000), &rich));
    }
}
