//! The client commands a newcomer meets first, against the real server on
//! an ephemeral port: `client health` (and its exit code), `client graph`
//! with its capability report and sheet, `client validate`, each matching
//! its local twin, and every subcommand's text output showing its numbers.

use std::time::Duration;

use crate::client::{client, json, motioncost, s, succeeds};
use crate::support::sample;
use crate::support::server::{TestServer, build, put_class, upload_amcs, wounded};
use motioncost::service::server::SERVICES;
use serde_json::{Value, json};

const WALKS: [&str; 3] = ["16_15", "16_16", "16_12"];
const RUNS: [&str; 2] = ["35", "36"];

fn clip_paths() -> Vec<std::path::PathBuf> {
    let walks = WALKS.iter().map(|w| sample(&format!("cmu-16/{w}.amc")));
    walks.chain(RUNS.iter().map(|r| sample(&format!("cmu-16/16_{r}.amc")))).collect()
}

/// A server with class `soldier` (three walks, two runs, the `wounded`
/// variant) built.
async fn served_soldier() -> TestServer {
    let server = TestServer::start().await;
    let channel = server.channel().await;
    let ids = upload_amcs(&channel, &sample("cmu-16/16.asf"), &clip_paths()).await;
    put_class(&channel, "soldier", &ids, vec![wounded()]).await;
    build(&channel, "soldier").await;
    server
}

