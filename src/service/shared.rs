//! Work shared by the replicas of one store. A graph build or a cost map
//! asked of several replicas at once is done by one: before computing, a
//! replica claims the work in the store ([`Leases`]); the others poll the
//! store with backoff until the result is there. The holder renews its
//! claim while it works, so a claim outlives a slow build but not a dead
//! replica: once it lapses, a waiter claims the work and does it.
//!
//! Within one replica, [`super::flight`] already joins identical work;
//! this is the same idea across processes, and does nothing for a store
//! that no other process shares.

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use super::error::ServiceResult;
use crate::control::Control;
use crate::store::{Leases, Store};

/// The first and the longest pause between two looks at the store while
/// another replica holds the work.
const FIRST_POLL: Duration = Duration::from_millis(20);
const LONGEST_POLL: Duration = Duration::from_millis(500);

/// This replica's claims on work in a shared store.
#[derive(Clone)]
pub struct Claims {
    /// `None` for a store no other process shares.
    leases: Option<Leases>,
    /// Names this replica in the claims it holds: host, process and a
    /// random part, so that a restarted process never renews the claim of
    /// the one it replaced.
    holder: Arc<str>,
    ttl: Duration,
}

/// The outcome of [`Claims::find_or_claim`].
pub enum Turn<T> {
    /// Someone's finished work, read from the store.
    Found(T),
    /// The work is ours to do; the claim is held until dropped.
    Mine(Claim),
}

impl Claims {
    pub fn new(store: &Store, ttl: Duration) -> Self {
        Self { leases: store.leases(), holder: holder_name().into(), ttl }
    }

    pub fn holder(&self) -> &str {
        &self.holder
    }

    /// Waits until `find` reads the work's result from the store, or the
    /// work is ours to do. Another replica's claim is waited out, polling
    /// with backoff; a claim that lapses (its holder died) is taken over.
    /// A store no one else shares has no claims: the work is ours at once.
    pub async fn find_or_claim<T, Found>(
        &self,
        key: String,
        control: &Control,
        find: impl Fn() -> Found,
    ) -> ServiceResult<Turn<T>>
    where
        Found: Future<Output = ServiceResult<Option<T>>>,
    {
        let Some(leases) = &self.leases else {
            return Ok(Turn::Mine(Claim { renewing: None }));
        };
        let mut pause = FIRST_POLL;
        loop {
            control.check().map_err(crate::Error::from)?;
            if leases.claim(&key, &self.holder, self.ttl).await? {
                // Looked again, since the last holder may have stored the
                // result and let go between our look and our claim.
                if let Some(found) = find().await? {
                    self.release(key);
                    return Ok(Turn::Found(found));
                }
                return Ok(Turn::Mine(self.renew_while_held(key)));
            }
            tokio::time::sleep(pause).await;
            pause = (pause * 2).min(LONGEST_POLL);
            if let Some(found) = find().await? {
                return Ok(Turn::Found(found));
            }
        }
    }

    /// Renews the claim every third of its life until the [`Claim`] is
    /// dropped, then lets it go.
    fn renew_while_held(&self, key: String) -> Claim {
        let claims = self.clone();
        let (stop, mut stopped) = tokio::sync::oneshot::channel::<()>();
        tokio::spawn(async move {
            let Some(leases) = &claims.leases else { return };
            let every = claims.ttl / 3;
            loop {
                tokio::select! {
                    _ = &mut stopped => break,
                    () = tokio::time::sleep(every) => {}
                }
                match leases.claim(&key, &claims.holder, claims.ttl).await {
                    Ok(true) => {}
                    // The work goes on: its result is the same whoever
                    // stores it, so a second computation is only waste.
                    Ok(false) => tracing::warn!(%key, "claim lapsed and was taken over"),
                    Err(e) => tracing::warn!(%key, error = %e, "claim not renewed"),
                }
            }
            claims.release(key);
        });
        Claim { renewing: Some(stop) }
    }

    /// Lets the claim go in the background: the result is stored already,
    /// and a claim not let go only lapses.
    fn release(&self, key: String) {
        let Some(leases) = self.leases.clone() else { return };
        let holder = Arc::clone(&self.holder);
        tokio::spawn(async move {
            if let Err(e) = leases.release(&key, &holder).await {
                tracing::warn!(%key, error = %e, "claim not released; it lapses");
            }
        });
    }
}

/// The right to do a piece of work, renewed until dropped; dropping it
/// lets the work go to whoever asks next.
pub struct Claim {
    renewing: Option<tokio::sync::oneshot::Sender<()>>,
}

impl Drop for Claim {
    fn drop(&mut self) {
        if let Some(stop) = self.renewing.take() {
            let _ = stop.send(());
        }
    }
}

/// `host/pid/random`: the host from `HOSTNAME` (a pod's name in
/// Kubernetes) or the kernel.
fn holder_name() -> String {
    let host = std::env::var("HOSTNAME")
        .ok()
        .or_else(|| std::fs::read_to_string("/proc/sys/kernel/hostname").ok())
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "host".into());
    let mut random = [0u8; 4];
    let nonce = getrandom::fill(&mut random).map_or(0, |()| u32::from_le_bytes(random));
    format!("{host}/{}/{nonce:08x}", std::process::id())
}
