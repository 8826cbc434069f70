//! The schema, versioned: `migrations/postgres/NNNN_name.sql`, applied in
//! order at [`PgStore::connect`](super::PgStore::connect).
//!
//! Each migration runs in its own transaction together with its row in
//! `schema_migrations(version, name, applied_at)`, so it is applied whole
//! or not at all. All of it happens under a session advisory lock,
//! [`MIGRATION_LOCK`], so that replicas starting together migrate once:
//! the others wait, then find nothing left to do. A database whose schema
//! is newer than this binary knows is refused, since this binary would
//! misread it.

use deadpool_postgres::{Client, GenericClient};

use super::Context;
use crate::store::StoreError;

pub(super) struct Migration {
    pub version: i32,
    pub name: &'static str,
    pub sql: &'static str,
}

/// Every migration, in version order.
pub(super) const MIGRATIONS: &[Migration] = &[
    Migration {
        version: 1,
        name: "initial",
        sql: include_str!("../../../migrations/postgres/0001_initial.sql"),
    },
    Migration {
        version: 2,
        name: "worlds",
        sql: include_str!("../../../migrations/postgres/0002_worlds.sql"),
    },
    Migration {
        version: 3,
        name: "graph_caches",
        sql: include_str!("../../../migrations/postgres/0003_graph_caches.sql"),
    },
];

/// The `pg_advisory_lock` key held while migrating: "moti" "on" in ASCII,
/// then 1, unlikely to be any other application's.
pub(super) const MIGRATION_LOCK: i64 = 0x6d6f_7469_6f6e_0001;

const OP: &str = "migrate";

/// Brings the schema of the database at `url` (redacted, for messages)
/// up to date.
pub(super) async fn run(client: &mut Client, url: &str) -> Result<(), StoreError> {
    client.execute("SELECT pg_advisory_lock($1)", &[&MIGRATION_LOCK]).await.ctx(OP)?;
    let result = apply(client, url).await;
    // Always unlock, even after a failure: the connection goes back to
    // the pool. Should this fail, the failure is reported and the pool
    // is dropped with the store, which ends the session and its lock.
    let unlocked = client.execute("SELECT pg_advisory_unlock($1)", &[&MIGRATION_LOCK]).await;
    result?;
    unlocked.ctx(OP).map(drop)
}

async fn apply(client: &mut Client, url: &str) -> Result<(), StoreError> {
    client
        .batch_execute(
            "CREATE TABLE IF NOT EXISTS schema_migrations (
                 version integer PRIMARY KEY,
                 name text NOT NULL,
                 applied_at timestamptz NOT NULL DEFAULT now()
             )",
        )
        .await
        .ctx(OP)?;
    let row = client
        .query_one("SELECT coalesce(max(version), 0) FROM schema_migrations", &[])
        .await
        .ctx(OP)?;
    let current: i32 = row.get(0);
    let latest = MIGRATIONS.last().map_or(0, |m| m.version);
    if current > latest {
        return Err(StoreError::Database(format!(
            "the schema of {url} is version {current}, newer than this motioncost knows \
             ({latest}): run a newer motioncost against it"
        )));
    }
    for migration in MIGRATIONS.iter().filter(|m| m.version > current) {
        let Migration { version, name, sql } = migration;
        let failed = |e: tokio_postgres::Error| {
            StoreError::Database(format!("{OP} {url} to {version:04}_{name}: {e}"))
        };
        let txn = client.transaction().await.map_err(failed)?;
        txn.batch_execute(sql).await.map_err(failed)?;
        let record = "INSERT INTO schema_migrations (version, name) VALUES ($1, $2)";
        txn.execute(record, &[version, name]).await.map_err(failed)?;
        txn.commit().await.map_err(failed)?;
        tracing::info!(version, name, "applied a schema migration");
    }
    Ok(())
}
