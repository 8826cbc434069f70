//! Every limit refuses with its code and names itself, and the server
//! goes on serving: the heavy-work queue, stream rates, idle and slow
//! streams, deadlines on streams, bytes per class, memory per map,
//! message sizes and streams per connection.

use std::time::Duration;

use motioncost::service::pb::{
    self, clip_service_client::ClipServiceClient, cost_map_service_client::CostMapServiceClient,
    query_service_client::QueryServiceClient,
};
use motioncost::service::stream::StreamLimits;
use motioncost::service::{Config, Options};
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::Code;
use tonic::transport::Channel;

use crate::support::server::{TestServer, build, put_class, slow_map_options, upload_amcs};
use crate::support::{sample, sample_clips};

fn walk_model() -> pb::ModelRef {
    pb::ModelRef { class_name: "walker".into(), variant: String::new(), behavior: "walk".into() }
}

/// A server on a fresh store with `config` and `options` changed by the
/// caller, the store's directory kept alive beside it.
async fn start(
    config: impl FnOnce(&mut Config),
    options: Options,
) -> (TestServer, tempfile::TempDir) {
    let temp = tempfile::tempdir().unwrap();
    let mut c = Config::new(temp.path());
    config(&mut c);
    (TestServer::start_with_options(c, &options).await, temp)
}

async fn walker(channel: &Channel) {
    let ids =
        upload_amcs(channel, &sample("cmu-16/16.asf"), &sample_clips("cmu-16", Some("walk"))).await;
    put_class(channel, "walker", &ids, vec![]).await;
    build(channel, "walker").await;
}

/// A map request that takes many seconds (an exact search on a big grid).
pub fn slow_map() -> pb::ComputeCostMapRequest {
    let options = slow_map_options();
    pb::ComputeCostMapRequest {
        model: Some(walk_model()),
        options: Some(options),
        png: false,
        start: None,
    }
}

fn grassfire(cells: u32) -> pb::ComputeCostMapRequest {
    let options = pb::MapOptions {
        grid: Some(pb::Grid { size_m: 20.0, cells }),
        algorithm: Some(pb::map_options::Algorithm::Grassfire(pb::Grassfire {})),
        ..Default::default()
    };
    pb::ComputeCostMapRequest {
        model: Some(walk_model()),
        options: Some(options),
        png: false,
        start: None,
    }
}

/// The map's first event, or the call's status.
async fn first_event(
    channel: &Channel,
    request: pb::ComputeCostMapRequest,
) -> Result<(), tonic::Status> {
    let mut maps = CostMapServiceClient::new(channel.clone());
    let mut events = maps.compute_cost_map(request).await?.into_inner();
    events.message().await.map(drop)
}

