//! Replicas over one PostgreSQL store, on this machine: path-cost
//! answers/s and cost-map requests/s with 1, 2 and 3 servers on one
//! database (in this process, each with its own engine, pool and LRU),
//! and what a map request costs when it misses the LRU and is read from
//! the store, redb against PostgreSQL. On 2 cores the replicas share the
//! same two cores, so they cannot add throughput; what they must not do
//! is add more than a store round trip per miss.
//!
//! Needs `MOTIONCOST_TEST_POSTGRES` (`.ci/postgres` starts a cluster);
//! without it the section says so and is skipped.

use std::time::{Duration, Instant};

use motioncost::digest::Digest;
use motioncost::service::pb::cost_map_service_client::CostMapServiceClient;
use motioncost::store::PgStore;

use super::support::server::{Backend, TestServer, build, put_class, upload_amcs};
use super::support::{sample, sample_clips};
use super::{MAP_CALLS, Row, answer_rates, bench_options, compute_map, percentile_ms};

/// What the replica rows are measured against: nothing, since on one
/// machine's cores replicas show what they cost, not what they scale to.
pub const NO_TARGET: &str = "—";

pub async fn figures(rows: &mut Vec<Row>) {
    if !crate::support::postgres::available() {
        eprintln!("replicas: skipped, set MOTIONCOST_TEST_POSTGRES");
        return;
    }
    let store = Backend::postgres();
    let seed = TestServer::on(&store).await;
    let channel = seed.channel().await;
    let ids = upload_amcs(&channel, &sample("cmu-16/16.asf"), &sample_clips("cmu-16", None)).await;
    put_class(&channel, "soldier", &ids, Vec::new()).await;
    build(&channel, "soldier").await;
    drop(channel);
    seed.stop().await;

    for n in 1..=3 {
        let mut servers = Vec::new();
        for _ in 0..n {
            servers.push(TestServer::start_on(&store, &bench_options()).await);
        }
        let mut channels = Vec::new();
        for s in &servers {
            channels.push(s.channel().await);
        }
        // One stream per replica, all at once; each stream's rate is its
        // best of the runs, and the replicas' rates add up.
        let streams: Vec<_> = channels
            .iter()
            .map(|c| {
                let c = c.clone();
                tokio::spawn(async move { answer_rates(&c).await })
            })
            .collect();
        let mut total = 0.0;
        for s in streams {
            total += s.await.expect("stream").into_iter().fold(0.0, f64::max);
        }
        rows.push(Row {
            figure: format!("path-cost answers/s, {n} replica(s) on PostgreSQL"),
            value: format!("{:.2}M/s", total / 1e6),
            target: NO_TARGET.into(),
            met: true,
            notes: format!("one pipelined stream per replica, batches of {}", super::BATCH),
        });

        let (per_s, first_ms) = map_requests(&channels).await;
        let firsts: Vec<String> = first_ms.iter().map(|ms| format!("{ms:.1}")).collect();
        rows.push(Row {
            figure: format!("cost-map requests/s, {n} replica(s) on PostgreSQL"),
            value: format!("{per_s:.0}/s"),
            target: NO_TARGET.into(),
            met: true,
            notes: format!(
                "{MAP_CALLS} calls of the 100×100 exact map over the replicas; each replica's \
                 first (LRU miss): {} ms",
                firsts.join(", ")
            ),
        });
        drop(channels);
        for s in servers {
            s.stop().await;
        }
    }

    let (redb, _) = miss_ms(&Backend::Redb).await;
    let (postgres, key) = miss_ms(&store).await;
    let Backend::Postgres(url) = store else { unreachable!("a PostgreSQL backend") };
    let (check, read) = miss_round_trips_ms(&url, key).await;
    let added = postgres - redb;
    rows.push(Row {
        figure: "map request missing the LRU, read from the store, p50".into(),
        value: format!("redb {redb:.3} ms, PostgreSQL {postgres:.3} ms"),
        target: "PostgreSQL − redb ≤ the miss's round trips + 0.2 ms".into(),
        met: added <= check + read + 0.2,
        notes: format!(
            "the 100×100 exact map with --cache-mb 0, {MAP_CALLS} calls each; PostgreSQL adds \
             {added:.3} ms a miss; its round trips, p50 of {MAP_CALLS}: the class's version \
             check {check:.3} ms and the map's read {read:.3} ms"
        ),
    });
}

/// p50 ms of the PostgreSQL store calls a map request makes when its map
/// is not in memory: the class's version check, and the map's read.
async fn miss_round_trips_ms(url: &str, key: Digest) -> (f64, f64) {
    let store = PgStore::connect(url, 1).await.expect("PostgreSQL store");
    let (mut checks, mut reads) = (Vec::new(), Vec::new());
    for _ in 0..MAP_CALLS {
        let started = Instant::now();
        assert!(store.class("soldier").await.expect("read").is_some());
        checks.push(started.elapsed());
        let started = Instant::now();
        assert!(store.map(&key).await.expect("read").is_some(), "the map is stored");
        reads.push(started.elapsed());
    }
    (percentile_ms(&mut checks, 0.5), percentile_ms(&mut reads, 0.5))
}

/// Requests/s of the map asked round-robin of the replicas (after it was
/// computed once, by the first), and each replica's first request, ms.
async fn map_requests(channels: &[tonic::transport::Channel]) -> (f64, Vec<f64>) {
    let mut clients: Vec<_> =
        channels.iter().map(|c| CostMapServiceClient::new(c.clone())).collect();
    let mut first_ms = Vec::new();
    for (i, client) in clients.iter_mut().enumerate() {
        let started = Instant::now();
        let map = compute_map(client).await;
        if i > 0 {
            assert!(map.cached, "replica {i} reads the map from the store");
        }
        first_ms.push(started.elapsed().as_secs_f64() * 1e3);
    }
    let started = Instant::now();
    let calls: Vec<_> = clients
        .into_iter()
        .map(|mut client| {
            let share = MAP_CALLS / channels.len();
            tokio::spawn(async move {
                for _ in 0..share {
                    assert!(compute_map(&mut client).await.cached);
                }
                share
            })
        })
        .collect();
    let mut done = 0;
    for c in calls {
        done += c.await.expect("calls");
    }
    (done as f64 / started.elapsed().as_secs_f64(), first_ms)
}

/// p50 ms of a stored map's request with no LRU (every call reads and
/// decodes it from the store), and the map's key.
async fn miss_ms(store: &Backend) -> (f64, Digest) {
    let temp = tempfile::tempdir().expect("temporary directory");
    let mut config = store.config(temp.path());
    config.cache_bytes = 0;
    let server = TestServer::start_with_options(config, &bench_options()).await;
    let channel = server.channel().await;
    if matches!(store, Backend::Redb) {
        let ids =
            upload_amcs(&channel, &sample("cmu-16/16.asf"), &sample_clips("cmu-16", None)).await;
        put_class(&channel, "soldier", &ids, Vec::new()).await;
        build(&channel, "soldier").await;
    }
    let mut client = CostMapServiceClient::new(channel.clone());
    let first = compute_map(&mut client).await;
    let key = Digest::from_hex(&first.cache_key).expect("a hex key");
    let mut times: Vec<Duration> = Vec::with_capacity(MAP_CALLS);
    for _ in 0..MAP_CALLS {
        let started = Instant::now();
        assert!(compute_map(&mut client).await.cached, "from the store");
        times.push(started.elapsed());
    }
    drop((client, channel));
    server.stop().await;
    (percentile_ms(&mut times, 0.5), key)
}
