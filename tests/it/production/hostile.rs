//! Hostile input over the wire: bytes no generated client would send
//! (garbage and truncated protobuf, a frame header claiming 4 GiB, an
//! oversized message, HTTP/1.1 and silence on the gRPC port) and numbers
//! no simulator should (NaN and ∞ poses, a grid of 10⁹ cells). Each gets
//! its status code, and afterwards a fresh connection still gets health
//! SERVING and real answers.

use std::net::SocketAddr;

use bytes::{BufMut, Bytes, BytesMut};
use motioncost::service::pb;
use prost::Message;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tonic::{Code, Status};
use tonic_types::StatusExt;

use crate::support::client::{Client, Metadata};
use crate::support::server::{TestServer, build, put_class, upload_amcs};
use crate::support::{sample, sample_clips};

/// A fresh connection gets health SERVING and a real answer.
async fn still_serves(server: &TestServer) {
    let mut client = Client::new(server.channel().await, Metadata::default());
    assert!(client.serving().await, "health says SERVING");
    let listed = client.clips.list_clips(pb::ListClipsRequest::default()).await;
    listed.expect("the server still answers a real call");
}

/// A gRPC message as it goes on the wire: uncompressed flag, big-endian
/// length, then the bytes.
fn frame(length: u32, payload: &[u8]) -> Bytes {
    let mut framed = BytesMut::with_capacity(5 + payload.len());
    framed.put_u8(0);
    framed.put_u32(length);
    framed.put_slice(payload);
    framed.freeze()
}

