//! Issue 8's guarantees, proven on real servers on loopback ports: auth,
//! limits and load shedding, TLS, graceful shutdown, metrics and logs,
//! hostile input, a short soak. One test binary, so CI links it once.

mod auth;
mod hostile;
mod limits;
mod metrics;
mod shutdown;
mod soak;
pub mod tls;
