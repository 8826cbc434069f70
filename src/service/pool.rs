//! The bounded pool heavy work runs on: graph builds and cost maps never
//! run on the async runtime's threads, so queries stay fast while they
//! run, and at most `threads` of them run at once (the rest wait their
//! turn without holding a thread).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

use tokio::sync::Semaphore;

use super::error::{ServiceError, ServiceResult};

#[derive(Clone)]
pub struct Pool {
    threads: usize,
    permits: Arc<Semaphore>,
    started: Arc<AtomicU64>,
    waiting: Arc<AtomicUsize>,
    rejected: Arc<AtomicU64>,
}

impl Pool {
    pub fn new(threads: usize) -> Self {
        let threads = threads.max(1);
        Self {
            threads,
            permits: Arc::new(Semaphore::new(threads)),
            started: Arc::default(),
            waiting: Arc::default(),
            rejected: Arc::default(),
        }
    }

    /// Runs `work` on a blocking thread once a permit is free.
    pub async fn run<T: Send + 'static>(
        &self,
        work: impl FnOnce() -> ServiceResult<T> + Send + 'static,
    ) -> ServiceResult<T> {
        let waiting = Waiting::new(&self.waiting);
        let permit = Arc::clone(&self.permits)
            .acquire_owned()
            .await
            .map_err(|_| ServiceError::Unavailable("the work pool is closed".into()))?;
        drop(waiting);
        self.started.fetch_add(1, Ordering::Relaxed);
        tokio::task::spawn_blocking(move || {
            let _permit = permit;
            work()
        })
        .await
        .map_err(|e| ServiceError::Unavailable(format!("work failed: {e}")))?
    }

    /// Pieces of work started so far.
    pub fn started(&self) -> u64 {
        self.started.load(Ordering::Relaxed)
    }

    /// Permits free now: `threads` when nothing runs.
    pub fn idle(&self) -> usize {
        self.permits.available_permits()
    }

    /// Pieces of work running now.
    pub fn running(&self) -> usize {
        self.threads - self.idle()
    }

    /// Pieces of work waiting for a thread.
    pub fn waiting(&self) -> usize {
        self.waiting.load(Ordering::Relaxed)
    }

    /// Pieces of work turned away since the pool started (none yet: the
    /// pool queues without bound).
    pub fn rejected(&self) -> u64 {
        self.rejected.load(Ordering::Relaxed)
    }
}

/// Counts one caller waiting for a permit, until it has one or gives up
/// (its future dropped).
struct Waiting<'a>(&'a AtomicUsize);

impl<'a> Waiting<'a> {
    fn new(count: &'a AtomicUsize) -> Self {
        count.fetch_add(1, Ordering::Relaxed);
        Self(count)
    }
}

impl Drop for Waiting<'_> {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::Relaxed);
    }
}
