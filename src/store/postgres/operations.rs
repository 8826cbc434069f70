//! The store's operations on PostgreSQL, one transaction each: what
//! [`Store`](super::super::Store) asks of this backend, and the leases
//! replicas share work by.

use std::time::Duration;

use super::{
    Context, Params, PgStore, TABLES, catalog_transaction, chunks, execute, query, query_opt,
    sql_version,
};
use crate::digest::Digest;
use crate::store::records::{decode, encode};
use crate::store::{
    ClassDefinition, ClassRecord, ClipRecord, GraphCacheRecord, GraphRecord, StoreError,
    WorldRecord,
};
use crate::world::World;

/// The operations of [`Store`](crate::store::Store).
impl PgStore {
    pub async fn put_clip(&self, clip: &ClipRecord, bytes: &[u8]) -> Result<bool, StoreError> {
        const OP: &str = "put_clip";
        let record = encode(clip)?;
        let (count, size) = chunks::shape(bytes)?;
        async {
            let mut client = self.client(OP).await?;
            let txn = catalog_transaction(&mut client, OP).await?;
            // Under the lock a conflict cannot happen between check and
            // insert, but DO NOTHING says what is meant: a stored id wins.
            let inserted = execute(
                &txn,
                OP,
                "INSERT INTO clips (id, record, bytes_chunks, bytes_size) VALUES ($1, $2, $3, $4) \
                 ON CONFLICT (id) DO NOTHING",
                &[&clip.id, &record, &count, &size],
            )
            .await?;
            if inserted == 0 {
                return Ok(false); // dropping the transaction rolls it back
            }
            if let Some(skeleton) = &clip.skeleton {
                let sql = "SELECT 1 FROM clips WHERE id = $1 AND id <> $2";
                if query_opt(&txn, OP, sql, &[skeleton, &clip.id]).await?.is_none() {
                    return Err(StoreError::UnknownClip { id: skeleton.clone() });
                }
            }
            let insert = "INSERT INTO clip_chunks (id, n, bytes) VALUES ($1, $2, $3)";
            chunks::write(&txn, OP, insert, &[&clip.id], bytes).await?;
            txn.commit().await.ctx(OP)?;
            Ok(true)
        }
        .await
    }

    pub async fn clip(&self, id: &str) -> Result<Option<ClipRecord>, StoreError> {
        const OP: &str = "clip";
        let row = async {
            let client = self.client(OP).await?;
            query_opt(&client, OP, "SELECT record FROM clips WHERE id = $1", &[&id]).await
        }
        .await?;
        row.map(|r| decode("clips", id, r.get(0))).transpose()
    }

    pub async fn clip_bytes(&self, id: &str) -> Result<Option<Vec<u8>>, StoreError> {
        const OP: &str = "clip_bytes";
        async {
            let client = self.client(OP).await?;
            let sql = "SELECT p.bytes_chunks, p.bytes_size, c.n, c.bytes \
                       FROM clips p LEFT JOIN clip_chunks c ON c.id = p.id \
                       WHERE p.id = $1 ORDER BY c.n";
            chunks::read(&client, OP, sql, &[&id], "clip_chunks", || id.to_owned()).await
        }
        .await
    }

    pub async fn clips(
        &self,
        after: Option<&str>,
        limit: usize,
    ) -> Result<Vec<ClipRecord>, StoreError> {
        const OP: &str = "clips";
        let limit = i64::try_from(limit).unwrap_or(i64::MAX);
        let rows = async {
            let client = self.client(OP).await?;
            let sql = "SELECT id, record FROM clips WHERE $1::text IS NULL OR id > $1 \
                       ORDER BY id LIMIT $2";
            query(&client, OP, sql, &[&after, &limit]).await
        }
        .await?;
        rows.iter().map(|r| decode("clips", r.get(0), r.get(1))).collect()
    }

