//! The bounded pool heavy work runs on: parsing, graph builds and cost
//! maps never run on the async runtime's threads, so queries stay fast
//! while they run. At most `threads` of them run at once and at most
//! `queue_depth` more wait their turn (without holding a thread); past
//! that, work is refused at once with RESOURCE_EXHAUSTED rather than
//! piling up behind a queue no deadline could clear.
//!
//! Callers ([`CallerId`]) share it fairly, so that one flooding the
//! server cannot starve the others:
//! - one caller holds at most `per_caller` places, running or waiting
//!   (more is refused at once), so it cannot fill the queue;
//! - one caller's work runs on all the threads but one (when there are
//!   two or more), so another caller's work finds a thread at once unless
//!   several others are busy too;
//! - a thread that frees goes to the waiting work of the caller with the
//!   least running, and of those to the one whose work started least
//!   recently, so callers take turns. Each caller's own work runs in the
//!   order it came.
//!
//! A thread's work spreads across the cores (the exact search's levels,
//! the distance pass's tiles, Monte Carlo's batches) on a rayon pool of
//! that thread's own, as many rayon threads as the global pool has, made
//! when the thread first runs work. On one rayon pool shared by all, a
//! heavy map's tasks hold every rayon thread, and a newcomer's small map
//! waits at each of its levels until one of them finishes; on pools of
//! their own, the newcomer's tasks start at once and the two maps' threads
//! share the cores as the operating system shares them, so the newcomer
//! gets its share of the machine instead of the gaps the heavy map leaves.
//! Each piece of work sees as many rayon threads as it would on the global
//! pool, so its results are the same. Idle rayon threads only cost memory
//! (their stacks): at most `threads` times the global pool's threads.

use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};

use tokio::sync::Notify;

use super::account::CallerId;
use super::error::{ServiceError, ServiceResult};

#[derive(Clone)]
pub struct Pool {
    inner: Arc<Inner>,
}

struct Inner {
    threads: usize,
    queue_depth: usize,
    /// Places (running or waiting) one caller may hold.
    per_caller: usize,
    /// Threads one caller's work may run on at once.
    share: usize,
    /// Each thread's rayon pool, by thread; `None` when it could not be
    /// made (its work then uses the global pool).
    cores: Vec<OnceLock<Option<rayon::ThreadPool>>>,
    state: Mutex<State>,
    /// Notified whenever a thread frees or the waiting line changes:
    /// waiters look again whether their turn has come.
    changed: Notify,
    rejected: AtomicU64,
    refused_per_caller: AtomicU64,
    started: AtomicU64,
}

struct State {
    admitted: usize,
    running: usize,
    /// Threads no work holds, by index into [`Inner::cores`].
    free: Vec<usize>,
    /// Callers holding places; one holding none is forgotten.
    callers: HashMap<CallerId, Load>,
    /// Admitted work waiting for a thread, by arrival.
    waiting: BTreeMap<u64, CallerId>,
    arrivals: u64,
    starts: u64,
}

impl State {
    fn new(threads: usize) -> Self {
        Self {
            admitted: 0,
            running: 0,
            free: (0..threads).rev().collect(),
            callers: HashMap::new(),
            waiting: BTreeMap::new(),
            arrivals: 0,
            starts: 0,
        }
    }
}

#[derive(Default)]
struct Load {
    admitted: usize,
    running: usize,
    /// The pool's count of starts when this caller's work last started.
    last_start: Option<u64>,
}

/// A place in the pool, taken before work is accepted and moved into the
/// worker, so that the work counts against the queue (and its caller's
/// places) until it ends.
pub struct Admission {
    pool: Arc<Inner>,
    caller: CallerId,
}

/// A thread the pool gave to one piece of work, until it ends.
struct Thread {
    pool: Arc<Inner>,
    caller: CallerId,
    /// Which thread, for its rayon pool.
    index: usize,
}

