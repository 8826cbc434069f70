//! A [`Store`](crate::store::Store) in a PostgreSQL database, shared by every replica.
//!
//! The driver is `tokio-postgres` behind a `deadpool-postgres` pool, on
//! the caller's runtime: a call is a future like any other, parked only on
//! its round trips, and dropping it drops its wait. Every wait for a
//! connection is bounded, so an unreachable server is UNAVAILABLE within
//! the timeout rather than a hang.
//!
//! The schema is versioned ([`migrate`]); large values are split into
//! chunks ([`chunks`]). Catalog writes (clips and classes) are serialized
//! across every replica by an advisory lock, see [`CATALOG_LOCK`].

mod chunks;
mod migrate;
mod operations;
#[cfg(test)]
pub(crate) mod testing;
#[cfg(test)]
mod tests;
mod tls;

use std::error::Error as _;
use std::path::Path;
use std::time::Duration;

use deadpool_postgres::{
    GenericClient, Manager, ManagerConfig, Pool, PoolError, RecyclingMethod, TimeoutType,
    Transaction,
};
use tokio_postgres::Row;
use tokio_postgres::types::ToSql;

use super::StoreError;

/// How long connecting, or waiting for a pooled connection, may take
/// before the operation fails instead of hanging.
const TIMEOUT: Duration = Duration::from_secs(10);

/// The `pg_advisory_xact_lock` key that every catalog write (`put_clip`,
/// `delete_clip`, `put_class`, `put_world`, `delete_world`) takes first:
/// "moti" "on" in ASCII, then 2 (1 is the migrations' key), unlikely to be
/// any other application's.
///
/// Those writes check other rows than the ones they change (a class's
/// clips exist, a clip is not listed by any class), which row locks alone
/// do not protect: a `put_class` and a `delete_clip` on two replicas could
/// each pass its check before the other commits, leaving a class naming a
/// deleted clip, and two `put_class` of one new name could both choose
/// version 1. Serializing catalog writes is the simplest correct answer,
/// and cheap because they are rare (redb serializes every write anyway).
/// The transaction stays READ COMMITTED on purpose: each statement after
/// the lock sees everything the previous holder committed.
const CATALOG_LOCK: i64 = 0x6d6f_7469_6f6e_0002;

/// Every table of ours, for [`Store::size_bytes`](crate::store::Store::size_bytes).
const TABLES: [&str; 12] = [
    "schema_migrations",
    "clips",
    "clip_chunks",
    "classes",
    "graphs",
    "graph_chunks",
    "graph_caches",
    "graph_cache_chunks",
    "maps",
    "map_chunks",
    "leases",
    "worlds",
];

/// A [`Store`](crate::store::Store) in a PostgreSQL database, shared by every replica.
pub struct PgStore {
    pool: Pool,
    /// The URL without its password, for messages.
    url: String,
    timeout: Duration,
}

/// Turns a driver error into a [`StoreError`] naming the store operation:
/// [`StoreError::Unavailable`] when the server could not be reached or
/// went away, so that callers may retry, else [`StoreError::Database`].
trait Context<T> {
    fn ctx(self, op: &str) -> Result<T, StoreError>;
}

impl<T> Context<T> for Result<T, tokio_postgres::Error> {
    fn ctx(self, op: &str) -> Result<T, StoreError> {
        self.map_err(|e| {
            let message = format!("{op}: {e}");
            if unreachable(&e) {
                StoreError::Unavailable(message)
            } else {
                StoreError::Database(message)
            }
        })
    }
}

/// Whether `e` says the server is out of reach rather than the request
/// or the setup wrong: a closed connection, a connection refused, reset
/// or timed out, or SQLSTATE class 08 (connection exception), 53300 (too
/// many connections), 57P01-57P03 (shutting down, starting up). A TLS
/// handshake that fails (an untrusted certificate) is not: retrying will
/// not fix it.
fn unreachable(e: &tokio_postgres::Error) -> bool {
    use std::io::ErrorKind as Io;
    if let Some(db) = e.as_db_error() {
        let code = db.code().code();
        return code.starts_with("08") || code == "53300" || code.starts_with("57P0");
    }
    let io = std::error::Error::source(e).and_then(|s| s.downcast_ref::<std::io::Error>());
    e.is_closed()
        || io.is_some_and(|io| {
            matches!(
                io.kind(),
                Io::ConnectionRefused
                    | Io::ConnectionReset
                    | Io::ConnectionAborted
                    | Io::NotConnected
                    | Io::BrokenPipe
                    | Io::TimedOut
                    | Io::UnexpectedEof
                    | Io::HostUnreachable
                    | Io::NetworkUnreachable
                    | Io::AddrNotAvailable
            )
        })
}

