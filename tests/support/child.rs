//! The real `motioncost` binary as a child process on `127.0.0.1:0`, for
//! what an in-process server cannot show: surviving `kill -9`, and the
//! server's own memory under load (`/proc/PID/status`).

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use tonic::transport::Channel;

use super::client::{Client, Metadata};

/// A `motioncost serve` process; killed (and reaped) when dropped.
pub struct ChildServer {
    child: Child,
    url: String,
}

impl ChildServer {
    /// Starts `motioncost serve` on a free port over the store in `data`,
    /// and waits until it says where it listens (its store may still be
    /// opening: [`ChildServer::channel`] waits for that).
    pub fn spawn(data: &Path) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_motioncost"))
            .args(["serve", "--no-samples", "--listen", "127.0.0.1:0", "--data"])
            .arg(data)
            .env("RUST_LOG", "warn")
            .stderr(Stdio::piped())
            .spawn()
            .expect("serve starts");
        let mut lines = BufReader::new(child.stderr.take().expect("stderr")).lines();
        let addr = lines
            .by_ref()
            .map_while(Result::ok)
            .find_map(|l| l.strip_prefix("motioncost listening on ").map(str::to_string))
            .expect("the server says where it listens");
        // Keep draining its log, so that a chatty server never blocks on a
        // full pipe.
        std::thread::spawn(move || lines.for_each(drop));
        Self { child, url: format!("http://{addr}") }
    }

    pub fn url(&self) -> &str {
        &self.url
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// A channel once health reports SERVING (the store open).
    pub async fn channel(&self) -> Channel {
        for _ in 0..400 {
            let endpoint = Channel::from_shared(self.url.clone()).expect("url");
            if let Ok(channel) = endpoint.connect().await
                && Client::new(channel.clone(), Metadata::default()).serving().await
            {
                return channel;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        panic!("no server serving at {}", self.url)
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
}

impl Drop for ChildServer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