/// Work in the waiting line; leaves it when it gets its thread or its
/// caller stops waiting.
struct Waiting<'p> {
    pool: &'p Inner,
    arrival: u64,
}

impl Pool {
    /// A pool of `threads` (at least one) with `queue_depth` places to
    /// wait in, of which one caller may hold `per_caller` (at least one).
    pub fn new(threads: usize, queue_depth: usize, per_caller: usize) -> Self {
        let threads = threads.max(1);
        let inner = Inner {
            threads,
            queue_depth,
            per_caller: per_caller.max(1),
            share: if threads > 1 { threads - 1 } else { 1 },
            cores: (0..threads).map(|_| OnceLock::new()).collect(),
            state: Mutex::new(State::new(threads)),
            changed: Notify::new(),
            rejected: AtomicU64::default(),
            refused_per_caller: AtomicU64::default(),
            started: AtomicU64::default(),
        };
        Self { inner: Arc::new(inner) }
    }

    /// A place for one piece of `caller`'s work, or RESOURCE_EXHAUSTED at
    /// once when the caller already holds its share of places, or every
    /// thread is busy and the queue is full.
    pub fn admit(&self, caller: &CallerId) -> ServiceResult<Admission> {
        let inner = &self.inner;
        let mut state = inner.lock();
        let held = state.callers.get(caller).map_or(0, |load| load.admitted);
        if held >= inner.per_caller {
            inner.refused_per_caller.fetch_add(1, Ordering::Relaxed);
            return Err(ServiceError::CallerBusy {
                caller: caller.clone(),
                limit: inner.per_caller,
            });
        }
        if state.admitted >= inner.threads + inner.queue_depth {
            inner.rejected.fetch_add(1, Ordering::Relaxed);
            return Err(ServiceError::Overloaded {
                threads: inner.threads,
                queued: inner.queue_depth,
            });
        }
        state.admitted += 1;
        state.callers.entry(caller.clone()).or_default().admitted += 1;
        Ok(Admission { pool: Arc::clone(inner), caller: caller.clone() })
    }

    /// Admits `caller`'s `work` and runs it on a blocking thread once its
    /// turn comes.
    pub async fn run<T: Send + 'static>(
        &self,
        caller: &CallerId,
        work: impl FnOnce() -> ServiceResult<T> + Send + 'static,
    ) -> ServiceResult<T> {
        let admission = self.admit(caller)?;
        self.run_admitted(admission, work).await
    }

    /// Runs admitted `work` on a blocking thread once its turn comes.
    pub async fn run_admitted<T: Send + 'static>(
        &self,
        admission: Admission,
        work: impl FnOnce() -> ServiceResult<T> + Send + 'static,
    ) -> ServiceResult<T> {
        let thread = self.inner.thread_for(&admission.caller).await;
        self.inner.started.fetch_add(1, Ordering::Relaxed);
        tokio::task::spawn_blocking(move || {
            let _held = admission;
            thread.run(work)
        })
        .await
        .map_err(joined)?
    }

    /// Pieces of work started so far.
    pub fn started(&self) -> u64 {
        self.inner.started.load(Ordering::Relaxed)
    }

    /// Threads free now: `threads` when nothing runs.
    pub fn idle(&self) -> usize {
        self.inner.threads - self.running()
    }

    /// Pieces of work running now.
    pub fn running(&self) -> usize {
        self.inner.lock().running
    }

    /// Admitted work waiting for a thread.
    pub fn waiting(&self) -> usize {
        self.inner.lock().waiting.len()
    }

    /// Work refused because the queue was full, since the server started.
    pub fn rejected(&self) -> u64 {
        self.inner.rejected.load(Ordering::Relaxed)
    }

    /// Work refused because its caller held all its places, since the
    /// server started.
    pub fn refused_per_caller(&self) -> u64 {
        self.inner.refused_per_caller.load(Ordering::Relaxed)
    }
}

