//! The default store: one redb file under the data directory. Its calls
//! block (a commit waits for the disk); [`Store`](super::Store) runs them
//! on blocking threads.
//!
//! redb commits copy-on-write with checksummed roots, so a crash at any
//! point leaves the last committed state. Its default durability,
//! `Immediate`, is kept: `commit` returns only after the data is fsynced,
//! which is what lets the service acknowledge a write once it returns.

use std::ops::Bound;
use std::path::Path;

use redb::{
    Database, Key, ReadTransaction, ReadableDatabase, ReadableTable, TableDefinition,
    WriteTransaction,
};

use super::records::{decode, encode};
use super::{
    ClassDefinition, ClassRecord, ClipRecord, GraphCacheRecord, GraphRecord, StoreError,
    WorldRecord,
};
use crate::digest::Digest;
use crate::world::World;

/// The database file inside the data directory.
const FILE: &str = "motioncost.redb";

// Names apart from the definitions, because `Corrupt` names its table
// with a `&'static str`.
const CLIPS_NAME: &str = "clips";
const CLIP_BYTES_NAME: &str = "clip_bytes";
const CLASSES_NAME: &str = "classes";
const GRAPHS_NAME: &str = "graphs";
const GRAPH_CACHES_NAME: &str = "graph_caches";
const MAPS_NAME: &str = "maps";
const WORLDS_NAME: &str = "worlds";

/// Every table maps its key to encoded bytes.
type Def<K> = TableDefinition<'static, K, &'static [u8]>;

const CLIPS: Def<&str> = TableDefinition::new(CLIPS_NAME);
const CLIP_BYTES: Def<&str> = TableDefinition::new(CLIP_BYTES_NAME);
const CLASSES: Def<&str> = TableDefinition::new(CLASSES_NAME);
/// Keyed by (class, version): tuples order by class, then version.
const GRAPHS: Def<(&str, u64)> = TableDefinition::new(GRAPHS_NAME);
/// Keyed by class: only the latest build's cache is kept.
const GRAPH_CACHES: Def<&str> = TableDefinition::new(GRAPH_CACHES_NAME);
const MAPS: Def<&[u8; 32]> = TableDefinition::new(MAPS_NAME);
/// Keyed by (world, version), as graphs are.
const WORLDS: Def<(&str, u64)> = TableDefinition::new(WORLDS_NAME);

/// Records in a redb file.
pub struct RedbStore {
    db: Database,
    path: std::path::PathBuf,
}

/// Turns any redb error into [`StoreError::Database`] naming the store
/// operation and the table or step that failed.
trait Context<T> {
    fn ctx(self, op: &str, place: &str) -> Result<T, StoreError>;
}

impl<T, E: Into<redb::Error>> Context<T> for Result<T, E> {
    fn ctx(self, op: &str, place: &str) -> Result<T, StoreError> {
        self.map_err(|e| StoreError::Database(format!("{op} ({place}): {}", e.into())))
    }
}

/// The page cache of a store opened without a size: enough for the
/// records and recent graphs; clip bytes are read once per build.
pub const DEFAULT_CACHE_BYTES: usize = 64 << 20;

impl RedbStore {
    /// The database file of the store in `dir`.
    fn file_in(dir: &Path) -> std::path::PathBuf {
        dir.join(FILE)
    }

    /// Opens the store in `dir`, creating the directory and the database
    /// file if they do not exist.
    pub fn open(dir: &Path) -> Result<Self, StoreError> {
        Self::open_with_cache(dir, DEFAULT_CACHE_BYTES)
    }

    /// Opens the store with `cache_bytes` of page cache: redb keeps pages
    /// it read or wrote up to this, so it bounds the store's share of the
    /// server's memory.
    pub fn open_with_cache(dir: &Path, cache_bytes: usize) -> Result<Self, StoreError> {
        const OP: &str = "open";
        std::fs::create_dir_all(dir).map_err(|e| {
            StoreError::Database(format!("creating data directory {}: {e}", dir.display()))
        })?;
        let path = Self::file_in(dir);
        let db = Database::builder()
            .set_cache_size(cache_bytes)
            .create(&path)
            .ctx(OP, &path.display().to_string())?;
        let store = Self { db, path };
        // Create every table up front, so that reads never meet a missing
        // one on a fresh file.
        let txn = store.write(OP)?;
        for (def, name) in [
            (CLIPS, CLIPS_NAME),
            (CLIP_BYTES, CLIP_BYTES_NAME),
            (CLASSES, CLASSES_NAME),
            (GRAPH_CACHES, GRAPH_CACHES_NAME),
        ] {
            txn.open_table(def).ctx(OP, name)?;
        }
        txn.open_table(GRAPHS).ctx(OP, GRAPHS_NAME)?;
        txn.open_table(MAPS).ctx(OP, MAPS_NAME)?;
        txn.open_table(WORLDS).ctx(OP, WORLDS_NAME)?;
        commit(txn, OP)?;
        Ok(store)
    }

