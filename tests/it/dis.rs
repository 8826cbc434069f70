//! The DIS gateway end to end: Entity State PDUs over loopback UDP into a
//! real gateway, read back through `EntityService` and asked about by
//! entity id through `QueryService`.
//!
//! [`opendis_entities_answer_as_their_poses_do`] sends with a DIS
//! implementation we did not write (PyPI's `opendis`) and checks the ENU
//! positions against PROJ's (`pyproj`) to a centimetre. Its Python comes
//! from a virtual environment of its own under `target/python-dis`
//! (`tests/dis/requirements.txt`, then `opendis==1.0` with `--no-deps`),
//! kept apart from the Python client's; `MOTIONCOST_DIS_PYTHON` names an
//! interpreter that has the packages instead. Without Python it fails,
//! never skips.

use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

use motioncost::dis::geodesy::Geodetic;
use motioncost::dis::reckon::Algorithm;
use motioncost::dis::send::{Outgoing, encode};
use motioncost::dis::table::TableConfig;
use motioncost::dis::{EntityId, Gateway, GatewayConfig, LocalFrame, Rules};
use motioncost::service::Options;
use motioncost::service::pb::{
    self, entity_service_client::EntityServiceClient, query_service_client::QueryServiceClient,
};
use tonic::Code;
use tonic::transport::Channel;

use crate::support::python::{repo, virtual_env};
use crate::support::server::{TestServer, build, put_class, upload_amcs};
use crate::support::{sample, sample_clips};

const ORIGIN: [f64; 3] = [36.595, -121.874, 12.0];
const OPENDIS: &str = "opendis==1.0";

/// The interpreter with opendis, numpy and pyproj: `MOTIONCOST_DIS_PYTHON`,
/// or the tests' own virtual environment, made and filled on first use.
fn python() -> PathBuf {
    if let Some(given) = std::env::var_os("MOTIONCOST_DIS_PYTHON") {
        return PathBuf::from(given);
    }
    // opendis 1.0 pins numpy < 2, and works with numpy 2.
    let requirements = repo().join("tests/dis/requirements.txt");
    virtual_env("python-dis", &requirements, &[&["--no-deps", OPENDIS]])
}

fn origin() -> Geodetic {
    Geodetic::try_new(ORIGIN[0], ORIGIN[1], ORIGIN[2]).expect("a place")
}

/// A gateway on a free loopback port, US lifeforms as soldiers.
async fn gateway(exercise: Option<u8>, max_entities: usize) -> Gateway {
    Gateway::bind(GatewayConfig {
        listen: "127.0.0.1:0".parse().unwrap(),
        exercise,
        table: TableConfig {
            frame: LocalFrame::new(origin()),
            rules: Rules(vec!["3:1:225:*=soldier".parse().unwrap()]),
            // Generous: a slow machine must not lose the entities mid-test.
            timeout: Duration::from_secs(120),
            max_entities,
        },
    })
    .await
    .expect("the gateway binds")
}

async fn server(gateway: &Gateway) -> (TestServer, Channel) {
    let options = Options { entities: Some(gateway.entities().clone()), ..Options::default() };
    let server = TestServer::start_empty(&options).await;
    let channel = server.channel().await;
    (server, channel)
}

async fn listed(channel: &Channel) -> pb::ListEntitiesResponse {
    let mut client = EntityServiceClient::new(channel.clone());
    client.list_entities(pb::ListEntitiesRequest {}).await.expect("entities list").into_inner()
}

