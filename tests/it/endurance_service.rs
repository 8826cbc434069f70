//! Endurance, every way in (issue 22 part A; the maps themselves are
//! proved in `endurance`): a class's endurance over
//! gRPC (stored, built into its graph and its variants', shown, refused
//! when not finite and positive), an actor's reserve in reach first, and
//! the command line's flags (`graph build`, `graph show`, `client class
//! put`, `client graph`, `--reserve`) and the Python package's presets.

use std::time::Duration;

use tonic::Code;

use crate::client::{client, json, motioncost, s};
use crate::support::server::{TestServer, build as build_class, field_of, upload_walk_bvh};
use crate::support::{sample, walker};
use motioncost::graph::Endurance;
use motioncost::service::pb;
use pb::graph_service_client::GraphServiceClient;
use pb::query_service_client::QueryServiceClient;

/// Uploads two synthetic walks (a straight one and a turning one).
async fn walk_ids(channel: &tonic::transport::Channel) -> Vec<String> {
    let mut ids = Vec::new();
    for (name, turn) in [("straight.bvh", 0.0), ("left.bvh", 90.0)] {
        ids.push(upload_walk_bvh(channel, &walker(1.4, 4.0, 60.0, turn), name).await);
    }
    ids
}

fn tiring(endurance: Option<pb::Endurance>) -> Option<pb::BuildSettings> {
    Some(pb::BuildSettings { endurance, ..Default::default() })
}

#[tokio::test]
async fn endurance_over_grpc_travels_with_the_class_and_its_variants() {
    let server = TestServer::start().await;
    let channel = server.channel().await;
    let ids = walk_ids(&channel).await;
    let mut graphs = GraphServiceClient::new(channel.clone());
    let slow = pb::Variant {
        name: "slow".into(),
        edits: vec![pb::GraphEdit { edit: Some(pb::graph_edit::Edit::MaxSpeedMps(1.6)) }],
    };
    let mut class = crate::support::server::class("walker", &ids, vec![slow]);
    let put = |class: &pb::AgentClass| pb::PutClassRequest { class: Some(class.clone()) };

    // Without endurance first: the graph never tires.
    let plain = graphs.put_class(put(&class)).await.expect("stored").into_inner();
    assert_eq!(plain.build.and_then(|b| b.endurance), None);
    let (_, untired) = build_class(&channel, "walker").await;
    assert!(untired.graphs.iter().all(|g| g.endurance.is_none()), "{untired:?}");

    let endurance =
        pb::Endurance { critical_speed_mps: 1.2, reserve_m: 40.0, recovery_tau_s: None };
    class.build = tiring(Some(endurance));
    let stored = graphs.put_class(put(&class)).await.expect("stored").into_inner();
    assert_eq!(stored.version, plain.version + 1, "a new setting is a new version");
    assert_eq!(stored.build.and_then(|b| b.endurance), Some(endurance));
    let got = graphs.get_class(pb::GetClassRequest { name: "walker".into() }).await.unwrap();
    assert_eq!(got.into_inner().build.and_then(|b| b.endurance), Some(endurance));
    let (_, tired) = build_class(&channel, "walker").await;
    // The class's graph and its variant's, each with the class's endurance
    // (tau left unset: the default) and bytes of their own.
    assert_eq!(tired.graphs.len(), 2, "{tired:?}");
    for (with, without) in tired.graphs.iter().zip(&untired.graphs) {
        assert_eq!(with.variant, without.variant);
        assert_eq!(with.endurance, Some(endurance), "{with:?}");
        assert_ne!(with.digest, without.digest, "{}", with.variant);
        assert_eq!((with.nodes, with.edges), (without.nodes, without.edges), "no edge changes");
    }

    // Settings that are not finite and positive are refused at put,
    // naming the setting.
    for (bad, field) in [
        (pb::Endurance { reserve_m: 0.0, ..endurance }, "reserve_m"),
        (pb::Endurance { critical_speed_mps: f64::NAN, ..endurance }, "critical_speed_mps"),
        (pb::Endurance { recovery_tau_s: Some(-1.0), ..endurance }, "recovery_tau_s"),
        (pb::Endurance::default(), "critical_speed_mps"),
    ] {
        class.build = tiring(Some(bad));
        let e = graphs.put_class(put(&class)).await.expect_err("refused");
        assert_eq!(e.code(), Code::InvalidArgument, "{bad:?}: {e:?}");
        let expected = format!("class.build.endurance.{field}");
        assert_eq!(field_of(&e).as_deref(), Some(expected.as_str()), "{bad:?}: {e:?}");
    }

    // An actor's reserve travels in its current motion, checked where it
    // is.
    let mut queries = QueryServiceClient::new(channel.clone());
    let actor = |reserve_fraction: Option<f64>| pb::Actor {
        model: Some(pb::ModelRef {
            class_name: "walker".into(),
            variant: String::new(),
            behavior: "walk".into(),
        }),
        pose: Some(pb::Pose::default()),
        current: Some(pb::MotionState { speed_mps: 1.4, reserve_fraction, ..Default::default() }),
        entity_id: String::new(),
    };
    let opponent = pb::Actor {
        pose: Some(pb::Pose { x_m: 3.0, y_m: 0.0, heading_rad: std::f64::consts::PI }),
        ..actor(None)
    };
    let options = pb::MapOptions {
        grid: Some(pb::Grid { size_m: 6.0, cells: 6 }),
        algorithm: Some(pb::map_options::Algorithm::Grassfire(pb::Grassfire {})),
        ..Default::default()
    };
    let situation = |agent: pb::Actor, opponent: pb::Actor| pb::ReachFirstRequest {
        agent: Some(agent),
        opponents: vec![opponent],
        options: Some(options.clone()),
        ..Default::default()
    };
    for (agent, them, field) in [
        (Some(2.0), None, "agent.current.reserve_fraction"),
        (None, Some(-0.5), "opponents[0].current.reserve_fraction"),
    ] {
        let mut o = opponent.clone();
        o.current.as_mut().expect("a motion").reserve_fraction = them;
        let request = situation(actor(agent), o);
        let e = match queries.reach_first(tokio_stream::iter([request])).await {
            Err(e) => e,
            Ok(answers) => answers.into_inner().message().await.expect_err("refused"),
        };
        assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
        assert_eq!(field_of(&e).as_deref(), Some(field), "{e:?}");
    }
    let request = situation(actor(Some(0.0)), opponent.clone());
    let mut answers = queries.reach_first(tokio_stream::iter([request])).await.unwrap();
    assert!(answers.get_mut().message().await.expect("answered").is_some());
    server.stop().await;
}