impl Inner {
    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Thread `index`'s rayon pool, made the first time it is asked for;
    /// `None` if the operating system would not start its threads.
    fn cores(&self, index: usize) -> Option<&rayon::ThreadPool> {
        let made = self.cores[index].get_or_init(|| {
            // Called off any rayon pool, so this is the global pool's size.
            let threads = rayon::current_num_threads();
            let built = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .thread_name(move |i| format!("work-{index}-rayon-{i}"))
                .build();
            built
                .inspect_err(|e| tracing::warn!(cause = %e, index, "no rayon pool of its own"))
                .ok()
        });
        made.as_ref()
    }

    /// Waits in line until the pool gives `caller`'s work a thread.
    async fn thread_for(self: &Arc<Self>, caller: &CallerId) -> Thread {
        let arrival = {
            let mut state = self.lock();
            let arrival = state.arrivals;
            state.arrivals += 1;
            state.waiting.insert(arrival, caller.clone());
            arrival
        };
        let _in_line = Waiting { pool: self, arrival };
        loop {
            // Listening before looking, so no change between the two is
            // missed.
            let changed = self.changed.notified();
            tokio::pin!(changed);
            changed.as_mut().enable();
            if let Some(index) = self.take(arrival) {
                return Thread { pool: Arc::clone(self), caller: caller.clone(), index };
            }
            changed.await;
        }
    }

    /// Gives work `arrival` a thread, its index, if its turn has come.
    fn take(&self, arrival: u64) -> Option<usize> {
        let mut state = self.lock();
        if self.next_to_run(&state) != Some(arrival) {
            return None;
        }
        let index = state.free.pop()?;
        let Some(caller) = state.waiting.remove(&arrival) else {
            state.free.push(index);
            return None;
        };
        state.running += 1;
        state.starts += 1;
        let start = state.starts;
        let load = state.callers.entry(caller).or_default();
        load.running += 1;
        load.last_start = Some(start);
        drop(state);
        // A thread may still be free for the next in line.
        self.changed.notify_waiters();
        Some(index)
    }

    /// The waiting work whose turn it is, if a thread is free: of callers
    /// under their share, the one with the least running, then the one
    /// that started work least recently (never first), then its oldest.
    fn next_to_run(&self, state: &State) -> Option<u64> {
        if state.running >= self.threads {
            return None;
        }
        let idle = Load::default();
        state
            .waiting
            .iter()
            .map(|(&arrival, caller)| (arrival, state.callers.get(caller).unwrap_or(&idle)))
            .filter(|(_, load)| load.running < self.share)
            .min_by_key(|&(arrival, load)| (load.running, load.last_start, arrival))
            .map(|(arrival, _)| arrival)
    }

    /// Lets go of one of `caller`'s places, or of thread `index` it ran on.
    fn release(&self, caller: &CallerId, place: bool, thread: Option<usize>) {
        let mut state = self.lock();
        state.admitted -= usize::from(place);
        state.running -= usize::from(thread.is_some());
        state.free.extend(thread);
        if let Some(load) = state.callers.get_mut(caller) {
            load.admitted -= usize::from(place);
            load.running -= usize::from(thread.is_some());
            if load.admitted == 0 {
                state.callers.remove(caller);
            }
        }
        drop(state);
        if thread.is_some() {
            self.changed.notify_waiters();
        }
    }
}

impl Drop for Admission {
    fn drop(&mut self) {
        self.pool.release(&self.caller, true, None);
    }
}

impl Thread {
    /// Runs `work` on this thread, its parallel parts on the thread's own
    /// rayon pool (or the global one, if that could not be made).
    fn run<T: Send>(&self, work: impl FnOnce() -> T + Send) -> T {
        match self.pool.cores(self.index) {
            Some(cores) => cores.install(work),
            None => work(),
        }
    }
}

impl Drop for Thread {
    fn drop(&mut self) {
        self.pool.release(&self.caller, false, Some(self.index));
    }
}

