//! `motioncost serve`: the service on a port, with the store under
//! `--data`, or in PostgreSQL (`--store`) shared with other replicas. On an
//! empty store it first imports the bundled samples and
//! builds the classes `soldier` (walk, run; variant `wounded`), `sneaker`
//! and `forward`, so that a fresh server answers queries at once.
//!
//! Without `--tokens` anyone who can connect may do anything, so the
//! server then listens on loopback only; with it, SIGHUP re-reads the file.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Weak};
use std::time::Duration;

use anyhow::{Context, bail};
use clap::{Args, ValueEnum};

use super::sample_clips;
use super::serve_options::{self, LimitArgs, TlsArgs};
use motioncost::mocap::files::{find_skeleton, sidecar_path};
use motioncost::mocap::{ClipFormat, LengthUnit};
use motioncost::service::engine::Upload;
use motioncost::service::observe::Exporter;
use motioncost::service::{Account, CallerId, Config, Engine, Tokens};
use motioncost::store::{
    BuildSettings, ClassClip, ClassDefinition, EditRecord, PgStore, ThresholdSetting, VariantRecord,
};

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Directory of the embedded store (created if missing).
    #[arg(long, default_value = "motioncost-data")]
    pub data: PathBuf,
    /// A PostgreSQL store shared with other replicas
    /// (`postgres://USER:PASSWORD@HOST:PORT/DB`), instead of the embedded
    /// one under `--data`. Give it in the environment, not the command
    /// line, to keep the password out of `ps`.
    #[arg(long, env = "MOTIONCOST_STORE", value_name = "URL", hide_env_values = true)]
    pub store: Option<String>,
    /// PEM CA certificates the PostgreSQL server's certificate must chain
    /// to, beside the system's roots (with `sslmode=require` in `--store`).
    #[arg(long, value_name = "FILE")]
    pub store_ca: Option<PathBuf>,
    /// Connections to the PostgreSQL store.
    #[arg(long, default_value_t = 8)]
    pub store_pool: usize,
    /// Seconds a replica's claim on a graph build or cost map lasts unless
    /// renewed (every third of it, while the work runs): how long work
    /// whose replica died waits before another takes it over.
    #[arg(long, default_value_t = 10.0)]
    pub lease_s: f64,
    /// Address to listen on (port 0 picks a free one).
    #[arg(long, default_value = "127.0.0.1:50051")]
    pub listen: SocketAddr,
    /// Also serve gRPC health alone, in plaintext, here (for Kubernetes
    /// probes when the main port speaks TLS).
    #[arg(long)]
    pub health_listen: Option<SocketAddr>,
    /// Do not import the bundled samples into an empty store.
    #[arg(long)]
    pub no_samples: bool,
    /// Memory for cached cost maps, MiB.
    #[arg(long, default_value_t = 256)]
    pub cache_mb: usize,
    /// Memory for the store's page cache, MiB.
    #[arg(long, default_value_t = 64)]
    pub store_cache_mb: usize,
    /// Heavy work (parsing, graph builds, cost maps) running at once
    /// (default: one per core).
    #[arg(long)]
    pub work_threads: Option<usize>,
    /// Bearer tokens and their roles (`motioncost token add` writes it);
    /// re-read on SIGHUP. Without it, only loopback addresses may listen.
    #[arg(long, value_name = "FILE")]
    pub tokens: Option<PathBuf>,
    /// Seconds open calls get to finish after SIGTERM or ctrl-c, before
    /// work still running is cancelled.
    #[arg(long, default_value_t = 10.0)]
    pub grace_s: f64,
    #[command(flatten)]
    pub tls: TlsArgs,
    #[command(flatten)]
    pub limits: LimitArgs,
    #[command(flatten)]
    pub dis: super::dis::DisServeArgs,
    /// Serve Prometheus metrics at http://ADDR/metrics (port 0 picks a
    /// free one).
    #[arg(long, value_name = "ADDR")]
    pub metrics_listen: Option<SocketAddr>,
    /// How log lines look on stderr.
    #[arg(long, value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LogFormat {
    /// For people.
    Text,
    /// One JSON object a line, for log collectors.
    Json,
}

pub fn run(args: &ServeArgs) -> anyhow::Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let engine = runtime.block_on(serve(args))?;
    // Dropping the runtime drops the calls the grace period cut, and with
    // them the last handles on the engine; blocking work was cancelled and
    // stops within a check.
    runtime.shutdown_timeout(Duration::from_millis(500));
    if engine.upgrade().is_some() {
        tracing::warn!("work still held the store at exit; it recovers on the next start");
    } else {
        tracing::info!("store closed");
    }
    Ok(())
}

