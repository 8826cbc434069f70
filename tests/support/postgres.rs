//! Fresh PostgreSQL databases for tests, on the server that
//! `MOTIONCOST_TEST_POSTGRES` names (see `.ci/postgres`).

/// The URL of a new, empty database; `None` (after printing `skipped: set
/// MOTIONCOST_TEST_POSTGRES`) when the variable is unset.
pub fn fresh_database() -> Option<String> {
    motioncost::store::testing::fresh_database()
}
