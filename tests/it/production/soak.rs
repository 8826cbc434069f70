//! A short soak in CI: eight clients of mixed traffic for five seconds
//! against the real binary get only answers or deliberate refusals, every
//! method answers, and the server serves afterwards.

use std::time::Duration;

use crate::support::client::{Client, Metadata};
use crate::support::process::Served;
use crate::support::soak::{METHODS, Plan, run};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_short_soak_gets_only_answers_and_deliberate_refusals() {
    let data = tempfile::tempdir().unwrap();
    let server = Served::start(data.path(), &[]);
    let plan = Plan { clients: 8, duration: Duration::from_secs(5), seed: 8 };
    let report = run(&server, &plan).await;
    report.print();
    assert_eq!(report.tally.unexpected_errors(), vec![], "only RESOURCE_EXHAUSTED is deliberate");
    for method in METHODS {
        assert!(report.tally.answered(method) >= 1, "{method} was never answered");
    }
    let mut client = Client::new(server.connect().await, Metadata::default());
    assert!(client.serving().await, "health says SERVING after the soak");
    let graph = client.graph("soldier").await.expect("the server still answers");
    assert!(graph.version >= 1);
}
