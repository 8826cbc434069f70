//! `motioncost client` against the real server: an in-process server on an
//! ephemeral port, the real binary as a subprocess, and the local commands
//! as the reference the answers must match.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use crate::support::sample;
use crate::support::server::TestServer;
use serde_json::Value;

const WALKS: [&str; 5] = ["15", "16", "17", "18", "29"];
const RUNS: [&str; 7] = ["35", "36", "41", "43", "51", "53", "55"];

/// Runs the binary off the runtime's threads (the server runs on them).
pub(crate) async fn motioncost(args: Vec<String>) -> Output {
    tokio::task::spawn_blocking(move || {
        Command::new(env!("CARGO_BIN_EXE_motioncost")).args(&args).output().expect("runs")
    })
    .await
    .expect("joins")
}

pub(crate) async fn succeeds(args: &[String]) -> Output {
    let out = motioncost(args.to_vec()).await;
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{args:?} failed: {err}");
    out
}

pub(crate) async fn json(args: &[String]) -> Value {
    let out = succeeds(args).await;
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{args:?}: not JSON ({e})"))
}

pub(crate) fn client(server: &TestServer, args: &[&str]) -> Vec<String> {
    let mut all = vec!["client".to_string(), "--server".into(), server.url()];
    all.extend(args.iter().map(|a| a.to_string()));
    all
}

fn clip_paths() -> Vec<PathBuf> {
    WALKS.iter().chain(&RUNS).map(|t| sample(&format!("cmu-16/16_{t}.amc"))).collect()
}

