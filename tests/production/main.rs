//! Issue 8's proofs for production, one test binary (one link): each area
//! in its own module.

#[path = "../support/mod.rs"]
mod support;

mod hostile;
mod soak;
