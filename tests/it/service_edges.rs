//! The service under bad input, cancellation, concurrency and probes: the
//! right status for every malformed upload and absurd request (with the
//! field at fault), nothing left behind, work that stops when its client
//! goes, identical work done once, and the standard health and reflection
//! services.

use crate::on_both_stores;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use crate::support::server::{
    Backend, TestServer, build, field_of, put_class, slow_map_options, upload_amcs, upload_bytes,
    wounded,
};
use crate::support::{sample, sample_clips, walker};
use motioncost::service::pb::{
    self, clip_service_client::ClipServiceClient, cost_map_service_client::CostMapServiceClient,
    graph_service_client::GraphServiceClient, query_service_client::QueryServiceClient,
};
use tonic::Code;
use tonic::transport::Channel;

fn bvh(seconds: f64, speed: f64) -> Vec<u8> {
    let mut bytes = Vec::new();
    motioncost::mocap::bvh::write(&walker(speed, seconds, 120.0, 90.0), &mut bytes).unwrap();
    bytes
}

fn header(name: &str, format: pb::ClipFormat) -> pb::UploadHeader {
    pb::UploadHeader {
        name: name.into(),
        format: format as i32,
        unit: "meters".into(),
        labels: vec!["walk".into()],
        ..Default::default()
    }
}

async fn clip_count(channel: &Channel) -> usize {
    let mut clips = ClipServiceClient::new(channel.clone());
    let page =
        clips.list_clips(pb::ListClipsRequest { page_size: 1000, page_token: String::new() });
    page.await.unwrap().into_inner().clips.len()
}

async fn first_event_then<T>(events: &mut tonic::Streaming<T>) -> T {
    events.message().await.expect("streams").expect("an event")
}

async fn bad_uploads_get_invalid_argument_with_the_place_and_leave_nothing(store: Backend) {
    let server = TestServer::on(&store).await;
    let channel = server.channel().await;
    let good = bvh(2.0, 1.4);
    let text = String::from_utf8(good.clone()).unwrap();

    let broken = text.replacen("CHANNELS 6", "CHANNELS six", 1);
    let e = upload_bytes(&channel, header("broken.bvh", pb::ClipFormat::Bvh), broken.as_bytes())
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
    assert!(
        e.message().starts_with("broken.bvh:5:11:"),
        "upload, line and column: {}",
        e.message()
    );
    assert!(field_of(&e).is_some(), "a BadRequest field violation");

    let truncated = &good[..good.len() / 3];
    let e = upload_bytes(&channel, header("cut.bvh", pb::ClipFormat::Bvh), truncated)
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");

    let slow = text.replacen("Frame Time: 0.00833333", "Frame Time: 10000000", 1);
    let e = upload_bytes(&channel, header("slow.bvh", pb::ClipFormat::Bvh), slow.as_bytes()).await;
    assert!(e.is_err(), "a ten-million-second frame time is refused");

    let mut unit = header("unit.bvh", pb::ClipFormat::Bvh);
    unit.unit = "furlongs".into();
    let e = upload_bytes(&channel, unit, &good).await.unwrap_err();
    assert_eq!((e.code(), field_of(&e).as_deref()), (Code::InvalidArgument, Some("header.unit")));

    let amc =
        upload_bytes(&channel, header("x.amc", pb::ClipFormat::Amc), b"1\n").await.unwrap_err();
    assert_eq!(field_of(&amc).as_deref(), Some("header.skeleton_id"), "{amc:?}");

    let e = upload_bytes(&channel, header("none", pb::ClipFormat::Unspecified), &good)
        .await
        .unwrap_err();
    assert_eq!((e.code(), field_of(&e).as_deref()), (Code::InvalidArgument, Some("header.format")));

    let mut labelled = header("labels.bvh", pb::ClipFormat::Bvh);
    labelled.label_ranges = "0 99999 walk\n".into();
    let e = upload_bytes(&channel, labelled, &good).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "labels past the clip's end: {e:?}");

    use pb::upload_request::Part;
    let chunk_first = vec![pb::UploadRequest { part: Some(Part::Chunk(good.clone())) }];
    let e = ClipServiceClient::new(channel.clone())
        .upload(tokio_stream::iter(chunk_first))
        .await
        .unwrap_err();
    assert_eq!((e.code(), field_of(&e).as_deref()), (Code::InvalidArgument, Some("header")));

    assert_eq!(clip_count(&channel).await, 0, "no bad upload left anything");
    let ok = upload_bytes(&channel, header("good.bvh", pb::ClipFormat::Bvh), &good).await.unwrap();
    assert!(ok.created, "and the server still takes a good one");
    assert_eq!(clip_count(&channel).await, 1);
    server.stop().await;
}

