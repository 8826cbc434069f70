//! Streams both ways. Out: long work's progress events while it runs,
//! then the result. In: a client's messages read under the server's
//! idle and rate limits. Both end at the deadline a client set
//! (`grpc-timeout`), which tonic does not apply to a stream once its
//! first response has gone.

use std::future::Future;
use std::pin::Pin;
use std::time::{Duration, Instant};

use tokio::sync::mpsc;
use tokio_stream::Stream;
use tokio_stream::wrappers::ReceiverStream;
use tonic::metadata::MetadataMap;
use tonic::{Status, Streaming};

use super::error::{ServiceError, ServiceResult};
use super::flight::Ticket;
use super::pb;
use crate::control::{Interrupted, Progress};

pub type EventStream<T> = Pin<Box<dyn Stream<Item = Result<T, Status>> + Send>>;

/// A channel and the response stream it feeds.
pub fn channel<T: Send + 'static>() -> (mpsc::Sender<Result<T, Status>>, EventStream<T>) {
    let (tx, rx) = mpsc::channel(16);
    (tx, Box::pin(ReceiverStream::new(rx)))
}

/// When the call must end, from its `grpc-timeout` header.
pub fn deadline(metadata: &MetadataMap) -> Option<Instant> {
    let text = metadata.get("grpc-timeout")?.to_str().ok()?;
    let (digits, unit) = text.split_at(text.len().checked_sub(1)?);
    let n: u64 = digits.parse().ok()?;
    let timeout = match unit {
        "H" => Duration::from_secs(n.saturating_mul(3600)),
        "M" => Duration::from_secs(n.saturating_mul(60)),
        "S" => Duration::from_secs(n),
        "m" => Duration::from_millis(n),
        "u" => Duration::from_micros(n),
        "n" => Duration::from_nanos(n),
        _ => return None,
    };
    Instant::now().checked_add(timeout)
}

/// Sends `ticket`'s progress as events until its result is in, and
/// returns the result. Gives up (dropping the ticket, which cancels work
/// nobody else waits for) when the client goes away or `deadline` passes.
pub async fn follow<T: Clone, E>(
    ticket: Ticket<T>,
    tx: &mpsc::Sender<Result<E, Status>>,
    event: impl Fn(pb::Progress) -> E,
    deadline: Option<Instant>,
) -> ServiceResult<T> {
    let mut progress = ticket.progress();
    let until = async {
        match deadline {
            Some(d) => tokio::time::sleep_until(d.into()).await,
            None => std::future::pending().await,
        }
    };
    tokio::pin!(until);
    let result = ticket.result();
    tokio::pin!(result);
    let mut last: Option<Progress> = None;
    let mut progress_open = true;
    loop {
        tokio::select! {
            outcome = &mut result => return outcome,
            changed = progress.changed(), if progress_open => {
                progress_open = changed.is_ok();
                let current = *progress.borrow_and_update();
                if progress_open && current != last {
                    last = current;
                    if let Some(p) = current {
                        let message = pb::Progress { phase: p.phase.name().to_string(), fraction: p.fraction };
                        if tx.send(Ok(event(message))).await.is_err() {
                            return Err(interrupted(Interrupted::Cancelled));
                        }
                    }
                }
            }
            () = tx.closed() => return Err(interrupted(Interrupted::Cancelled)),
            () = &mut until => return Err(past_deadline()),
        }
    }
}

fn interrupted(i: Interrupted) -> ServiceError {
    ServiceError::Core(i.into())
}

/// How the server reads a client's stream: the longest silence between
/// messages, and the most messages a second (a burst of one second's worth
/// is allowed).
#[derive(Debug, Clone, Copy)]
pub struct StreamLimits {
    pub idle: Duration,
    pub messages_per_s: f64,
}

/// A client's stream read under [`StreamLimits`] and the call's deadline.
pub struct Inbound<T> {
    stream: Streaming<T>,
    limits: StreamLimits,
    deadline: Option<Instant>,
    /// Messages that may arrive now without breaking the rate (a token
    /// bucket of one second's worth).
    allowance: f64,
    refilled: Instant,
}

impl<T> Inbound<T> {
    pub fn new(stream: Streaming<T>, limits: StreamLimits, deadline: Option<Instant>) -> Self {
        let allowance = limits.messages_per_s.max(1.0);
        Self { stream, limits, deadline, allowance, refilled: Instant::now() }
    }

    /// The next message, `None` when the client has finished; an error when
    /// the deadline passes, the client goes quiet for longer than the idle
    /// limit, or sends faster than the rate allows.
    pub async fn next(&mut self) -> Result<Option<T>, Status> {
        let quiet_until = Instant::now() + self.limits.idle;
        let wait_until = self.deadline.map_or(quiet_until, |d| d.min(quiet_until));
        let message = tokio::time::timeout_at(wait_until.into(), self.stream.message()).await;
        let Ok(message) = message else {
            return Err(if self.deadline.is_some_and(|d| d <= quiet_until) {
                past_deadline().into()
            } else {
                ServiceError::TimedOut(format!(
                    "no message for {} s (the server's idle timeout)",
                    self.limits.idle.as_secs_f64()
                ))
                .into()
            });
        };
        let Some(message) = message? else { return Ok(None) };
        self.take_allowance()?;
        Ok(Some(message))
    }

    fn take_allowance(&mut self) -> Result<(), Status> {
        let rate = self.limits.messages_per_s.max(1.0);
        let now = Instant::now();
        let earned = now.duration_since(self.refilled).as_secs_f64() * rate;
        self.allowance = (self.allowance + earned).min(rate);
        self.refilled = now;
        if self.allowance < 1.0 {
            let limit = crate::LimitExceeded::new(
                "stream_batches_per_s",
                "messages a second on this stream",
                rate + 1.0,
                rate,
            );
            return Err(ServiceError::from(limit).into());
        }
        self.allowance -= 1.0;
        Ok(())
    }

    /// Runs `work` for one message, cut short (and dropped, which cancels
    /// work nobody else waits for) when the call's deadline passes.
    pub async fn within_deadline<R>(
        &self,
        work: impl Future<Output = ServiceResult<R>>,
    ) -> ServiceResult<R> {
        match self.deadline {
            Some(d) => tokio::time::timeout_at(d.into(), work)
                .await
                .unwrap_or_else(|_| Err(past_deadline())),
            None => work.await,
        }
    }
}

fn past_deadline() -> ServiceError {
    ServiceError::TimedOut("the call's deadline (grpc-timeout) passed".into())
}
