//! The one integration-test binary: every suite is a module here, so the
//! library, the fixtures in [`support`] and the test harness are compiled
//! and linked once (cargo's own suite is laid out this way).
//!
//! Suites that need PostgreSQL run when `MOTIONCOST_TEST_POSTGRES` names a
//! throwaway cluster (`.ci/postgres` starts one); elsewhere they are
//! skipped and counted as skipped, and with `CI` set a missing server
//! fails them instead.

#[macro_use]
mod support;

mod asf_amc;
mod bvh;
mod capability;
mod cli;
mod client;
mod client_reports;
mod costmap;
mod costmap_cmu;
mod crash;
mod cross_format;
mod dis;
mod endurance;
mod endurance_service;
mod fk;
mod fuzz_corpus;
mod graph;
mod graph_scale;
mod incremental;
mod mirror;
mod path_columns;
mod production;
mod python_client;
mod python_package;
mod reach;
mod replicas;
mod rig;
mod service;
mod service_edges;
mod validation;
mod validation_service;
mod walls;
mod work_bounds;
mod worlds;