impl Drop for Waiting<'_> {
    fn drop(&mut self) {
        let left = self.pool.lock().waiting.remove(&self.arrival).is_some();
        if left {
            // Work behind this one may be next now.
            self.pool.changed.notify_waiters();
        }
    }
}

/// Why blocking work came back without its result: a panic is a bug
/// (INTERNAL, logged with its message); a task cancelled because the
/// runtime is going away is UNAVAILABLE.
pub fn joined(e: tokio::task::JoinError) -> ServiceError {
    if !e.is_panic() {
        return ServiceError::Unavailable(format!("work was cancelled: {e}"));
    }
    let payload = e.into_panic();
    let message = payload
        .downcast_ref::<&str>()
        .map(|s| (*s).to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into());
    tracing::error!(panic = %message, "work panicked");
    ServiceError::Internal(format!("work panicked: {message}"))
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicBool, AtomicUsize};
    use std::time::Duration;

    use super::*;

    fn peer(last: u8) -> CallerId {
        CallerId::Peer(std::net::IpAddr::from([10, 0, 0, last]))
    }

    /// Work that holds its thread until `release` is set.
    fn hold(release: &Arc<AtomicBool>) -> impl FnOnce() -> ServiceResult<()> + Send + 'static {
        let release = Arc::clone(release);
        move || {
            while !release.load(Ordering::SeqCst) {
                std::thread::sleep(Duration::from_millis(1));
            }
            Ok(())
        }
    }

    /// Runs `work` for `caller` in a task of its own.
    fn spawn(
        pool: &Pool,
        caller: CallerId,
        work: impl FnOnce() -> ServiceResult<()> + Send + 'static,
    ) -> tokio::task::JoinHandle<ServiceResult<()>> {
        let pool = pool.clone();
        tokio::spawn(async move { pool.run(&caller, work).await })
    }

    async fn until(pool: &Pool, running: usize, waiting: usize) {
        while (pool.running(), pool.waiting()) != (running, waiting) {
            tokio::task::yield_now().await;
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn work_past_the_queue_is_refused_at_once_and_admitted_later() {
        let pool = Pool::new(1, 1, 8);
        let release = Arc::new(AtomicBool::new(false));
        let running = spawn(&pool, peer(1), hold(&release));
        let queued = spawn(&pool, peer(2), hold(&release));
        until(&pool, 1, 1).await;
        let refused = pool.run(&peer(3), || Ok(())).await;
        assert!(matches!(refused, Err(ServiceError::Overloaded { threads: 1, queued: 1 })));
        assert_eq!(pool.rejected(), 1);
        release.store(true, Ordering::SeqCst);
        running.await.unwrap().unwrap();
        queued.await.unwrap().unwrap();
        pool.run(&peer(3), || Ok(())).await.expect("a place is free again");
        assert_eq!((pool.running(), pool.waiting()), (0, 0));
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_flooding_caller_keeps_to_its_places_and_leaves_a_thread_to_others() {
        let pool = Pool::new(2, 8, 3);
        let release = Arc::new(AtomicBool::new(false));
        let flood: Vec<_> = (0..3).map(|_| spawn(&pool, peer(1), hold(&release))).collect();
        until(&pool, 1, 2).await;
        let refused = pool.run(&peer(1), || Ok(())).await;
        let Err(e @ ServiceError::CallerBusy { limit: 3, .. }) = refused else {
            panic!("{refused:?}")
        };
        assert!(e.to_string().contains("peer 10.0.0.1 already has 3"), "{e}");
        assert_eq!((pool.refused_per_caller(), pool.rejected()), (1, 0));
        pool.run(&peer(2), || Ok(())).await.expect("another caller runs at once");
        release.store(true, Ordering::SeqCst);
        for work in flood {
            work.await.unwrap().unwrap();
        }
        assert_eq!((pool.running(), pool.waiting(), pool.idle()), (0, 0, 2));
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_freed_thread_goes_to_the_caller_whose_turn_it_is() {
        let pool = Pool::new(2, 8, 8);
        let order = Arc::new(Mutex::new(Vec::new()));
        let noting = |name: &'static str| {
            let order = Arc::clone(&order);
            move || {
                order.lock().unwrap().push(name);
                Ok(())
            }
        };
        let (first, other) = (Arc::new(AtomicBool::new(false)), Arc::new(AtomicBool::new(false)));
        // The flooder's first job holds one thread and its second waits
        // (one caller, one thread of two); a third caller holds the other.
        let a1 = spawn(&pool, peer(1), hold(&first));
        until(&pool, 1, 0).await;
        let a2 = spawn(&pool, peer(1), noting("flooder's second"));
        until(&pool, 1, 1).await;
        let b1 = spawn(&pool, peer(3), hold(&other));
        until(&pool, 2, 1).await;
        let s1 = spawn(&pool, peer(2), noting("newcomer's first"));
        until(&pool, 2, 2).await;
        // The flooder's older work and the newcomer's both wait; the
        // newcomer has not had a turn yet.
        first.store(true, Ordering::SeqCst);
        for work in [a1, a2, s1] {
            work.await.unwrap().unwrap();
        }
        assert_eq!(*order.lock().unwrap(), ["newcomer's first", "flooder's second"]);
        other.store(true, Ordering::SeqCst);
        b1.await.unwrap().unwrap();
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_newcomers_parallel_work_is_not_held_behind_anothers_rayon_tasks() {
        use rayon::prelude::*;
        let pool = Pool::new(2, 8, 8);
        let (holding, done, gave_up) = (
            Arc::new(AtomicUsize::new(0)),
            Arc::new(AtomicBool::new(false)),
            Arc::new(AtomicBool::new(false)),
        );
        // The flooder's work holds every rayon thread it can reach until
        // the newcomer's parallel work is done. Were the two on one rayon
        // pool, the newcomer's would wait for the flooder's, which gives
        // up after a minute so that the test fails rather than hangs.
        let flooder = {
            let (holding, done, gave_up) =
                (Arc::clone(&holding), Arc::clone(&done), Arc::clone(&gave_up));
            spawn(&pool, peer(1), move || {
                rayon::broadcast(|_| {
                    holding.fetch_add(1, Ordering::SeqCst);
                    let until = std::time::Instant::now() + Duration::from_secs(60);
                    while !done.load(Ordering::SeqCst) {
                        if std::time::Instant::now() > until {
                            gave_up.store(true, Ordering::SeqCst);
                            return;
                        }
                        std::thread::sleep(Duration::from_millis(1));
                    }
                });
                Ok(())
            })
        };
        while holding.load(Ordering::SeqCst) < rayon::current_num_threads() {
            tokio::task::yield_now().await;
        }
        let sum = pool.run(&peer(2), || Ok((1..=1000u64).into_par_iter().sum::<u64>())).await;
        assert_eq!(sum.unwrap(), 500_500);
        assert_eq!(
            rayon::current_num_threads(),
            pool.run(&peer(2), || Ok(rayon::current_num_threads())).await.unwrap(),
            "as many rayon threads as the global pool"
        );
        done.store(true, Ordering::SeqCst);
        flooder.await.unwrap().unwrap();
        assert!(!gave_up.load(Ordering::SeqCst), "the newcomer's work waited for the flooder's");
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn work_that_panics_is_internal_and_frees_its_place() {
        let pool = Pool::new(1, 0, 1);
        let failed =
            pool.run(&peer(1), || -> ServiceResult<()> { panic!("index 7 out of range") }).await;
        let Err(ServiceError::Internal(message)) = failed else { panic!("{failed:?}") };
        assert_eq!(message, "work panicked: index 7 out of range");
        let status = tonic::Status::from(ServiceError::Internal(message));
        assert_eq!(status.code(), tonic::Code::Internal);
        pool.run(&peer(1), || Ok(())).await.expect("the place is free again");
    }
}
