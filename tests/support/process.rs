//! The real `motioncost serve` binary as a child process, for what only a
//! process shows: signals, exit codes, `kill -9`.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tonic::transport::Channel;
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::{HealthCheckRequest, health_client::HealthClient};

/// A server process on a free loopback port.
pub struct Served {
    pub child: Child,
    pub url: String,
    /// `ADDR` of the metrics port, with `--metrics-listen`.
    pub metrics: Option<String>,
    /// What it logged after saying where it listens.
    pub log: Arc<Mutex<Vec<String>>>,
}

impl Served {
    /// Starts `serve --no-samples --listen 127.0.0.1:0 --data DATA ARGS…`
    /// and waits until it says where it listens.
    pub fn start(data: &Path, args: &[&str]) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_motioncost"))
            .args(["serve", "--no-samples", "--listen", "127.0.0.1:0", "--data"])
            .arg(data)
            .args(args)
            .env("RUST_LOG", "info")
            .stderr(Stdio::piped())
            .spawn()
            .expect("serve starts");
        let mut lines = BufReader::new(child.stderr.take().expect("stderr")).lines();
        let mut metrics = None;
        let addr = loop {
            let line = lines.next().expect("the server says where it listens").expect("stderr");
            if let Some(addr) = line.strip_prefix("motioncost metrics on ") {
                metrics = Some(addr.to_string());
            } else if let Some(addr) = line.strip_prefix("motioncost listening on ") {
                break addr.to_string();
            }
        };
        let log = Arc::new(Mutex::new(Vec::new()));
        let keep = Arc::clone(&log);
        std::thread::spawn(move || {
            for line in lines.map_while(Result::ok) {
                keep.lock().unwrap().push(line);
            }
        });
        Self { child, url: format!("http://{addr}"), metrics, log }
    }

    /// A channel, once the server reports SERVING (its store open).
    pub async fn connect(&self) -> Channel {
        for _ in 0..400 {
            if let Ok(channel) = Channel::from_shared(self.url.clone()).unwrap().connect().await {
                let mut health = HealthClient::new(channel.clone());
                let check = health.check(HealthCheckRequest { service: String::new() }).await;
                if check.is_ok_and(|r| r.into_inner().status() == ServingStatus::Serving) {
                    return channel;
                }
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        panic!("no server serving at {}", self.url)
    }

    /// Whether a logged line contains `text`.
    pub fn logged(&self, text: &str) -> bool {
        self.log.lock().unwrap().iter().any(|l| l.contains(text))
    }

    /// The log up to the first line containing `text`, once there is one
    /// (waiting at most a minute: the server may log a call after its
    /// client has the answer).
    pub async fn log_until(&self, text: &str) -> Vec<String> {
        for _ in 0..1200 {
            let log = self.log.lock().unwrap().clone();
            if let Some(at) = log.iter().position(|l| l.contains(text)) {
                return log[..=at].to_vec();
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        panic!("nothing logged {text:?}; the log: {:#?}", self.log.lock().unwrap())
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
