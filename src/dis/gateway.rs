//! The gateway's socket: one tokio task receives datagrams into one
//! fixed buffer and applies each PDU to the [`Entities`] table, and
//! another sweeps out the silent entities once a second.
//!
//! Receiving never blocks the runtime: the socket is tokio's, and the
//! work per datagram is a parse and a table insert (microseconds), so it
//! runs on the task itself; tokio's cooperative budget makes a flood
//! yield to other tasks. A flood larger than one core can take is dropped
//! by the kernel's socket buffer, and the memory held is the table's
//! bounded size plus one 64 KiB buffer.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use tokio::net::UdpSocket;
use tokio::task::JoinHandle;

use super::pdu::{PduResult, decode};
use super::table::{Entities, TableConfig};

/// Per-PDU counter: `motioncost_dis_pdus_total{result}`.
pub const PDUS_TOTAL: &str = "motioncost_dis_pdus_total";
/// Entities held: `motioncost_dis_entities`.
pub const ENTITIES: &str = "motioncost_dis_entities";

/// Where and what the gateway listens for.
#[derive(Debug, Clone)]
pub struct GatewayConfig {
    pub listen: SocketAddr,
    /// Only this exercise's PDUs; `None` takes every exercise.
    pub exercise: Option<u8>,
    pub table: TableConfig,
}

/// A running gateway: its table, its address; dropping it stops it.
pub struct Gateway {
    entities: Entities,
    local_addr: SocketAddr,
    tasks: [JoinHandle<()>; 2],
}

impl Gateway {
    /// Binds the socket and starts receiving. The metrics counters are
    /// registered now, so install the recorder first.
    ///
    /// # Errors
    /// The address cannot be bound.
    pub async fn bind(config: GatewayConfig) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(config.listen).await?;
        let local_addr = socket.local_addr()?;
        let entities = Entities::new(config.table);
        metrics::describe_counter!(PDUS_TOTAL, "DIS PDUs received, by what became of them");
        metrics::describe_gauge!(ENTITIES, "DIS entities the gateway holds");
        let counters: Vec<metrics::Counter> = PduResult::ALL
            .iter()
            .map(|r| metrics::counter!(PDUS_TOTAL, "result" => r.label()))
            .collect();
        let receiver = tokio::spawn(receive(socket, entities.clone(), config.exercise, counters));
        let sweeper = tokio::spawn(sweep(entities.clone()));
        tracing::info!(%local_addr, exercise = ?config.exercise, "DIS gateway listening");
        Ok(Self { entities, local_addr, tasks: [receiver, sweeper] })
    }

    /// The table, for the service.
    #[must_use]
    pub fn entities(&self) -> &Entities {
        &self.entities
    }

    /// The address bound (the port `:0` picked).
    #[must_use]
    pub fn local_addr(&self) -> SocketAddr {
        self.local_addr
    }
}

impl Drop for Gateway {
    fn drop(&mut self) {
        for task in &self.tasks {
            task.abort();
        }
    }
}

async fn receive(
    socket: UdpSocket,
    entities: Entities,
    exercise: Option<u8>,
    counters: Vec<metrics::Counter>,
) {
    // The largest UDP payload: a datagram never needs more, and nothing
    // is allocated from what a packet says.
    let mut buffer = vec![0u8; 65_536];
    loop {
        let received = match socket.recv_from(&mut buffer).await {
            Ok((n, _)) => n,
            Err(e) => {
                // ICMP errors of earlier sends, a closed socket: go on.
                tracing::debug!(error = %e, "DIS receive");
                tokio::task::yield_now().await;
                continue;
            }
        };
        let now = Instant::now();
        decode(&buffer[..received], exercise, |decoded| {
            let result = match decoded {
                Ok(update) => entities.apply(update, now),
                Err(dropped) => {
                    entities.count(dropped);
                    dropped
                }
            };
            counters[result.index()].increment(1);
        });
    }
}

async fn sweep(entities: Entities) {
    let mut ticks = tokio::time::interval(Duration::from_secs(1));
    ticks.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        ticks.tick().await;
        let expired = entities.sweep(Instant::now());
        if expired > 0 {
            tracing::debug!(expired, "DIS entities expired");
        }
        metrics::gauge!(ENTITIES).set(entities.len() as f64);
    }
}
