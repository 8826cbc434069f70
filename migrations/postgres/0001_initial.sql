-- motioncost's first schema: the records of src/store, as the redb store
-- keeps them, plus leases.
--
-- Keys are text in the "C" collation, so that they sort by bytes, as redb
-- sorts them, whatever the database's default collation is. Records are
-- the store's own encoding (src/store/records.rs, a format byte and
-- postcard). Large values (clip bytes, graph records, maps) live in
-- *_chunks tables, one row per 8 MiB piece numbered from 0; their parent
-- row holds the number of chunks and the total size, so that a missing
-- chunk reads as corrupt instead of as a shorter value. Chunks go with
-- their parent (ON DELETE CASCADE).

CREATE TABLE clips (
    id text COLLATE "C" PRIMARY KEY,
    record bytea NOT NULL,
    bytes_chunks integer NOT NULL,
    bytes_size bigint NOT NULL
);

CREATE TABLE clip_chunks (
    id text COLLATE "C" NOT NULL REFERENCES clips (id) ON DELETE CASCADE,
    n integer NOT NULL,
    bytes bytea NOT NULL,
    PRIMARY KEY (id, n)
);

CREATE TABLE classes (
    name text COLLATE "C" PRIMARY KEY,
    version bigint NOT NULL,
    record bytea NOT NULL
);

-- A graph's whole record (graph bytes and report) is chunked.
CREATE TABLE graphs (
    class text COLLATE "C" NOT NULL,
    version bigint NOT NULL,
    chunks integer NOT NULL,
    size bigint NOT NULL,
    PRIMARY KEY (class, version)
);

CREATE TABLE graph_chunks (
    class text COLLATE "C" NOT NULL,
    version bigint NOT NULL,
    n integer NOT NULL,
    bytes bytea NOT NULL,
    PRIMARY KEY (class, version, n),
    FOREIGN KEY (class, version) REFERENCES graphs (class, version) ON DELETE CASCADE
);

CREATE TABLE maps (
    key bytea PRIMARY KEY CHECK (length(key) = 32),
    chunks integer NOT NULL,
    size bigint NOT NULL
);

CREATE TABLE map_chunks (
    key bytea NOT NULL REFERENCES maps (key) ON DELETE CASCADE,
    n integer NOT NULL,
    bytes bytea NOT NULL,
    PRIMARY KEY (key, n)
);

-- Claims on work (the Leases trait), timed by the database's clock.
CREATE TABLE leases (
    key text COLLATE "C" PRIMARY KEY,
    holder text NOT NULL,
    expires timestamptz NOT NULL
);
