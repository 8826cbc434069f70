//! Large values (clip bytes, graph records, cost maps, up to hundreds of
//! MB) as rows of at most [`CHUNK_BYTES`], numbered from 0.
//!
//! A value's parent row holds its number of chunks and its size; a read
//! joins parent and chunks in one statement, so one snapshot, and any
//! gap, extra or short chunk is [`StoreError::Corrupt`]. Writes go in
//! the caller's transaction, with the parent row.

use std::pin::pin;

use deadpool_postgres::{GenericClient, Transaction};
use tokio_postgres::types::ToSql;
use tokio_stream::StreamExt;

use super::{Context, Params};
use crate::store::StoreError;

/// The largest chunk: well under PostgreSQL's 1 GB field limit, and small
/// enough that a reader holds only a few beyond the value it builds.
pub(super) const CHUNK_BYTES: usize = 8 << 20;

/// The number of chunks of `bytes` and their size, as the parent row
/// keeps them.
pub(super) fn shape(bytes: &[u8]) -> Result<(i32, i64), StoreError> {
    let too_big = || StoreError::Database(format!("a value of {} bytes is too large", bytes.len()));
    let count = i32::try_from(bytes.len().div_ceil(CHUNK_BYTES)).map_err(|_| too_big())?;
    let size = i64::try_from(bytes.len()).map_err(|_| too_big())?;
    Ok((count, size))
}

/// Inserts the chunks of `bytes` with `insert`, whose parameters are
/// `key…, n, bytes`.
pub(super) async fn write(
    txn: &Transaction<'_>,
    op: &str,
    insert: &str,
    key: Params<'_>,
    bytes: &[u8],
) -> Result<(), StoreError> {
    let statement = txn.prepare_cached(insert).await.ctx(op)?;
    for (n, chunk) in bytes.chunks(CHUNK_BYTES).enumerate() {
        let n = n as i32; // fits: `shape` checked the count
        let mut params: Vec<&(dyn ToSql + Sync)> = key.to_vec();
        params.push(&n);
        params.push(&chunk);
        txn.execute(&statement, &params).await.ctx(op)?;
    }
    Ok(())
}

/// Reads a value with `select`, which returns `(chunks, size, n, bytes)`
/// ordered by `n`: no row when the value is absent, one row with a null
/// `n` when it has no chunks. Chunks are appended as they arrive, so the
/// rows are never all held at once. `table` and `key` name the value
/// when it is corrupt.
pub(super) async fn read(
    client: &deadpool_postgres::Client,
    op: &str,
    select: &str,
    params: Params<'_>,
    table: &'static str,
    key: impl Fn() -> String,
) -> Result<Option<Vec<u8>>, StoreError> {
    let corrupt = |reason: String| StoreError::Corrupt { table, key: key(), reason };
    let statement = client.prepare_cached(select).await.ctx(op)?;
    let rows = client.query_raw(&statement, params.iter().copied()).await.ctx(op)?;
    let mut rows = pin!(rows);
    let mut value: Option<(Vec<u8>, i32, i64)> = None;
    let mut seen = 0;
    while let Some(row) = rows.next().await {
        let row = row.ctx(op)?;
        let (out, count, _) = match &mut value {
            Some(v) => v,
            None => {
                let (count, size): (i32, i64) = (row.try_get(0).ctx(op)?, row.try_get(1).ctx(op)?);
                // A row's recorded size is not trusted with an allocation
                // (a damaged one could claim exabytes): at most one chunk
                // up front, the rest as chunks arrive.
                let capacity = usize::try_from(size).unwrap_or(0).min(CHUNK_BYTES);
                value.insert((Vec::with_capacity(capacity), count, size))
            }
        };
        let Some(n) = row.try_get::<_, Option<i32>>(2).ctx(op)? else { continue };
        if n != seen {
            return Err(corrupt(format!("chunk {seen} of {count} missing")));
        }
        if n >= *count {
            return Err(corrupt(format!("chunk {n} beyond the {count} recorded")));
        }
        out.extend_from_slice(row.try_get::<_, &[u8]>(3).ctx(op)?);
        seen += 1;
    }
    let Some((out, count, size)) = value else { return Ok(None) };
    if seen != count {
        return Err(corrupt(format!("chunk {seen} of {count} missing")));
    }
    if i64::try_from(out.len()) != Ok(size) {
        return Err(corrupt(format!("{} bytes in chunks, {size} recorded", out.len())));
    }
    Ok(Some(out))
}