#[tokio::test]
async fn the_command_line_builds_shows_and_puts_endurance() {
    let dir = tempfile::tempdir().expect("temporary directory");
    let clips = [sample("cmu-16/16_17.amc"), sample("cmu-16/16_29.amc")];
    let build_args = |out: &std::path::Path, flags: &[&str]| {
        let mut args = vec!["graph".to_string(), "build".into(), "--class".into(), "w".into()];
        args.extend(clips.iter().map(|c| s(c)));
        args.extend(["--out".into(), s(out), "--json".into()]);
        args.extend(flags.iter().map(|f| f.to_string()));
        args
    };
    let soldier = serde_json::json!({
        "critical_speed_mps": Endurance::SOLDIER.critical_speed_mps,
        "reserve_m": Endurance::SOLDIER.reserve_m,
        "recovery_tau_s": null,
    });
    let own =
        serde_json::json!({ "critical_speed_mps": 2.0, "reserve_m": 40.0, "recovery_tau_s": 30.0 });
    let preset = dir.path().join("soldier.mcgraph");
    for (flags, expected, out) in [
        (&[][..], serde_json::Value::Null, dir.path().join("plain.mcgraph")),
        (&["--endurance", "soldier"][..], soldier.clone(), preset.clone()),
        (
            &["--critical-speed-mps", "2", "--reserve-m", "40", "--recovery-tau-s", "30"][..],
            own,
            dir.path().join("own.mcgraph"),
        ),
    ] {
        let built = json(&build_args(&out, flags)).await;
        let shown = json(&["graph".into(), "show".into(), s(&out), "--json".into()]).await;
        for summary in [&built, &shown] {
            assert_eq!(summary["endurance"], expected, "{flags:?}: {summary}");
        }
    }

    // What clap and the settings' checks refuse, naming the flag.
    let unused = dir.path().join("unused.mcgraph");
    for (flags, says) in [
        (&["--reserve-m", "40"][..], "--critical-speed-mps"),
        (&["--critical-speed-mps", "2"][..], "--reserve-m"),
        (&["--recovery-tau-s", "30"][..], "--reserve-m"),
        (
            &["--endurance", "soldier", "--critical-speed-mps", "2", "--reserve-m", "4"][..],
            "cannot be used",
        ),
        (&["--endurance", "marathoner"][..], "soldier"),
        (&["--critical-speed-mps", "2", "--reserve-m", "0"][..], "--reserve-m"),
        (&["--critical-speed-mps", "nan", "--reserve-m", "40"][..], "--critical-speed-mps"),
        (
            &["--critical-speed-mps", "2", "--reserve-m", "4", "--recovery-tau-s", "-1"][..],
            "--recovery-tau-s",
        ),
    ] {
        let out = motioncost(build_args(&unused, flags)).await;
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(says), "{flags:?}: {err}");
    }
    let graph = s(&preset);
    for reserve in ["2", "-0.1", "nan"] {
        let args = ["costmap", graph.as_str(), "--behavior", "walk", "--reserve", reserve];
        let out = motioncost(args.iter().map(|a| a.to_string()).collect()).await;
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains("--reserve"), "{reserve}: {err}");
    }

    let server = TestServer::start().await;
    let channel = server.channel().await;
    let ids = crate::support::server::upload_amcs(&channel, &sample("cmu-16/16.asf"), &clips).await;
    let mut put: Vec<String> = client(&server, &["class", "put", "walkers"]);
    put.extend(ids.iter().cloned());
    put.extend(["--endurance".into(), "soldier".into(), "--json".into()]);
    let class = json(&put).await;
    assert_eq!(class["build"]["endurance"], soldier, "{class}");
    let built = json(&client(&server, &["build", "walkers", "--json"])).await;
    let shown = json(&client(&server, &["graph", "walkers", "--json"])).await;
    assert_eq!(shown["endurance"], soldier, "{shown} after {built}");
    // On the service the reserve travels in the current motion: it needs
    // a speed, and is checked before anything is sent.
    for (flags, says) in
        [(&["--reserve", "0.5"][..], "--speed"), (&["--reserve", "2"][..], "--reserve")]
    {
        let mut args = client(&server, &["costmap", "walkers", "--behavior", "walk"]);
        args.extend(flags.iter().map(|f| f.to_string()));
        let out = motioncost(args).await;
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(says), "{flags:?}: {err}");
    }
    let mut tired = client(&server, &["costmap", "walkers", "--behavior", "walk", "--json"]);
    // Any frame starts it (a wide tolerance): only the reserve is at test.
    let flags = ["--speed", "1.2", "--speed-tol", "5", "--reserve", "0.25", "--cells", "4"];
    tired.extend(flags.map(String::from));
    let map = json(&tired).await;
    assert!(map.is_object(), "{map}");
    server.stop().await;
}

