//! `kill -9` loses nothing acknowledged: the real binary serves, takes an
//! upload, a class, a build and a map, dies without warning, and a new
//! process on the same data directory serves all of it (the map from the
//! store, not recomputed).

mod support;

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};

use motioncost::service::pb::{self, cost_map_service_client::CostMapServiceClient};
use support::server::{build, put_class, upload_amcs};
use support::{sample, sample_clips};
use tonic::transport::Channel;

/// Starts `motioncost serve` on a free port; returns it and its address.
fn serve(data: &std::path::Path) -> (Child, String) {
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
    std::thread::spawn(move || lines.for_each(drop));
    (child, format!("http://{addr}"))
}

/// Connects once the server reports SERVING (its store open).
async fn connect(url: &str) -> Channel {
    use tonic_health::pb::health_check_response::ServingStatus;
    use tonic_health::pb::{HealthCheckRequest, health_client::HealthClient};
    for _ in 0..400 {
        if let Ok(channel) = Channel::from_shared(url.to_string()).unwrap().connect().await {
            let mut health = HealthClient::new(channel.clone());
            let check = health.check(HealthCheckRequest { service: String::new() }).await;
            if check.is_ok_and(|r| r.into_inner().status() == ServingStatus::Serving) {
                return channel;
            }
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    panic!("no server serving at {url}")
}

async fn walk_map(channel: &Channel) -> pb::CostMap {
    let model = pb::ModelRef {
        class_name: "walker".into(),
        variant: String::new(),
        behavior: "walk".into(),
    };
    let request = pb::ComputeCostMapRequest { model: Some(model), options: None, png: false };
    let mut client = CostMapServiceClient::new(channel.clone());
    let mut events = client.compute_cost_map(request).await.expect("map starts").into_inner();
    while let Some(event) = events.message().await.expect("map streams") {
        if let Some(pb::cost_map_event::Event::Map(map)) = event.event {
            return map;
        }
    }
    panic!("no map")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_9_loses_nothing_acknowledged() {
    let data = tempfile::tempdir().unwrap();
    let (mut first, url) = serve(data.path());
    let channel = connect(&url).await;
    let ids =
        upload_amcs(&channel, &sample("cmu-16/16.asf"), &sample_clips("cmu-16", Some("walk")))
            .await;
    put_class(&channel, "walker", &ids, vec![]).await;
    let (_, graph) = build(&channel, "walker").await;
    let map = walk_map(&channel).await;
    assert!(!map.cached);
    first.kill().expect("kill -9");
    first.wait().unwrap();

    let (mut second, url) = serve(data.path());
    let channel = connect(&url).await;
    let again = walk_map(&channel).await;
    assert!(again.cached, "the acknowledged map is in the store");
    assert_eq!(again.seconds_f32, map.seconds_f32);
    let mut graphs = pb::graph_service_client::GraphServiceClient::new(channel.clone());
    let got = graphs.get_graph(pb::GetGraphRequest { class_name: "walker".into() }).await.unwrap();
    assert_eq!(got.into_inner().graphs[0].digest, graph.graphs[0].digest);
    let mut clips = pb::clip_service_client::ClipServiceClient::new(channel.clone());
    let listed = clips.list_clips(pb::ListClipsRequest::default()).await.unwrap().into_inner();
    assert_eq!(listed.clips.len(), ids.len() + 1, "every clip and the skeleton");
    second.kill().unwrap();
    second.wait().unwrap();
}
