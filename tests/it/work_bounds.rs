//! Issue 19's bounds on each request's work, on real servers on loopback
//! ports: a request whose maps cost more than `--max-request-work` is
//! refused naming the budget and leaves nothing behind, and a caller
//! flooding the server with heavy maps is held to its places in the work
//! pool while a second caller is served.

use std::sync::atomic::Ordering;
use std::time::Duration;

use motioncost::service::Config;
use motioncost::service::pb;
use tonic::Code;

use crate::support::callers::TwoCallers;
use crate::support::client::{Client, Metadata};
use crate::support::server::{TestServer, build, put_class, slow_map_options, upload_amcs};
use crate::support::{sample, sample_clips};

fn map_request(class: &str, behavior: &str, options: pb::MapOptions) -> pb::ComputeCostMapRequest {
    let model = pb::ModelRef {
        class_name: class.into(),
        variant: String::new(),
        behavior: behavior.into(),
    };
    pb::ComputeCostMapRequest {
        model: Some(model),
        options: Some(options),
        png: false,
        start: None,
    }
}

fn exact(size_m: f64, cells: u32) -> pb::MapOptions {
    pb::MapOptions {
        grid: Some(pb::Grid { size_m, cells }),
        algorithm: Some(pb::map_options::Algorithm::Exact(pb::Exact::default())),
        ..Default::default()
    }
}

/// The units a refusal says the request spent, and checks that it names
/// the budget and its flag.
fn spent_of(refused: &tonic::Status, limit: u64) -> u64 {
    assert_eq!(refused.code(), Code::ResourceExhausted, "{refused:?}");
    let message = refused.message();
    for named in [format!("max_request_work = {limit}"), "--max-request-work".into()] {
        assert!(message.contains(&named), "{message}");
    }
    let spent = message.split("work is ").nth(1).and_then(|rest| rest.split(' ').next());
    spent.and_then(|n| n.parse().ok()).unwrap_or_else(|| panic!("no units spent in {message}"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_request_over_its_work_budget_is_refused_naming_it_and_leaves_no_trace() {
    const LIMIT: u64 = 10_000;
    let data = tempfile::tempdir().unwrap();
    let mut config = Config::new(data.path());
    config.max_request_work = LIMIT;
    let server = TestServer::start_with(config).await;
    let channel = server.channel().await;
    let runs = sample_clips("cmu-16", Some("run"));
    let ids = upload_amcs(&channel, &sample("cmu-16/16.asf"), &runs).await;
    put_class(&channel, "runner", &ids, vec![]).await;
    build(&channel, "runner").await;
    let mut client = Client::new(channel, Metadata::default());

    // The paper's run map, exact: over a hundred thousand expansions.
    let paper = || map_request("runner", "run", exact(15.24, 10));
    let refused = client.map(paper()).await.unwrap_err();
    let spent = spent_of(&refused, LIMIT);
    assert!(spent > LIMIT, "{spent}");
    // A query stream's batch is a request of its own, bounded the same way.
    let query = pb::PathCostQuery {
        id: 1,
        model: paper().model,
        start: Some(pb::Pose::default()),
        target: Some(pb::Point { x_m: 3.0, y_m: 0.0 }),
        start_entity: String::new(),
    };
    let batch = pb::PathCostBatch { queries: vec![query], options: paper().options, columns: None };
    let mut answers =
        client.queries.path_cost(tokio_stream::iter([batch])).await.unwrap().into_inner();
    spent_of(&answers.message().await.unwrap_err(), LIMIT);
    assert_eq!(server.engine().cache_usage().0, 0, "no partial map is cached");
    assert_eq!(server.engine().stats().await.work_over_budget, 2);
    // Within the budget a request is served: 100 cells of grassfire cost 7.
    let fire = pb::MapOptions {
        algorithm: Some(pb::map_options::Algorithm::Grassfire(pb::Grassfire {})),
        ..Default::default()
    };
    client.map(map_request("runner", "run", fire)).await.expect("a grassfire fits");
    server.stop().await;

    // The default budget on the same store: the map is computed, since
    // nothing of the refused runs was stored, and the refused run had
    // stopped at its budget, long before the map's end.
    let server = TestServer::start_with(Config::new(data.path())).await;
    let mut client = Client::new(server.channel().await, Metadata::default());
    let map = client.map(paper()).await.expect("the map fits the default budget");
    assert!(!map.cached, "computed anew");
    assert_eq!(server.engine().counts().maps_computed.load(Ordering::Relaxed), 1);
    let expansions = map.stats.expect("stats").expansions;
    assert!(spent <= expansions, "{spent} units spent of the map's {expansions}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_second_caller_is_served_while_the_first_floods() {
    // Two workers, whatever the machine: one caller may run on one.
    let mut callers = TwoCallers::start(|config| config.work_threads = 2).await;
    let per_caller = motioncost::service::engine::DEFAULT_MAX_HEAVY_PER_CALLER;
    // Heavy maps, each new (a grid of its own) and seconds long, all asked
    // at once.
    let flood: Vec<_> = (0..per_caller as u32 + 4)
        .map(|i| {
            let mut maps = callers.first.maps.clone();
            let options = pb::MapOptions {
                grid: Some(pb::Grid { size_m: 30.0, cells: 30 + i }),
                ..slow_map_options()
            };
            let request = map_request("soldier", "walk", options);
            tokio::spawn(async move { maps.compute_cost_map(request).await })
        })
        .collect();
    let (mut computing, mut refused) = (Vec::new(), Vec::new());
    for call in flood {
        match call.await.unwrap() {
            Ok(events) => computing.push(events.into_inner()),
            Err(status) => refused.push(status),
        }
    }
    assert_eq!((computing.len(), refused.len()), (per_caller, 4));
    for status in &refused {
        assert_eq!(status.code(), Code::ResourceExhausted, "{status:?}");
        let message = status.message();
        assert!(message.contains("--max-heavy-per-caller"), "{message}");
        assert!(message.contains(&format!("already has {per_caller}")), "{message}");
    }

    // The second caller's map, exact and so spread over the cores like the
    // flood's, is answered while the flood's first map still runs: neither
    // a thread of the pool nor the cores the flood's map spreads over make
    // it wait for the flood.
    let small = map_request("soldier", "run", exact(15.24, 11));
    let map = callers.second.map(small).await.expect("the second caller is served");
    assert!(!map.cached, "a new map, computed while the flood runs");
    let server = &callers.server;
    let stats = server.engine().stats().await;
    assert_eq!(stats.maps_in_flight, per_caller, "the flood is still in the air");
    assert_eq!(server.engine().pool().running(), 1, "the flood's first map still runs");
    assert_eq!(stats.work_refused_per_caller, 4);

    drop(computing);
    while server.engine().pool().running() + server.engine().pool().waiting() > 0 {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    callers.server.stop().await;
}
