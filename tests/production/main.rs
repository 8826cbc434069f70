//! Issue 8's guarantees, proven on a real server: limits and load
//! shedding, TLS, graceful shutdown, metrics and logs. One test binary, so
//! CI links it once.

#[path = "../support/mod.rs"]
mod support;

mod limits;
mod metrics;
mod shutdown;
mod tls;
