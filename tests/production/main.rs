//! Production readiness (issue 8), one test binary for every area so CI
//! links once: each module starts real servers on loopback ports.

#[path = "../support/mod.rs"]
mod support;

mod auth;
