//! Several servers on one PostgreSQL database answer as one: what one
//! stores the others serve, identical work asked of several is done once,
//! a class change is seen at the next request, and work whose replica was
//! killed is finished by another; and a PostgreSQL restart under them is
//! ridden out. Servers run in this process (so their work counts can be
//! read) except where one must die by `kill -9`. Each test is ignored
//! without `MOTIONCOST_TEST_POSTGRES`.

use std::process::Command;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use crate::support::postgres::PrivateCluster;
use crate::support::process::Served;
use crate::support::server::{
    Backend, TestServer, build, put_class, slow_map_options, upload_amcs,
};
use crate::support::{sample, sample_clips};
use motioncost::service::pb::{
    self, cost_map_service_client::CostMapServiceClient, graph_service_client::GraphServiceClient,
    query_service_client::QueryServiceClient,
};
use tonic::Code;
use tonic::transport::Channel;

/// `n` servers on one fresh database.
async fn replicas(n: usize) -> (Backend, Vec<TestServer>) {
    let store = Backend::postgres();
    let mut servers = Vec::new();
    for _ in 0..n {
        servers.push(TestServer::on(&store).await);
    }
    (store, servers)
}

async fn upload_walks(channel: &Channel) -> Vec<String> {
    upload_amcs(channel, &sample("cmu-16/16.asf"), &sample_clips("cmu-16", Some("walk"))).await
}

fn walk() -> pb::ModelRef {
    pb::ModelRef { class_name: "walker".into(), variant: String::new(), behavior: "walk".into() }
}

fn map_request(options: pb::MapOptions) -> pb::ComputeCostMapRequest {
    pb::ComputeCostMapRequest {
        model: Some(walk()),
        options: Some(options),
        png: false,
        start: None,
    }
}

/// A map quick to compute (grassfire), for tests about who computes it.
fn small_map() -> pb::ComputeCostMapRequest {
    map_request(pb::MapOptions {
        grid: Some(pb::Grid { size_m: 20.0, cells: 40 }),
        algorithm: Some(pb::map_options::Algorithm::Grassfire(pb::Grassfire {})),
        ..Default::default()
    })
}

/// The map a request ends with, or its status.
async fn cost_map(
    channel: &Channel,
    request: pb::ComputeCostMapRequest,
) -> Result<pb::CostMap, tonic::Status> {
    let mut maps = CostMapServiceClient::new(channel.clone());
    let mut events = maps.compute_cost_map(request).await?.into_inner();
    while let Some(event) = events.message().await? {
        if let Some(pb::cost_map_event::Event::Map(map)) = event.event {
            return Ok(map);
        }
    }
    panic!("the map stream ended without a map")
}

fn maps_computed(servers: &[TestServer]) -> Vec<u64> {
    servers.iter().map(|s| s.engine().counts().maps_computed.load(Ordering::Relaxed)).collect()
}

fn builds_run(servers: &[TestServer]) -> Vec<u64> {
    servers.iter().map(|s| s.engine().counts().builds_run.load(Ordering::Relaxed)).collect()
}