/// One call to `path` whose request body is `body`, byte for byte, over a
/// new HTTP/2 connection: what no generated client would send. Returns the
/// call's status (from the headers of a trailers-only answer, or the
/// trailers).
async fn raw_call(addr: SocketAddr, path: &str, body: Bytes) -> Status {
    let tcp = TcpStream::connect(addr).await.expect("connects");
    let (client, connection) = h2::client::handshake(tcp).await.expect("HTTP/2 handshake");
    tokio::spawn(connection);
    let mut client = client.ready().await.expect("the connection is ready");
    // The one place these calls get their headers: a token would be an
    // `authorization` header here.
    let request = http::Request::post(format!("http://{addr}{path}"))
        .header("content-type", "application/grpc")
        .header("te", "trailers")
        .body(())
        .expect("a request");
    let (response, mut send) = client.send_request(request, false).expect("the request goes");
    send.send_data(body, true).expect("the body goes");
    let response = response.await.expect("a response");
    if let Some(status) = Status::from_header_map(response.headers()) {
        return status;
    }
    let mut body = response.into_body();
    while let Some(chunk) = body.data().await {
        let chunk = chunk.expect("the body reads");
        let _ = body.flow_control().release_capacity(chunk.len());
    }
    let trailers = body.trailers().await.expect("trailers read").expect("trailers");
    Status::from_header_map(&trailers).expect("a grpc-status trailer")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_and_oversized_messages_get_their_codes() {
    let server = TestServer::start().await;
    let addr = server.addr();

    let garbage = [0xff; 24];
    let status = raw_call(addr, "/motioncost.v1.ClipService/GetClip", frame(24, &garbage)).await;
    assert_eq!(status.code(), Code::Internal, "tonic calls an undecodable message INTERNAL");
    assert!(status.message().contains("decode"), "{status:?}");

    let whole = pb::GetClassRequest { name: "a".repeat(40) }.encode_to_vec();
    let cut = &whole[..whole.len() / 2];
    let status =
        raw_call(addr, "/motioncost.v1.GraphService/GetClass", frame(cut.len() as u32, cut)).await;
    assert_eq!(status.code(), Code::Internal, "{status:?}");
    assert!(status.message().contains("decode"), "{status:?}");

    // A streamed request: the handler meets the bad message mid-stream.
    let status = raw_call(addr, "/motioncost.v1.ClipService/Upload", frame(24, &garbage)).await;
    assert_eq!(status.code(), Code::Internal, "{status:?}");

    // The length is checked against the 64 MiB limit before anything is
    // reserved for the body, so the claim costs nothing.
    let status =
        raw_call(addr, "/motioncost.v1.ClipService/GetClip", frame(u32::MAX, b"short")).await;
    assert_eq!(status.code(), Code::OutOfRange, "tonic's code for too long a message");
    assert!(status.message().contains("4294967295"), "{status:?}");
    still_serves(&server).await;

    // A real message over the limit, from the generated client.
    let mut client = Client::new(server.channel().await, Metadata::default());
    let huge = pb::GetClassRequest { name: "x".repeat(64 << 20) };
    let status = client.graphs.get_class(huge).await.unwrap_err();
    assert_eq!(status.code(), Code::OutOfRange, "{status:?}");
    assert!(status.message().contains("too large"), "{status:?}");
    still_serves(&server).await;
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn http1_garbage_and_silent_connections_leave_others_served() {
    let server = TestServer::start().await;
    let mut http1 = TcpStream::connect(server.addr()).await.expect("connects");
    http1
        .write_all(b"GET / HTTP/1.1\r\nHost: localhost\r\n\r\n\x00\xff garbage \xfe\r\n")
        .await
        .expect("writes");
    let mut answer = Vec::new();
    // The server hangs up on a connection that does not start HTTP/2.
    let _ = http1.read_to_end(&mut answer).await;
    assert!(!answer.starts_with(b"HTTP/1.1 200"), "no HTTP/1.1 success: {answer:?}");

    let silent: Vec<TcpStream> = {
        let mut silent = Vec::new();
        for _ in 0..16 {
            silent.push(TcpStream::connect(server.addr()).await.expect("connects"));
        }
        silent
    };
    still_serves(&server).await;
    drop(silent);
    still_serves(&server).await;
    server.stop().await;
}

fn code_and_field(status: &Status) -> (Code, Option<String>) {
    let field = status
        .get_details_bad_request()
        .and_then(|b| b.field_violations.first().map(|v| v.field.clone()));
    (status.code(), field)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn non_finite_numbers_and_a_billion_cells_are_refused_by_name() {
    let server = TestServer::start().await;
    let channel = server.channel().await;
    let ids =
        upload_amcs(&channel, &sample("cmu-16/16.asf"), &sample_clips("cmu-16", Some("walk")))
            .await;
    put_class(&channel, "walker", &ids, vec![]).await;
    build(&channel, "walker").await;
    let mut client = Client::new(channel, Metadata::default());
    let walk = || pb::ModelRef {
        class_name: "walker".into(),
        variant: String::new(),
        behavior: "walk".into(),
    };
    let pose = |x_m, y_m, heading_rad| Some(pb::Pose { x_m, y_m, heading_rad });
    let point = |x_m, y_m| Some(pb::Point { x_m, y_m });
    let (nan, inf) = (f64::NAN, f64::INFINITY);

    // Path cost: the first bad query ends the stream with its field.
    for (query, field) in [
        (
            pb::PathCostQuery {
                start: pose(0.0, 0.0, inf),
                target: point(1.0, 0.0),
                ..Default::default()
            },
            "queries[0].start.heading_rad",
        ),
        (
            pb::PathCostQuery {
                start: pose(0.0, 0.0, 0.0),
                target: point(1.0, nan),
                ..Default::default()
            },
            "queries[0].target.y_m",
        ),
    ] {
        let query = pb::PathCostQuery { model: Some(walk()), ..query };
        let batch = pb::PathCostBatch { queries: vec![query], options: None, columns: None };
        let mut answers =
            client.queries.path_cost(tokio_stream::iter([batch])).await.unwrap().into_inner();
        let status = answers.message().await.unwrap_err();
        assert_eq!(code_and_field(&status), (Code::InvalidArgument, Some(field.into())));
    }

    let actor = |pose| {
        Some(pb::Actor { model: Some(walk()), pose, current: None, entity_id: String::new() })
    };
    for (situation, field) in [
        (
            pb::ReachFirstRequest { agent: actor(pose(nan, 0.0, 0.0)), ..Default::default() },
            "agent.pose.x_m",
        ),
        (
            pb::ReachFirstRequest {
                agent: actor(pose(0.0, 0.0, 0.0)),
                opponents: vec![actor(pose(1.0, -inf, 0.0)).unwrap()],
                ..Default::default()
            },
            "opponents[0].pose.y_m",
        ),
        (
            pb::ReachFirstRequest {
                agent: actor(pose(0.0, 0.0, 0.0)),
                target: point(nan, 1.0),
                ..Default::default()
            },
            "target.x_m",
        ),
    ] {
        let mut answers =
            client.queries.reach_first(tokio_stream::iter([situation])).await.unwrap().into_inner();
        let status = answers.message().await.unwrap_err();
        assert_eq!(code_and_field(&status), (Code::InvalidArgument, Some(field.into())));
    }

    for (start, goal, field) in [
        (pose(0.0, inf, 0.0), point(1.0, 1.0), "start.y_m"),
        (pose(0.0, 0.0, 0.0), point(nan, 1.0), "goal.x_m"),
    ] {
        let request = pb::SelectBehaviorRequest {
            class_name: "walker".into(),
            start,
            goal,
            behaviors: vec!["walk".into()],
            ..Default::default()
        };
        let status = client.queries.select_behavior(request).await.unwrap_err();
        assert_eq!(code_and_field(&status), (Code::InvalidArgument, Some(field.into())));
    }

    let environment = pb::Environment { start: pose(0.0, 0.0, nan), ..Default::default() };
    let options = pb::MapOptions { environment: Some(environment), ..Default::default() };
    let request = pb::ComputeCostMapRequest {
        model: Some(walk()),
        options: Some(options),
        png: false,
        start: None,
    };
    let status = client.map(request).await.unwrap_err();
    assert_eq!(
        code_and_field(&status),
        (Code::InvalidArgument, Some("options.environment.start.heading_rad".into()))
    );

    // Map options the library checks name its own parameter (`alpha`,
    // `environment.obstacles[0]`), so only the name's end is asserted.
    let triangle = |y_m| pb::Polygon {
        vertices: vec![
            pb::Point { x_m: 1.0, y_m },
            pb::Point { x_m: 2.0, y_m: 0.0 },
            pb::Point { x_m: 2.0, y_m: 1.0 },
        ],
    };
    let obstacle = pb::Environment {
        start: pose(0.0, 0.0, 0.0),
        obstacles: vec![triangle(nan)],
        zones: vec![],
    };
    for (options, field) in [
        (pb::MapOptions { alpha: nan, ..Default::default() }, "alpha"),
        (pb::MapOptions { clearance_m: Some(nan), ..Default::default() }, "clearance_m"),
        (pb::MapOptions { clearance_m: Some(-0.1), ..Default::default() }, "clearance_m"),
        (pb::MapOptions { clearance_m: Some(1e9), ..Default::default() }, "clearance_m"),
        (pb::MapOptions { environment: Some(obstacle), ..Default::default() }, "obstacles[0]"),
    ] {
        let request = pb::ComputeCostMapRequest {
            model: Some(walk()),
            options: Some(options),
            png: false,
            start: None,
        };
        let (code, named) = code_and_field(&client.map(request).await.unwrap_err());
        assert_eq!(code, Code::InvalidArgument);
        assert!(named.as_deref().is_some_and(|n| n.ends_with(field)), "{named:?} names {field}");
    }

    // 31623² > 10⁹ cells: refused before anything is allocated, naming the
    // limit, whichever call asks.
    let billion = pb::MapOptions {
        grid: Some(pb::Grid { size_m: 1000.0, cells: 31623 }),
        ..Default::default()
    };
    let request = pb::ComputeCostMapRequest {
        model: Some(walk()),
        options: Some(billion.clone()),
        png: false,
        start: None,
    };
    let map_status = client.map(request).await.unwrap_err();
    let query = pb::PathCostQuery {
        model: Some(walk()),
        start: pose(0.0, 0.0, 0.0),
        target: point(1.0, 0.0),
        ..Default::default()
    };
    let batch = pb::PathCostBatch { queries: vec![query], options: Some(billion), columns: None };
    let mut answers =
        client.queries.path_cost(tokio_stream::iter([batch])).await.unwrap().into_inner();
    let path_status = answers.message().await.unwrap_err();
    for status in [map_status, path_status] {
        assert!(
            matches!(status.code(), Code::InvalidArgument | Code::ResourceExhausted),
            "{status:?}"
        );
        assert!(status.message().contains("max_cells_per_side"), "the limit named: {status:?}");
    }
    still_serves(&server).await;
    server.stop().await;
}