/// Lists until `done` holds (UDP arrives when it arrives), at most 20 s.
async fn listed_until(
    channel: &Channel,
    done: impl Fn(&pb::ListEntitiesResponse) -> bool,
) -> pb::ListEntitiesResponse {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let now = listed(channel).await;
        if done(&now) || Instant::now() > deadline {
            return now;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// The listing once the gateway has stopped taking in PDUs: the same
/// counts twice, 100 ms apart (a flood's last packets may still be
/// queued when the table first shows it full).
async fn listed_when_quiet(channel: &Channel) -> pb::ListEntitiesResponse {
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut last = listed(channel).await;
    loop {
        tokio::time::sleep(Duration::from_millis(100)).await;
        let now = listed(channel).await;
        if now.pdus == last.pdus || Instant::now() > deadline {
            return now;
        }
        last = now;
    }
}

fn count(listed: &pb::ListEntitiesResponse, result: &str) -> u64 {
    listed.pdus.get(result).copied().unwrap_or(0)
}

fn soldier_pdu(entity: u16, exercise: u8) -> Outgoing {
    Outgoing {
        id: EntityId { site: 1, application: 3101, entity },
        entity_type: "3:1:225:1".parse().unwrap(),
        exercise,
        version: 7,
        at: origin(),
        heading_rad: 0.0,
        speed_mps: 1.0,
        turn_rate_rad_s: 0.0,
        algorithm: Algorithm::Fpw,
        deactivated: false,
        marking: String::new(),
    }
}

fn reach_by_entity(agent: &str, opponent: &str, behavior: &str) -> pb::ReachFirstRequest {
    let actor = |id: &str| pb::Actor {
        model: Some(pb::ModelRef { behavior: behavior.into(), ..Default::default() }),
        entity_id: id.into(),
        ..Default::default()
    };
    pb::ReachFirstRequest {
        id: 7,
        agent: Some(actor(agent)),
        opponents: vec![actor(opponent)],
        action_time_s: 0.3,
        margin_s: 0.1,
        options: Some(small_exact()),
        ..Default::default()
    }
}

/// A small exact map: the test is about entities, not map sizes.
fn small_exact() -> pb::MapOptions {
    pb::MapOptions {
        grid: Some(pb::Grid { size_m: 6.0, cells: 6 }),
        algorithm: Some(pb::map_options::Algorithm::Exact(pb::Exact::default())),
        ..Default::default()
    }
}

async fn reach(
    channel: &Channel,
    r: pb::ReachFirstRequest,
) -> Result<pb::ReachFirstAnswer, tonic::Status> {
    let mut client = QueryServiceClient::new(channel.clone());
    let mut answers = client.reach_first(tokio_stream::iter([r])).await?.into_inner();
    Ok(answers.message().await?.expect("an answer"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_packets_are_counted_and_dropped_and_the_gateway_goes_on() {
    let gateway = gateway(Some(3), 50).await;
    let (server, channel) = server(&gateway).await;
    let to: SocketAddr = gateway.local_addr();
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let good = encode(&soldier_pdu(1, 3)).unwrap();
    let send = |bytes: &[u8]| {
        socket.send_to(bytes, to).unwrap();
    };
    let mut nan = good.clone();
    nan[48..56].copy_from_slice(&f64::NAN.to_be_bytes());
    let mut v5 = good.clone();
    v5[0] = 5;
    let other_exercise = encode(&soldier_pdu(2, 4)).unwrap();
    let tank = encode(&Outgoing { entity_type: "1:1:225:1".parse().unwrap(), ..soldier_pdu(3, 3) })
        .unwrap();
    for (bytes, _) in [
        (&good[..60], "truncated"),
        (&v5[..], "bad_version"),
        (&nan[..], "implausible"),
        (&other_exercise[..], "other_exercise"),
        (&tank[..], "unmapped"),
        (&b"not DIS at all"[..], "truncated"),
    ] {
        send(bytes);
    }
    let expected = [
        ("truncated", 2),
        ("bad_version", 1),
        ("implausible", 1),
        ("other_exercise", 1),
        ("unmapped", 1),
    ];
    let now = listed_until(&channel, |l| expected.iter().all(|(r, n)| count(l, r) >= *n)).await;
    for (result, n) in expected {
        assert_eq!(count(&now, result), n, "{result}: {:?}", now.pdus);
    }
    assert!(now.entities.is_empty(), "{:?}", now.entities);

    // A watcher: the (empty) table, then each change.
    let mut watch = EntityServiceClient::new(channel.clone())
        .watch_entities(pb::WatchEntitiesRequest {})
        .await
        .expect("watch")
        .into_inner();
    let first = watch.message().await.unwrap().and_then(|e| e.event);
    assert_eq!(first, Some(pb::entity_event::Event::Synced(true)));

    // A flood of new entities: the table stops at its cap, and counts the rest.
    let flood = 5_000u16;
    for entity in 100..100 + flood {
        send(&encode(&soldier_pdu(entity, 3)).unwrap());
    }
    listed_until(&channel, |l| l.entities.len() == 50 && count(l, "table_full") > 0).await;
    // Only then may a slot freed below stay free.
    let now = listed_when_quiet(&channel).await;
    assert_eq!(now.entities.len(), 50, "capped");
    assert_eq!(count(&now, "accepted"), 50);
    assert!(count(&now, "table_full") > 0, "{:?}", now.pdus);
    assert!(count(&now, "accepted") + count(&now, "table_full") <= u64::from(flood));
    let Some(pb::entity_event::Event::Updated(seen)) =
        watch.message().await.unwrap().and_then(|e| e.event)
    else {
        panic!("an update")
    };
    assert_eq!(seen.id, "1:3101:100");

    // Still serving: a known entity answers, an unknown one is NOT_FOUND by name.
    send(&encode(&Outgoing { deactivated: true, ..soldier_pdu(100, 3) }).unwrap());
    let now = listed_until(&channel, |l| count(l, "deactivated") == 1).await;
    assert_eq!(now.entities.len(), 49, "deactivated at once");
    assert!(!now.entities.iter().any(|e| e.id == "1:3101:100"));
    let status = reach(&channel, reach_by_entity("9:9:9", "1:3101:101", "walk")).await.unwrap_err();
    assert_eq!(status.code(), Code::NotFound, "{status:?}");
    assert!(status.message().contains("9:9:9"), "{}", status.message());
    let status =
        reach(&channel, reach_by_entity("1:3101:100", "1:3101:101", "walk")).await.unwrap_err();
    assert_eq!(status.code(), Code::NotFound, "deactivated: {status:?}");
    let status = reach(&channel, reach_by_entity("nine", "1:3101:101", "walk")).await.unwrap_err();
    assert_eq!(status.code(), Code::InvalidArgument, "{status:?}");
    assert!(status.message().contains("agent.entity_id"), "{}", status.message());
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn opendis_entities_answer_as_their_poses_do() {
    let python = tokio::task::spawn_blocking(python).await.expect("python setup");
    let gateway = gateway(Some(3), 100).await;
    let (server, channel) = server(&gateway).await;
    // The class first: the entities must still be fresh when asked about.
    let ids = upload_amcs(&channel, &sample("cmu-16/16.asf"), &sample_clips("cmu-16", None)).await;
    put_class(&channel, "soldier", &ids, Vec::new()).await;
    build(&channel, "soldier").await;

    let to = gateway.local_addr().to_string();
    let origin = format!("{},{},{}", ORIGIN[0], ORIGIN[1], ORIGIN[2]);
    let script = repo().join("tests/dis/send_entities.py");
    let output = tokio::task::spawn_blocking(move || {
        Command::new(&python)
            .arg(&script)
            .args(["--to", &to, "--origin", &origin, "--exercise", "3"])
            .output()
            .unwrap_or_else(|e| panic!("{}: {e}", python.display()))
    })
    .await
    .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&output.stderr));
    let expected: serde_json::Value =
        serde_json::from_str(stdout.lines().last().expect("the JSON line")).expect("JSON");

    let now = listed_until(&channel, |l| {
        count(l, "accepted") >= 9 && count(l, "other_exercise") >= 1 && count(l, "unmapped") >= 1
    })
    .await;
    assert_eq!(count(&now, "accepted"), 9, "{:?}", now.pdus);
    assert_eq!(count(&now, "other_exercise"), 1);
    assert_eq!(count(&now, "unmapped"), 1);
    assert_eq!(now.entities.len(), 3);
    for e in &now.entities {
        let want = &expected[&e.id];
        let f = |k: &str| want[k].as_f64().unwrap_or_else(|| panic!("{k} of {want}"));
        let pose = e.pose.unwrap();
        // Back from the dead-reckoned pose to the last update's.
        let v = [want["v_enu"][0].as_f64().unwrap(), want["v_enu"][1].as_f64().unwrap()];
        let (x, y) = (pose.x_m - v[0] * e.age_s, pose.y_m - v[1] * e.age_s);
        assert!((x - f("x_m")).abs() < 0.01, "{}: x {x} vs PROJ {}", e.id, f("x_m"));
        assert!((y - f("y_m")).abs() < 0.01, "{}: y {y} vs PROJ {}", e.id, f("y_m"));
        assert!((e.z_m - f("z_m")).abs() < 0.01, "{}: z {} vs PROJ {}", e.id, e.z_m, f("z_m"));
        let turn = (pose.heading_rad - f("heading_rad") + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        assert!(
            turn.abs() < 1e-3,
            "{}: heading {} vs {}",
            e.id,
            pose.heading_rad,
            f("heading_rad")
        );
        let speed = e.current.unwrap().speed_mps;
        assert!((speed - f("speed_mps")).abs() < 1e-3, "{}: speed {speed}", e.id);
        assert_eq!(e.class_name, "soldier");
        assert_eq!(e.protocol_version, if e.id == "1:3101:44" { 6 } else { 7 });
    }

    // The walker asked how it would run against the runner: by id, then
    // with the poses and motions the answer says it read, spelled out.
    let by_id = reach(&channel, reach_by_entity("1:3101:42", "1:3101:43", "run")).await.unwrap();
    assert_eq!(by_id.entities.len(), 2);
    let [me, them] = [&by_id.entities[0], &by_id.entities[1]];
    assert_eq!((me.id.as_str(), them.id.as_str()), ("1:3101:42", "1:3101:43"));
    let observed = me.observed.unwrap().speed_mps;
    assert!((observed - 1.3).abs() < 1e-3, "{me:?}");
    let used = me.used.unwrap().speed_mps;
    assert_eq!(me.speed_fell_back, (used - 1.3).abs() > 1e-9, "{me:?}");
    let spelled = |r: &pb::ResolvedEntity| pb::Actor {
        model: Some(pb::ModelRef {
            class_name: "soldier".into(),
            variant: String::new(),
            behavior: "run".into(),
        }),
        pose: r.pose,
        current: r.used,
        entity_id: String::new(),
    };
    let asked = pb::ReachFirstRequest {
        agent: Some(spelled(me)),
        opponents: vec![spelled(them)],
        ..reach_by_entity("", "", "run")
    };
    let spelled_out = reach(&channel, asked).await.unwrap();
    assert!(!by_id.cells.is_empty());
    assert_eq!(by_id.cells, spelled_out.cells);
    assert_eq!(by_id.best, spelled_out.best);

    // PathCost and SelectBehavior from the runner, by id and spelled out.
    let target = Some(pb::Point { x_m: 6.0, y_m: 6.0 });
    let run = || pb::ModelRef { behavior: "run".into(), ..Default::default() };
    let by_id = pb::PathCostBatch {
        queries: vec![pb::PathCostQuery {
            id: 5,
            model: Some(run()),
            start: None,
            target,
            start_entity: "1:3101:43".into(),
        }],
        options: Some(small_exact()),
        columns: None,
    };
    let mut client = QueryServiceClient::new(channel.clone());
    let answered = |batch: pb::PathCostBatch| {
        let mut client = client.clone();
        async move {
            let mut answers = client.path_cost(tokio_stream::iter([batch])).await.unwrap();
            answers.get_mut().message().await.unwrap().expect("answers")
        }
    };
    let from_entity = answered(by_id).await;
    let [read] = &from_entity.entities[..] else { panic!("{from_entity:?}") };
    assert_eq!((read.id.as_str(), read.query_id), ("1:3101:43", 5));
    let spelled = pb::PathCostBatch {
        queries: vec![pb::PathCostQuery {
            id: 5,
            model: Some(pb::ModelRef { class_name: "soldier".into(), ..run() }),
            start: read.pose,
            target,
            start_entity: String::new(),
        }],
        options: Some(pb::MapOptions { current: read.used, ..small_exact() }),
        columns: None,
    };
    assert_eq!(from_entity.answers, answered(spelled).await.answers);
    let select = |start_entity: &str, start, current| pb::SelectBehaviorRequest {
        class_name: if start_entity.is_empty() { "soldier".into() } else { String::new() },
        start,
        goal: target,
        behaviors: vec!["run".into()],
        options: Some(pb::MapOptions { current, ..small_exact() }),
        start_entity: start_entity.into(),
        ..Default::default()
    };
    let by_id = client.select_behavior(select("1:3101:43", None, None)).await.unwrap().into_inner();
    let read = &by_id.entities[0];
    let spelled = select("", read.pose, read.used);
    let spelled = client.select_behavior(spelled).await.unwrap().into_inner();
    assert_eq!(by_id.costs, spelled.costs);
    server.stop().await;
}
