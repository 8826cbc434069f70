//! The Python package's pytest suite (`clients/python/tests`), run by
//! `cargo test`: the package built and installed from the sources
//! ([`crate::support::python`]), then pytest, whose fixtures start this
//! build's `motioncost serve` on free loopback ports (plain with metrics,
//! with tokens, with TLS from a throwaway CA made here). It fails, never
//! skips, when Python, the package or a server cannot start, and when
//! pytest skips or finds no test.

use std::time::Duration;

use crate::production::tls::new_pki;
use crate::support::python::{package_dir, python, run};

/// The suite takes seconds; a loaded machine gets plenty more.
const PYTEST_TIMEOUT: Duration = Duration::from_secs(600);

#[test]
fn pytest_suite_passes_against_live_servers() {
    let python = python();
    let pki = new_pki();
    let tls = tempfile::tempdir().expect("a folder for the certificates");
    for (name, pem) in
        [("ca.pem", &pki.ca), ("server.pem", &pki.server.cert), ("server.key", &pki.server.key)]
    {
        std::fs::write(tls.path().join(name), pem).expect("writing a certificate");
    }
    let binary = std::path::Path::new(env!("CARGO_BIN_EXE_motioncost"));
    let env = [("MOTIONCOST_BIN", binary), ("MOTIONCOST_TEST_TLS", tls.path())];
    // No cache folder and no bytecode beside the sources.
    let args = ["-m", "pytest", "-p", "no:cacheprovider", "-rfEs", "tests"];
    let out = run(python, &args, &package_dir(), &env, PYTEST_TIMEOUT);
    // Shown with `cargo test --release --test it python_package -- --nocapture`.
    println!("{}", out.stdout);
    assert!(out.success, "pytest failed:\n--- stdout\n{}\n--- stderr\n{}", out.stdout, out.stderr);
    let summary = out
        .stdout
        .lines()
        .rev()
        .find(|l| l.contains(" passed"))
        .unwrap_or_else(|| panic!("no pytest summary in:\n{}\n{}", out.stdout, out.stderr));
    assert!(
        !summary.contains("skipped") && !summary.contains("deselected"),
        "the suite must run every test: {summary}"
    );
}