    pub async fn delete_clip(&self, id: &str) -> Result<(), StoreError> {
        const OP: &str = "delete_clip";
        async {
            let mut client = self.client(OP).await?;
            let txn = catalog_transaction(&mut client, OP).await?;
            if query_opt(&txn, OP, "SELECT 1 FROM clips WHERE id = $1", &[&id]).await?.is_none() {
                return Err(StoreError::NotFound { what: "clip", id: id.to_owned() });
            }
            // Full scans, as in redb: deletes are rare and tables hold
            // hundreds of rows.
            let sql = "SELECT name, record FROM classes ORDER BY name";
            for row in query(&txn, OP, sql, &[]).await? {
                let name: &str = row.get(0);
                let class: ClassRecord = decode("classes", name, row.get(1))?;
                if class.definition.clips.iter().any(|c| c.clip_id == id) {
                    let by = format!("class {name}");
                    return Err(StoreError::InUse { id: id.to_owned(), by });
                }
            }
            for row in query(&txn, OP, "SELECT id, record FROM clips ORDER BY id", &[]).await? {
                let other: &str = row.get(0);
                let clip: ClipRecord = decode("clips", other, row.get(1))?;
                if clip.skeleton.as_deref() == Some(id) {
                    let by = format!("clip {other}");
                    return Err(StoreError::InUse { id: id.to_owned(), by });
                }
            }
            // Its chunks go with it (ON DELETE CASCADE).
            execute(&txn, OP, "DELETE FROM clips WHERE id = $1", &[&id]).await?;
            txn.commit().await.ctx(OP)
        }
        .await
    }

    pub async fn put_class(&self, definition: &ClassDefinition) -> Result<ClassRecord, StoreError> {
        const OP: &str = "put_class";
        let name = definition.name.as_str();
        async {
            let mut client = self.client(OP).await?;
            let txn = catalog_transaction(&mut client, OP).await?;
            let ids: Vec<&str> = definition.clips.iter().map(|c| c.clip_id.as_str()).collect();
            let sql = "SELECT id FROM clips WHERE id = ANY($1)";
            let stored = query(&txn, OP, sql, &[&ids]).await?;
            let stored: Vec<&str> = stored.iter().map(|r| r.get(0)).collect();
            if let Some(missing) = ids.iter().find(|id| !stored.contains(id)) {
                return Err(StoreError::UnknownClip { id: (*missing).to_owned() });
            }
            let sql = "SELECT record FROM classes WHERE name = $1";
            let previous = query_opt(&txn, OP, sql, &[&name]).await?;
            let previous: Option<ClassRecord> =
                previous.map(|r| decode("classes", name, r.get(0))).transpose()?;
            let version = match previous {
                // A retried request must not bump the version.
                Some(p) if p.definition == *definition => return Ok(p),
                Some(p) => p.version + 1,
                None => 1,
            };
            let record = ClassRecord { definition: definition.clone(), version };
            let sql = "INSERT INTO classes (name, version, record) VALUES ($1, $2, $3) \
                       ON CONFLICT (name) DO UPDATE SET version = EXCLUDED.version, \
                       record = EXCLUDED.record";
            execute(&txn, OP, sql, &[&name, &sql_version(version)?, &encode(&record)?]).await?;
            txn.commit().await.ctx(OP)?;
            Ok(record)
        }
        .await
    }

    pub async fn class(&self, name: &str) -> Result<Option<ClassRecord>, StoreError> {
        const OP: &str = "class";
        let row = async {
            let client = self.client(OP).await?;
            query_opt(&client, OP, "SELECT record FROM classes WHERE name = $1", &[&name]).await
        }
        .await?;
        row.map(|r| decode("classes", name, r.get(0))).transpose()
    }

    pub async fn classes(&self) -> Result<Vec<ClassRecord>, StoreError> {
        const OP: &str = "classes";
        let rows = async {
            let client = self.client(OP).await?;
            query(&client, OP, "SELECT name, record FROM classes ORDER BY name", &[]).await
        }
        .await?;
        rows.iter().map(|r| decode("classes", r.get(0), r.get(1))).collect()
    }

    pub async fn put_graph(&self, graph: &GraphRecord) -> Result<(), StoreError> {
        let record = encode(graph)?;
        let version = sql_version(graph.version)?;
        let sql = [
            "INSERT INTO graphs (class, version, chunks, size) VALUES ($1, $2, $3, $4) \
             ON CONFLICT (class, version) DO UPDATE SET chunks = EXCLUDED.chunks, \
             size = EXCLUDED.size",
            "DELETE FROM graph_chunks WHERE class = $1 AND version = $2",
            "INSERT INTO graph_chunks (class, version, n, bytes) VALUES ($1, $2, $3, $4)",
        ];
        let key: Params<'_> = &[&graph.class, &version];
        self.put_chunked("put_graph", sql, key, &record).await
    }

