//! The Python package's example (`clients/python/example.py`) against a
//! live in-process server: upload, class, build and 10,000 path costs from
//! numpy arrays, twice on one store. The interpreter and the installed
//! package come from [`crate::support::python`], which never skips.

use std::path::Path;
use std::time::Duration;

use crate::support::python::{Run, python, repo, run};
use crate::support::server::TestServer;

/// The example uploads, builds a graph of two clips and answers 10,000
/// queries; a debug-free test build does that in well under a minute.
const EXAMPLE_TIMEOUT: Duration = Duration::from_secs(600);

/// Runs `example.py --server ADDR`. Blocks: call it off the server's
/// runtime threads.
fn run_example(python: &Path, server: &str) -> Run {
    let script = repo().join("clients/python/example.py");
    let script = script.to_str().expect("a UTF-8 path");
    run(python, &[script, "--server", server], &repo(), &[], EXAMPLE_TIMEOUT)
}

fn line<'a>(run: &'a Run, prefix: &str) -> &'a str {
    run.stdout.lines().find(|l| l.starts_with(prefix)).unwrap_or_else(|| {
        panic!(
            "no line starting {prefix:?} in example.py's output:\n{}\n{}",
            run.stdout, run.stderr
        )
    })
}

/// `N reachable` in the path-cost line.
fn reachable_count(path_cost: &str) -> u64 {
    let before = path_cost.split(" reachable").next().expect("reachable count");
    let count = before.rsplit(' ').next().expect("reachable count");
    count.parse().unwrap_or_else(|e| panic!("{count:?} in {path_cost:?}: {e}"))
}

fn check_run(run: &Run, addr: &str) {
    assert!(
        run.success,
        "example.py failed:\n--- stdout\n{}\n--- stderr\n{}",
        run.stdout, run.stderr
    );
    line(run, &format!("connected to {addr}"));
    assert!(line(run, "uploaded 16.asf: skeleton ").contains("31 joints"), "{}", run.stdout);
    line(run, "uploaded 16_35.amc: ");
    assert!(line(run, "uploaded 16_15.amc: ").contains("'walk'"), "{}", run.stdout);
    let built = line(run, "built python-example v1: ");
    assert!(built.contains("run ") && built.contains("walk "), "{built}");
    let path_cost = line(run, "path cost: 10000 queries in 10 batches");
    let reachable = reachable_count(path_cost);
    assert!(reachable > 0 && reachable < 10_000, "{path_cost}");
    line(run, "checks passed");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn python_example_runs_against_a_live_server() {
    let python = tokio::task::spawn_blocking(python).await.expect("python setup");
    let server = TestServer::start().await;
    let addr = server.addr().to_string();
    assert!(Path::new(&repo().join("samples/cmu-16/16.asf")).is_file());

    let first = {
        let addr = addr.clone();
        tokio::task::spawn_blocking(move || run_example(python, &addr))
            .await
            .expect("example thread")
    };
    // Shown with `cargo test --release --test it python_client -- --nocapture`.
    println!("{}", first.stdout);
    check_run(&first, &addr);
    assert!(
        line(&first, "class python-example ").contains("version 1 (built version 0)"),
        "{}",
        first.stdout
    );
    assert!(
        first.stdout.lines().any(|l| l.starts_with("  build: ")),
        "no build progress:\n{}",
        first.stdout
    );

    // Again on the same store: the same clips and class, already built, and
    // the same answers.
    let second = {
        let addr = addr.clone();
        tokio::task::spawn_blocking(move || run_example(python, &addr))
            .await
            .expect("example thread")
    };
    check_run(&second, &addr);
    assert!(
        line(&second, "class python-example ").contains("version 1 (built version 1)"),
        "{}",
        second.stdout
    );
    let answers = |run: &Run| line(run, "seconds to reach by run: ").to_string();
    assert_eq!(answers(&first), answers(&second));
    let reachable = |run: &Run| reachable_count(line(run, "path cost: "));
    assert_eq!(reachable(&first), reachable(&second));

    server.stop().await;
}
