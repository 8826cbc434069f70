//! How a server runs: where its store is, and the bounds of its work.

use std::path::PathBuf;
use std::time::Duration;

use crate::costmap::MapLimits;
use crate::store::StoreConfig;

/// Units of work one request may spend by default: 250M, a minute or two
/// of one core for exact maps (about 0.3 µs a state expanded on the
/// bundled soldier). The exact search stops at its memory, not at a state
/// count, so the largest legitimate maps cost what they expand: the
/// soldier's walk map on a 30 m field of 1 m cells 17M, on a 60 m field
/// 83M; a reach-first contest on a 30 m field with both actors' current
/// motion (two conditioned maps and their floors) fits with room.
pub const DEFAULT_MAX_REQUEST_WORK: u64 = 250_000_000;

/// Heavy work one caller may have in the pool by default: a quarter of
/// the default queue, so it takes four callers to fill it.
pub const DEFAULT_MAX_HEAVY_PER_CALLER: usize = 16;

/// How a server runs.
#[derive(Debug, Clone)]
pub struct Config {
    /// Where the store is; the caller opens it and hands it to
    /// [`Engine::new`](super::Engine::new).
    pub store: StoreConfig,
    /// How long a claim on shared work lasts unless renewed.
    pub lease: Duration,
    /// The map cache's budget, bytes.
    pub cache_bytes: usize,
    /// Heavy work (parsing, builds, maps) running at once.
    pub work_threads: usize,
    /// Heavy work waiting for a thread; more is refused at once.
    pub queue_depth: usize,
    /// Heavy work (running or waiting) one caller may have in the pool;
    /// more is refused at once.
    pub max_heavy_per_caller: usize,
    /// Units of work one request's maps may cost together (see
    /// [`crate::control`] for the units).
    pub max_request_work: u64,
    /// Bounds on one map request, memory among them.
    pub map_limits: MapLimits,
    /// Largest sum of a class's clip sizes, bytes.
    pub max_class_bytes: u64,
    /// Bounds on a stored world.
    pub world_limits: crate::world::WorldLimits,
}

impl Config {
    /// The defaults, with the embedded store in `data_dir`.
    pub fn new(data_dir: impl Into<PathBuf>) -> Self {
        let threads = std::thread::available_parallelism().map_or(2, usize::from);
        Self {
            store: StoreConfig::embedded(data_dir),
            lease: Duration::from_secs(10),
            cache_bytes: 256 << 20,
            work_threads: threads,
            queue_depth: 64,
            max_heavy_per_caller: DEFAULT_MAX_HEAVY_PER_CALLER,
            max_request_work: DEFAULT_MAX_REQUEST_WORK,
            map_limits: MapLimits::default(),
            max_class_bytes: 2 << 30,
            world_limits: crate::world::WorldLimits::default(),
        }
    }
}