async fn absurd_requests_get_the_right_codes_and_the_server_keeps_serving(store: Backend) {
    let server = TestServer::on(&store).await;
    let channel = server.channel().await;
    let ids =
        upload_amcs(&channel, &sample("cmu-16/16.asf"), &sample_clips("cmu-16", Some("run"))).await;
    let mut graphs = GraphServiceClient::new(channel.clone());
    let unknown_clip = pb::AgentClass {
        name: "ghost".into(),
        clips: vec![pb::ClassClip { clip_id: "feed".into(), labels: vec![] }],
        ..Default::default()
    };
    let e = graphs.put_class(pb::PutClassRequest { class: Some(unknown_clip) }).await.unwrap_err();
    assert_eq!(
        (e.code(), field_of(&e).as_deref()),
        (Code::InvalidArgument, Some("class.clips[0].clip_id"))
    );
    let bad_name = pb::AgentClass { name: "a b/c".into(), ..Default::default() };
    let e = graphs.put_class(pb::PutClassRequest { class: Some(bad_name) }).await.unwrap_err();
    assert_eq!(field_of(&e).as_deref(), Some("class.name"));
    let mut bad_variant = wounded();
    bad_variant.edits[0] =
        pb::GraphEdit { edit: Some(pb::graph_edit::Edit::DisableBehavior("fly".into())) };
    let class = pb::AgentClass {
        name: "runner".into(),
        clips: ids.iter().map(|id| pb::ClassClip { clip_id: id.clone(), labels: vec![] }).collect(),
        variants: vec![bad_variant],
        ..Default::default()
    };
    let e = graphs.put_class(pb::PutClassRequest { class: Some(class) }).await.unwrap_err();
    assert_eq!(field_of(&e).as_deref(), Some("class.variants[0].edits[0].disable_behavior"));

    put_class(&channel, "runner", &ids, vec![]).await;
    let model = |behavior: &str| pb::ModelRef {
        class_name: "runner".into(),
        variant: String::new(),
        behavior: behavior.into(),
    };
    let mut maps = CostMapServiceClient::new(channel.clone());
    let request = |model, options| pb::ComputeCostMapRequest {
        model: Some(model),
        options: Some(options),
        png: false,
        start: None,
    };
    let e =
        maps.compute_cost_map(request(model("run"), pb::MapOptions::default())).await.unwrap_err();
    assert_eq!(e.code(), Code::FailedPrecondition, "not built yet: {e:?}");
    build(&channel, "runner").await;

    let huge = pb::MapOptions {
        grid: Some(pb::Grid { size_m: 10.0, cells: 1_000_000_000 }),
        ..Default::default()
    };
    let e = maps.compute_cost_map(request(model("run"), huge)).await.unwrap_err();
    assert!(matches!(e.code(), Code::ResourceExhausted | Code::InvalidArgument), "{e:?}");
    let nan = pb::MapOptions {
        grid: Some(pb::Grid { size_m: f64::NAN, cells: 10 }),
        ..Default::default()
    };
    let e = maps.compute_cost_map(request(model("run"), nan)).await.unwrap_err();
    assert_eq!(field_of(&e).as_deref(), Some("options.grid.size_m"));
    let e =
        maps.compute_cost_map(request(model("swim"), pb::MapOptions::default())).await.unwrap_err();
    assert_eq!(
        (e.code(), field_of(&e).as_deref()),
        (Code::InvalidArgument, Some("model.behavior"))
    );
    let mut ghost = model("run");
    ghost.class_name = "ghost".into();
    let e = maps.compute_cost_map(request(ghost, pb::MapOptions::default())).await.unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    let mut no_variant = model("run");
    no_variant.variant = "tired".into();
    let e =
        maps.compute_cost_map(request(no_variant, pb::MapOptions::default())).await.unwrap_err();
    assert_eq!(e.code(), Code::NotFound);

    let mut queries = QueryServiceClient::new(channel.clone());
    let nan_start = pb::PathCostQuery {
        id: 1,
        model: Some(model("run")),
        start: Some(pb::Pose { x_m: f64::NAN, y_m: 0.0, heading_rad: 0.0 }),
        target: Some(pb::Point { x_m: 1.0, y_m: 0.0 }),
        start_entity: String::new(),
    };
    let batch = pb::PathCostBatch { queries: vec![nan_start], options: None, columns: None };
    let mut answers =
        queries.path_cost(tokio_stream::iter(vec![batch])).await.unwrap().into_inner();
    let e = answers.message().await.unwrap_err();
    assert_eq!(
        (e.code(), field_of(&e).as_deref()),
        (Code::InvalidArgument, Some("queries[0].start.x_m"))
    );

    let good = pb::PathCostQuery {
        id: 2,
        model: Some(model("run")),
        start: Some(pb::Pose::default()),
        target: Some(pb::Point { x_m: 3.0, y_m: 0.0 }),
        start_entity: String::new(),
    };
    let batch = pb::PathCostBatch { queries: vec![good.clone()], options: None, columns: None };
    let mut answers =
        queries.path_cost(tokio_stream::iter(vec![batch])).await.unwrap().into_inner();
    let answer = answers.message().await.unwrap().unwrap().answers[0];
    assert!(answer.reachable && answer.seconds > 0.5 && answer.seconds < 3.0, "{answer:?}");

    // A map's refusal names the query, or the actor, it is for.
    let swim = pb::PathCostQuery { model: Some(model("swim")), ..good.clone() };
    let batch = pb::PathCostBatch { queries: vec![good, swim], options: None, columns: None };
    let mut answers =
        queries.path_cost(tokio_stream::iter(vec![batch])).await.unwrap().into_inner();
    let e = answers.message().await.unwrap_err();
    assert_eq!(
        (e.code(), field_of(&e).as_deref()),
        (Code::InvalidArgument, Some("queries[1].model.behavior"))
    );
    let actor = |x_m, speed_mps| pb::Actor {
        model: Some(model("run")),
        pose: Some(pb::Pose { x_m, ..Default::default() }),
        current: Some(pb::MotionState { speed_mps, ..Default::default() }),
        entity_id: String::new(),
    };
    let contest = pb::ReachFirstRequest {
        agent: Some(actor(0.0, 3.0)),
        opponents: vec![actor(4.0, 3.0), actor(6.0, 40.0)],
        ..Default::default()
    };
    let mut answers =
        queries.reach_first(tokio_stream::iter(vec![contest])).await.unwrap().into_inner();
    let e = answers.message().await.unwrap_err();
    assert_eq!(
        (e.code(), field_of(&e).as_deref()),
        (Code::InvalidArgument, Some("opponents[1].current")),
        "{e:?}"
    );
    server.stop().await;
}

