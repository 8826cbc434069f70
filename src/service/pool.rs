//! The bounded pool heavy work runs on: parsing, graph builds and cost
//! maps never run on the async runtime's threads, so queries stay fast
//! while they run. At most `threads` of them run at once and at most
//! `queue_depth` more wait their turn (without holding a thread); past
//! that, work is refused at once with RESOURCE_EXHAUSTED rather than
//! piling up behind a queue no deadline could clear.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

use tokio::sync::{OwnedSemaphorePermit, Semaphore};

use super::error::{ServiceError, ServiceResult};

#[derive(Clone)]
pub struct Pool {
    threads: usize,
    queue_depth: usize,
    /// One permit per thread: held while work runs.
    running: Arc<Semaphore>,
    /// One permit per thread or queue place: held from admission to the
    /// end of the work.
    admitted: Arc<Semaphore>,
    waiting: Arc<AtomicUsize>,
    rejected: Arc<AtomicU64>,
    started: Arc<AtomicU64>,
}

/// A place in the pool, taken before work is accepted and moved into the
/// worker, so that the work counts against the queue until it ends.
pub struct Admission {
    _place: OwnedSemaphorePermit,
}

impl Pool {
    pub fn new(threads: usize, queue_depth: usize) -> Self {
        let threads = threads.max(1);
        Self {
            threads,
            queue_depth,
            running: Arc::new(Semaphore::new(threads)),
            admitted: Arc::new(Semaphore::new(threads + queue_depth)),
            waiting: Arc::default(),
            rejected: Arc::default(),
            started: Arc::default(),
        }
    }

    /// A place for one piece of work, or RESOURCE_EXHAUSTED at once when
    /// every thread is busy and the queue is full.
    pub fn admit(&self) -> ServiceResult<Admission> {
        match Arc::clone(&self.admitted).try_acquire_owned() {
            Ok(place) => Ok(Admission { _place: place }),
            Err(_) => {
                self.rejected.fetch_add(1, Ordering::Relaxed);
                Err(ServiceError::Overloaded { threads: self.threads, queued: self.queue_depth })
            }
        }
    }

    /// Admits `work` and runs it on a blocking thread once one is free.
    pub async fn run<T: Send + 'static>(
        &self,
        work: impl FnOnce() -> ServiceResult<T> + Send + 'static,
    ) -> ServiceResult<T> {
        let admission = self.admit()?;
        self.run_admitted(admission, work).await
    }

    /// Runs admitted `work` on a blocking thread once one is free.
    pub async fn run_admitted<T: Send + 'static>(
        &self,
        admission: Admission,
        work: impl FnOnce() -> ServiceResult<T> + Send + 'static,
    ) -> ServiceResult<T> {
        self.waiting.fetch_add(1, Ordering::Relaxed);
        let permit = Arc::clone(&self.running).acquire_owned().await;
        self.waiting.fetch_sub(1, Ordering::Relaxed);
        let permit =
            permit.map_err(|_| ServiceError::Unavailable("the work pool is closed".into()))?;
        self.started.fetch_add(1, Ordering::Relaxed);
        tokio::task::spawn_blocking(move || {
            let _held = (permit, admission);
            work()
        })
        .await
        .map_err(joined)?
    }

    /// Pieces of work started so far.
    pub fn started(&self) -> u64 {
        self.started.load(Ordering::Relaxed)
    }

    /// Threads free now: `threads` when nothing runs.
    pub fn idle(&self) -> usize {
        self.running.available_permits()
    }

    /// Pieces of work running now.
    pub fn running(&self) -> usize {
        self.threads - self.idle()
    }

    /// Admitted work waiting for a thread.
    pub fn waiting(&self) -> usize {
        self.waiting.load(Ordering::Relaxed)
    }

    /// Work refused because the queue was full, since the server started.
    pub fn rejected(&self) -> u64 {
        self.rejected.load(Ordering::Relaxed)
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
    use std::sync::atomic::AtomicBool;
    use std::time::Duration;

    use super::*;

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn work_past_the_queue_is_refused_at_once_and_admitted_later() {
        let pool = Pool::new(1, 1);
        let release = Arc::new(AtomicBool::new(false));
        let hold = |release: &Arc<AtomicBool>| {
            let release = Arc::clone(release);
            move || {
                while !release.load(Ordering::SeqCst) {
                    std::thread::sleep(Duration::from_millis(1));
                }
                Ok(())
            }
        };
        let running = tokio::spawn({
            let (pool, work) = (pool.clone(), hold(&release));
            async move { pool.run(work).await }
        });
        let queued = tokio::spawn({
            let (pool, work) = (pool.clone(), hold(&release));
            async move { pool.run(work).await }
        });
        while pool.running() + pool.waiting() < 2 {
            tokio::task::yield_now().await;
        }
        let refused = pool.run(|| Ok(())).await;
        assert!(matches!(refused, Err(ServiceError::Overloaded { threads: 1, queued: 1 })));
        assert_eq!(pool.rejected(), 1);
        release.store(true, Ordering::SeqCst);
        running.await.unwrap().unwrap();
        queued.await.unwrap().unwrap();
        pool.run(|| Ok(())).await.expect("a place is free again");
        assert_eq!((pool.running(), pool.waiting()), (0, 0));
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn work_that_panics_is_internal_and_frees_its_place() {
        let pool = Pool::new(1, 0);
        let failed = pool.run(|| -> ServiceResult<()> { panic!("index 7 out of range") }).await;
        let Err(ServiceError::Internal(message)) = failed else { panic!("{failed:?}") };
        assert_eq!(message, "work panicked: index 7 out of range");
        let status = tonic::Status::from(ServiceError::Internal(message));
        assert_eq!(status.code(), tonic::Code::Internal);
        pool.run(|| Ok(())).await.expect("the place is free again");
    }
}
