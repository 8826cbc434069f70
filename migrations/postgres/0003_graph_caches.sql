-- What each class's last build kept for the next one to start from
-- (src/graph/incremental.rs): one row per class, replaced by every build,
-- in chunks as graphs are (a cache holds a build's candidates: up to tens
-- of MiB).

CREATE TABLE graph_caches (
    class text COLLATE "C" NOT NULL PRIMARY KEY,
    chunks integer NOT NULL,
    size bigint NOT NULL
);

CREATE TABLE graph_cache_chunks (
    class text COLLATE "C" NOT NULL,
    n integer NOT NULL,
    bytes bytea NOT NULL,
    PRIMARY KEY (class, n),
    FOREIGN KEY (class) REFERENCES graph_caches (class) ON DELETE CASCADE
);