/// Runs a command that must fail; returns its stdout and stderr.
async fn fails(args: &[String]) -> (String, String) {
    let out = motioncost(args.to_vec()).await;
    let (stdout, stderr) =
        (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(!out.status.success(), "{args:?} should fail: {stdout}");
    assert!(!stderr.contains("panicked"), "{args:?} panicked: {stderr}");
    (stdout.into_owned(), stderr.into_owned())
}

/// Runs a command's text form; checks that it shows its figures.
async fn text(args: &[String]) -> String {
    let out = String::from_utf8_lossy(&succeeds(args).await.stdout).into_owned();
    assert!(!out.trim().is_empty(), "{args:?} printed nothing");
    assert!(!out.contains("items]"), "{args:?} hides numbers:\n{out}");
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_answers_per_service_and_fails_unless_serving() {
    let server = TestServer::start().await;
    let table = text(&client(&server, &["health"])).await;
    for service in SERVICES.iter().chain(&["(overall)"]) {
        let line = table.lines().find(|l| l.starts_with(service)).unwrap_or_else(|| {
            panic!("no {service} in\n{table}");
        });
        assert!(line.ends_with(" SERVING"), "{line}");
    }
    let all = json(&client(&server, &["health", "--json"])).await;
    assert_eq!(all["serving"], true);
    assert_eq!(all["services"].as_array().unwrap().len(), SERVICES.len() + 1);
    assert_eq!(all["services"][0], json!({ "service": "", "status": "SERVING" }));
    let one =
        json(&client(&server, &["health", "--service", "motioncost.v1.QueryService", "--json"]))
            .await;
    assert_eq!(
        one["services"],
        json!([{ "service": "motioncost.v1.QueryService", "status": "SERVING" }])
    );
    let (_, err) = fails(&client(&server, &["health", "--service", "motioncost.v1.Nothing"])).await;
    assert!(err.contains("NotFound") && err.contains("motioncost.v1.Nothing"), "{err}");
    let url = server.url();
    server.stop().await;
    let (_, err) = fails(&["client", "--server", url.as_str(), "health"].map(String::from)).await;
    assert!(err.contains(&format!("connecting to {url}")), "{err}");

    // A server whose store is not open yet says so, and the command fails.
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let url = format!("http://{}", listener.local_addr().unwrap());
    let starting = motioncost::service::start(listener, &Default::default()).await.unwrap();
    let args = ["client", "--server", url.as_str(), "health"].map(String::from);
    let (table, err) = fails(&args).await;
    assert!(
        table.contains("motioncost.v1.QueryService") && table.contains("NOT_SERVING"),
        "{table}"
    );
    assert!(err.contains("not serving") && err.contains("(overall) is NOT_SERVING"), "{err}");
    starting.shutdown(Duration::from_secs(5)).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn graph_describes_reports_capability_and_draws_the_sheet() {
    let server = served_soldier().await;
    let scratch = tempfile::tempdir().unwrap();

    let own = json(&client(&server, &["graph", "soldier", "--json"])).await;
    assert_eq!((own["class"].clone(), own["variant"].clone()), (json!("soldier"), Value::Null));
    assert_eq!((own["version"].clone(), own["class_version"].clone()), (json!(1), json!(1)));
    assert_eq!(own["variants"], json!(["wounded"]));
    assert!(own["behaviors"]["run"]["edges"].as_u64() > Some(0), "{own}");
    let hurt =
        json(&client(&server, &["graph", "soldier", "--variant", "wounded", "--json"])).await;
    assert_eq!(hurt["variant"], "wounded");
    assert_eq!(hurt["behaviors"]["run"]["edges"], 0, "wounded cannot run: {hurt}");
    assert_ne!(hurt["digest"], own["digest"]);
    let (_, err) = fails(&client(&server, &["graph", "soldier", "--variant", "tired"])).await;
    assert!(err.contains("\"tired\"") && err.contains("its variants: wounded"), "{err}");
    let (_, err) = fails(&client(&server, &["graph", "nobody"])).await;
    assert!(err.contains("NotFound") && err.contains("nobody"), "{err}");

    // The capability report: the local `graph report`'s figures and keys.
    let served = json(&client(&server, &["graph", "soldier", "--capability", "--json"])).await;
    let graph = scratch.path().join("soldier.mcgraph");
    let mut local =
        ["graph", "build", "--class", "soldier", "--json", "--out"].map(String::from).to_vec();
    local.push(s(&graph));
    local.extend(clip_paths().iter().map(|p| s(p)));
    json(&local).await;
    let here = json(&["graph".into(), "report".into(), s(&graph), "--json".into()]).await;
    let capability = &served["capability"];
    for key in
        ["class", "fps", "envelope_window_s", "asymmetry_m", "clips", "dropped_clips", "behaviors"]
    {
        assert_eq!(capability[key], here[key], "{key}");
    }
    let run = &capability["behaviors"][0];
    assert_eq!(run["behavior"], "run");
    assert_eq!(run["reach"].as_array().map(Vec::len), Some(3), "{run}");
    assert!(run["speed_mps"]["max"].as_f64() > Some(1.5), "{run}");
    let report =
        text(&client(&server, &["graph", "soldier", "--variant", "wounded", "--capability"])).await;
    assert!(
        report.contains("soldier/wounded (30 Hz)") && report.contains("cannot loop"),
        "{report}"
    );
    assert!(report.contains("speed m/s min/med/max"), "{report}");

    // The sheet, as the server draws it: a PNG of sensible size.
    let png = scratch.path().join("sheet.png");
    let described = text(&client(&server, &["graph", "soldier", "--png", &s(&png)])).await;
    assert!(described.contains("top_speed_mps"), "{described}");
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()));
    let mut reader = decoder.read_info().expect("a PNG");
    let mut pixels = vec![0; reader.output_buffer_size().expect("a size")];
    let frame = reader.next_frame(&mut pixels).expect("it decodes");
    assert!((640..4000).contains(&frame.width) && (200..4000).contains(&frame.height), "{frame:?}");
    assert!(pixels.iter().any(|&p| p != pixels[0]), "a blank sheet");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn validate_matches_the_local_validation_and_writes_pictures() {
    let server = served_soldier().await;
    let scratch = tempfile::tempdir().unwrap();
    let grid = ["--size-m", "12", "--cell-m", "0.5"];
    let dir = scratch.path().join("pictures");
    let mut args = vec!["validate", "soldier", "--behavior", "walk", "--json", "--png-dir"];
    let dir_text = s(&dir);
    args.push(&dir_text);
    args.extend(grid);
    let served = json(&client(&server, &args)).await;
    let clips = served["clips"].as_array().unwrap();
    let names: Vec<&str> = clips.iter().map(|c| c["clip"].as_str().unwrap()).collect();
    let walks: Vec<String> = WALKS.iter().map(|w| format!("{w}.amc")).collect();
    assert_eq!(names, walks, "one clip a fold, in class order");
    for c in clips {
        let png = std::fs::read(c["png"].as_str().unwrap()).unwrap();
        assert!(png.starts_with(b"\x89PNG"), "{c}");
    }
    let runs = served["skipped"].as_array().unwrap();
    assert_eq!(runs.len(), RUNS.len(), "{served}");
    assert!(runs.iter().all(|r| r["reason"].as_str().unwrap().contains("walk")), "{served}");

    // The same validation locally, of the same files.
    let mut local = ["validate", "--behavior", "walk", "--json"].map(String::from).to_vec();
    local.extend(grid.map(String::from));
    local.extend(clip_paths().iter().map(|p| s(p)));
    let here = json(&local).await;
    assert_eq!(served["overall"], here["overall"]);
    assert_eq!(served["folds"], here["folds"]);
    for (a, b) in clips.iter().zip(here["clips"].as_array().unwrap()) {
        for key in ["clip", "fold", "cells", "violations", "tightness", "grassfire_violations"] {
            assert_eq!(a[key], b[key], "{key}: {a} vs {b}");
        }
    }
    let mut table = vec!["validate", "soldier", "--behavior", "walk", "--folds", "2"];
    table.extend(grid);
    let table = text(&client(&server, &table)).await;
    assert!(
        table.contains("violations") && table.lines().any(|l| l.starts_with("overall")),
        "{table}"
    );
    let (_, err) =
        fails(&client(&server, &["validate", "soldier", "--behavior", "walk", "--folds", "1"]))
            .await;
    assert!(err.contains("--folds"), "{err}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_subcommands_text_shows_its_numbers() {
    let server = served_soldier().await;
    let scratch = tempfile::tempdir().unwrap();
    let uploaded = text(&client(&server, &["upload", &s(&sample("cmu-16/16_17.amc"))])).await;
    assert!(uploaded.contains("16_17.amc") && uploaded.contains("height m"), "{uploaded}");
    let clips = text(&client(&server, &["clips"])).await;
    let id =
        clips.lines().find(|l| l.contains("16_35.amc")).unwrap().split_whitespace().next().unwrap();
    let put =
        text(&client(&server, &["class", "put", "runner", id, "--variant", "slow=max-speed=2"]))
            .await;
    assert!(put.contains("max-speed=2") && !put.contains('{'), "{put}");
    let built = text(&client(&server, &["build", "soldier"])).await;
    assert!(
        built.lines().any(|l| l.trim_start().starts_with("walk ")),
        "a row per behavior:\n{built}"
    );
    let queries = scratch.path().join("q.csv");
    std::fs::write(&queries, "id,x,y,heading_deg,tx,ty\n1,0,0,0,2,0\n").unwrap();
    for args in [
        vec!["classes"],
        vec!["graph", "soldier"],
        vec!["costmap", "soldier", "--behavior", "walk"],
        vec!["select", "soldier", "--from", "0,0,0", "--to", "4,0", "--behaviors", "walk,run"],
        vec!["reach", "--self", "soldier:run:0,0,0", "--opponent", "soldier/wounded:walk:6,0,180"],
        vec!["world", "put", "yard", "--obstacle", "2,-1,2.5,3"],
        vec!["world", "get", "yard"],
        vec!["worlds"],
        vec!["path-cost", "soldier", "--behavior", "walk", "--queries", queries.to_str().unwrap()],
    ] {
        text(&client(&server, &args)).await;
    }
    let select = text(&client(
        &server,
        &["select", "soldier", "--from", "0,0,0", "--to", "4,0", "--behaviors", "walk,run"],
    ))
    .await;
    let walk = select.lines().find(|l| l.trim_start().starts_with("walk")).unwrap();
    assert!(walk.split_whitespace().nth(1).unwrap().parse::<f64>().is_ok(), "{select}");
    server.stop().await;
}
