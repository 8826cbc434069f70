//! The bounded pool heavy work runs on: graph builds and cost maps never
//! run on the async runtime's threads, so queries stay fast while they
//! run, and at most `threads` of them run at once (the rest wait their
//! turn without holding a thread).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use tokio::sync::Semaphore;

use super::error::{ServiceError, ServiceResult};

#[derive(Clone)]
pub struct Pool {
    permits: Arc<Semaphore>,
    started: Arc<AtomicU64>,
}

impl Pool {
    pub fn new(threads: usize) -> Self {
        Self { permits: Arc::new(Semaphore::new(threads.max(1))), started: Arc::default() }
    }

    /// Runs `work` on a blocking thread once a permit is free.
    pub async fn run<T: Send + 'static>(
        &self,
        work: impl FnOnce() -> ServiceResult<T> + Send + 'static,
    ) -> ServiceResult<T> {
        let permit = Arc::clone(&self.permits)
            .acquire_owned()
            .await
            .map_err(|_| ServiceError::Unavailable("the work pool is closed".into()))?;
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
}
