//! Fresh PostgreSQL databases for tests, on the server that
//! `MOTIONCOST_TEST_POSTGRES` names (see `.ci/postgres`): the store's own
//! test helper, included as it is, so that the library's API carries no
//! test code and both test suites share one implementation.

#[path = "../../../src/store/postgres/testing.rs"]
mod testing;

pub use testing::{ENV, fresh_database};

/// Whether [`ENV`] names a server (benches measure PostgreSQL only then).
pub fn available() -> bool {
    std::env::var_os(ENV).is_some_and(|url| !url.is_empty())
}

/// A PostgreSQL cluster of a test's own, to stop and start without
/// touching the server every other test shares: initdb'd in a temporary
/// directory with the binaries and the user `.ci/postgres` found
/// (`MOTIONCOST_TEST_PG_BIN`, `MOTIONCOST_TEST_PG_USER`), on a free port.
pub struct PrivateCluster {
    bin: std::path::PathBuf,
    /// Who runs the server (initdb refuses root); `None`: the caller.
    user: Option<String>,
    dir: tempfile::TempDir,
    port: u16,
}

impl PrivateCluster {
    /// A new cluster, running.
    ///
    /// # Panics
    /// When `.ci/postgres` left no binaries to use, or the cluster does
    /// not start.
    pub fn start() -> Self {
        let bin = std::env::var_os("MOTIONCOST_TEST_PG_BIN")
            .map(std::path::PathBuf::from)
            .expect("MOTIONCOST_TEST_PG_BIN: the PostgreSQL binaries (`source .ci/postgres`)");
        let user = std::env::var("MOTIONCOST_TEST_PG_USER").ok().filter(|_| is_root());
        let dir = tempfile::tempdir().expect("a directory for the cluster");
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("a free port")
            .port();
        let cluster = Self { bin, user, dir, port };
        if let Some(user) = &cluster.user {
            cluster.run(
                std::process::Command::new("chown").args([user.as_str()]).arg(cluster.dir.path()),
            );
        }
        let db = cluster.dir.path().join("db");
        cluster.pg("initdb", |c| c.arg("-D").arg(&db).args(["-A", "trust", "-U", "postgres"]));
        cluster.start_again();
        cluster
    }

    /// The admin URL of the cluster's `postgres` database.
    pub fn url(&self) -> String {
        format!("postgres://postgres@127.0.0.1:{}/postgres", self.port)
    }

    /// Stops the server the way an operator does, `pg_ctl stop -m fast`:
    /// clients are cut off, the last checkpoint is written.
    pub fn stop(&self) {
        let db = self.dir.path().join("db");
        self.pg("pg_ctl", |c| c.arg("-D").arg(&db).args(["-w", "-m", "fast", "stop"]));
    }

    /// Starts the server again on the same data and port, waiting until it
    /// accepts connections.
    pub fn start_again(&self) {
        let (db, log) = (self.dir.path().join("db"), self.dir.path().join("server.log"));
        let options = format!(
            "-p {} -k {} -c listen_addresses=127.0.0.1 -c max_connections=50",
            self.port,
            self.dir.path().display()
        );
        self.pg("pg_ctl", |c| {
            c.arg("-D").arg(&db).arg("-l").arg(&log).args(["-w", "-o", &options, "start"])
        });
    }

    /// Runs binary `name` of the cluster's PostgreSQL, as its user.
    fn pg(
        &self,
        name: &str,
        args: impl FnOnce(&mut std::process::Command) -> &mut std::process::Command,
    ) {
        let program = self.bin.join(name);
        let mut command = match &self.user {
            Some(user) => {
                let mut c = std::process::Command::new("runuser");
                c.args(["-u", user.as_str(), "--"]).arg(&program);
                c
            }
            None => std::process::Command::new(&program),
        };
        command.current_dir(self.dir.path());
        self.run(args(&mut command));
    }

    fn run(&self, command: &mut std::process::Command) {
        let out = command.output().unwrap_or_else(|e| panic!("{command:?}: {e}"));
        let log = std::fs::read_to_string(self.dir.path().join("server.log")).unwrap_or_default();
        assert!(
            out.status.success(),
            "{command:?} failed:\n{}\n{}\n{log}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

impl Drop for PrivateCluster {
    fn drop(&mut self) {
        let db = self.dir.path().join("db");
        let program = self.bin.join("pg_ctl");
        let mut command = match &self.user {
            Some(user) => {
                let mut c = std::process::Command::new("runuser");
                c.args(["-u", user.as_str(), "--"]).arg(&program);
                c
            }
            None => std::process::Command::new(&program),
        };
        let _ = command.arg("-D").arg(&db).args(["-m", "immediate", "stop"]).output();
    }
}

fn is_root() -> bool {
    std::process::Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
}
