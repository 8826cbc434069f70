//! How a server runs: where its store is, and the bounds of its work.

use std::path::PathBuf;
use std::time::Duration;

use crate::costmap::MapLimits;
use crate::store::StoreConfig;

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
    /// Bounds on one map request, memory among them.
    pub map_limits: MapLimits,
    /// Largest sum of a class's clip sizes, bytes.
    pub max_class_bytes: u64,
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
            map_limits: MapLimits::default(),
            max_class_bytes: 2 << 30,
        }
    }
}