    fn write(&self, op: &str) -> Result<WriteTransaction, StoreError> {
        self.db.begin_write().ctx(op, "begin write")
    }

    fn read(&self, op: &str) -> Result<ReadTransaction, StoreError> {
        self.db.begin_read().ctx(op, "begin read")
    }

    /// One value, copied out of its read transaction.
    fn get<'k, K: Key + 'static>(
        &self,
        op: &str,
        def: Def<K>,
        name: &str,
        key: impl std::borrow::Borrow<K::SelfType<'k>>,
    ) -> Result<Option<Vec<u8>>, StoreError> {
        let txn = self.read(op)?;
        let table = txn.open_table(def).ctx(op, name)?;
        let value = table.get(key).ctx(op, name)?;
        Ok(value.map(|v| v.value().to_vec()))
    }

    fn put<'k, K: Key + 'static>(
        &self,
        op: &str,
        def: Def<K>,
        name: &str,
        key: impl std::borrow::Borrow<K::SelfType<'k>>,
        bytes: &[u8],
    ) -> Result<(), StoreError> {
        let txn = self.write(op)?;
        txn.open_table(def).ctx(op, name)?.insert(key, bytes).ctx(op, name)?;
        commit(txn, op)
    }
}

fn commit(txn: WriteTransaction, op: &str) -> Result<(), StoreError> {
    txn.commit().ctx(op, "commit")
}

/// The operations of [`Store`](super::Store), blocking.
impl RedbStore {
    pub fn put_clip(&self, clip: &ClipRecord, bytes: &[u8]) -> Result<bool, StoreError> {
        const OP: &str = "put_clip";
        let txn = self.write(OP)?;
        {
            let mut clips = txn.open_table(CLIPS).ctx(OP, CLIPS_NAME)?;
            if clips.get(clip.id.as_str()).ctx(OP, CLIPS_NAME)?.is_some() {
                return Ok(false); // dropping the transaction aborts it
            }
            if let Some(skeleton) = &clip.skeleton
                && clips.get(skeleton.as_str()).ctx(OP, CLIPS_NAME)?.is_none()
            {
                return Err(StoreError::UnknownClip { id: skeleton.clone() });
            }
            clips.insert(clip.id.as_str(), encode(clip)?.as_slice()).ctx(OP, CLIPS_NAME)?;
            let mut raw = txn.open_table(CLIP_BYTES).ctx(OP, CLIP_BYTES_NAME)?;
            raw.insert(clip.id.as_str(), bytes).ctx(OP, CLIP_BYTES_NAME)?;
        }
        commit(txn, OP)?;
        Ok(true)
    }

    pub fn clip(&self, id: &str) -> Result<Option<ClipRecord>, StoreError> {
        let bytes = self.get("clip", CLIPS, CLIPS_NAME, id)?;
        bytes.map(|b| decode(CLIPS_NAME, id, &b)).transpose()
    }

    pub fn clip_bytes(&self, id: &str) -> Result<Option<Vec<u8>>, StoreError> {
        self.get("clip_bytes", CLIP_BYTES, CLIP_BYTES_NAME, id)
    }

    pub fn clips(&self, after: Option<&str>, limit: usize) -> Result<Vec<ClipRecord>, StoreError> {
        const OP: &str = "clips";
        let txn = self.read(OP)?;
        let table = txn.open_table(CLIPS).ctx(OP, CLIPS_NAME)?;
        let lower = after.map_or(Bound::Unbounded, Bound::Excluded);
        let range = table.range((lower, Bound::Unbounded)).ctx(OP, CLIPS_NAME)?;
        range
            .take(limit)
            .map(|entry| {
                let (key, value) = entry.ctx(OP, CLIPS_NAME)?;
                decode(CLIPS_NAME, key.value(), value.value())
            })
            .collect()
    }

