//! The Prometheus endpoint: `GET /metrics` in the text format, from the
//! process's recorder, with the engine's numbers sampled at each scrape.
//!
//! We bind the listener ourselves rather than use the exporter crate's
//! own: that one cannot say which port `:0` picked, and sampling on
//! scrape (instead of on a timer) means a scrape always sees the numbers
//! of that moment.

use std::convert::Infallible;
use std::net::SocketAddr;
use std::time::Duration;

use http::header::CONTENT_TYPE;
use http::{HeaderValue, Request, Response, StatusCode};
use http_body_util::Full;
use hyper::body::{Bytes, Incoming};
use hyper::server::conn::http1;
use hyper::service::service_fn;
use hyper_util::rt::TokioIo;
use metrics_exporter_prometheus::{BuildError, PrometheusBuilder, PrometheusHandle};
use tokio::net::TcpListener;

use super::{
    BUILDS_IN_FLIGHT, CACHE_BYTES, CACHE_EVICTIONS, CACHE_HITS, CACHE_MAPS, CACHE_MISSES,
    MAPS_IN_FLIGHT, STORE_BYTES, WORK_OVER_BUDGET, WORK_QUEUED, WORK_REFUSED_PER_CALLER,
    WORK_REJECTED, WORK_RUNNING, describe,
};
use crate::service::engine::Stats;
use crate::service::server::EngineSlot;

/// Histogram buckets, seconds: every histogram we keep is a duration,
/// from a quick unary call (milliseconds) to a large build (minutes).
const SECONDS_BUCKETS: &[f64] = &[
    0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0,
    120.0, 300.0, 600.0,
];

/// How often histogram samples are folded into buckets between scrapes,
/// so that memory stays bounded when nobody scrapes.
const UPKEEP: Duration = Duration::from_secs(5);

#[derive(Debug, thiserror::Error)]
pub enum ObserveError {
    #[error("listening for metrics on {addr}: {source}")]
    Bind { addr: SocketAddr, source: std::io::Error },
    #[error("installing the metrics recorder: {0}")]
    Recorder(#[from] BuildError),
}

/// The process's metrics recorder and the listener scrapes come to.
pub struct Exporter {
    listener: TcpListener,
    handle: PrometheusHandle,
}

impl Exporter {
    /// Binds `addr` and installs the Prometheus recorder for the whole
    /// process, so it must come before the server starts counting calls.
    ///
    /// # Errors
    /// The address cannot be bound, or a recorder is installed already.
    pub async fn bind(addr: SocketAddr) -> Result<Self, ObserveError> {
        let listener =
            TcpListener::bind(addr).await.map_err(|source| ObserveError::Bind { addr, source })?;
        let handle = PrometheusBuilder::new().set_buckets(SECONDS_BUCKETS)?.install_recorder()?;
        describe();
        Ok(Self { listener, handle })
    }

    /// Where scrapes go (the port `:0` picked).
    ///
    /// # Errors
    /// The socket has no local address (it always has, once bound).
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.listener.local_addr()
    }

    /// Answers scrapes until the runtime stops, sampling the engine in
    /// `engines` once it is open.
    pub async fn serve(self, engines: EngineSlot) {
        let upkeep = self.handle.clone();
        tokio::spawn(async move {
            let mut ticks = tokio::time::interval(UPKEEP);
            loop {
                ticks.tick().await;
                upkeep.run_upkeep();
            }
        });
        loop {
            let stream = match self.listener.accept().await {
                Ok((stream, _)) => stream,
                Err(e) => {
                    // Out of file descriptors, say: let some close.
                    tracing::warn!(error = %e, "accepting a metrics scrape");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                    continue;
                }
            };
            let (handle, engines) = (self.handle.clone(), engines.clone());
            let scrape =
                service_fn(move |request| scrape(request, handle.clone(), engines.clone()));
            tokio::spawn(async move {
                if let Err(e) =
                    http1::Builder::new().serve_connection(TokioIo::new(stream), scrape).await
                {
                    tracing::debug!(error = %e, "metrics connection");
                }
            });
        }
    }
}

async fn scrape(
    request: Request<Incoming>,
    handle: PrometheusHandle,
    engines: EngineSlot,
) -> Result<Response<Full<Bytes>>, Infallible> {
    if request.uri().path() != "/metrics" {
        return Ok(reply(StatusCode::NOT_FOUND, "text/plain", "only /metrics is here\n".into()));
    }
    if let Ok(engine) = engines.get() {
        sample(&engine.stats().await);
    }
    // Rendering walks every series.
    let rendered = tokio::task::spawn_blocking(move || handle.render()).await;
    Ok(match rendered {
        Ok(text) => reply(StatusCode::OK, "text/plain; version=0.0.4", text),
        Err(e) => reply(StatusCode::INTERNAL_SERVER_ERROR, "text/plain", format!("{e}\n")),
    })
}

fn reply(status: StatusCode, content_type: &'static str, body: String) -> Response<Full<Bytes>> {
    let mut response = Response::new(Full::new(Bytes::from(body)));
    *response.status_mut() = status;
    response.headers_mut().insert(CONTENT_TYPE, HeaderValue::from_static(content_type));
    response
}

/// Sets the engine's metrics to `stats`.
fn sample(stats: &Stats) {
    use metrics::{counter, gauge};
    counter!(CACHE_HITS).absolute(stats.cache.hits);
    counter!(CACHE_MISSES).absolute(stats.cache.misses);
    counter!(CACHE_EVICTIONS).absolute(stats.cache.evictions);
    gauge!(CACHE_BYTES).set(stats.cache.bytes as f64);
    gauge!(CACHE_MAPS).set(stats.cache.maps as f64);
    gauge!(WORK_RUNNING).set(stats.work_running as f64);
    gauge!(WORK_QUEUED).set(stats.work_waiting as f64);
    counter!(WORK_REJECTED).absolute(stats.work_rejected);
    counter!(WORK_REFUSED_PER_CALLER).absolute(stats.work_refused_per_caller);
    counter!(WORK_OVER_BUDGET).absolute(stats.work_over_budget);
    gauge!(BUILDS_IN_FLIGHT).set(stats.builds_in_flight as f64);
    gauge!(MAPS_IN_FLIGHT).set(stats.maps_in_flight as f64);
    gauge!(STORE_BYTES).set(stats.store_bytes as f64);
}
