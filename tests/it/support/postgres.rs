//! Fresh PostgreSQL databases for tests, on the server that
//! `MOTIONCOST_TEST_POSTGRES` names (see `.ci/postgres`): the store's own
//! test helper, included as it is, so that the library's API carries no
//! test code and both test suites share one implementation.

#[path = "../../../src/store/postgres/testing.rs"]
mod testing;

pub use testing::{ENV, fresh_database};

/// Whether [`ENV`] names a server (benches measure PostgreSQL only then).
pub fn available() -> bool {
    std::env::var_os(ENV).is_some_and(|url| !url.is_empty())
}