    pub async fn graph(
        &self,
        class: &str,
        version: u64,
    ) -> Result<Option<GraphRecord>, StoreError> {
        const OP: &str = "graph";
        let key = || format!("{class} v{version}");
        let Ok(sql_version) = i64::try_from(version) else { return Ok(None) };
        let record = async {
            let client = self.client(OP).await?;
            let sql = "SELECT p.chunks, p.size, c.n, c.bytes FROM graphs p \
                       LEFT JOIN graph_chunks c ON (c.class, c.version) = (p.class, p.version) \
                       WHERE p.class = $1 AND p.version = $2 ORDER BY c.n";
            chunks::read(&client, OP, sql, &[&class, &sql_version], "graph_chunks", key).await
        }
        .await?;
        record.map(|b| decode("graphs", &key(), &b)).transpose()
    }

    pub async fn put_graph_cache(&self, cache: &GraphCacheRecord) -> Result<(), StoreError> {
        let record = encode(cache)?;
        let sql = [
            "INSERT INTO graph_caches (class, chunks, size) VALUES ($1, $2, $3) \
             ON CONFLICT (class) DO UPDATE SET chunks = EXCLUDED.chunks, size = EXCLUDED.size",
            "DELETE FROM graph_cache_chunks WHERE class = $1",
            "INSERT INTO graph_cache_chunks (class, n, bytes) VALUES ($1, $2, $3)",
        ];
        let key: Params<'_> = &[&cache.class];
        self.put_chunked("put_graph_cache", sql, key, &record).await
    }

    pub async fn graph_cache(&self, class: &str) -> Result<Option<GraphCacheRecord>, StoreError> {
        const OP: &str = "graph_cache";
        let record = async {
            let client = self.client(OP).await?;
            let sql = "SELECT p.chunks, p.size, c.n, c.bytes FROM graph_caches p \
                       LEFT JOIN graph_cache_chunks c ON c.class = p.class \
                       WHERE p.class = $1 ORDER BY c.n";
            let key = || class.to_string();
            chunks::read(&client, OP, sql, &[&class], "graph_cache_chunks", key).await
        }
        .await?;
        record.map(|b| decode("graph_caches", class, &b)).transpose()
    }

    pub async fn put_world(&self, name: &str, world: &World) -> Result<WorldRecord, StoreError> {
        const OP: &str = "put_world";
        let id = world.id().hex();
        async {
            let mut client = self.client(OP).await?;
            // Under the catalog lock, so two replicas putting one name
            // cannot both choose the next version.
            let txn = catalog_transaction(&mut client, OP).await?;
            let sql = "SELECT version, record FROM worlds WHERE name = $1 \
                       ORDER BY version DESC LIMIT 1";
            let current = query_opt(&txn, OP, sql, &[&name]).await?;
            let current: Option<WorldRecord> = current
                .map(|r| decode("worlds", &format!("{name} v{}", r.get::<_, i64>(0)), r.get(1)))
                .transpose()?;
            let version = match current {
                // A retried request must not bump the version.
                Some(c) if c.id == id => return Ok(c),
                Some(c) => c.version + 1,
                None => 1,
            };
            let record = WorldRecord { name: name.to_owned(), version, id, world: world.clone() };
            let sql = "INSERT INTO worlds (name, version, record) VALUES ($1, $2, $3)";
            execute(&txn, OP, sql, &[&name, &sql_version(version)?, &encode(&record)?]).await?;
            txn.commit().await.ctx(OP)?;
            Ok(record)
        }
        .await
    }

    pub async fn world(
        &self,
        name: &str,
        version: Option<u64>,
    ) -> Result<Option<WorldRecord>, StoreError> {
        const OP: &str = "world";
        let version = match version.map(i64::try_from) {
            None => None,
            Some(Ok(v)) => Some(v),
            Some(Err(_)) => return Ok(None),
        };
        let row = async {
            let client = self.client(OP).await?;
            let sql = "SELECT version, record FROM worlds \
                       WHERE name = $1 AND ($2::bigint IS NULL OR version = $2) \
                       ORDER BY version DESC LIMIT 1";
            query_opt(&client, OP, sql, &[&name, &version]).await
        }
        .await?;
        row.map(|r| decode("worlds", &format!("{name} v{}", r.get::<_, i64>(0)), r.get(1)))
            .transpose()
    }