/// A class whose build takes many seconds: four ten-minute walks.
async fn slow_class(channel: &Channel) {
    let mut ids = Vec::new();
    for (i, speed) in [1.2, 1.4, 1.6, 1.8].into_iter().enumerate() {
        let clip = upload_bytes(
            channel,
            header(&format!("long{i}.bvh"), pb::ClipFormat::Bvh),
            &bvh(600.0, speed),
        )
        .await
        .unwrap();
        ids.push(clip.clip.unwrap().id);
    }
    put_class(channel, "long", &ids, vec![]).await;
}

/// Waits until the pool has nothing running; returns how long it took.
async fn until_idle(server: &TestServer, threads: usize) -> Duration {
    let started = Instant::now();
    while server.engine().pool().idle() < threads {
        assert!(started.elapsed() < Duration::from_secs(10), "work did not stop");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    started.elapsed()
}

async fn a_cancelled_build_and_a_cancelled_map_stop(store: Backend) {
    let server = TestServer::on(&store).await;
    let threads = server.engine().pool().idle();
    let channel = server.channel().await;
    slow_class(&channel).await;
    let mut graphs = GraphServiceClient::new(channel.clone());
    let mut events = graphs
        .build_graph(pb::BuildGraphRequest { class_name: "long".into(), full: false })
        .await
        .unwrap()
        .into_inner();
    let first = first_event_then(&mut events).await;
    assert!(
        matches!(first.event, Some(pb::build_graph_event::Event::Progress(_))),
        "the build is running"
    );
    drop(events);
    let stopped = until_idle(&server, threads).await;
    assert!(stopped < Duration::from_secs(2), "the build stopped {stopped:?} after the cancel");
    let e = graphs
        .get_graph(pb::GetGraphRequest { class_name: "long".into(), ..Default::default() })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::FailedPrecondition, "nothing was stored: {e:?}");
    assert_eq!(server.engine().counts().builds_run.load(Ordering::Relaxed), 1);

    // A deadline stops a build the same way.
    let mut request =
        tonic::Request::new(pb::BuildGraphRequest { class_name: "long".into(), full: false });
    request.set_timeout(Duration::from_millis(1500));
    let mut events = graphs.build_graph(request).await.unwrap().into_inner();
    let ended = loop {
        match events.message().await {
            Ok(Some(_)) => {}
            Ok(None) => panic!("the build finished inside its deadline"),
            Err(e) => break e,
        }
    };
    assert!(matches!(ended.code(), Code::DeadlineExceeded | Code::Cancelled), "{ended:?}");
    until_idle(&server, threads).await;

    // A big exact map, cancelled after its first progress event.
    let ids =
        upload_amcs(&channel, &sample("cmu-16/16.asf"), &sample_clips("cmu-16", Some("walk")))
            .await;
    put_class(&channel, "walker", &ids, vec![]).await;
    build(&channel, "walker").await;
    let computed = server.engine().counts().maps_computed.load(Ordering::Relaxed);
    let options = slow_map_options();
    let model = pb::ModelRef {
        class_name: "walker".into(),
        variant: String::new(),
        behavior: "walk".into(),
    };
    let mut maps = CostMapServiceClient::new(channel.clone());
    let request = pb::ComputeCostMapRequest {
        model: Some(model),
        options: Some(options),
        png: false,
        start: None,
    };
    let mut events = maps.compute_cost_map(request).await.unwrap().into_inner();
    let first = first_event_then(&mut events).await;
    assert!(
        matches!(first.event, Some(pb::cost_map_event::Event::Progress(_))),
        "the map is computing"
    );
    drop(events);
    let stopped = until_idle(&server, threads).await;
    assert!(stopped < Duration::from_secs(2), "the map stopped {stopped:?} after the cancel");
    assert_eq!(server.engine().counts().maps_computed.load(Ordering::Relaxed), computed + 1);
    assert_eq!(server.engine().cache_usage().0, 0, "no partial map was kept");
    server.stop().await;
}