/// Serves until SIGTERM or ctrl-c, then shuts down in order; returns a
/// weak handle on the engine, to tell whether the store closed.
async fn serve(args: &ServeArgs) -> anyhow::Result<Weak<Engine>> {
    let grace = serve_options::seconds("--grace-s", args.grace_s)?;
    let mut options = args.limits.options(&args.tls)?;
    options.auth = load_tokens(args)?;
    let dis = args.dis.config()?;
    let mut config = Config::new(&args.data);
    if let Some(url) = &args.store {
        if !(url.starts_with("postgres://") || url.starts_with("postgresql://")) {
            bail!("--store {}: only postgres:// URLs are known", PgStore::redact(url));
        }
        config.store.postgres = Some(url.clone());
    }
    if let Some(ca) = &args.store_ca {
        if config.store.postgres.is_none() {
            bail!("--store-ca {}: only with a PostgreSQL --store", ca.display());
        }
        config.store.postgres_ca = Some(ca.clone());
    }
    if args.store_pool == 0 {
        bail!("--store-pool must be at least 1");
    }
    config.store.pool = args.store_pool;
    config.lease = serve_options::seconds("--lease-s", args.lease_s)?;
    config.cache_bytes = args.cache_mb.saturating_mul(1 << 20);
    config.store.cache_bytes = args.store_cache_mb.saturating_mul(1 << 20);
    if let Some(threads) = args.work_threads {
        config.work_threads = threads;
    }
    args.limits.apply(&mut config)?;
    // Before the server starts, so that its first calls are counted.
    let exporter = match args.metrics_listen {
        Some(addr) => Some(Exporter::bind(addr).await?),
        None => None,
    };
    // After the recorder, so that its counters are the exporter's; held
    // until the server stops.
    let gateway = match dis {
        Some(config) => Some(super::dis::bind(config).await?),
        None => None,
    };
    options.entities = gateway.as_ref().map(|g| g.entities().clone());
    let listener = tokio::net::TcpListener::bind(args.listen)
        .await
        .with_context(|| format!("listening on {}", args.listen))?;
    let addr = listener.local_addr()?;
    let mut running =
        motioncost::service::start(listener, &options).await.context("starting the server")?;
    if let Some(health_addr) = args.health_listen {
        let health = tokio::net::TcpListener::bind(health_addr)
            .await
            .with_context(|| format!("listening on {health_addr} for health"))?;
        eprintln!("motioncost health on {}", health.local_addr()?);
        running.serve_health(health);
    }
    if let Some(exporter) = exporter {
        eprintln!("motioncost metrics on {}", exporter.local_addr()?);
        tokio::spawn(exporter.serve(running.engines()));
    }
    let scheme = if args.tls.enabled() { "https" } else { "http" };
    eprintln!("motioncost listening on {addr}");
    let store = match &args.store {
        Some(url) => PgStore::redact(url),
        None => args.data.display().to_string(),
    };
    tracing::info!(%addr, scheme, %store, "listening");
    let stop = shutdown_signal();
    tokio::pin!(stop);
    let engine = tokio::select! {
        opened = open(&config, args.no_samples) => Arc::new(opened?),
        () = &mut stop => {
            running.shutdown(grace).await?;
            return Ok(Weak::new());
        }
    };
    running.ready(Arc::clone(&engine)).await;
    tracing::info!(replica = engine.replica(), "serving");
    tokio::select! {
        failed = running.failed() => failed?,
        () = &mut stop => {
            tracing::info!(grace_s = args.grace_s, "shutting down");
            running.shutdown(grace).await?;
        }
    }
    drop(gateway);
    tracing::info!("stopped");
    Ok(Arc::downgrade(&engine))
}

/// Opens the store and the engine on it, importing the samples into an
/// empty one.
async fn open(config: &Config, no_samples: bool) -> anyhow::Result<Engine> {
    let opening = |e: &dyn std::fmt::Display| {
        anyhow::anyhow!("opening the store at {}: {e}", config.store.location())
    };
    let store = config.store.open().await.map_err(|e| opening(&e))?;
    let engine = Engine::new(store, config).await.map_err(|e| opening(&e))?;
    if !no_samples && engine.classes().await?.is_empty() {
        import_samples(&engine).await.context("importing the bundled samples")?;
    }
    Ok(engine)
}

/// The `--tokens` file, reloaded on SIGHUP from now on; without one, the
/// refusal of a non-loopback `--listen`.
fn load_tokens(args: &ServeArgs) -> anyhow::Result<Option<Tokens>> {
    let Some(path) = &args.tokens else {
        if !args.listen.ip().is_loopback() {
            bail!(
                "--listen {} is reachable from other machines, which needs --tokens FILE \
                 (create one with `motioncost token add`)",
                args.listen
            );
        }
        eprintln!("auth is off (no --tokens): only this machine can connect");
        tracing::warn!("auth is off (no --tokens): only this machine can connect");
        return Ok(None);
    };
    let tokens = Tokens::load(path)?;
    let counts = tokens.counts();
    eprintln!("auth is on: {counts} tokens from {}", path.display());
    tracing::info!(%counts, file = %path.display(), "tokens loaded");
    if counts.total() == 0 {
        tracing::warn!("no tokens: every call but health and reflection is refused");
    }
    reload_on_hangup(&tokens)?;
    Ok(Some(tokens))
}