async fn until_idle(server: &TestServer) {
    while server.engine().pool().running() + server.engine().pool().waiting() > 0 {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn work_past_the_queue_is_refused_at_once_while_identical_work_joins() {
    let (server, _temp) = start(
        |c| {
            c.work_threads = 1;
            c.queue_depth = 0;
        },
        Options::default(),
    )
    .await;
    let channel = server.channel().await;
    walker(&channel).await;
    let mut maps = CostMapServiceClient::new(channel.clone());
    let mut slow = maps.compute_cost_map(slow_map()).await.unwrap().into_inner();
    assert!(
        matches!(
            slow.message().await.unwrap().unwrap().event,
            Some(pb::cost_map_event::Event::Progress(_))
        ),
        "the slow map is computing"
    );
    let refused = first_event(&channel, grassfire(20)).await.unwrap_err();
    assert_eq!(refused.code(), Code::ResourceExhausted, "{refused:?}");
    assert!(refused.message().contains("capacity"), "{}", refused.message());
    // The same map joins the one in the air: it takes no place.
    first_event(&channel, slow_map()).await.expect("identical work joins");
    assert_eq!(server.engine().pool().rejected(), 1);
    drop(slow);
    until_idle(&server).await;
    first_event(&channel, grassfire(20)).await.expect("a place is free again");
    server.stop().await;
}

/// Sends `count` empty path-cost batches at once; returns the answers
/// before the stream ended, and how it ended.
async fn path_cost_burst(channel: &Channel, count: usize) -> (usize, Result<(), tonic::Status>) {
    let batches = (0..count).map(|_| pb::PathCostBatch::default()).collect::<Vec<_>>();
    let mut queries = QueryServiceClient::new(channel.clone());
    let mut answers = queries.path_cost(tokio_stream::iter(batches)).await.unwrap().into_inner();
    let mut got = 0;
    loop {
        match answers.message().await {
            Ok(Some(_)) => got += 1,
            Ok(None) => return (got, Ok(())),
            Err(e) => return (got, Err(e)),
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stream_faster_than_its_rate_is_refused_after_its_burst() {
    let stream = StreamLimits { messages_per_s: 5.0, ..Options::default().stream };
    let (server, _temp) = start(|_| {}, Options { stream, ..Options::default() }).await;
    let channel = server.channel().await;
    let (answered, ended) = path_cost_burst(&channel, 50).await;
    let e = ended.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    assert!(e.message().contains("stream_batches_per_s"), "{}", e.message());
    assert!((5..50).contains(&answered), "{answered} answers before the refusal");
    let (answered, ended) = path_cost_burst(&channel, 3).await;
    assert_eq!(
        (answered, ended.map_err(|e| e.code())),
        (3, Ok(())),
        "a new stream has its own rate"
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn silent_and_slow_streams_are_ended() {
    let stream = StreamLimits { idle: Duration::from_secs(1), ..Options::default().stream };
    let options = Options { stream, upload_timeout: Duration::from_secs(3), ..Options::default() };
    let (server, _temp) = start(|_| {}, options).await;
    let channel = server.channel().await;

    // A query stream opened and left silent.
    let (_tx, rx) = mpsc::channel::<pb::PathCostBatch>(1);
    let mut queries = QueryServiceClient::new(channel.clone());
    let mut answers = queries.path_cost(ReceiverStream::new(rx)).await.unwrap().into_inner();
    let e = answers.message().await.unwrap_err();
    assert_eq!(e.code(), Code::DeadlineExceeded, "{e:?}");
    assert!(e.message().contains("idle"), "{}", e.message());

    // A slow-loris upload: a byte at a time, each inside the idle limit,
    // never finishing.
    let (tx, rx) = mpsc::channel::<pb::UploadRequest>(1);
    use pb::upload_request::Part;
    let header = pb::UploadHeader {
        name: "slow.bvh".into(),
        format: pb::ClipFormat::Bvh as i32,
        ..Default::default()
    };
    tx.send(pb::UploadRequest { part: Some(Part::Header(header)) }).await.unwrap();
    let drip = tokio::spawn(async move {
        while tx.send(pb::UploadRequest { part: Some(Part::Chunk(b"H".to_vec())) }).await.is_ok() {
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    });
    let e =
        ClipServiceClient::new(channel.clone()).upload(ReceiverStream::new(rx)).await.unwrap_err();
    assert_eq!(e.code(), Code::DeadlineExceeded, "{e:?}");
    assert!(e.message().contains("upload timeout"), "{}", e.message());
    drip.abort();

    assert_eq!(path_cost_burst(&channel, 2).await.0, 2, "the server goes on serving");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_streams_deadline_holds_after_its_first_answer() {
    let (server, _temp) = start(|_| {}, Options::default()).await;
    let channel = server.channel().await;
    let (tx, rx) = mpsc::channel::<pb::PathCostBatch>(4);
    let mut request = tonic::Request::new(ReceiverStream::new(rx));
    request.set_timeout(Duration::from_secs(2));
    let mut queries = QueryServiceClient::new(channel.clone());
    let mut answers = queries.path_cost(request).await.unwrap().into_inner();
    tx.send(pb::PathCostBatch::default()).await.unwrap();
    answers.message().await.unwrap().expect("the first answer");
    let e = answers.message().await.unwrap_err();
    assert_eq!(e.code(), Code::DeadlineExceeded, "{e:?}");
    assert!(e.message().contains("grpc-timeout"), "{}", e.message());
    drop(tx);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn map_memory_and_message_sizes_are_bounded() {
    let (server, _temp) = start(|c| c.map_limits.memory_bytes = 1 << 20, Options::default()).await;
    let channel = server.channel().await;
    walker(&channel).await;
    let e = first_event(&channel, grassfire(1000)).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    assert!(e.message().contains("memory_bytes"), "{}", e.message());
    first_event(&channel, grassfire(20)).await.expect("a small map fits");
    server.stop().await;

    let options = Options { max_message_bytes: 1 << 20, ..Options::default() };
    let (server, _temp) = start(|_| {}, options).await;
    let channel = server.channel().await;
    walker(&channel).await;
    // tonic reports a message over the limit, either way, as OUT_OF_RANGE.
    let queries = (0..100_000)
        .map(|id| pb::PathCostQuery { id, model: Some(walk_model()), ..Default::default() })
        .collect();
    let big = pb::PathCostBatch { queries, options: None, columns: None };
    let mut client = QueryServiceClient::new(channel.clone());
    let e = match client.path_cost(tokio_stream::iter([big])).await {
        Ok(answers) => answers.into_inner().message().await.unwrap_err(),
        Err(e) => e,
    };
    assert_eq!(e.code(), Code::OutOfRange, "{e:?}");
    let e = first_event(&channel, grassfire(600)).await.unwrap_err();
    assert_eq!(e.code(), Code::OutOfRange, "a 600x600 map is over 1 MiB: {e:?}");
    first_event(&channel, grassfire(20)).await.expect("the server goes on serving");
    // A probabilistic reach-first answer lists every cell the agent
    // reaches: on a fine grid that is over 1 MiB, refused with what to do.
    let every = fine_reach(0);
    let e = reach_answer(&channel, every).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    assert!(e.message().contains("max_message_bytes"), "{}", e.message());
    assert!(e.message().contains("max_cells"), "{}", e.message());
    let answer = reach_answer(&channel, fine_reach(1000)).await.expect("the best 1000 fit");
    assert_eq!(answer.cells.len(), 1000);
    server.stop().await;
}

/// A walker against a walker 5 m ahead, probabilistic, on a 300² grid,
/// listing at most `max_cells`.
fn fine_reach(max_cells: u32) -> pb::ReachFirstRequest {
    let actor = |x_m, heading_rad| pb::Actor {
        model: Some(walk_model()),
        pose: Some(pb::Pose { x_m, y_m: 0.0, heading_rad }),
        current: None,
        entity_id: String::new(),
    };
    pb::ReachFirstRequest {
        agent: Some(actor(0.0, 0.0)),
        opponents: vec![actor(5.0, std::f64::consts::PI)],
        options: grassfire(300).options,
        probabilistic: true,
        max_cells,
        ..Default::default()
    }
}

async fn reach_answer(
    channel: &Channel,
    situation: pb::ReachFirstRequest,
) -> Result<pb::ReachFirstAnswer, tonic::Status> {
    let mut client = QueryServiceClient::new(channel.clone());
    let mut answers = client.reach_first(tokio_stream::iter([situation])).await?.into_inner();
    Ok(answers.message().await?.expect("an answer"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_class_holds_at_most_its_bytes_of_clips() {
    let (server, _temp) = start(|c| c.max_class_bytes = 10_000, Options::default()).await;
    let channel = server.channel().await;
    let ids =
        upload_amcs(&channel, &sample("cmu-16/16.asf"), &sample_clips("cmu-16", Some("walk")))
            .await;
    let mut graphs = pb::graph_service_client::GraphServiceClient::new(channel.clone());
    let class = pb::AgentClass {
        name: "big".into(),
        clips: ids.iter().map(|id| pb::ClassClip { clip_id: id.clone(), labels: vec![] }).collect(),
        ..Default::default()
    };
    let e = graphs.put_class(pb::PutClassRequest { class: Some(class) }).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    assert!(e.message().contains("max_class_bytes"), "{}", e.message());
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_connection_holds_at_most_its_streams() {
    let options = Options { max_streams_per_connection: 1, ..Options::default() };
    let (server, _temp) = start(|_| {}, options).await;
    let channel = server.channel().await;
    let (tx, rx) = mpsc::channel::<pb::PathCostBatch>(1);
    let mut queries = QueryServiceClient::new(channel.clone());
    let open = queries.path_cost(ReceiverStream::new(rx)).await.unwrap().into_inner();
    let list = pb::ListClipsRequest::default;
    let mut other = ClipServiceClient::new(server.channel().await);
    other.list_clips(list()).await.expect("another connection is not held back");
    let mut clips = ClipServiceClient::new(channel.clone());
    let waited = tokio::time::timeout(Duration::from_millis(500), clips.list_clips(list())).await;
    assert!(waited.is_err(), "a second call waits while the first holds the connection");
    drop((tx, open));
    clips.list_clips(list()).await.expect("the stream's place is free");
    server.stop().await;
}
