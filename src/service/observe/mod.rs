//! What an operator sees of the service: a metric, a log span and a
//! request id for every call ([`calls`], a tower layer in front of every
//! service), the engine's numbers sampled when Prometheus scrapes
//! ([`exporter`]), and the names all of them go by.
//!
//! Everything records through the `metrics` facade, which does nothing
//! until [`Exporter::bind`] installs the process's recorder: without
//! `--metrics-listen` the layer still runs, for the span and the id.

pub mod calls;
pub mod exporter;
pub mod methods;

pub use calls::ObserveLayer;
pub use exporter::{Exporter, ObserveError};
pub use methods::Methods;

use metrics::{Unit, describe_counter, describe_gauge, describe_histogram};

pub const STARTED: &str = "grpc_server_started_total";
pub const HANDLED: &str = "grpc_server_handled_total";
pub const HANDLING_SECONDS: &str = "grpc_server_handling_seconds";
pub const CACHE_HITS: &str = "motioncost_cache_hits_total";
pub const CACHE_MISSES: &str = "motioncost_cache_misses_total";
pub const CACHE_EVICTIONS: &str = "motioncost_cache_evictions_total";
pub const CACHE_BYTES: &str = "motioncost_cache_bytes";
pub const CACHE_MAPS: &str = "motioncost_cache_maps";
pub const WORK_RUNNING: &str = "motioncost_work_running";
pub const WORK_QUEUED: &str = "motioncost_work_queued";
pub const WORK_REJECTED: &str = "motioncost_work_rejected_total";
pub const WORK_REFUSED_PER_CALLER: &str = "motioncost_work_refused_per_caller_total";
pub const WORK_OVER_BUDGET: &str = "motioncost_work_over_budget_total";
pub const BUILDS_IN_FLIGHT: &str = "motioncost_builds_in_flight";
pub const MAPS_IN_FLIGHT: &str = "motioncost_maps_in_flight";
pub const BUILD_SECONDS: &str = "motioncost_build_seconds";
pub const MAP_SECONDS: &str = "motioncost_map_seconds";
pub const STORE_BYTES: &str = "motioncost_store_bytes";

/// Gives every metric its help text and unit (the exporter's `# HELP`).
fn describe() {
    describe_counter!(STARTED, "gRPC calls started");
    describe_counter!(HANDLED, "gRPC calls finished, by status code");
    describe_histogram!(
        HANDLING_SECONDS,
        Unit::Seconds,
        "from a call's start to the end of its response"
    );
    describe_counter!(CACHE_HITS, "cost maps found in the memory cache");
    describe_counter!(CACHE_MISSES, "cost maps looked for and not in the memory cache");
    describe_counter!(CACHE_EVICTIONS, "cost maps pushed out of the cache to make room");
    describe_gauge!(CACHE_BYTES, Unit::Bytes, "memory the cached cost maps hold");
    describe_gauge!(CACHE_MAPS, "cost maps in the memory cache");
    describe_gauge!(WORK_RUNNING, "heavy work (parsing, builds, maps) running");
    describe_gauge!(WORK_QUEUED, "heavy work waiting for a thread");
    describe_counter!(WORK_REJECTED, "heavy work turned away: the queue was full");
    describe_counter!(
        WORK_REFUSED_PER_CALLER,
        "heavy work turned away: its caller held --max-heavy-per-caller places"
    );
    describe_counter!(
        WORK_OVER_BUDGET,
        "requests refused for spending more than --max-request-work"
    );
    describe_gauge!(BUILDS_IN_FLIGHT, "graph builds running");
    describe_gauge!(MAPS_IN_FLIGHT, "cost maps being computed");
    describe_histogram!(BUILD_SECONDS, Unit::Seconds, "time a finished graph build took");
    describe_histogram!(MAP_SECONDS, Unit::Seconds, "time a finished cost map took");
    describe_gauge!(
        STORE_BYTES,
        Unit::Bytes,
        "size of the store on disk (the redb file or the PostgreSQL tables)"
    );
}