type Params<'a> = &'a [&'a (dyn ToSql + Sync)];

/// A statement's rows; statements are prepared once per connection.
async fn query(
    c: &impl GenericClient,
    op: &str,
    sql: &str,
    params: Params<'_>,
) -> Result<Vec<Row>, StoreError> {
    let statement = c.prepare_cached(sql).await.ctx(op)?;
    c.query(&statement, params).await.ctx(op)
}

async fn query_opt(
    c: &impl GenericClient,
    op: &str,
    sql: &str,
    params: Params<'_>,
) -> Result<Option<Row>, StoreError> {
    let statement = c.prepare_cached(sql).await.ctx(op)?;
    c.query_opt(&statement, params).await.ctx(op)
}

/// Runs a statement; the number of rows it changed.
async fn execute(
    c: &impl GenericClient,
    op: &str,
    sql: &str,
    params: Params<'_>,
) -> Result<u64, StoreError> {
    let statement = c.prepare_cached(sql).await.ctx(op)?;
    c.execute(&statement, params).await.ctx(op)
}

/// A transaction holding [`CATALOG_LOCK`] until it ends.
async fn catalog_transaction<'c>(
    client: &'c mut deadpool_postgres::Client,
    op: &str,
) -> Result<Transaction<'c>, StoreError> {
    let txn = client.transaction().await.ctx(op)?;
    execute(&txn, op, "SELECT pg_advisory_xact_lock($1)", &[&CATALOG_LOCK]).await?;
    Ok(txn)
}

/// A version as the database keeps it (`bigint`).
fn sql_version(version: u64) -> Result<i64, StoreError> {
    i64::try_from(version)
        .map_err(|_| StoreError::Database(format!("version {version} exceeds PostgreSQL's bigint")))
}

impl PgStore {
    /// Connects with a pool of up to `pool_size` connections and brings
    /// the schema up to date ([`migrate`]). Connecting, and every wait for
    /// a pooled connection later, fails after 10 s rather than hang.
    ///
    /// The URL's `sslmode` decides TLS: `disable`, `prefer` (the default:
    /// TLS when the server offers it, its certificate unchecked, as in
    /// libpq) or `require` (TLS, with a certificate that chains to the
    /// system's roots and names the host).
    pub async fn connect(url: &str, pool_size: usize) -> Result<Self, StoreError> {
        Self::connect_with_ca(url, pool_size, None).await
    }

    /// [`PgStore::connect`], trusting also the CA certificates in the PEM
    /// file `ca` for the server's certificate; only with `sslmode=require`,
    /// the one mode that checks it.
    pub async fn connect_with_ca(
        url: &str,
        pool_size: usize,
        ca: Option<&Path>,
    ) -> Result<Self, StoreError> {
        Self::connect_with(url, pool_size, ca, TIMEOUT).await
    }

    async fn connect_with(
        url: &str,
        pool_size: usize,
        ca: Option<&Path>,
        timeout: Duration,
    ) -> Result<Self, StoreError> {
        let redacted = Self::redact(url);
        let mut config: tokio_postgres::Config = url
            .parse()
            .map_err(|e| StoreError::Database(format!("invalid PostgreSQL URL {redacted}: {e}")))?;
        let tls = tls::connector(config.get_ssl_mode(), ca, &redacted)?;
        config.connect_timeout(timeout);
        if config.get_application_name().is_none() {
            config.application_name("motioncost");
        }
        let manager = Manager::from_config(
            config,
            tls,
            ManagerConfig { recycling_method: RecyclingMethod::Fast },
        );
        let pool = Pool::builder(manager)
            .max_size(pool_size.max(1))
            .runtime(deadpool_postgres::Runtime::Tokio1)
            .wait_timeout(Some(timeout))
            .create_timeout(Some(timeout))
            .recycle_timeout(Some(timeout))
            .build()
            .map_err(|e| StoreError::Database(format!("pool for {redacted}: {e}")))?;
        let store = Self { pool, url: redacted, timeout };
        let mut client = store.client("connect").await?;
        migrate::run(&mut client, &store.url).await?;
        drop(client);
        Ok(store)
    }