    pub fn delete_clip(&self, id: &str) -> Result<(), StoreError> {
        const OP: &str = "delete_clip";
        let txn = self.write(OP)?;
        {
            let mut clips = txn.open_table(CLIPS).ctx(OP, CLIPS_NAME)?;
            if clips.get(id).ctx(OP, CLIPS_NAME)?.is_none() {
                return Err(StoreError::NotFound { what: "clip", id: id.to_owned() });
            }
            // Full scans: deletes are rare and tables hold hundreds of
            // rows, not enough to pay for reverse-index tables.
            let classes = txn.open_table(CLASSES).ctx(OP, CLASSES_NAME)?;
            for entry in classes.iter().ctx(OP, CLASSES_NAME)? {
                let (key, value) = entry.ctx(OP, CLASSES_NAME)?;
                let class: ClassRecord = decode(CLASSES_NAME, key.value(), value.value())?;
                if class.definition.clips.iter().any(|c| c.clip_id == id) {
                    let by = format!("class {}", key.value());
                    return Err(StoreError::InUse { id: id.to_owned(), by });
                }
            }
            for entry in clips.iter().ctx(OP, CLIPS_NAME)? {
                let (key, value) = entry.ctx(OP, CLIPS_NAME)?;
                let clip: ClipRecord = decode(CLIPS_NAME, key.value(), value.value())?;
                if clip.skeleton.as_deref() == Some(id) {
                    let by = format!("clip {}", key.value());
                    return Err(StoreError::InUse { id: id.to_owned(), by });
                }
            }
            clips.remove(id).ctx(OP, CLIPS_NAME)?;
            let mut raw = txn.open_table(CLIP_BYTES).ctx(OP, CLIP_BYTES_NAME)?;
            raw.remove(id).ctx(OP, CLIP_BYTES_NAME)?;
        }
        commit(txn, OP)
    }

    pub fn put_class(&self, definition: &ClassDefinition) -> Result<ClassRecord, StoreError> {
        const OP: &str = "put_class";
        let name = definition.name.as_str();
        let txn = self.write(OP)?;
        let record = {
            let clips = txn.open_table(CLIPS).ctx(OP, CLIPS_NAME)?;
            for clip in &definition.clips {
                if clips.get(clip.clip_id.as_str()).ctx(OP, CLIPS_NAME)?.is_none() {
                    return Err(StoreError::UnknownClip { id: clip.clip_id.clone() });
                }
            }
            let mut classes = txn.open_table(CLASSES).ctx(OP, CLASSES_NAME)?;
            let previous = classes.get(name).ctx(OP, CLASSES_NAME)?;
            let previous: Option<ClassRecord> =
                previous.map(|v| decode(CLASSES_NAME, name, v.value())).transpose()?;
            let version = match previous {
                // A retried request must not bump the version.
                Some(p) if p.definition == *definition => return Ok(p),
                Some(p) => p.version + 1,
                None => 1,
            };
            let record = ClassRecord { definition: definition.clone(), version };
            classes.insert(name, encode(&record)?.as_slice()).ctx(OP, CLASSES_NAME)?;
            record
        };
        commit(txn, OP)?;
        Ok(record)
    }

    pub fn class(&self, name: &str) -> Result<Option<ClassRecord>, StoreError> {
        let bytes = self.get("class", CLASSES, CLASSES_NAME, name)?;
        bytes.map(|b| decode(CLASSES_NAME, name, &b)).transpose()
    }

    pub fn classes(&self) -> Result<Vec<ClassRecord>, StoreError> {
        const OP: &str = "classes";
        let txn = self.read(OP)?;
        let table = txn.open_table(CLASSES).ctx(OP, CLASSES_NAME)?;
        let range = table.iter().ctx(OP, CLASSES_NAME)?;
        range
            .map(|entry| {
                let (key, value) = entry.ctx(OP, CLASSES_NAME)?;
                decode(CLASSES_NAME, key.value(), value.value())
            })
            .collect()
    }

    pub fn put_graph(&self, graph: &GraphRecord) -> Result<(), StoreError> {
        let key = (graph.class.as_str(), graph.version);
        self.put("put_graph", GRAPHS, GRAPHS_NAME, key, &encode(graph)?)
    }

    pub fn graph(&self, class: &str, version: u64) -> Result<Option<GraphRecord>, StoreError> {
        let bytes = self.get("graph", GRAPHS, GRAPHS_NAME, (class, version))?;
        let key = format!("{class} v{version}");
        bytes.map(|b| decode(GRAPHS_NAME, &key, &b)).transpose()
    }

    pub fn put_graph_cache(&self, cache: &GraphCacheRecord) -> Result<(), StoreError> {
        let key = cache.class.as_str();
        self.put("put_graph_cache", GRAPH_CACHES, GRAPH_CACHES_NAME, key, &encode(cache)?)
    }

    pub fn graph_cache(&self, class: &str) -> Result<Option<GraphCacheRecord>, StoreError> {
        let bytes = self.get("graph_cache", GRAPH_CACHES, GRAPH_CACHES_NAME, class)?;
        bytes.map(|b| decode(GRAPH_CACHES_NAME, class, &b)).transpose()
    }

    pub fn put_world(&self, name: &str, world: &World) -> Result<WorldRecord, StoreError> {
        const OP: &str = "put_world";
        let id = world.id().hex();
        let txn = self.write(OP)?;
        let record = {
            let mut table = txn.open_table(WORLDS).ctx(OP, WORLDS_NAME)?;
            let current = latest(&table, name, OP)?;
            let version = match current {
                // A retried request must not bump the version.
                Some(c) if c.id == id => return Ok(c),
                Some(c) => c.version + 1,
                None => 1,
            };
            let record = WorldRecord { name: name.to_owned(), version, id, world: world.clone() };
            table.insert((name, version), encode(&record)?.as_slice()).ctx(OP, WORLDS_NAME)?;
            record
        };
        commit(txn, OP)?;
        Ok(record)
    }

