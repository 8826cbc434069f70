//! The real `motioncost serve` binary as a child process on free ports:
//! its addresses read from the lines it prints at start, its later stderr
//! lines kept for the test, killed when dropped.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use tonic::transport::Channel;

pub struct Served {
    child: Child,
    /// `http://ADDR` of the gRPC port.
    pub url: String,
    /// `ADDR` of the metrics port, with `--metrics-listen`.
    pub metrics: Option<String>,
    /// Stderr lines after `motioncost listening on`.
    lines: mpsc::Receiver<String>,
}

impl Served {
    /// `motioncost serve --no-samples --listen 127.0.0.1:0 --data DATA
    /// ARGS` at log level `info`.
    pub fn start(data: &std::path::Path, args: &[&str]) -> Self {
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
        let url = loop {
            let line = lines.next().expect("the server says where it listens").expect("stderr");
            if let Some(addr) = line.strip_prefix("motioncost metrics on ") {
                metrics = Some(addr.to_string());
            } else if let Some(addr) = line.strip_prefix("motioncost listening on ") {
                break format!("http://{addr}");
            }
        };
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in lines.map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        Self { child, url, metrics, lines: rx }
    }

    /// A channel, once the server reports SERVING (its store open).
    pub async fn channel(&self) -> Channel {
        use tonic_health::pb::health_check_response::ServingStatus;
        use tonic_health::pb::{HealthCheckRequest, health_client::HealthClient};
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

    /// Stderr lines up to and including the first that `wanted` accepts
    /// (waiting for it, at most a minute).
    pub fn lines_until(&self, wanted: impl Fn(&str) -> bool) -> Vec<String> {
        let mut seen = Vec::new();
        loop {
            let line = self.lines.recv_timeout(Duration::from_secs(60)).unwrap_or_else(|e| {
                panic!("no such line ({e}); the server wrote {seen:#?}");
            });
            let found = wanted(&line);
            seen.push(line);
            if found {
                return seen;
            }
        }
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
