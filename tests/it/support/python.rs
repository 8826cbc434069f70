//! Python for the tests of the Python package (`clients/python`): an
//! interpreter with the package installed, and scripts run under it with a
//! time limit.
//!
//! The tests bring their own Python packages: a virtual environment under
//! `target/python` (made once with `python3 -m venv`, made again when
//! `clients/python/requirements.txt` changes) with those pinned
//! requirements from PyPI, so that `cargo test` passes on a machine whose
//! Python has no packages. `MOTIONCOST_PYTHON` names an interpreter that
//! already has them instead (a virtual environment's: the package is
//! installed into it). The package itself is built and installed into the
//! interpreter once per test run (its build hook generates the stubs from
//! `proto/`), so the tests always run today's sources. Nothing here skips:
//! without a Python it fails and says what is missing.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn package_dir() -> PathBuf {
    repo().join("clients/python")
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

/// The interpreter the Python tests run: `MOTIONCOST_PYTHON`, or the
/// tests' own virtual environment, made and filled on first use; the
/// `motioncost` package freshly installed into it. Blocks (call it off
/// the runtime's threads); every caller in the process shares one setup.
pub fn python() -> &'static Path {
    static PYTHON: OnceLock<PathBuf> = OnceLock::new();
    PYTHON.get_or_init(|| {
        let python = environment();
        require_requirements(&python);
        install_package(&python);
        python
    })
}

/// `MOTIONCOST_PYTHON`, or the virtual environment with the requirements.
fn environment() -> PathBuf {
    if let Some(given) = std::env::var_os("MOTIONCOST_PYTHON") {
        return PathBuf::from(given);
    }
    virtual_env("python", &package_dir().join("requirements.txt"), &[])
}

/// The interpreter of the virtual environment `target/NAME`, filled from
/// the `requirements` file and then by `pip install` of each of `extra`'s
/// argument lists; made on first use, and made again when what it would
/// install changes. Blocks.
pub fn virtual_env(name: &str, requirements: &Path, extra: &[&[&str]]) -> PathBuf {
    let target =
        std::env::var_os("CARGO_TARGET_DIR").map_or_else(|| repo().join("target"), PathBuf::from);
    let venv = target.join(name);
    let interpreter = venv.join("bin/python");
    let shown = requirements.strip_prefix(repo()).unwrap_or(requirements).display().to_string();
    let mut wanted =
        std::fs::read_to_string(requirements).unwrap_or_else(|e| panic!("reading {shown}: {e}"));
    for args in extra {
        wanted.push_str(&format!("{}\n", args.join(" ")));
    }
    // What the environment was filled from, written last: an environment
    // cut short by a failed install is made again.
    let stamp = venv.join("requirements.txt");
    if std::fs::read_to_string(&stamp).ok().as_deref() == Some(wanted.as_str()) {
        return interpreter;
    }
    let _ = std::fs::remove_dir_all(&venv);
    let system = std::env::var("PYTHON").unwrap_or_else(|_| "python3".into());
    run_or_panic(
        Command::new(&system).args(["-m", "venv"]).arg(&venv),
        &format!("making a virtual environment with `{system} -m venv` (Python 3.11+ with venv)"),
    );
    let pip = || {
        let mut c = Command::new(&interpreter);
        c.args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check"]);
        c
    };
    run_or_panic(pip().arg("-r").arg(requirements), &format!("installing {shown} from PyPI"));
    for args in extra {
        run_or_panic(pip().args(*args), &format!("installing {} from PyPI", args.join(" ")));
    }
    std::fs::write(&stamp, wanted).expect("writing the environment's stamp");
    interpreter
}

/// Fails, with what is missing, unless the interpreter imports what the
/// package's build and tests need.
fn require_requirements(python: &Path) {
    let imports = "import grpc, grpc_tools, numpy, google.protobuf, google.rpc.status_pb2, \
                   setuptools, pytest";
    let output = Command::new(python)
        .args(["-c", imports])
        .output()
        .unwrap_or_else(|e| panic!("the Python tests need `{}`: {e}", python.display()));
    assert!(
        output.status.success(),
        "`{}` lacks a package of clients/python/requirements.txt:\n{}",
        python.display(),
        String::from_utf8_lossy(&output.stderr)
    );
}

/// Builds and installs `clients/python` with the environment's own
/// setuptools and grpcio-tools (no download, no build environment of its
/// own), replacing any earlier install.
fn install_package(python: &Path) {
    run_or_panic(
        Command::new(python)
            .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check"])
            .args(["--no-build-isolation", "--no-deps", "--no-index", "--force-reinstall"])
            .arg(package_dir()),
        "building and installing clients/python (python3 -m pip install ./clients/python)",
    );
}

/// What a script printed, and whether it succeeded.
pub struct Run {
    pub success: bool,
    pub stdout: String,
    pub stderr: String,
}

/// Runs `python ARGS…` in `dir` with `env` added, killed after `timeout`
/// (which fails the test). Blocks: call it off the runtime's threads.
pub fn run(
    python: &Path,
    args: &[&str],
    dir: &Path,
    env: &[(&str, &Path)],
    timeout: Duration,
) -> Run {
    let mut command = Command::new(python);
    command.args(args).current_dir(dir).env("PYTHONDONTWRITEBYTECODE", "1");
    for (key, value) in env {
        command.env(key, value);
    }
    let mut child = command
        .env_remove("MOTIONCOST_TOKEN")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{} {args:?}: {e}", python.display()));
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
        if let Some(status) = child.try_wait().expect("waiting for Python") {
            break Some(status);
        }
        if began.elapsed() > timeout {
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
        "python {args:?} ran past {timeout:?}:\n{}\n{}",
        run.stdout,
        run.stderr
    );
    run
}
