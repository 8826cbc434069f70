//! The soak (issue 8): N concurrent clients of mixed traffic for M seconds
//! against the real release binary on 127.0.0.1, as `tests/it/support/soak.rs`
//! describes; prints per-method p50/p99/max latency and count, failures by
//! gRPC code, and the server's RSS after warm-up, at the end and at peak.
//!
//! Run: `cargo bench --bench soak` (32 clients, 60 s); change the size with
//! `SOAK_CLIENTS`, `SOAK_SECONDS` and `SOAK_SEED`, or
//! `cargo bench --bench soak -- --clients 8 --seconds 10 --seed 1`.

#[path = "../tests/it/support/mod.rs"]
mod support;

use std::time::Duration;

use support::process::Served;
use support::soak::{Plan, run};

/// A setting from `--NAME VALUE`, else the `SOAK_NAME` variable, else
/// `default`.
fn setting(name: &str, default: u64) -> u64 {
    let args: Vec<String> = std::env::args().collect();
    let flag = format!("--{name}");
    let from_args = args.iter().position(|a| *a == flag).and_then(|i| args.get(i + 1)).cloned();
    let from_env = std::env::var(format!("SOAK_{}", name.to_uppercase())).ok();
    from_args.or(from_env).map_or(default, |v| {
        v.parse().unwrap_or_else(|_| panic!("{flag} takes a whole number, not {v:?}"))
    })
}

fn main() {
    let plan = Plan {
        clients: setting("clients", 32) as usize,
        duration: Duration::from_secs(setting("seconds", 60)),
        seed: setting("seed", 2004),
    };
    let runtime =
        tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("tokio runtime");
    let report = runtime.block_on(async {
        let data = tempfile::tempdir().expect("temporary data directory");
        let server = Served::start(data.path(), &[]);
        run(&server, &plan).await
    });
    report.print();
    let unexpected = report.tally.unexpected_errors();
    if !unexpected.is_empty() {
        eprintln!("\nfailures other than RESOURCE_EXHAUSTED: {unexpected:?}");
        std::process::exit(1);
    }
}
