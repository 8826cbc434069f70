-- Worlds (src/world): every version of each named world, as the redb
-- store keys them, (name, version). A record holds the whole world, its
-- raster included (at most a few hundred KiB under the default limits),
-- so it needs no chunks.

CREATE TABLE worlds (
    name text COLLATE "C" NOT NULL,
    version bigint NOT NULL,
    record bytea NOT NULL,
    PRIMARY KEY (name, version)
);
