//! Issue 8's guarantees, proven on real servers on loopback ports: auth,
//! limits and load shedding, TLS, graceful shutdown. One test binary, so
//! CI links it once.

#[path = "../support/mod.rs"]
mod support;

mod auth;
mod limits;
mod shutdown;
mod tls;
