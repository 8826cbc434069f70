//! PathCost's columnar batches (one packed array per coordinate, as numpy
//! clients send them) against its rows on a real server: the same
//! seconds, ids echoed only when sent, the form of the answer following
//! the form asked, both forms on one stream, and bad columns refused with
//! the column named.

use rand::{RngExt, SeedableRng};
use tonic::Code;
use tonic::transport::Channel;

use crate::support::sample;
use crate::support::server::{TestServer, build, field_of, put_class, upload_amcs};
use motioncost::service::pb::{self, query_service_client::QueryServiceClient};

/// A server with class `runner`: subject 16's run and walk.
async fn runner_server() -> (TestServer, Channel) {
    let server = TestServer::start().await;
    let channel = server.channel().await;
    let clips = [sample("cmu-16/16_35.amc"), sample("cmu-16/16_15.amc")];
    let ids = upload_amcs(&channel, &sample("cmu-16/16.asf"), &clips).await;
    put_class(&channel, "runner", &ids, vec![]).await;
    build(&channel, "runner").await;
    (server, channel)
}

fn run() -> pb::ModelRef {
    pb::ModelRef { class_name: "runner".into(), variant: String::new(), behavior: "run".into() }
}

/// `n` queries from random poses to random targets, most of them ahead
/// (where a run reaches), some behind or off the map.
fn random_columns(n: usize, seed: u64) -> pb::PathCostColumns {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut c = pb::PathCostColumns { model: Some(run()), ..Default::default() };
    for i in 0..n {
        c.ids.push(1000 + 7 * i as u64);
        c.start_x_m.push(rng.random_range(-50.0..50.0));
        c.start_y_m.push(rng.random_range(-50.0..50.0));
        let heading: f64 = rng.random_range(-4.0..4.0);
        c.start_heading_rad.push(heading);
        let (ahead, left) = (rng.random_range(-4.0..10.0), rng.random_range(-3.0..3.0));
        let (sin, cos) = heading.sin_cos();
        c.target_x_m.push(c.start_x_m[i] + cos * ahead - sin * left);
        c.target_y_m.push(c.start_y_m[i] + sin * ahead + cos * left);
    }
    c
}

/// The same queries as rows.
fn rows(c: &pb::PathCostColumns) -> Vec<pb::PathCostQuery> {
    (0..c.start_x_m.len())
        .map(|i| pb::PathCostQuery {
            id: c.ids[i],
            model: c.model.clone(),
            start: Some(pb::Pose {
                x_m: c.start_x_m[i],
                y_m: c.start_y_m[i],
                heading_rad: c.start_heading_rad[i],
            }),
            target: Some(pb::Point { x_m: c.target_x_m[i], y_m: c.target_y_m[i] }),
            start_entity: String::new(),
        })
        .collect()
}

fn of_rows(queries: Vec<pb::PathCostQuery>) -> pb::PathCostBatch {
    pb::PathCostBatch { queries, options: None, columns: None }
}

