//! Issue 8's guarantees, proven on a real server: limits and load
//! shedding, TLS, graceful shutdown. One test binary, so CI links it once.

#[path = "../support/mod.rs"]
mod support;

mod limits;
mod shutdown;
mod tls;