    pub fn world(
        &self,
        name: &str,
        version: Option<u64>,
    ) -> Result<Option<WorldRecord>, StoreError> {
        const OP: &str = "world";
        let txn = self.read(OP)?;
        let table = txn.open_table(WORLDS).ctx(OP, WORLDS_NAME)?;
        match version {
            None => latest(&table, name, OP),
            Some(v) => {
                let value = table.get((name, v)).ctx(OP, WORLDS_NAME)?;
                let key = format!("{name} v{v}");
                value.map(|b| decode(WORLDS_NAME, &key, b.value())).transpose()
            }
        }
    }

    pub fn worlds(&self) -> Result<Vec<WorldRecord>, StoreError> {
        const OP: &str = "worlds";
        let txn = self.read(OP)?;
        let table = txn.open_table(WORLDS).ctx(OP, WORLDS_NAME)?;
        // Keys sort by name, then version: a name's last entry is current.
        let mut out: Vec<WorldRecord> = Vec::new();
        let mut last: Option<(String, u64, Vec<u8>)> = None;
        for entry in table.iter().ctx(OP, WORLDS_NAME)? {
            let (key, value) = entry.ctx(OP, WORLDS_NAME)?;
            let (name, version) = key.value();
            if let Some((n, v, bytes)) = last.take_if(|l| l.0 != name) {
                out.push(decode(WORLDS_NAME, &format!("{n} v{v}"), &bytes)?);
            }
            last = Some((name.to_owned(), version, value.value().to_vec()));
        }
        if let Some((n, v, bytes)) = last {
            out.push(decode(WORLDS_NAME, &format!("{n} v{v}"), &bytes)?);
        }
        Ok(out)
    }

    pub fn delete_world(&self, name: &str) -> Result<u64, StoreError> {
        const OP: &str = "delete_world";
        let txn = self.write(OP)?;
        let removed = {
            let mut table = txn.open_table(WORLDS).ctx(OP, WORLDS_NAME)?;
            let versions: Vec<u64> = table
                .range((name, 0)..=(name, u64::MAX))
                .ctx(OP, WORLDS_NAME)?
                .map(|e| e.map(|(k, _)| k.value().1))
                .collect::<Result<_, _>>()
                .ctx(OP, WORLDS_NAME)?;
            if versions.is_empty() {
                return Err(StoreError::NotFound { what: "world", id: name.to_owned() });
            }
            for v in &versions {
                table.remove((name, *v)).ctx(OP, WORLDS_NAME)?;
            }
            versions.len() as u64
        };
        commit(txn, OP)?;
        Ok(removed)
    }

    pub fn put_map(&self, key: &Digest, bytes: &[u8]) -> Result<(), StoreError> {
        self.put("put_map", MAPS, MAPS_NAME, &key.0, bytes)
    }

    pub fn map(&self, key: &Digest) -> Result<Option<Vec<u8>>, StoreError> {
        self.get("map", MAPS, MAPS_NAME, &key.0)
    }

    pub fn size_bytes(&self) -> Result<u64, StoreError> {
        let meta = std::fs::metadata(&self.path);
        meta.map(|m| m.len()).map_err(|e| {
            StoreError::Database(format!("size_bytes (stat {}): {e}", self.path.display()))
        })
    }
}

/// The current (highest) version of world `name` in `table`.
fn latest(
    table: &impl ReadableTable<(&'static str, u64), &'static [u8]>,
    name: &str,
    op: &str,
) -> Result<Option<WorldRecord>, StoreError> {
    let mut range = table.range((name, 0)..=(name, u64::MAX)).ctx(op, WORLDS_NAME)?;
    let Some(entry) = range.next_back() else { return Ok(None) };
    let (key, value) = entry.ctx(op, WORLDS_NAME)?;
    let key = format!("{name} v{}", key.value().1);
    decode(WORLDS_NAME, &key, value.value()).map(Some)
}

#[cfg(test)]
impl RedbStore {
    /// Writes raw `bytes` as the record of `key` in `table` (`clips` or
    /// `classes`), for tests of unreadable records.
    pub(super) fn put_raw(&self, table: &str, key: &str, bytes: &[u8]) {
        let def = match table {
            CLIPS_NAME => CLIPS,
            CLASSES_NAME => CLASSES,
            _ => panic!("no raw writes to {table}"),
        };
        self.put("test", def, table, key, bytes).unwrap();
    }
}
