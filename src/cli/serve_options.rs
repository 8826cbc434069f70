//! `motioncost serve`'s limits and TLS flags, and how they become the
//! server's [`Options`] and the engine's [`Config`]. Each limit has a
//! default that suits one server on a shared network; the README's
//! operator section says what each protects.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, bail};
use clap::Args;

use motioncost::service::engine::{DEFAULT_MAX_HEAVY_PER_CALLER, DEFAULT_MAX_REQUEST_WORK};
use motioncost::service::stream::StreamLimits;
use motioncost::service::{Config, Options};
use tonic::transport::{Certificate, Identity, ServerTlsConfig};

const MIB: u64 = 1 << 20;

#[derive(Debug, Args)]
pub struct LimitArgs {
    /// Largest gRPC message either way, MiB.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u64).range(1..=2047))]
    pub max_message_mb: u64,
    /// Largest clip upload, MiB.
    #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u64).range(1..=1 << 20))]
    pub max_clip_mb: u64,
    /// Largest sum of one class's clip sizes, MiB.
    #[arg(long, default_value_t = 2048, value_parser = clap::value_parser!(u64).range(1..=1 << 30))]
    pub max_class_mb: u64,
    /// Most batches a second on one path-cost or reach-first stream (a
    /// second's worth may come at once).
    #[arg(long, default_value_t = 2000.0)]
    pub stream_batches_per_s: f64,
    /// Calls open at once on one connection (HTTP/2 streams).
    #[arg(long, default_value_t = 128, value_parser = clap::value_parser!(u32).range(1..))]
    pub max_streams_per_connection: u32,
    /// Builds, maps and uploads waiting for a worker; past it calls get
    /// RESOURCE_EXHAUSTED at once.
    #[arg(long, default_value_t = 64)]
    pub queue_depth: usize,
    /// Builds, maps and uploads one caller (a token; without --tokens, a
    /// peer address) may have running or waiting at once; past it its
    /// calls get RESOURCE_EXHAUSTED at once. However many it has, one
    /// caller's work runs on every worker but one.
    #[arg(
        long,
        default_value_t = DEFAULT_MAX_HEAVY_PER_CALLER,
        value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..)
    )]
    pub max_heavy_per_caller: usize,
    /// Work one request's maps may cost together, in units of about one
    /// state the exact search expands (the README says what each algorithm
    /// charges); past it the request gets RESOURCE_EXHAUSTED.
    #[arg(
        long,
        default_value_t = DEFAULT_MAX_REQUEST_WORK,
        value_parser = clap::value_parser!(u64).range(1..)
    )]
    pub max_request_work: u64,
    /// Memory one cost-map request may use, MiB.
    #[arg(long, default_value_t = 2048, value_parser = clap::value_parser!(u64).range(1..=1 << 30))]
    pub map_memory_mb: u64,
    /// Longest silence on a client's stream, seconds.
    #[arg(long, default_value_t = 60.0)]
    pub idle_timeout_s: f64,
    /// Longest an upload may take, seconds.
    #[arg(long, default_value_t = 600.0)]
    pub upload_timeout_s: f64,
}

#[derive(Debug, Args)]
pub struct TlsArgs {
    /// The server's certificate chain (PEM); with --tls-key, serves TLS.
    #[arg(long, requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// The server's private key (PEM).
    #[arg(long, requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// Clients must present a certificate this CA (PEM) signed: mutual TLS.
    #[arg(long, requires = "tls_cert")]
    pub tls_client_ca: Option<PathBuf>,
}

/// A positive, finite number of seconds as a duration.
pub fn seconds(flag: &str, value: f64) -> anyhow::Result<Duration> {
    if value.is_nan() || value <= 0.0 {
        bail!("{flag} {value}: must be a positive number of seconds");
    }
    Duration::try_from_secs_f64(value).with_context(|| format!("{flag} {value}: too long"))
}

impl LimitArgs {
    /// The server's options for these limits.
    pub fn options(&self, tls: &TlsArgs) -> anyhow::Result<Options> {
        let rate = self.stream_batches_per_s;
        if !(rate >= 1.0 && rate.is_finite()) {
            bail!("--stream-batches-per-s {rate}: must be at least 1");
        }
        Ok(Options {
            max_message_bytes: usize::try_from(self.max_message_mb * MIB)?,
            max_upload_bytes: self.max_clip_mb * MIB,
            upload_timeout: seconds("--upload-timeout-s", self.upload_timeout_s)?,
            stream: StreamLimits {
                idle: seconds("--idle-timeout-s", self.idle_timeout_s)?,
                messages_per_s: rate,
            },
            max_streams_per_connection: self.max_streams_per_connection,
            tls: tls.config()?,
            auth: None,
            entities: None,
        })
    }

    /// Sets the engine's limits in `config`.
    pub fn apply(&self, config: &mut Config) -> anyhow::Result<()> {
        config.queue_depth = self.queue_depth;
        config.max_heavy_per_caller = self.max_heavy_per_caller;
        config.max_request_work = self.max_request_work;
        config.map_limits.memory_bytes = usize::try_from(self.map_memory_mb * MIB)?;
        config.max_class_bytes = self.max_class_mb * MIB;
        Ok(())
    }
}

impl TlsArgs {
    fn config(&self) -> anyhow::Result<Option<ServerTlsConfig>> {
        let (Some(cert), Some(key)) = (&self.tls_cert, &self.tls_key) else { return Ok(None) };
        let identity = Identity::from_pem(read(cert)?, read(key)?);
        let mut config = ServerTlsConfig::new().identity(identity);
        if let Some(ca) = &self.tls_client_ca {
            config = config.client_ca_root(Certificate::from_pem(read(ca)?));
        }
        Ok(Some(config))
    }

    pub fn enabled(&self) -> bool {
        self.tls_cert.is_some()
    }
}

fn read(path: &PathBuf) -> anyhow::Result<Vec<u8>> {
    std::fs::read(path).with_context(|| format!("reading {}", path.display()))
}