async fn eight_identical_requests_compute_once(store: Backend) {
    let server = TestServer::on(&store).await;
    let channel = server.channel().await;
    let ids = upload_amcs(&channel, &sample("cmu-16/16.asf"), &sample_clips("cmu-16", None)).await;
    put_class(&channel, "soldier", &ids, vec![wounded()]).await;
    build(&channel, "soldier").await;
    let options =
        pb::MapOptions { grid: Some(pb::Grid { size_m: 20.0, cells: 20 }), ..Default::default() };
    let model = pb::ModelRef {
        class_name: "soldier".into(),
        variant: String::new(),
        behavior: "walk".into(),
    };
    let calls = (0..8).map(|_| {
        let (channel, options, model) = (channel.clone(), options.clone(), model.clone());
        tokio::spawn(async move {
            let mut maps = CostMapServiceClient::new(channel);
            let request = pb::ComputeCostMapRequest {
                model: Some(model),
                options: Some(options),
                png: false,
                start: None,
            };
            let mut events = maps.compute_cost_map(request).await.unwrap().into_inner();
            while let Some(event) = events.message().await.unwrap() {
                if let Some(pb::cost_map_event::Event::Map(map)) = event.event {
                    return map;
                }
            }
            panic!("no map")
        })
    });
    let maps: Vec<pb::CostMap> = futures_join(calls).await;
    assert_eq!(
        server.engine().counts().maps_computed.load(Ordering::Relaxed),
        1,
        "one computation for eight"
    );
    for map in &maps[1..] {
        assert_eq!(map.cache_key, maps[0].cache_key);
        assert_eq!(map.seconds_f32, maps[0].seconds_f32);
    }
    server.stop().await;
}

