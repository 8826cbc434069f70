//! Observability through the real binary: `/metrics` counts calls by
//! method and code (streams when they end, a cancelled one as CANCELLED)
//! and shows the engine's cache, work and store; every response carries
//! its request id; `--log-format json` writes one JSON object a line.

use std::io::{Read, Write};

use motioncost::service::pb::{
    self, cost_map_service_client::CostMapServiceClient, graph_service_client::GraphServiceClient,
    query_service_client::QueryServiceClient,
};
use tonic::Code;
use tonic::transport::Channel;

use crate::support::process::Served;
use crate::support::server::{build, put_class, upload_amcs};
use crate::support::{sample, sample_clips};

/// One scrape of `/metrics`.
struct Scrape(String);

impl Scrape {
    /// `GET /metrics` over a plain socket.
    fn of(addr: &str) -> Self {
        let mut socket = std::net::TcpStream::connect(addr).expect("metrics port");
        write!(socket, "GET /metrics HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n")
            .unwrap();
        let mut response = String::new();
        socket.read_to_string(&mut response).expect("a scrape");
        let (head, body) = response.split_once("\r\n\r\n").expect("headers, then the body");
        assert!(head.starts_with("HTTP/1.1 200"), "{head}");
        Self(body.to_string())
    }

    /// The sum of the series of `name` whose labels include `labels`; 0
    /// when there is none (a counter nothing has counted yet).
    fn value(&self, name: &str, labels: &[(&str, &str)]) -> f64 {
        let mut sum = 0.0;
        for line in self.0.lines().filter(|l| !l.starts_with('#')) {
            let Some((series, value)) = line.rsplit_once(' ') else { continue };
            let (series_name, series_labels) = match series.split_once('{') {
                Some((n, rest)) => (n, rest.trim_end_matches('}')),
                None => (series, ""),
            };
            let has = |(k, v): &(&str, &str)| {
                series_labels.split(',').any(|pair| pair == format!("{k}=\"{v}\""))
            };
            if series_name == name && labels.iter().all(has) {
                sum += value.parse::<f64>().unwrap_or_else(|e| panic!("{line}: {e}"));
            }
        }
        sum
    }

    fn handled(&self, method: &str, code: &str) -> f64 {
        self.value("grpc_server_handled_total", &[("grpc_method", method), ("grpc_code", code)])
    }
}

fn walk() -> pb::ModelRef {
    pb::ModelRef { class_name: "walker".into(), variant: String::new(), behavior: "walk".into() }
}

/// The walker's default cost map, to the end of its stream.
async fn walk_map(channel: &Channel) -> pb::CostMap {
    let request =
        pb::ComputeCostMapRequest { model: Some(walk()), options: None, png: false, start: None };
    let mut client = CostMapServiceClient::new(channel.clone());
    let mut events = client.compute_cost_map(request).await.expect("map starts").into_inner();
    let mut map = None;
    while let Some(event) = events.message().await.expect("map streams") {
        if let Some(pb::cost_map_event::Event::Map(m)) = event.event {
            map = Some(m);
        }
    }
    map.expect("a map")
}