/// The Python package's presets are the library's.
#[test]
fn python_endurance_presets_are_the_librarys() {
    use crate::support::python::{python, repo, run};
    let code =
        "import json; from motioncost._wire import ENDURANCE_PRESETS as p; print(json.dumps(p))";
    let out = run(python(), &["-c", code], &repo(), &[], Duration::from_secs(120));
    assert!(out.success, "{}\n{}", out.stdout, out.stderr);
    let presets: serde_json::Value = serde_json::from_str(out.stdout.trim()).expect("JSON");
    let soldier = &presets["soldier"];
    let found = Endurance::preset("soldier").expect("the library's preset");
    assert_eq!(soldier["critical_speed_mps"].as_f64(), Some(found.critical_speed_mps));
    assert_eq!(soldier["reserve_m"].as_f64(), Some(found.reserve_m));
    assert_eq!(
        soldier.get("recovery_tau_s").and_then(serde_json::Value::as_f64),
        found.recovery_tau_s
    );
    assert_eq!(presets.as_object().map(|p| p.len()), Some(1), "{presets}");
}

/// Reach first plans each actor's map with that actor's reserve, or the
/// spec's when it brings none.
#[test]
fn each_contestant_brings_its_reserve_to_its_map_request() {
    use motioncost::costmap::MapSpec;
    use motioncost::costmap::reach::{Contestant, ReachParams, Rule, Situation};
    use motioncost::graph::GroundPose;
    let contestant = |x: f64, reserve_fraction: Option<f64>| Contestant {
        model: "g",
        behavior: "walk".into(),
        pose: GroundPose::new(x, 0.0, 0.0),
        motion: None,
        reserve_fraction,
        spread_s: 0.45,
    };
    let situation = Situation {
        agent: contestant(0.0, Some(0.25)),
        opponents: vec![contestant(3.0, None), contestant(-3.0, Some(0.0))],
        spec: MapSpec { reserve_fraction: 0.5, ..MapSpec::default() },
        params: ReachParams::default(),
        rule: Rule::Deterministic,
    };
    let plan = situation.plan(1000).expect("plans");
    let reserves: Vec<f64> = plan.iter().map(|(_, r)| r.params.reserve_fraction).collect();
    assert_eq!(reserves, [0.25, 0.5, 0.0]);
}

