//! Streaming long work to a client: progress events while it runs, then
//! the result; and the deadline a client set (`grpc-timeout`), which
//! tonic does not apply to a stream once it has started.

use std::pin::Pin;
use std::time::{Duration, Instant};

use tokio::sync::mpsc;
use tokio_stream::Stream;
use tokio_stream::wrappers::ReceiverStream;
use tonic::Status;
use tonic::metadata::MetadataMap;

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
            () = &mut until => return Err(interrupted(Interrupted::DeadlineExceeded)),
        }
    }
}

fn interrupted(i: Interrupted) -> ServiceError {
    ServiceError::Core(i.into())
}