fn get_class(name: &str, id: Option<&str>) -> tonic::Request<pb::GetClassRequest> {
    let mut request = tonic::Request::new(pb::GetClassRequest { name: name.into() });
    if let Some(id) = id {
        request.metadata_mut().insert("x-request-id", id.parse().unwrap());
    }
    request
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn metrics_count_every_call_by_method_and_code_and_show_the_engine() {
    let data = tempfile::tempdir().unwrap();
    let server = Served::start(data.path(), &["--metrics-listen", "127.0.0.1:0"]);
    let metrics = server.metrics().expect("serve prints the metrics address");
    let channel = server.connect().await;

    let clips = sample_clips("cmu-16", Some("walk"));
    let ids = upload_amcs(&channel, &sample("cmu-16/16.asf"), &clips).await;
    put_class(&channel, "walker", &ids, vec![]).await;
    build(&channel, "walker").await;
    let mut graphs = GraphServiceClient::new(channel.clone());
    graphs.get_class(get_class("walker", None)).await.expect("a class");
    let missing = graphs.get_class(get_class("nope", None)).await.unwrap_err();
    assert_eq!(missing.code(), Code::NotFound);
    let (first, again) = (walk_map(&channel).await, walk_map(&channel).await);
    assert!(!first.cached && again.cached);
    let after_maps = Scrape::of(&metrics);
    assert_eq!(after_maps.value("motioncost_cache_misses_total", &[]), 1.0);
    assert_eq!(after_maps.value("motioncost_cache_hits_total", &[]), 1.0);
    assert_eq!(after_maps.value("motioncost_cache_maps", &[]), 1.0);
    assert!(after_maps.value("motioncost_cache_bytes", &[]) > 0.0);

    let query = pb::PathCostQuery {
        id: 7,
        model: Some(walk()),
        start: Some(pb::Pose::default()),
        target: Some(pb::Point { x_m: 2.0, y_m: 0.0 }),
        start_entity: String::new(),
    };
    let batch = pb::PathCostBatch { queries: vec![query], options: None, columns: None };
    let mut queries = QueryServiceClient::new(channel.clone());
    let mut answers = queries.path_cost(tokio_stream::iter([batch])).await.unwrap().into_inner();
    let answered = answers.message().await.unwrap().expect("an answer batch");
    assert_eq!(answered.answers[0].id, 7);
    assert!(answers.message().await.unwrap().is_none(), "the stream ends");

    // A watch never ends on its own: the client drops it mid-stream.
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel.clone());
    let watch = tonic_health::pb::HealthCheckRequest { service: String::new() };
    let mut watching = health.watch(watch).await.unwrap().into_inner();
    watching.message().await.unwrap().expect("the current status");
    drop(watching);
    // The server learns of the cancel after the client: wait for it.
    let mut end = Scrape::of(&metrics);
    for _ in 0..600 {
        if end.handled("Watch", "CANCELLED") > 0.0 {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
        end = Scrape::of(&metrics);
    }

    let uploads = (ids.len() + 1) as f64;
    let upload = [("grpc_method", "Upload"), ("grpc_type", "client_stream")];
    assert_eq!(end.value("grpc_server_started_total", &upload), uploads);
    assert_eq!(end.handled("Upload", "OK"), uploads);
    assert_eq!(end.handled("BuildGraph", "OK"), 1.0);
    assert_eq!(end.handled("GetClass", "OK"), 1.0);
    assert_eq!(end.handled("GetClass", "NOT_FOUND"), 1.0);
    assert_eq!(end.handled("ComputeCostMap", "OK"), 2.0);
    assert_eq!(end.handled("PathCost", "OK"), 1.0);
    assert_eq!(end.handled("Watch", "CANCELLED"), 1.0);
    let path_cost = [("grpc_service", "motioncost.v1.QueryService"), ("grpc_type", "bidi_stream")];
    assert_eq!(end.value("grpc_server_started_total", &path_cost), 1.0);
    let get = [("grpc_method", "GetClass"), ("grpc_type", "unary")];
    assert_eq!(end.value("grpc_server_handling_seconds_count", &get), 2.0);
    assert_eq!(
        end.value("grpc_server_started_total", &[]),
        end.value("grpc_server_handled_total", &[]),
        "every call that started has ended, with a code"
    );
    assert_eq!(end.value("grpc_server_handled_total", &[("grpc_code", "UNKNOWN")]), 0.0);
    assert_eq!(end.value("motioncost_build_seconds_count", &[]), 1.0);
    assert!(end.value("motioncost_map_seconds_count", &[]) >= 1.0);
    assert!(end.value("motioncost_build_seconds_sum", &[]) > 0.0);
    assert!(end.value("motioncost_store_bytes", &[]) > 0.0);
    assert_eq!(end.value("motioncost_builds_in_flight", &[]), 0.0);
    assert_eq!(end.value("motioncost_work_rejected_total", &[]), 0.0);
    assert!(end.0.contains("# TYPE motioncost_work_queued gauge"), "{}", end.0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_response_carries_its_request_id_errors_too_and_so_does_the_log() {
    let data = tempfile::tempdir().unwrap();
    let mut server = Served::start(data.path(), &[]);
    let mut graphs = GraphServiceClient::new(server.connect().await);
    let id = |metadata: &tonic::metadata::MetadataMap| {
        metadata.get("x-request-id").expect("an x-request-id").to_str().unwrap().to_string()
    };

    let mut listed = tonic::Request::new(pb::ListClassesRequest {});
    listed.metadata_mut().insert("x-request-id", "abc".parse().unwrap());
    assert_eq!(id(graphs.list_classes(listed).await.unwrap().metadata()), "abc");
    let made = id(graphs.list_classes(pb::ListClassesRequest {}).await.unwrap().metadata());
    assert!(made.len() == 32 && made.bytes().all(|b| b.is_ascii_hexdigit()), "{made}");

    let failed = graphs.get_class(get_class("nope", Some("abc-err"))).await.unwrap_err();
    assert_eq!((failed.code(), id(failed.metadata()).as_str()), (Code::NotFound, "abc-err"));
    let failed = graphs.get_class(get_class("nope", None)).await.unwrap_err();
    assert_eq!(id(failed.metadata()).len(), 32);
    let too_long = "x".repeat(129);
    let failed = graphs.get_class(get_class("nope", Some(&too_long))).await.unwrap_err();
    assert_eq!(id(failed.metadata()).len(), 32, "an unreasonable id is replaced");

    let line = server.wait_for("request_id=abc-err");
    assert!(line.contains("method=/motioncost.v1.GraphService/GetClass"), "{line}");
    assert!(line.contains("code=NOT_FOUND") && line.contains("close"), "{line}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn json_logs_are_one_object_a_line_and_a_call_closes_with_its_span() {
    let data = tempfile::tempdir().unwrap();
    let mut server = Served::start(data.path(), &["--log-format", "json"]);
    let mut graphs = GraphServiceClient::new(server.connect().await);
    graphs.get_class(get_class("nope", Some("json-1"))).await.unwrap_err();

    server.wait_for("json-1");
    let started = server.said.iter().position(|l| l.starts_with("motioncost listening on "));
    let parsed: Vec<serde_json::Value> = server.said[started.expect("a start line") + 1..]
        .iter()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l:?} is not JSON: {e}")))
        .collect();
    assert!(parsed.iter().all(|v| v["level"].is_string() && v["timestamp"].is_string()));
    let close = parsed.last().unwrap();
    assert_eq!(close["fields"]["message"], "close");
    assert!(close["fields"]["time.busy"].is_string(), "{close}");
    let span = &close["span"];
    assert_eq!(span["name"], "rpc");
    assert_eq!(span["method"], "/motioncost.v1.GraphService/GetClass");
    assert_eq!(span["request_id"], "json-1");
    assert_eq!(span["code"], "NOT_FOUND");
    assert!(span["peer"].as_str().is_some_and(|p| p.starts_with("127.0.0.1:")), "{span}");
}