/// Re-reads the tokens on every SIGHUP; a bad file keeps the tokens in use.
/// The handler is in place before the server starts, since SIGHUP's default
/// action would end the process.
#[cfg(unix)]
fn reload_on_hangup(tokens: &Tokens) -> anyhow::Result<()> {
    use tokio::signal::unix::{SignalKind, signal};
    let mut hangups = signal(SignalKind::hangup()).context("listening for SIGHUP")?;
    let tokens = tokens.clone();
    tokio::spawn(async move {
        while hangups.recv().await.is_some() {
            // A few lines of text: reading them here holds the runtime
            // thread for microseconds, not worth a blocking task.
            match tokens.reload() {
                Ok(counts) => tracing::info!(%counts, "tokens reloaded"),
                Err(e) => {
                    tracing::error!(error = %e, "tokens not reloaded; the previous ones stay")
                }
            }
        }
    });
    Ok(())
}

#[cfg(not(unix))]
fn reload_on_hangup(_: &Tokens) -> anyhow::Result<()> {
    Ok(())
}

/// Ctrl-C or SIGTERM.
async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {},
        () = term => {},
    }
}

/// The sample classes: name, sample folder, behaviors, variants.
fn sample_classes() -> Vec<(&'static str, &'static str, Vec<VariantRecord>)> {
    let wounded = VariantRecord {
        name: "wounded".into(),
        edits: vec![EditRecord::DisableBehavior("run".into()), EditRecord::MaxSpeed(1.6)],
    };
    vec![
        ("soldier", "cmu-16", vec![wounded]),
        ("sneaker", "cmu-17-sneak", Vec::new()),
        ("forward", "cmu-06-dribble", Vec::new()),
    ]
}

async fn import_samples(engine: &Engine) -> anyhow::Result<()> {
    let account = engine.account(CallerId::Server);
    for (class, folder, variants) in sample_classes() {
        let mut clips = Vec::new();
        for path in sample_clips(folder, None)? {
            let id = upload_file(engine, &account, &path).await?;
            clips.push(ClassClip { clip_id: id, labels: Vec::new() });
        }
        let definition = ClassDefinition {
            name: class.into(),
            clips,
            build: BuildSettings {
                fps: 30.0,
                window: 10,
                threshold: ThresholdSetting::Percentile(
                    motioncost::graph::build::DEFAULT_PERCENTILE,
                ),
                // Mirrors took the held-out walks' and runs' violations
                // to none (README, "Mirrored capture").
                mirror: true,
                // The samples keep the paper's agents, who never tire.
                endurance: None,
            },
            variants,
            arrival_spread_s: motioncost::costmap::reach::DEFAULT_SPREAD_S,
        };
        let stored = engine.put_class(&account, definition).await;
        stored.map_err(|e| anyhow::anyhow!("class {class}: {e}"))?;
        let job = engine.build(&account, class, false).await.map_err(|e| anyhow::anyhow!("{e}"))?;
        let built = job.finished().await.map_err(|e| anyhow::anyhow!("building {class}: {e}"))?;
        tracing::info!(class, version = built.version, "sample class built");
    }
    Ok(())
}

/// Uploads a sample clip (and, for AMC, the skeleton beside it: see
/// [`find_skeleton`]) with its `.labels` sidecar; returns the clip's id.
async fn upload_file(engine: &Engine, account: &Account, path: &Path) -> anyhow::Result<String> {
    let extension = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    let format = match ClipFormat::from_extension(extension) {
        Some(format @ (ClipFormat::Bvh | ClipFormat::Amc)) => format,
        _ => bail!("{}: not a .bvh or .amc clip", path.display()),
    };
    let skeleton_id = match format {
        ClipFormat::Amc => {
            let Some(asf) = find_skeleton(path) else {
                bail!("{}: no skeleton beside it", path.display());
            };
            Some(upload(engine, account, &asf, ClipFormat::Asf, None).await?)
        }
        _ => None,
    };
    upload(engine, account, path, format, skeleton_id).await
}

async fn upload(
    engine: &Engine,
    account: &Account,
    path: &Path,
    format: ClipFormat,
    skeleton_id: Option<String>,
) -> anyhow::Result<String> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let label_ranges = std::fs::read_to_string(sidecar_path(path)).unwrap_or_default();
    let upload = Upload {
        name: path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
        format,
        unit: LengthUnit::Auto,
        unit_text: "auto".into(),
        skeleton_id,
        labels: Vec::new(),
        label_ranges,
        amc_fps: None,
        accept_implausible: false,
    };
    let (record, _) = engine
        .upload(account, upload, bytes)
        .await
        .with_context(|| format!("uploading {}", path.display()))?;
    Ok(record.id)
}