/// A spent runner is slower than a fresh one, each ReachFirst actor by its
/// own reserve: a soldier-endurance class of the bundled runs, the same
/// situation with the agent fresh and spent.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_spent_agent_reaches_first_fewer_cells_or_later() {
    let server = TestServer::start().await;
    let channel = server.channel().await;
    let runs: Vec<_> =
        ["35", "36", "41"].iter().map(|t| sample(&format!("cmu-16/16_{t}.amc"))).collect();
    let ids = crate::support::server::upload_amcs(&channel, &sample("cmu-16/16.asf"), &runs).await;
    let mut class = crate::support::server::class("runner", &ids, vec![]);
    class.build = tiring(Some(pb::Endurance {
        critical_speed_mps: Endurance::SOLDIER.critical_speed_mps,
        reserve_m: Endurance::SOLDIER.reserve_m,
        recovery_tau_s: None,
    }));
    let mut graphs = GraphServiceClient::new(channel.clone());
    graphs.put_class(pb::PutClassRequest { class: Some(class) }).await.expect("stored");
    build_class(&channel, "runner").await;
    let mut queries = QueryServiceClient::new(channel.clone());
    let actor = |x_m: f64, reserve_fraction: f64| pb::Actor {
        model: Some(pb::ModelRef {
            class_name: "runner".into(),
            variant: String::new(),
            behavior: "run".into(),
        }),
        pose: Some(pb::Pose { x_m, y_m: 0.0, heading_rad: 0.0 }),
        // Any frame starts it: only the reserve differs.
        current: Some(pb::MotionState {
            speed_mps: 0.0,
            speed_tolerance_mps: Some(20.0),
            reserve_fraction: Some(reserve_fraction),
            ..Default::default()
        }),
        entity_id: String::new(),
    };
    let mut reached = Vec::new();
    for reserve in [1.0, 0.0] {
        // A fresh opponent 20 m behind: seconds late wherever the agent
        // goes (so the cells the agent wins are the ones it reaches).
        let request = pb::ReachFirstRequest {
            agent: Some(actor(0.0, reserve)),
            opponents: vec![actor(-20.0, 1.0)],
            ..Default::default()
        };
        let mut answers = queries.reach_first(tokio_stream::iter([request])).await.unwrap();
        let answer = answers.get_mut().message().await.expect("answered").expect("an answer");
        let cells: std::collections::BTreeMap<(u32, u32), f64> =
            answer.cells.iter().map(|c| ((c.col, c.row), c.self_s)).collect();
        reached.push(cells);
    }
    let (fresh, spent) = (&reached[0], &reached[1]);
    assert!(!fresh.is_empty(), "the fresh runner reaches cells");
    for (cell, s) in spent {
        let f =
            fresh.get(cell).unwrap_or_else(|| panic!("{cell:?}: only the spent runner reaches it"));
        assert!(*s >= f - 1e-3, "{cell:?}: spent {s} s, fresh {f} s");
    }
    let later = spent.iter().filter(|(cell, s)| **s > fresh[*cell] + 0.05).count();
    assert!(
        spent.len() < fresh.len() || later > 0,
        "the spent runner is no slower: {} cells of {}, none later",
        spent.len(),
        fresh.len()
    );
    server.stop().await;
}
