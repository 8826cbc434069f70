//! The Python client (`clients/python/example.py`) against a live in-process
//! server: the proto alone makes a working client in another language.
//!
//! The test brings its own Python packages: a virtual environment under
//! `target/python` (made once with `python3 -m venv`, refreshed when
//! `clients/python/requirements.txt` changes) with those requirements
//! installed from PyPI, so that `cargo test` passes on a machine whose
//! Python has no packages. `MOTIONCOST_PYTHON` names an interpreter that
//! already has them instead. It never skips: without a Python it fails and
//! says what is missing.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::support::server::TestServer;

/// The example uploads, builds a graph of two clips and answers 10,000
/// queries; a debug-free test build does that in well under a minute.
const EXAMPLE_TIMEOUT: Duration = Duration::from_secs(600);

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Runs `command`, panicking with its output unless it succeeds.
fn run_or_panic(command: &mut Command, what: &str) {
    let output = command.output().unwrap_or_else(|e| panic!("{what}: {e}"));
    assert!(
        output.status.success(),
        "{what} failed:\n{}\n{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
}

/// The interpreter to run the example with: `MOTIONCOST_PYTHON`, or the
/// test's own virtual environment, made and filled on first use.
fn python() -> PathBuf {
    if let Some(given) = std::env::var_os("MOTIONCOST_PYTHON") {
        return PathBuf::from(given);
    }
    let target =
        std::env::var_os("CARGO_TARGET_DIR").map_or_else(|| repo().join("target"), PathBuf::from);
    let venv = target.join("python");
    let interpreter = venv.join("bin/python");
    let requirements = std::fs::read_to_string(repo().join("clients/python/requirements.txt"))
        .expect("clients/python/requirements.txt");
    // The requirements the environment was filled from, written last: an
    // environment cut short by a failed install is made again.
    let stamp = venv.join("requirements.txt");
    if std::fs::read_to_string(&stamp).ok().as_deref() == Some(requirements.as_str()) {
        return interpreter;
    }
    let _ = std::fs::remove_dir_all(&venv);
    let system = std::env::var("PYTHON").unwrap_or_else(|_| "python3".into());
    run_or_panic(
        Command::new(&system).args(["-m", "venv"]).arg(&venv),
        &format!("making a virtual environment with `{system} -m venv` (Python 3.11+ with venv)"),
    );
    run_or_panic(
        Command::new(&interpreter)
            .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check", "-r"])
            .arg(repo().join("clients/python/requirements.txt")),
        "installing clients/python/requirements.txt from PyPI",
    );
    std::fs::write(&stamp, requirements).expect("writing the environment's stamp");
    interpreter
}

/// Fails, with what is missing, unless the interpreter imports the
/// client's packages.
fn require_python_packages(python: &Path) {
    let output = Command::new(python)
        .args(["-c", "import grpc, grpc_tools, numpy, google.protobuf"])
        .output()
        .unwrap_or_else(|e| panic!("the Python client test needs `{}`: {e}", python.display()));
    assert!(
        output.status.success(),
        "`{}` lacks grpcio, grpcio-tools, protobuf or numpy (clients/python/requirements.txt):\n{}",
        python.display(),
        String::from_utf8_lossy(&output.stderr)
    );
}

struct Run {
    success: bool,
    stdout: String,
    stderr: String,
}

/// Runs `example.py --server ADDR`, killed after `EXAMPLE_TIMEOUT`. Blocks:
/// call it off the server's runtime threads.
fn run_example(python: &Path, server: &str) -> Run {
    let script = repo().join("clients/python/example.py");
    let mut child = Command::new(python)
        .arg(&script)
        .args(["--server", server])
        .current_dir(repo())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{} {}: {e}", python.display(), script.display()));
    let drain = |mut pipe: Box<dyn Read + Send>| {
        std::thread::spawn(move || {
            let mut text = String::new();
            pipe.read_to_string(&mut text).map(|_| text).unwrap_or_default()
        })
    };
    let stdout = drain(Box::new(child.stdout.take().expect("piped stdout")));
    let stderr = drain(Box::new(child.stderr.take().expect("piped stderr")));
    let began = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().expect("waiting for example.py") {
            break Some(status);
        }
        if began.elapsed() > EXAMPLE_TIMEOUT {
            child.kill().ok();
            child.wait().ok();
            break None;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let run = Run {
        success: status.is_some_and(|s| s.success()),
        stdout: stdout.join().expect("stdout reader"),
        stderr: stderr.join().expect("stderr reader"),
    };
    assert!(
        status.is_some(),
        "example.py ran past {EXAMPLE_TIMEOUT:?}:\n{}\n{}",
        run.stdout,
        run.stderr
    );
    run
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
    require_python_packages(&python);
    let server = TestServer::start().await;
    let addr = server.addr().to_string();
    assert!(Path::new(&repo().join("samples/cmu-16/16.asf")).is_file());

    let first = {
        let (python, addr) = (python.clone(), addr.clone());
        tokio::task::spawn_blocking(move || run_example(&python, &addr))
            .await
            .expect("example thread")
    };
    // Shown with `cargo test --test python_client -- --nocapture`.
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
        let (python, addr) = (python.clone(), addr.clone());
        tokio::task::spawn_blocking(move || run_example(&python, &addr))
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
