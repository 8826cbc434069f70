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

use std::sync::Arc;
use std::time::Duration;

use super::error::{ServiceError, ServiceResult};
use crate::control::Control;
use crate::store::{Leases, Store};

/// The first and the longest pause between two looks at the store while
/// another replica holds the work.
const FIRST_POLL: Duration = Duration::from_millis(20);
const LONGEST_POLL: Duration = Duration::from_millis(500);

/// This replica's claims on work in a shared store.
#[derive(Clone)]
pub struct Claims {
    store: Arc<dyn Store>,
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
    pub fn new(store: Arc<dyn Store>, ttl: Duration) -> Self {
        Self { store, holder: holder_name().into(), ttl }
    }

    pub fn holder(&self) -> &str {
        &self.holder
    }

    /// Waits until `find` reads the work's result from the store, or the
    /// work is ours to do. Another replica's claim is waited out, polling
    /// with backoff; a claim that lapses (its holder died) is taken over.
    /// A store no one else shares has no claims: the work is ours at once.
    pub async fn find_or_claim<T: Send + 'static>(
        &self,
        key: String,
        control: &Control,
        find: impl Fn(&dyn Store) -> ServiceResult<Option<T>> + Clone + Send + 'static,
    ) -> ServiceResult<Turn<T>> {
        if self.store.leases().is_none() {
            return Ok(Turn::Mine(Claim { renewing: None }));
        }
        let mut pause = FIRST_POLL;
        loop {
            control.check().map_err(crate::Error::from)?;
            let claimed =
                self.call(&key, |leases, key, holder, ttl| leases.claim(key, holder, ttl));
            if claimed.await? {
                // Looked again, since the last holder may have stored the
                // result and let go between our look and our claim.
                if let Some(found) = self.read(find.clone()).await? {
                    self.release(key);
                    return Ok(Turn::Found(found));
                }
                return Ok(Turn::Mine(self.renew_while_held(key)));
            }
            tokio::time::sleep(pause).await;
            pause = (pause * 2).min(LONGEST_POLL);
            if let Some(found) = self.read(find.clone()).await? {
                return Ok(Turn::Found(found));
            }
        }
    }

    async fn read<T: Send + 'static>(
        &self,
        find: impl FnOnce(&dyn Store) -> ServiceResult<Option<T>> + Send + 'static,
    ) -> ServiceResult<Option<T>> {
        let store = Arc::clone(&self.store);
        super::engine::blocking(move || find(store.as_ref())).await
    }

    /// One call on the store's leases, off the runtime's threads.
    async fn call<T: Send + 'static>(
        &self,
        key: &str,
        f: impl FnOnce(&dyn Leases, &str, &str, Duration) -> Result<T, crate::store::StoreError>
        + Send
        + 'static,
    ) -> ServiceResult<T> {
        let (store, key, holder, ttl) =
            (Arc::clone(&self.store), key.to_string(), Arc::clone(&self.holder), self.ttl);
        super::engine::blocking(move || {
            let leases = store.leases().ok_or_else(|| {
                ServiceError::Unavailable("the store has no leases to claim".into())
            })?;
            Ok(f(leases, &key, &holder, ttl)?)
        })
        .await
    }

    /// Renews the claim every third of its life until the [`Claim`] is
    /// dropped, then lets it go.
    fn renew_while_held(&self, key: String) -> Claim {
        let claims = self.clone();
        let (stop, mut stopped) = tokio::sync::oneshot::channel::<()>();
        tokio::spawn(async move {
            let every = claims.ttl / 3;
            loop {
                tokio::select! {
                    _ = &mut stopped => break,
                    () = tokio::time::sleep(every) => {}
                }
                let renewed = claims.call(&key, |l, k, h, ttl| l.claim(k, h, ttl)).await;
                match renewed {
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
        let claims = self.clone();
        tokio::spawn(async move {
            let released = claims.call(&key, |l, k, h, _| l.release(k, h)).await;
            if let Err(e) = released {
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
