//! SIGTERM shuts the real binary down in order: health turns NOT_SERVING,
//! new connections are refused, open calls get the grace period, work
//! still running is cancelled, the store closes, and the process exits 0
//! within the grace period and a second (a timing the issue sets; the
//! margin is wide, the exit takes milliseconds past the grace period).

use std::time::{Duration, Instant};

use motioncost::service::pb::{
    self, cost_map_service_client::CostMapServiceClient, query_service_client::QueryServiceClient,
};
use motioncost::store::RedbStore;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::{HealthCheckRequest, health_client::HealthClient};

use super::limits::slow_map;
use crate::support::process::Served;
use crate::support::server::{build, put_class, upload_amcs};
use crate::support::{sample, sample_clips};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_drains_then_cancels_then_exits_zero() {
    let data = tempfile::tempdir().unwrap();
    let grace = Duration::from_secs(2);
    let mut served = Served::start(data.path(), &["--grace-s", "2", "--work-threads", "1"]);
    let channel = served.connect().await;
    let ids =
        upload_amcs(&channel, &sample("cmu-16/16.asf"), &sample_clips("cmu-16", Some("walk")))
            .await;
    put_class(&channel, "walker", &ids, vec![]).await;
    build(&channel, "walker").await;

    // Open when the signal comes: a health watch, an idle query stream and
    // a long build.
    let mut health = HealthClient::new(channel.clone());
    let watch = HealthCheckRequest { service: "motioncost.v1.QueryService".into() };
    let mut watch = health.watch(watch).await.unwrap().into_inner();
    assert_eq!(watch.message().await.unwrap().unwrap().status(), ServingStatus::Serving);
    let (batches, rx) = mpsc::channel::<pb::PathCostBatch>(1);
    let mut answers = QueryServiceClient::new(channel.clone())
        .path_cost(ReceiverStream::new(rx))
        .await
        .unwrap()
        .into_inner();
    let mut maps = CostMapServiceClient::new(channel.clone());
    let mut computing = maps.compute_cost_map(slow_map()).await.unwrap().into_inner();
    computing.message().await.unwrap().expect("the map reports progress");

    let signalled = Instant::now();
    served.signal("TERM");
    assert_eq!(
        watch.message().await.unwrap().unwrap().status(),
        ServingStatus::NotServing,
        "health turns first"
    );
    // Calls already open still work inside the grace period.
    batches.send(pb::PathCostBatch::default()).await.unwrap();
    answers.message().await.unwrap().expect("an open stream is still answered");
    let refused = loop {
        match tokio::net::TcpStream::connect(served.url.trim_start_matches("http://")).await {
            Ok(_) if signalled.elapsed() < grace => {
                tokio::time::sleep(Duration::from_millis(20)).await
            }
            Ok(_) => break false,
            Err(_) => break true,
        }
    };
    assert!(refused, "new connections are refused during the grace period");

    let status = loop {
        if let Some(status) = served.child.try_wait().unwrap() {
            break status;
        }
        assert!(signalled.elapsed() < grace + Duration::from_secs(10), "the server did not exit");
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    let took = signalled.elapsed();
    assert!(status.success(), "exit status {status:?}");
    assert!(took >= grace, "the open calls got their grace period ({took:?})");
    eprintln!("exited {took:?} after SIGTERM with a {grace:?} grace period");
    assert!(took < grace + Duration::from_secs(1), "exited {took:?} after SIGTERM");
    loop {
        match computing.message().await {
            Ok(Some(pb::CostMapEvent { event: Some(pb::cost_map_event::Event::Map(_)) })) => {
                panic!("the long map was cancelled, not finished")
            }
            Ok(Some(_)) => {}
            Ok(None) | Err(_) => break,
        }
    }
    served.wait_for("store closed");
    drop(served);
    let store = RedbStore::open(data.path()).expect("the store opens");
    assert!(store.graph("walker", 1).unwrap().is_some(), "acknowledged work is kept");
}