    /// `url` with any password replaced by `***`, for logs: the one in a
    /// URL's user info, and any `password=` parameter or keyword.
    pub fn redact(url: &str) -> String {
        let mut out = url.to_owned();
        if let Some(scheme_end) = out.find("://") {
            let rest = scheme_end + 3;
            let authority_end = out[rest..].find(['/', '?']).map_or(out.len(), |i| rest + i);
            if let Some(at) = out[rest..authority_end].rfind('@')
                && let Some(colon) = out[rest..rest + at].find(':')
            {
                out.replace_range(rest + colon + 1..rest + at, "***");
            }
        }
        let mut from = 0;
        while let Some(i) = out[from..].find("password=") {
            let start = from + i + "password=".len();
            let end = out[start..].find(['&', ' ']).map_or(out.len(), |j| start + j);
            out.replace_range(start..end, "***");
            from = start + 3;
        }
        out
    }

    /// A pooled connection, or an error naming the server, within the
    /// timeout.
    async fn client(&self, op: &str) -> Result<deadpool_postgres::Client, StoreError> {
        self.pool.get().await.map_err(|e| {
            let (url, secs) = (&self.url, self.timeout.as_secs_f64());
            match e {
                PoolError::Timeout(TimeoutType::Wait) => StoreError::Unavailable(format!(
                    "{op}: no connection to {url} free within {secs} s"
                )),
                PoolError::Timeout(_) => StoreError::Unavailable(format!(
                    "{op}: connecting to {url} timed out after {secs} s"
                )),
                // The driver's own message leaves out the cause (refused,
                // certificate not trusted, ...): its sources say it.
                PoolError::Backend(e) => {
                    let mut message = format!("{op}: connecting to {url}: {e}");
                    let mut source = e.source();
                    while let Some(cause) = source {
                        message = format!("{message}: {cause}");
                        source = cause.source();
                    }
                    if unreachable(&e) {
                        StoreError::Unavailable(message)
                    } else {
                        StoreError::Database(message)
                    }
                }
                e => StoreError::Database(format!("{op}: connection pool of {url}: {e}")),
            }
        })
    }

    /// Runs `sql` on a pooled connection, for tests that need to reach
    /// behind the store.
    #[cfg(test)]
    async fn sql(&self, sql: &str, params: Params<'_>) -> Vec<Row> {
        async {
            let client = self.client("test").await?;
            client.query(sql, params).await.ctx("test")
        }
        .await
        .unwrap_or_else(|e| panic!("{sql}: {e}"))
    }

    /// Writes raw `bytes` as the record of `key` in `table` (`clips` or
    /// `classes`), for tests of unreadable records.
    #[cfg(test)]
    pub(in crate::store) async fn put_raw(&self, table: &str, key: &str, bytes: &[u8]) {
        let sql = match table {
            "clips" => {
                "INSERT INTO clips (id, record, bytes_chunks, bytes_size) VALUES ($1, $2, 0, 0)"
            }
            "classes" => "INSERT INTO classes (name, version, record) VALUES ($1, 0, $2)",
            _ => panic!("no raw writes to {table}"),
        };
        self.sql(sql, &[&key, &bytes]).await;
    }

    /// Replaces a value kept in chunks: its parent row with `upsert`
    /// (`key…, chunks, size`), its old chunks with `clear` (`key…`), the
    /// new ones with `insert` (`key…, n, bytes`), in one transaction.
    async fn put_chunked(
        &self,
        op: &str,
        [upsert, clear, insert]: [&str; 3],
        key: Params<'_>,
        bytes: &[u8],
    ) -> Result<(), StoreError> {
        let (count, size) = chunks::shape(bytes)?;
        let mut client = self.client(op).await?;
        let txn = client.transaction().await.ctx(op)?;
        let parent: Vec<&(dyn ToSql + Sync)> =
            key.iter().copied().chain([&count as _, &size as _]).collect();
        // The upsert locks the parent row, so that two writers of one key
        // replace its chunks one after the other.
        execute(&txn, op, upsert, &parent).await?;
        execute(&txn, op, clear, key).await?;
        chunks::write(&txn, op, insert, key, bytes).await?;
        txn.commit().await.ctx(op)
    }
}
