//! Fresh PostgreSQL databases for tests and benches, on the server that
//! [`ENV`] names. Not part of the library: the store's unit tests compile
//! it, and `tests/it/support/postgres.rs` includes this very file, so both
//! share one implementation. It depends on nothing of the crate.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

use tokio_postgres::NoTls;

/// The environment variable with an admin URL of the test server, e.g.
/// `postgres://postgres@127.0.0.1:5432/postgres`.
pub const ENV: &str = "MOTIONCOST_TEST_POSTGRES";

/// The environment variable with the PEM file of the CA that signed the
/// test server's certificate, when the server speaks TLS (`.ci/postgres`).
pub const CA_ENV: &str = "MOTIONCOST_TEST_POSTGRES_CA";

/// Creates an empty database `mc_<pid>_<counter>_<nanos>` on the server
/// that [`ENV`] names and returns its URL.
///
/// Only tests that may run call this: a test that needs PostgreSQL is
/// marked ignored unless [`ENV`] (or `CI`) is set when it is built (see
/// `build.rs`), so the summary counts it as skipped rather than passed.
///
/// # Panics
///
/// When [`ENV`] is unset (`CI` is, or the test was run with
/// `--include-ignored`), or the server cannot be reached or refuses: a
/// test that was asked to use PostgreSQL must not pass without it.
pub fn fresh_database() -> String {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let admin = std::env::var(ENV).ok().filter(|url| !url.is_empty());
    let Some(admin) = admin else {
        panic!(
            "this test needs PostgreSQL: set {ENV} to the admin URL of a throwaway server \
             (`source .ci/postgres` starts one)"
        );
    };
    let nanos = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.subsec_nanos());
    let counter = COUNTER.fetch_add(1, Ordering::Relaxed);
    let name = format!("mc_{}_{counter}_{nanos}", std::process::id());
    // On a thread of its own: the caller may be on an async runtime,
    // where starting another would panic.
    let created = std::thread::scope(|s| s.spawn(|| create(&admin, &name)).join());
    if let Err(e) = created.expect("creating a test database") {
        panic!("creating database {name} on the server {ENV} names: {e}");
    }
    with_database(&admin, &name)
}

fn create(admin: &str, name: &str) -> Result<(), tokio_postgres::Error> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("a runtime for creating a test database");
    runtime.block_on(async {
        let (client, connection) = tokio_postgres::connect(admin, NoTls).await?;
        let connection = tokio::spawn(connection);
        client.batch_execute(&format!("CREATE DATABASE {name}")).await?;
        drop(client);
        let _ = connection.await;
        Ok(())
    })
}

/// `url` naming database `name` instead of its own.
pub fn with_database(url: &str, name: &str) -> String {
    let Some(scheme_end) = url.find("://") else {
        // Keyword form: a later keyword overrides an earlier one.
        return format!("{url} dbname={name}");
    };
    let (base, query) = url.split_at(url.find('?').unwrap_or(url.len()));
    let authority = scheme_end + 3;
    let host_end = base[authority..].find('/').map_or(base.len(), |i| authority + i);
    format!("{}/{name}{query}", &base[..host_end])
}

/// `url` with the connection parameter `key=value` added, in a URL's
/// query or as one more keyword.
pub fn with_param(url: &str, key: &str, value: &str) -> String {
    if !url.contains("://") {
        return format!("{url} {key}={value}");
    }
    let separator = match url.find('?') {
        None => '?',
        Some(i) if i + 1 == url.len() || url.ends_with('&') => {
            return format!("{url}{key}={value}");
        }
        Some(_) => '&',
    };
    format!("{url}{separator}{key}={value}")
}