fn of_columns(columns: pb::PathCostColumns) -> pb::PathCostBatch {
    pb::PathCostBatch { queries: Vec::new(), options: None, columns: Some(columns) }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn columns_answer_as_rows_do_in_the_form_asked() {
    let (server, channel) = runner_server().await;
    let columns = random_columns(5000, 11);
    let mut without_ids = columns.clone();
    without_ids.ids.clear();
    // Rows, columns with ids, columns without: one stream, answered in order.
    let batches =
        vec![of_rows(rows(&columns)), of_columns(columns.clone()), of_columns(without_ids)];
    let mut client = QueryServiceClient::new(channel.clone());
    let mut answers = client.path_cost(tokio_stream::iter(batches)).await.unwrap().into_inner();
    let by_rows = answers.message().await.unwrap().expect("the rows' answers");
    let with_ids = answers.message().await.unwrap().expect("the columns' answers");
    let bare = answers.message().await.unwrap().expect("the id-less columns' answers");
    assert!(answers.message().await.unwrap().is_none(), "three batches, three answers");

    assert!(by_rows.columns.is_none(), "rows are answered in rows");
    assert_eq!(by_rows.answers.len(), 5000);
    let ids: Vec<u64> = by_rows.answers.iter().map(|a| a.id).collect();
    assert_eq!(ids, columns.ids);
    let reachable = by_rows.answers.iter().filter(|a| a.reachable).count();
    assert!(reachable > 300 && reachable < 4000, "{reachable} of 5000 reachable");

    for (answer, ids) in [(&with_ids, columns.ids.clone()), (&bare, Vec::new())] {
        assert!(answer.answers.is_empty(), "columns are answered in columns");
        let c = answer.columns.as_ref().expect("answer columns");
        assert_eq!(c.ids, ids, "ids echoed exactly when sent");
        assert_eq!((c.seconds.len(), c.reachable.len()), (5000, 5000));
        for (i, row) in by_rows.answers.iter().enumerate() {
            assert_eq!(c.reachable[i], row.reachable, "query {i}");
            if row.reachable {
                assert_eq!(c.seconds[i].to_bits(), row.seconds.to_bits(), "query {i}");
            }
        }
    }
    // An empty batch of columns is answered with empty columns.
    let empty = pb::PathCostColumns { model: Some(run()), ..Default::default() };
    let mut answers =
        client.path_cost(tokio_stream::iter([of_columns(empty)])).await.unwrap().into_inner();
    let answer = answers.message().await.unwrap().expect("an answer");
    assert_eq!(answer.columns.expect("columns").seconds.len(), 0);
    server.stop().await;
}

/// The field a one-batch stream of `batch` is refused for.
async fn refused(channel: &Channel, batch: pb::PathCostBatch) -> (Code, Option<String>, String) {
    let mut client = QueryServiceClient::new(channel.clone());
    let mut answers = client.path_cost(tokio_stream::iter([batch])).await.unwrap().into_inner();
    let e = answers.message().await.expect_err("the batch is refused");
    (e.code(), field_of(&e), e.message().to_string())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_columns_are_refused_naming_the_column() {
    let (server, channel) = runner_server().await;
    let good = random_columns(8, 5);
    let invalid = |field: &str| (Code::InvalidArgument, Some(field.to_string()));

    let mut short = good.clone();
    short.target_y_m.pop();
    let (code, field, message) = refused(&channel, of_columns(short)).await;
    assert_eq!((code, field), invalid("columns.target_y_m"));
    assert!(message.contains("has 7 values") && message.contains("has 8"), "{message}");

    let mut ids = good.clone();
    ids.ids.push(1);
    let (code, field, _) = refused(&channel, of_columns(ids)).await;
    assert_eq!((code, field), invalid("columns.ids"));

    let mut nan = good.clone();
    nan.start_heading_rad[2] = f64::NAN;
    let (code, field, _) = refused(&channel, of_columns(nan)).await;
    assert_eq!((code, field), invalid("columns.start_heading_rad[2]"));

    let mut infinite = good.clone();
    infinite.target_x_m[7] = f64::INFINITY;
    let (code, field, _) = refused(&channel, of_columns(infinite)).await;
    assert_eq!((code, field), invalid("columns.target_x_m[7]"));

    let mut no_model = good.clone();
    no_model.model = None;
    let (code, field, _) = refused(&channel, of_columns(no_model)).await;
    assert_eq!((code, field), invalid("columns.model"));

    let mut no_behavior = good.clone();
    no_behavior.model.as_mut().unwrap().behavior.clear();
    let (code, field, _) = refused(&channel, of_columns(no_behavior)).await;
    assert_eq!((code, field), invalid("columns.model.behavior"));

    let both = pb::PathCostBatch { queries: rows(&good), options: None, columns: Some(good) };
    let (code, field, message) = refused(&channel, both).await;
    assert_eq!((code, field), invalid("columns"));
    assert!(message.contains("not both"), "{message}");
    server.stop().await;
}