pub(crate) fn s(p: &Path) -> String {
    p.to_str().unwrap().to_string()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn upload_build_map_and_query_match_the_local_commands() {
    let server = TestServer::start().await;
    let scratch = tempfile::tempdir().unwrap();

    // Upload: the skeleton goes up beside the clips; labels from sidecars.
    let paths = clip_paths();
    let mut upload = client(&server, &["upload", "--json"]);
    upload.extend(paths.iter().map(|p| s(p)));
    let uploaded = json(&upload).await;
    let clips = uploaded["clips"].as_array().unwrap();
    assert_eq!(clips.len(), paths.len());
    for (i, (clip, path)) in clips.iter().zip(&paths).enumerate() {
        assert_eq!(clip["name"], path.file_name().unwrap().to_str().unwrap());
        assert!(clip["frames"].as_u64().unwrap() > 0, "{clip}");
        let label = if i < WALKS.len() { "walk" } else { "run" };
        assert_eq!(clip["labels"], serde_json::json!([label]), "{clip}");
    }
    let listed = json(&client(&server, &["clips", "--json"])).await;
    // The clips and their skeleton.
    assert_eq!(listed["clips"].as_array().unwrap().len(), paths.len() + 1);

    // Define and build on the server.
    let mut put = client(&server, &["class", "put", "soldier", "--json"]);
    put.extend(clips.iter().map(|c| c["id"].as_str().unwrap().to_string()));
    put.extend(["--variant".into(), "slow=no-run,max-speed=1.6".into()]);
    let class = json(&put).await;
    assert_eq!(class["version"], 1);
    assert_eq!(class["variants"][0]["edits"], serde_json::json!(["no-run", "max-speed=1.6"]));
    let built = json(&client(&server, &["build", "soldier", "--json"])).await;
    assert_eq!(built["class"], "soldier");
    assert_eq!(built["version"], 1);
    assert!(built["behaviors"]["walk"]["edges"].as_u64().unwrap() > 0, "{built}");

    // The same graph built locally.
    let graph = scratch.path().join("soldier.mcgraph");
    let mut local = vec!["graph", "build", "--class", "soldier", "--json", "--out"]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
    local.push(s(&graph));
    local.extend(paths.iter().map(|p| s(p)));
    let local_build = json(&local).await;
    for key in ["nodes", "edges", "transitions", "frames", "windows", "threshold"] {
        assert_eq!(built[key], local_build[key], "{key}");
    }

    // Cost maps: the server's equals the local one, cell for cell.
    for behavior in ["walk", "run"] {
        let remote =
            json(&client(&server, &["costmap", "soldier", "--behavior", behavior, "--json"])).await;
        let here: Vec<String> = ["costmap", &s(&graph), "--behavior", behavior, "--json"]
            .iter()
            .map(|a| a.to_string())
            .collect();
        let here = json(&here).await;
        for key in ["cell_size_m", "cells_x", "cells_y", "origin"] {
            assert_eq!(remote[key], here[key], "{behavior} {key}");
        }
        assert_eq!(remote["stats"]["cells_reached"], here["stats"]["cells_reached"]);
        let rows = |v: &Value| v["seconds"].as_array().unwrap().clone();
        for (a, b) in rows(&remote).iter().zip(rows(&here).iter()).flat_map(|(a, b)| {
            a.as_array().unwrap().clone().into_iter().zip(b.as_array().unwrap().clone())
        }) {
            match (a.as_f64(), b.as_f64()) {
                (Some(a), Some(b)) => assert!((a - b).abs() <= 1e-3, "{behavior}: {a} vs {b}"),
                (None, None) => {}
                _ => panic!("{behavior}: reachability differs: {a} vs {b}"),
            }
        }
        assert!(remote.get("cached").is_some() && remote.get("compute_s").is_some());
    }
    let png = scratch.path().join("walk.png");
    succeeds(&client(&server, &["costmap", "soldier", "--behavior", "walk", "--png", &s(&png)]))
        .await;
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));

    // Path cost: a pose and its rotated, moved copy give the same answer;
    // a target far off the map is unreachable.
    let queries = scratch.path().join("q.csv");
    std::fs::write(
        &queries,
        "id,x,y,heading_deg,tx,ty\n1,0,0,0,2,0\n2,10,-3,90,10,-1\n3,0,0,0,500,0\n",
    )
    .unwrap();
    let answers = scratch.path().join("a.csv");
    let mut path_cost = client(&server, &["path-cost", "soldier", "--behavior", "walk"]);
    path_cost.extend(["--queries".into(), s(&queries), "--out".into(), s(&answers)]);
    let out = succeeds(&path_cost).await;
    assert!(String::from_utf8_lossy(&out.stderr).contains("answers/s"));
    let text = std::fs::read_to_string(&answers).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "id,seconds");
    assert_eq!(lines.len(), 4, "{text}");
    let seconds = |line: &str| line.split_once(',').unwrap().1.to_string();
    assert!(lines[1].starts_with("1,") && lines[2].starts_with("2,") && lines[3] == "3,");
    let a: f64 = seconds(lines[1]).parse().unwrap();
    let b: f64 = seconds(lines[2]).parse().unwrap();
    assert!(a > 0.0 && (a - b).abs() < 1e-6, "{a} vs {b}");

    // Select and reach answer with the local keys.
    let select = json(&client(
        &server,
        &[
            "select",
            "soldier",
            "--from",
            "0,0,0",
            "--to",
            "4,0",
            "--behaviors",
            "walk,run",
            "--json",
        ],
    ))
    .await;
    assert_eq!(select["behaviors"].as_array().unwrap().len(), 2);
    assert!(select["best"].is_string(), "{select}");
    let reach = json(&client(
        &server,
        &[
            "reach",
            "--self",
            "soldier:run:0,0,0",
            "--opponent",
            "soldier/slow:walk:6,0,180",
            "--json",
        ],
    ))
    .await;
    assert!(!reach["cells"].as_array().unwrap().is_empty(), "{reach}");

    // Reach first has one implementation: a scene of several opponents
    // gives the same answer locally, from the graph file, and from the
    // server, under either rule, picture included.
    let scene = |model: &str| {
        let actor = |a: &str| format!("{model}:{a}");
        let mut args = vec!["--self".to_string(), actor("run:0,0,0")];
        for o in ["walk:6,0,180", "run:4,3,-90", "walk:-3,-2,45"] {
            args.extend(["--opponent".to_string(), actor(o)]);
        }
        args.extend(["--target", "5,1", "--action-time", "0.3", "--json"].map(String::from));
        args
    };
    for sigma in [None, Some("0.45")] {
        let (remote_png, local_png) = (scratch.path().join("r.png"), scratch.path().join("l.png"));
        let mut remote = client(&server, &["reach", "--png", &s(&remote_png)]);
        let mut local = vec!["reach".to_string(), "--png".into(), s(&local_png)];
        remote.extend(scene("soldier"));
        local.extend(scene(&s(&graph)));
        if let Some(sigma) = sigma {
            remote.extend(["--sigma".to_string(), sigma.to_string()]);
            local.extend(["--sigma".to_string(), sigma.to_string()]);
        }
        let (remote, local) = (json(&remote).await, json(&local).await);
        assert!(remote["cells"].as_array().unwrap().len() >= 3, "{sigma:?}: {remote}");
        assert_eq!(remote["cells"], local["cells"], "{sigma:?}");
        assert_eq!(remote["best"], local["best"], "{sigma:?}");
        assert_eq!(std::fs::read(&remote_png).unwrap(), std::fs::read(&local_png).unwrap());
    }

    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bad_upload_fails_naming_the_line() {
    let server = TestServer::start().await;
    let scratch = tempfile::tempdir().unwrap();
    let bad = scratch.path().join("bad.bvh");
    std::fs::write(&bad, "HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0 zzz\n").unwrap();
    let out = motioncost(client(&server, &["upload", &s(&bad)])).await;
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "a bad upload succeeded");
    assert!(err.contains("InvalidArgument"), "{err}");
    assert!(err.contains(":4") || err.contains("line 4"), "no line in {err}");
    assert!(!err.contains("panicked"), "{err}");
    let listed = json(&client(&server, &["clips", "--json"])).await;
    assert!(listed["clips"].as_array().unwrap().is_empty(), "a bad upload was stored");

    let missing = motioncost(client(&server, &["build", "nobody"])).await;
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("NotFound"));
    server.stop().await;
}