async fn futures_join<T: Send + 'static>(
    handles: impl Iterator<Item = tokio::task::JoinHandle<T>>,
) -> Vec<T> {
    let mut out = Vec::new();
    for h in handles.collect::<Vec<_>>() {
        out.push(h.await.unwrap());
    }
    out
}

async fn health_says_not_serving_until_the_store_is_open(store: Backend) {
    use tonic_health::pb::health_check_response::ServingStatus;
    use tonic_health::pb::{HealthCheckRequest, health_client::HealthClient};
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let url = format!("http://{}", listener.local_addr().unwrap());
    let running = motioncost::service::start(listener, &motioncost::service::Options::default())
        .await
        .unwrap();
    let channel = Channel::from_shared(url).unwrap().connect().await.unwrap();
    let mut health = HealthClient::new(channel.clone());
    let check = HealthCheckRequest { service: "motioncost.v1.ClipService".into() };
    let status = health.check(check.clone()).await.unwrap().into_inner().status();
    assert_eq!(status, ServingStatus::NotServing);
    let e = ClipServiceClient::new(channel.clone())
        .list_clips(pb::ListClipsRequest::default())
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::Unavailable, "{e:?}");
    let data = tempfile::tempdir().unwrap();
    let config = store.config(data.path());
    let opened = config.store.open().await.unwrap();
    let engine = motioncost::service::Engine::new(opened, &config).await.unwrap();
    running.ready(std::sync::Arc::new(engine)).await;
    assert_eq!(health.check(check).await.unwrap().into_inner().status(), ServingStatus::Serving);
    assert_eq!(clip_count(&channel).await, 0);
}

async fn health_and_reflection_answer(store: Backend) {
    use tonic_health::pb::health_check_response::ServingStatus;
    use tonic_health::pb::{HealthCheckRequest, health_client::HealthClient};
    let server = TestServer::on(&store).await;
    let channel = server.channel().await;
    let mut health = HealthClient::new(channel.clone());
    for service in ["", "motioncost.v1.ClipService", "motioncost.v1.QueryService"] {
        let status = health.check(HealthCheckRequest { service: service.into() }).await.unwrap();
        assert_eq!(status.into_inner().status(), ServingStatus::Serving, "{service:?}");
    }
    let e = health.check(HealthCheckRequest { service: "nope".into() }).await.unwrap_err();
    assert_eq!(e.code(), Code::NotFound);

    use tonic_reflection::pb::v1::ServerReflectionRequest;
    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;
    let mut reflection = ServerReflectionClient::new(channel.clone());
    let request = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let mut responses = reflection
        .server_reflection_info(tokio_stream::iter(vec![request]))
        .await
        .unwrap()
        .into_inner();
    let response = responses.message().await.unwrap().unwrap();
    let Some(MessageResponse::ListServicesResponse(list)) = response.message_response else {
        panic!("{response:?}")
    };
    let names: Vec<String> = list.service.into_iter().map(|s| s.name).collect();
    for service in [
        "motioncost.v1.ClipService",
        "motioncost.v1.GraphService",
        "motioncost.v1.CostMapService",
        "motioncost.v1.QueryService",
        "grpc.health.v1.Health",
    ] {
        assert!(names.iter().any(|n| n == service), "{service} in {names:?}");
    }

    use tonic_reflection::pb::v1alpha::ServerReflectionRequest as AlphaReflectionRequest;
    use tonic_reflection::pb::v1alpha::server_reflection_client::ServerReflectionClient as AlphaClient;
    use tonic_reflection::pb::v1alpha::server_reflection_request::MessageRequest as AlphaRequest;
    let mut alpha = AlphaClient::new(channel.clone());
    let request = AlphaReflectionRequest {
        host: String::new(),
        message_request: Some(AlphaRequest::FileContainingSymbol(
            "motioncost.v1.QueryService".into(),
        )),
    };
    let mut responses =
        alpha.server_reflection_info(tokio_stream::iter(vec![request])).await.unwrap().into_inner();
    assert!(responses.message().await.unwrap().unwrap().message_response.is_some());
    server.stop().await;
}