async fn graph_digests(channel: &Channel) -> Vec<String> {
    let mut graphs = GraphServiceClient::new(channel.clone());
    let got = graphs
        .get_graph(pb::GetGraphRequest { class_name: "walker".into(), ..Default::default() })
        .await;
    got.expect("the graph").into_inner().graphs.into_iter().map(|g| g.digest).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[cfg_attr(not(postgres_tests), ignore = "needs PostgreSQL: set MOTIONCOST_TEST_POSTGRES")]
async fn uploaded_on_one_built_on_another_queried_on_a_third() {
    let (_store, servers) = replicas(3).await;
    let [a, b, c] =
        [servers[0].channel().await, servers[1].channel().await, servers[2].channel().await];
    let ids = upload_walks(&a).await;
    put_class(&a, "walker", &ids, vec![]).await;
    let (_, graph) = build(&b, "walker").await;
    assert_eq!(builds_run(&servers), [0, 1, 0]);

    let built: Vec<String> = graph.graphs.iter().map(|g| g.digest.clone()).collect();
    assert_eq!(graph_digests(&c).await, built, "C serves the graph B built");
    let map = cost_map(&c, small_map()).await.unwrap();
    assert!(!map.cached);
    let mut queries = QueryServiceClient::new(c.clone());
    let query = pb::PathCostQuery {
        id: 1,
        model: Some(walk()),
        start: Some(pb::Pose::default()),
        target: Some(pb::Point { x_m: 3.0, y_m: 0.0 }),
        start_entity: String::new(),
    };
    let batch =
        pb::PathCostBatch { queries: vec![query], options: small_map().options, columns: None };
    let mut answers = queries.path_cost(tokio_stream::iter([batch])).await.unwrap().into_inner();
    let answer = answers.message().await.unwrap().expect("an answer");
    assert!(answer.answers[0].reachable && answer.answers[0].seconds > 0.5, "{answer:?}");

    let again = cost_map(&a, small_map()).await.unwrap();
    assert!(again.cached, "A serves the map C computed, from the store");
    assert_eq!(again.seconds_f32, map.seconds_f32);
    assert_eq!(maps_computed(&servers), [0, 0, 1]);
    assert_eq!(builds_run(&servers), [0, 1, 0], "nobody built twice");
    drop((a, b, c, queries));
    for server in servers {
        server.stop().await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[cfg_attr(not(postgres_tests), ignore = "needs PostgreSQL: set MOTIONCOST_TEST_POSTGRES")]
async fn eight_identical_maps_over_three_replicas_compute_once() {
    let (_store, servers) = replicas(3).await;
    let first = servers[0].channel().await;
    let ids = upload_walks(&first).await;
    put_class(&first, "walker", &ids, vec![]).await;
    build(&first, "walker").await;
    // Slow enough that all eight are asked while the first is computed.
    let options = slow_map_options();
    let mut calls = Vec::new();
    for i in 0..8 {
        let channel = servers[i % 3].channel().await;
        let request = map_request(options.clone());
        calls.push(tokio::spawn(async move { cost_map(&channel, request).await.unwrap() }));
    }
    let mut maps = Vec::new();
    for call in calls {
        maps.push(call.await.unwrap());
    }
    let computed = maps_computed(&servers);
    assert_eq!(computed.iter().sum::<u64>(), 1, "one computation for eight: {computed:?}");
    for map in &maps[1..] {
        assert_eq!(map.cache_key, maps[0].cache_key);
        assert_eq!(map.seconds_f32, maps[0].seconds_f32);
        assert_eq!(map.reachable, maps[0].reachable);
    }
    drop(first);
    for server in servers {
        server.stop().await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[cfg_attr(not(postgres_tests), ignore = "needs PostgreSQL: set MOTIONCOST_TEST_POSTGRES")]
async fn a_class_change_on_one_replica_is_seen_by_the_next_query_on_another() {
    let (_store, servers) = replicas(2).await;
    let (a, b) = (servers[0].channel().await, servers[1].channel().await);
    let ids = upload_walks(&a).await;
    put_class(&a, "walker", &ids, vec![]).await;
    build(&a, "walker").await;
    let before = cost_map(&b, small_map()).await.unwrap();

    let changed = put_class(&a, "walker", &ids[1..], vec![]).await;
    assert_eq!(changed.version, 2);
    let mut graphs = GraphServiceClient::new(b.clone());
    let seen = graphs.get_class(pb::GetClassRequest { name: "walker".into() }).await.unwrap();
    assert_eq!(seen.into_inner().version, 2, "B reads the version A acknowledged");
    let stale = cost_map(&b, small_map()).await.unwrap_err();
    assert_eq!(stale.code(), Code::FailedPrecondition, "no map of version 1: {stale:?}");

    build(&a, "walker").await;
    let after = cost_map(&b, small_map()).await.unwrap();
    assert_ne!(after.cache_key, before.cache_key, "the map of the new graph");
    drop((a, b, graphs));
    for server in servers {
        server.stop().await;
    }
}

/// Who holds the claim on a map now, by a query of the leases table.
fn map_claim_holder(url: &str) -> Option<String> {
    let out = Command::new("psql")
        .args([url, "-tAc", "select holder from leases where key like 'map/%' and expires > now()"])
        .output()
        .expect("psql runs");
    assert!(out.status.success(), "psql: {}", String::from_utf8_lossy(&out.stderr));
    let holder = String::from_utf8_lossy(&out.stdout).trim().to_string();
    (!holder.is_empty()).then_some(holder)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[cfg_attr(not(postgres_tests), ignore = "needs PostgreSQL: set MOTIONCOST_TEST_POSTGRES")]
async fn a_map_whose_replica_is_killed_is_finished_by_another() {
    let Backend::Postgres(url) = Backend::postgres() else { unreachable!("a PostgreSQL backend") };
    let (dir_a, dir_b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let args = ["--store", url.as_str(), "--store-pool", "4", "--lease-s", "2"];
    let doomed = Served::start(dir_a.path(), &args);
    let survivor = Served::start(dir_b.path(), &args);
    let a = doomed.connect().await;
    let ids = upload_walks(&a).await;
    put_class(&a, "walker", &ids, vec![]).await;
    build(&a, "walker").await;

    let request = map_request(slow_map_options());
    let on_a = tokio::spawn({
        let (a, request) = (a.clone(), request.clone());
        async move { cost_map(&a, request).await }
    });
    let started = Instant::now();
    let holder = loop {
        if let Some(holder) = map_claim_holder(&url) {
            break holder;
        }
        assert!(started.elapsed() < Duration::from_secs(30), "A never claimed the map");
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    let b = survivor.connect().await;
    let on_b = tokio::spawn(async move { cost_map(&b, request).await });
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert!(!on_b.is_finished(), "B waits for A's claim");
    doomed.kill();
    let killed = Instant::now();
    assert!(on_a.await.unwrap().is_err(), "A's caller lost its server");

    let map = on_b.await.unwrap().expect("B finishes the map");
    assert!(!map.cached, "B computed it itself, after A's claim lapsed");
    assert!(map.stats.as_ref().is_some_and(|s| s.cells_reached > 0));
    assert!(killed.elapsed() >= Duration::from_secs(1), "B waited out A's claim");
    let after = map_claim_holder(&url);
    assert_ne!(after.as_deref(), Some(holder.as_str()), "A's claim is gone");
}

/// PostgreSQL stopped (`pg_ctl stop -m fast`) and started again under two
/// replicas that serve and write: during the outage every call is
/// UNAVAILABLE well within its deadline, a write is refused rather than
/// acknowledged, and once the server is back both replicas serve again on
/// their own, with everything acknowledged before. The cluster is the
/// test's own, so no other test loses its server.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[cfg_attr(not(postgres_tests), ignore = "needs PostgreSQL: set MOTIONCOST_TEST_POSTGRES")]
async fn replicas_ride_out_a_postgres_restart() {
    let cluster = PrivateCluster::start();
    let store = Backend::Postgres(cluster.url());
    let (a, b) = (TestServer::on(&store).await, TestServer::on(&store).await);
    let (ca, cb) = (a.channel().await, b.channel().await);
    let ids = upload_walks(&ca).await;
    put_class(&ca, "walker", &ids, vec![]).await;
    build(&ca, "walker").await;
    let before = cost_map(&cb, small_map()).await.expect("a map before the outage");

    cluster.stop();
    let deadline = Duration::from_secs(5);
    let get_class = |channel: &Channel| {
        let mut graphs = GraphServiceClient::new(channel.clone());
        let mut request = tonic::Request::new(pb::GetClassRequest { name: "walker".into() });
        request.set_timeout(deadline);
        async move { graphs.get_class(request).await }
    };
    for channel in [&ca, &cb] {
        let started = Instant::now();
        let e = get_class(channel).await.expect_err("no store, no class");
        assert_eq!(e.code(), Code::Unavailable, "{e:?}");
        assert!(started.elapsed() < deadline, "answered in {:?}", started.elapsed());
    }
    let mut graphs = GraphServiceClient::new(cb.clone());
    let changed = crate::support::server::class("walker", &ids[..2], vec![]);
    let refused = graphs.put_class(pb::PutClassRequest { class: Some(changed) }).await;
    assert_eq!(refused.expect_err("a write without a store").code(), Code::Unavailable);

    cluster.start_again();
    let back = Instant::now();
    for channel in [&ca, &cb] {
        loop {
            match get_class(channel).await {
                Ok(class) => {
                    assert_eq!(class.into_inner().version, 1, "the refused write left nothing");
                    break;
                }
                Err(e) => assert_eq!(e.code(), Code::Unavailable, "{e:?}"),
            }
            assert!(back.elapsed() < Duration::from_secs(30), "no recovery in 30 s");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
    eprintln!("replicas serve again {:?} after PostgreSQL is back", back.elapsed());
    assert!(back.elapsed() < Duration::from_secs(10), "recovered in {:?}", back.elapsed());
    // Everything acknowledged is there: the map comes from the store.
    let after = cost_map(&ca, small_map()).await.expect("the map after the outage");
    assert!(after.cached, "the stored map is served, not recomputed");
    assert_eq!(after.seconds_f32, before.seconds_f32);
    assert_eq!(after.cache_key, before.cache_key);
    assert_eq!(graph_digests(&cb).await.len(), 1);
    a.stop().await;
    b.stop().await;
}
