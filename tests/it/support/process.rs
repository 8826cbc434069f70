//! The real `motioncost serve` binary as a child process on
//! `127.0.0.1:0`, for what only a process shows: signals, exit codes,
//! start-up messages, surviving `kill -9`, and the server's own memory
//! under load (`/proc/PID/status`).

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use tonic::transport::Channel;

/// `motioncost …` with no token in its environment.
pub fn motioncost(args: &[&str]) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_motioncost"));
    command.args(args).env_remove("MOTIONCOST_TOKEN");
    command
}

/// `motioncost serve` in its own process on a free loopback port, its
/// stderr read line by line.
pub struct Served {
    pub child: Child,
    pub url: String,
    /// What it said so far, up to the last line waited for.
    pub said: Vec<String>,
    lines: mpsc::Receiver<String>,
}

impl Served {
    /// Starts `serve --no-samples --listen 127.0.0.1:0 --data DATA ARGS…`
    /// and waits until it serves (its store open).
    pub fn start(data: &Path, args: &[&str]) -> Self {
        let mut command = motioncost(&["serve", "--no-samples", "--listen", "127.0.0.1:0"]);
        command.arg("--data").arg(data).args(args);
        let mut child =
            command.env("RUST_LOG", "info").stderr(Stdio::piped()).spawn().expect("serve starts");
        let stderr = BufReader::new(child.stderr.take().expect("stderr"));
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            stderr.lines().map_while(Result::ok).try_for_each(|l| tx.send(l))
        });
        let mut served = Self { child, url: String::new(), said: Vec::new(), lines };
        let listening = served.wait_for("motioncost listening on ");
        served.url = listening.replace("motioncost listening on ", "http://");
        // `serve: serving` in text, `"message":"serving"` in JSON.
        served.wait_for("serving");
        served
    }

    /// The next line that contains `text`, keeping the ones before it.
    pub fn wait_for(&mut self, text: &str) -> String {
        loop {
            let line = self.lines.recv_timeout(Duration::from_secs(120)).unwrap_or_else(|e| {
                panic!("the server never said {text:?} ({e}): {:?}", self.said)
            });
            self.said.push(line.clone());
            if line.contains(text) {
                return line;
            }
        }
    }

    /// `ADDR` of the metrics port, with `--metrics-listen`.
    pub fn metrics(&self) -> Option<String> {
        let found = self.said.iter().find_map(|l| l.strip_prefix("motioncost metrics on "));
        found.map(str::to_string)
    }

    /// Whether a line said so far contains `text`.
    pub fn said(&self, text: &str) -> bool {
        self.said.iter().any(|l| l.contains(text))
    }

    pub async fn connect(&self) -> Channel {
        Channel::from_shared(self.url.clone()).unwrap().connect().await.expect("connects")
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// `kill -9`, then reap the process.
    pub fn kill(mut self) {
        self.child.kill().expect("kill -9");
        self.child.wait().expect("reaped");
    }

    /// Resident memory now and at its peak (`VmRSS`, `VmHWM`), MiB.
    pub fn memory_mib(&self) -> Option<(f64, f64)> {
        let pid = self.pid().to_string();
        Some((super::status_mib(&pid, "VmRSS")?, super::status_mib(&pid, "VmHWM")?))
    }

    /// Sends `signal` (a name `kill` knows, e.g. TERM).
    pub fn signal(&self, signal: &str) {
        let sent = Command::new("kill")
            .args([format!("-{signal}"), self.child.id().to_string()])
            .status()
            .expect("kill runs");
        assert!(sent.success(), "kill -{signal}");
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
