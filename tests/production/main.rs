//! Issue 8 (production) end to end, in one test binary to save link time:
//! one module per area.

#[path = "../support/mod.rs"]
mod support;

mod metrics;