on_both_stores!(
    bad_uploads_get_invalid_argument_with_the_place_and_leave_nothing,
    absurd_requests_get_the_right_codes_and_the_server_keeps_serving,
    a_cancelled_build_and_a_cancelled_map_stop,
    eight_identical_requests_compute_once,
    health_says_not_serving_until_the_store_is_open,
    health_and_reflection_answer,
);

/// Capture no person made is refused at upload with the figures and the
/// unit that fits, or kept with a warning when the upload accepts it; a
/// build that guts its capture says so; a variant whose edits leave
/// nothing is refused, at PutClass once a build shows it. The store plays
/// no part here, so redb alone.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn doubtful_capture_is_refused_or_named() {
    let server = TestServer::start().await;
    let channel = server.channel().await;
    // A walker in meters sent as centimeters: 1.7 cm tall.
    let mut tiny = header("tiny.bvh", pb::ClipFormat::Bvh);
    tiny.unit = "centimeters".into();
    let e = upload_bytes(&channel, tiny.clone(), &bvh(2.0, 1.4)).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
    assert!(e.message().contains("stands 0.02 m tall"), "{}", e.message());
    assert!(e.message().contains("unit meters would make it 1.6"), "{}", e.message());
    assert_eq!(clip_count(&channel).await, 0, "a refused upload leaves nothing");
    tiny.accept_implausible = true;
    let kept = upload_bytes(&channel, tiny, &bvh(2.0, 1.4)).await.unwrap().clip.unwrap();
    assert!(kept.accept_implausible && kept.warnings[0].starts_with("accepted as it is"));
    let fine =
        upload_bytes(&channel, header("walk.bvh", pb::ClipFormat::Bvh), &bvh(2.0, 1.4)).await;
    let fine = fine.unwrap().clip.unwrap();
    assert!((fine.height_m - 1.7).abs() < 0.05, "{}", fine.height_m);
    assert!((fine.mean_speed_mps - 1.4).abs() < 0.05, "{}", fine.mean_speed_mps);
    assert_eq!((fine.facing_source.as_str(), fine.warnings.len()), ("feet", 0));

    // Four walks and one short run: the run keeps a sixth of its frames.
    let takes: Vec<_> = ["16_15", "16_16", "16_17", "16_53"]
        .iter()
        .map(|t| sample(&format!("cmu-16/{t}.amc")))
        .collect();
    let ids = upload_amcs(&channel, &sample("cmu-16/16.asf"), &takes).await;
    use pb::graph_edit::Edit;
    let frozen = pb::Variant {
        name: "frozen".into(),
        edits: vec![pb::GraphEdit { edit: Some(Edit::MaxSpeedMps(0.01)) }],
    };
    put_class(&channel, "walker", &ids, vec![frozen.clone()]).await;
    let mut graphs = GraphServiceClient::new(channel.clone());
    let built =
        graphs.build_graph(pb::BuildGraphRequest { class_name: "walker".into(), full: false });
    let mut events = built.await.unwrap().into_inner();
    let e = loop {
        match events.message().await {
            Ok(Some(_)) => continue,
            Ok(None) => panic!("a build of an emptied variant is refused"),
            Err(e) => break e,
        }
    };
    assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
    assert!(e.message().contains("walker/frozen has no edges left"), "{}", e.message());
    assert!(e.message().contains("max speed 0.01 m/s"), "{}", e.message());

    put_class(&channel, "walker", &ids, vec![]).await;
    let (_, graph) = build(&channel, "walker").await;
    let warnings = graph.report.unwrap().warnings;
    assert!(
        warnings.iter().any(|w| w.starts_with("behavior \"run\" keeps") && w.contains("of its")),
        "{warnings:?}"
    );
    // Now the last build shows the variant empty: PutClass refuses it.
    let mut class = crate::support::server::class("walker", &ids, vec![frozen]);
    class.clips.iter_mut().for_each(|c| c.labels.clear());
    let e = graphs.put_class(pb::PutClassRequest { class: Some(class) }).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
    assert_eq!(field_of(&e).as_deref(), Some("class.variants[0].edits"));
    server.stop().await;
}