    pub async fn worlds(&self) -> Result<Vec<WorldRecord>, StoreError> {
        const OP: &str = "worlds";
        let rows = async {
            let client = self.client(OP).await?;
            let sql = "SELECT DISTINCT ON (name) name, version, record FROM worlds \
                       ORDER BY name, version DESC";
            query(&client, OP, sql, &[]).await
        }
        .await?;
        rows.iter()
            .map(|r| {
                let key = format!("{} v{}", r.get::<_, &str>(0), r.get::<_, i64>(1));
                decode("worlds", &key, r.get(2))
            })
            .collect()
    }

    pub async fn delete_world(&self, name: &str) -> Result<u64, StoreError> {
        const OP: &str = "delete_world";
        async {
            let mut client = self.client(OP).await?;
            let txn = catalog_transaction(&mut client, OP).await?;
            let removed = execute(&txn, OP, "DELETE FROM worlds WHERE name = $1", &[&name]).await?;
            if removed == 0 {
                return Err(StoreError::NotFound { what: "world", id: name.to_owned() });
            }
            txn.commit().await.ctx(OP)?;
            Ok(removed)
        }
        .await
    }

    pub async fn put_map(&self, key: &Digest, bytes: &[u8]) -> Result<(), StoreError> {
        let sql = [
            "INSERT INTO maps (key, chunks, size) VALUES ($1, $2, $3) \
             ON CONFLICT (key) DO UPDATE SET chunks = EXCLUDED.chunks, size = EXCLUDED.size",
            "DELETE FROM map_chunks WHERE key = $1",
            "INSERT INTO map_chunks (key, n, bytes) VALUES ($1, $2, $3)",
        ];
        let key = &key.0[..];
        self.put_chunked("put_map", sql, &[&key], bytes).await
    }

    pub async fn map(&self, key: &Digest) -> Result<Option<Vec<u8>>, StoreError> {
        const OP: &str = "map";
        let hex = || key.to_string();
        let key = &key.0[..];
        async {
            let client = self.client(OP).await?;
            let sql = "SELECT p.chunks, p.size, c.n, c.bytes \
                       FROM maps p LEFT JOIN map_chunks c ON c.key = p.key \
                       WHERE p.key = $1 ORDER BY c.n";
            chunks::read(&client, OP, sql, &[&key], "map_chunks", hex).await
        }
        .await
    }

    pub async fn size_bytes(&self) -> Result<u64, StoreError> {
        const OP: &str = "size_bytes";
        let row = async {
            let client = self.client(OP).await?;
            let sql = "SELECT coalesce(sum(pg_total_relation_size(t::regclass)), 0)::bigint \
                       FROM unnest($1::text[]) AS t";
            query(&client, OP, sql, &[&&TABLES[..]]).await
        }
        .await?;
        let size: i64 = row.first().map_or(0, |r| r.get(0));
        Ok(size.max(0) as u64)
    }
}

/// The operations of [`Leases`](crate::store::Leases).
impl PgStore {
    pub async fn claim(&self, key: &str, holder: &str, ttl: Duration) -> Result<bool, StoreError> {
        const OP: &str = "claim";
        let ttl = ttl.as_secs_f64();
        async {
            let client = self.client(OP).await?;
            // One statement: free, lapsed or our own claims are taken (the
            // update's WHERE), and a running claim of another holder
            // leaves no row to return. now() is the database's clock.
            let sql = "INSERT INTO leases (key, holder, expires) \
                       VALUES ($1, $2, now() + make_interval(secs => $3)) \
                       ON CONFLICT (key) DO UPDATE \
                       SET holder = EXCLUDED.holder, expires = EXCLUDED.expires \
                       WHERE leases.holder = EXCLUDED.holder OR leases.expires < now() \
                       RETURNING 1";
            let row = query_opt(&client, OP, sql, &[&key, &holder, &ttl]).await?;
            Ok(row.is_some())
        }
        .await
    }

    pub async fn release(&self, key: &str, holder: &str) -> Result<(), StoreError> {
        const OP: &str = "release";
        async {
            let client = self.client(OP).await?;
            let sql = "DELETE FROM leases WHERE key = $1 AND holder = $2";
            execute(&client, OP, sql, &[&key, &holder]).await.map(drop)
        }
        .await
    }
}
