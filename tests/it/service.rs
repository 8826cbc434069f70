//! The service end to end: the real server on a real port, talked to
//! through the generated clients, checked against the library.

use crate::on_both_stores;
use std::f64::consts::PI;
use std::time::Duration;

use crate::support::server::{
    Backend, TestServer, build as build_class, class, field_of, put_class, seconds, upload_amcs,
    wounded,
};
use crate::support::{load_clip, sample, sample_clips};
use motioncost::Control;
use motioncost::costmap::embed::path_cost;
use motioncost::costmap::reach::{
    Actor, DEFAULT_SPREAD_S, Noisy, ReachParams, Rule, Scoring, opponent_grid, reach_first,
    reach_first_noisy,
};
use motioncost::costmap::select::{goal_grid, select_behavior};
use motioncost::costmap::{
    Algorithm, CostMap, ExactParams, GridSpec, MapLimits, MapRequest, MonteCarloParams,
    MotionState, UnrollParams, compute_map,
};
use motioncost::graph::build::{BuildParams, build, prepare};
use motioncost::graph::edit::{Edit, derive};
use motioncost::graph::{GroundPose, MotionGraph};
use motioncost::mocap::LengthUnit;
use motioncost::service::pb::{
    self, cost_map_service_client::CostMapServiceClient, graph_service_client::GraphServiceClient,
    query_service_client::QueryServiceClient,
};
use rand::{RngExt, SeedableRng};
use tonic::Code;
use tonic::transport::Channel;

/// The soldier's clips (subject 16: walks and runs), uploaded.
async fn upload_soldier(channel: &Channel) -> Vec<String> {
    upload_amcs(channel, &sample("cmu-16/16.asf"), &sample_clips("cmu-16", None)).await
}

/// A server with the soldier class (and its wounded variant) built.
async fn soldier_server(store: &Backend) -> (TestServer, Channel) {
    let server = TestServer::on(store).await;
    let channel = server.channel().await;
    let ids = upload_soldier(&channel).await;
    put_class(&channel, "soldier", &ids, vec![wounded()]).await;
    build_class(&channel, "soldier").await;
    (server, channel)
}

/// The library's soldier graph and its wounded variant, from the files.
fn library_soldier() -> (MotionGraph, MotionGraph) {
    let clips: Vec<_> = sample_clips("cmu-16", None)
        .iter()
        .map(|p| (load_clip(p, LengthUnit::Auto).expect("sample loads"), Vec::new()))
        .collect();
    let params = BuildParams { class: "soldier".into(), ..BuildParams::default() };
    let (prepared, behaviors) =
        prepare(&clips, &params.validate().expect("valid build params")).expect("prepare");
    let (graph, _) = build(
        &prepared,
        behaviors,
        &params.validate().expect("valid build params"),
        &Control::new(),
    )
    .expect("build");
    let edits = [Edit::DisableBehavior("run".into()), Edit::MaxSpeed(1.6)];
    let hurt = derive(&graph, "soldier/wounded", &edits).expect("wounded");
    (graph, hurt)
}

fn library_map(graph: &MotionGraph, request: &MapRequest) -> CostMap {
    let valid = request.validate(graph, graph.digest(), &MapLimits::default()).expect("valid");
    compute_map(graph, &valid, &Control::new()).expect("map").map
}

fn paper_request(behavior: &str, algorithm: Algorithm) -> MapRequest {
    MapRequest {
        behavior: behavior.into(),
        grid: GridSpec::square(15.24, 10),
        params: UnrollParams::default(),
        algorithm,
        environment: None,
        motion: None,
    }
}

fn model(behavior: &str, variant: &str) -> pb::ModelRef {
    pb::ModelRef {
        class_name: "soldier".into(),
        variant: variant.into(),
        behavior: behavior.into(),
    }
}

/// Computes a map over the service: progress events, then the map.
async fn service_map(
    channel: &Channel,
    model: pb::ModelRef,
    options: pb::MapOptions,
) -> Result<(Vec<pb::Progress>, pb::CostMap), tonic::Status> {
    use pb::cost_map_event::Event;
    let mut client = CostMapServiceClient::new(channel.clone());
    let request = pb::ComputeCostMapRequest {
        model: Some(model),
        options: Some(options),
        png: false,
        start: None,
    };
    let mut events = client.compute_cost_map(request).await?.into_inner();
    let mut progress = Vec::new();
    while let Some(event) = events.message().await? {
        match event.event {
            Some(Event::Progress(p)) => progress.push(p),
            Some(Event::Map(m)) => return Ok((progress, m)),
            None => panic!("empty event"),
        }
    }
    panic!("map stream ended without a map")
}

fn library_seconds(map: &CostMap) -> Vec<Option<f32>> {
    map.frames.iter().map(|f| f.is_finite().then(|| (f / map.fps) as f32)).collect()
}

fn assert_same_map(service: &pb::CostMap, library: &CostMap) {
    assert_eq!(
        (service.cells_x as usize, service.cells_y as usize),
        (library.grid.cells_x, library.grid.cells_y)
    );
    assert_eq!(service.cell_size_m, library.grid.cell_size_m);
    let (s, l) = (seconds(service), library_seconds(library));
    assert!(l.iter().filter(|c| c.is_some()).count() > 1, "the map reaches something");
    for (i, (a, b)) in s.iter().zip(&l).enumerate() {
        assert_eq!(
            a.map(f32::to_bits),
            b.map(f32::to_bits),
            "cell {i}: service {a:?} vs library {b:?}"
        );
    }
}

fn exact() -> pb::MapOptions {
    pb::MapOptions {
        algorithm: Some(pb::map_options::Algorithm::Exact(pb::Exact::default())),
        ..Default::default()
    }
}

async fn upload_define_build_with_progress_then_read_back(store: Backend) {
    let server = TestServer::on(&store).await;
    let channel = server.channel().await;
    let ids = upload_soldier(&channel).await;
    assert_eq!(ids.len(), 18);
    let retried = crate::support::server::upload_file(
        &channel,
        &sample("cmu-16/16.asf"),
        pb::ClipFormat::Asf,
        "",
    )
    .await
    .expect("retry");
    assert!(!retried.created, "a retried upload is the same clip");

    let mut clips = pb::clip_service_client::ClipServiceClient::new(channel.clone());
    let (mut seen, mut token) = (Vec::new(), String::new());
    loop {
        let page = clips
            .list_clips(pb::ListClipsRequest { page_size: 5, page_token: token.clone() })
            .await
            .unwrap()
            .into_inner();
        assert!(page.clips.len() <= 5);
        seen.extend(page.clips.into_iter().map(|c| c.id));
        if page.next_page_token.is_empty() {
            break;
        }
        token = page.next_page_token;
    }
    assert_eq!(seen.len(), 19, "18 clips and their skeleton, each once");
    let run = clips.get_clip(pb::GetClipRequest { id: ids[9].clone() }).await.unwrap().into_inner();
    assert_eq!(run.name, "16_35.amc");
    assert_eq!(run.labels.len() + run.label_ranges.lines().count(), 1);
    assert!((1.4..2.1).contains(&run.height_m), "{}", run.height_m);

    let class = put_class(&channel, "soldier", &ids, vec![wounded()]).await;
    assert_eq!(class.version, 1);
    let again = put_class(&channel, "soldier", &ids, vec![wounded()]).await;
    assert_eq!(again.version, 1, "an unchanged class keeps its version");
    let (progress, graph) = build_class(&channel, "soldier").await;
    assert!(!progress.is_empty(), "the build streams progress");
    for pair in progress.windows(2) {
        if pair[0].phase == pair[1].phase {
            assert!(pair[1].fraction >= pair[0].fraction, "{pair:?}");
        }
    }
    assert!(progress.iter().all(|p| (0.0..=1.0).contains(&p.fraction)));
    assert_eq!(graph.version, 1);
    assert_eq!(graph.graphs.len(), 2);
    let (base, hurt) = library_soldier();
    assert_eq!(
        graph.graphs[0].digest,
        base.digest().hex(),
        "the service builds the library's graph"
    );
    assert_eq!(graph.graphs[1].digest, hurt.digest().hex());
    assert_eq!(graph.graphs[1].variant, "wounded");
    let report = graph.report.as_ref().unwrap();
    assert!(report.transitions_kept > 0 && report.scc_fraction > 0.5, "{report:?}");
    let walk = graph.graphs[0].behaviors.iter().find(|b| b.name == "walk").unwrap();
    assert!(walk.frames_kept > 0 && walk.frames_kept <= walk.frames_in_clips);
    assert!(graph.graphs[1].behaviors.iter().all(|b| b.name != "run" || b.edges == 0));

    let mut graphs = GraphServiceClient::new(channel.clone());
    let got = graphs
        .get_graph(pb::GetGraphRequest { class_name: "soldier".into(), ..Default::default() })
        .await
        .unwrap();
    assert_eq!(got.into_inner().graphs[0].digest, graph.graphs[0].digest);
    let listed = graphs.list_classes(pb::ListClassesRequest {}).await.unwrap().into_inner();
    assert_eq!(listed.classes.len(), 1);
    assert_eq!(listed.classes[0].built_version, 1);

    let in_use = clips.delete_clip(pb::DeleteClipRequest { id: ids[0].clone() }).await;
    assert_eq!(in_use.unwrap_err().code(), Code::FailedPrecondition);
    server.stop().await;
}

async fn maps_equal_the_library_bit_for_bit(store: Backend) {
    let (server, channel) = soldier_server(&store).await;
    let (base, hurt) = library_soldier();

    let (_, walk) = service_map(&channel, model("walk", ""), exact()).await.unwrap();
    assert!(!walk.cached);
    assert_same_map(
        &walk,
        &library_map(&base, &paper_request("walk", Algorithm::Exact(ExactParams::default()))),
    );

    let mc = pb::MonteCarlo {
        seed: 7,
        patience: Some(20_000),
        max_walks: Some(100_000),
        time_limit_s: Some(600.0),
    };
    let options = pb::MapOptions {
        algorithm: Some(pb::map_options::Algorithm::MonteCarlo(mc)),
        ..Default::default()
    };
    let (_, run) = service_map(&channel, model("run", ""), options).await.unwrap();
    let params = MonteCarloParams {
        seed: 7,
        patience: Some(20_000),
        max_walks: Some(100_000),
        time_limit: Some(Duration::from_secs(600)),
    };
    assert_same_map(
        &run,
        &library_map(&base, &paper_request("run", Algorithm::MonteCarlo(params))),
    );
    assert!(run.stats.as_ref().unwrap().reproducible);

    let fire = pb::MapOptions {
        algorithm: Some(pb::map_options::Algorithm::Grassfire(pb::Grassfire {})),
        ..Default::default()
    };
    let (_, grassfire) = service_map(&channel, model("run", ""), fire).await.unwrap();
    assert_same_map(&grassfire, &library_map(&base, &paper_request("run", Algorithm::Grassfire)));

    let (_, limping) = service_map(&channel, model("walk", "wounded"), exact()).await.unwrap();
    assert_same_map(
        &limping,
        &library_map(&hurt, &paper_request("walk", Algorithm::Exact(ExactParams::default()))),
    );
    let no_run = service_map(&channel, model("run", "wounded"), exact()).await.unwrap_err();
    assert_eq!(no_run.code(), Code::FailedPrecondition, "the wounded cannot run: {no_run:?}");

    let (_, again) = service_map(&channel, model("walk", ""), exact()).await.unwrap();
    assert!(again.cached, "the second request comes from the cache");
    assert_eq!(again.seconds_f32, walk.seconds_f32);
    assert_eq!(
        server.engine().counts().maps_computed.load(std::sync::atomic::Ordering::Relaxed),
        4
    );
    server.stop().await;
}

async fn path_cost_answers_equal_embed(store: Backend) {
    let (server, channel) = soldier_server(&store).await;
    let (base, _) = library_soldier();
    let map = library_map(&base, &paper_request("run", Algorithm::Exact(ExactParams::default())));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let queries: Vec<pb::PathCostQuery> = (0..100_000u64)
        .map(|id| {
            let start = pb::Pose {
                x_m: rng.random_range(-20.0..20.0),
                y_m: rng.random_range(-20.0..20.0),
                heading_rad: rng.random_range(-4.0..4.0),
            };
            let target = pb::Point {
                x_m: rng.random_range(-25.0..25.0),
                y_m: rng.random_range(-25.0..25.0),
            };
            pb::PathCostQuery {
                id: id * 3 + 1,
                model: Some(model("run", "")),
                start: Some(start),
                target: Some(target),
                start_entity: String::new(),
            }
        })
        .collect();
    let batches: Vec<pb::PathCostBatch> = queries
        .chunks(1024)
        .map(|c| pb::PathCostBatch { queries: c.to_vec(), options: Some(exact()), columns: None })
        .collect();
    let mut client = QueryServiceClient::new(channel.clone());
    let mut answers = client.path_cost(tokio_stream::iter(batches)).await.unwrap().into_inner();
    let (mut n, mut reachable) = (0usize, 0usize);
    while let Some(batch) = answers.message().await.unwrap() {
        for answer in batch.answers {
            let q = &queries[n];
            assert_eq!(answer.id, q.id, "answers come in order with their ids");
            let (s, t) = (q.start.unwrap(), q.target.unwrap());
            let expected =
                path_cost(&map, GroundPose::new(s.x_m, s.y_m, s.heading_rad), (t.x_m, t.y_m))
                    .unwrap();
            assert_eq!(answer.reachable, expected.is_some(), "query {n}");
            if let Some(e) = expected {
                assert_eq!(answer.seconds, e, "query {n}");
                reachable += 1;
            }
            n += 1;
        }
    }
    assert_eq!(n, 100_000);
    assert!(reachable > 1000 && reachable < n, "{reachable} of {n} reachable");
    server.stop().await;
}

async fn reach_first_and_select_equal_the_library(store: Backend) {
    let (server, channel) = soldier_server(&store).await;
    let (base, hurt) = library_soldier();
    let agent = GroundPose::new(0.0, 0.0, 0.0);
    let opponent = GroundPose::new(6.0, 1.0, std::f64::consts::PI);
    let mut client = QueryServiceClient::new(channel.clone());
    let situation = pb::ReachFirstRequest {
        id: 9,
        agent: Some(pb::Actor {
            model: Some(model("walk", "")),
            pose: Some(pb::Pose::default()),
            current: None,
            entity_id: String::new(),
        }),
        opponents: vec![pb::Actor {
            model: Some(model("walk", "wounded")),
            pose: Some(pb::Pose { x_m: 6.0, y_m: 1.0, heading_rad: std::f64::consts::PI }),
            current: None,
            entity_id: String::new(),
        }],
        action_time_s: 0.5,
        margin_s: 0.2,
        target: Some(pb::Point { x_m: 5.0, y_m: 0.0 }),
        options: Some(exact()),
        ..Default::default()
    };
    let mut answers =
        client.reach_first(tokio_stream::iter(vec![situation])).await.unwrap().into_inner();
    let answer = answers.message().await.unwrap().expect("one answer");
    assert_eq!(answer.id, 9);

    let exact_params = Algorithm::Exact(ExactParams::default());
    let mine = paper_request("walk", exact_params);
    let mine_map = library_map(&base, &mine);
    let mut theirs = paper_request("walk", exact_params);
    theirs.grid =
        opponent_grid(&mine.grid, agent, opponent, MapLimits::default().max_cells_per_side)
            .unwrap();
    let their_map = library_map(&hurt, &theirs);
    let params = ReachParams {
        action_s: 0.5,
        margin_s: 0.2,
        scoring: Scoring::NearTarget { x: 5.0, y: 0.0 },
    };
    let expected = reach_first(
        Actor { map: &mine_map, pose: agent },
        &[Actor { map: &their_map, pose: opponent }],
        &params,
    )
    .unwrap();
    assert!(!expected.cells.is_empty(), "some cells qualify");
    assert_eq!(answer.cells.len(), expected.cells.len());
    for (a, e) in answer.cells.iter().zip(&expected.cells) {
        assert_eq!((a.col as usize, a.row as usize), (e.col, e.row));
        assert_eq!((a.x_m, a.y_m, a.self_s, a.score), (e.x, e.y, e.self_s, e.score));
        assert_eq!(a.opponent_reachable, e.opponent_s.is_some());
        assert_eq!(a.opponent_s, e.opponent_s.unwrap_or(0.0));
    }
    assert_eq!(
        answer.best.as_ref().map(|b| (b.col, b.row)),
        answer.cells.first().map(|b| (b.col, b.row))
    );

    let goal = (6.0, 0.0);
    let response = client
        .select_behavior(pb::SelectBehaviorRequest {
            class_name: "soldier".into(),
            variant: String::new(),
            start: Some(pb::Pose::default()),
            goal: Some(pb::Point { x_m: goal.0, y_m: goal.1 }),
            behaviors: vec!["walk".into(), "run".into()],
            options: Some(exact()),
            start_entity: String::new(),
        })
        .await
        .unwrap()
        .into_inner();
    let maps: Vec<CostMap> = ["walk", "run"]
        .iter()
        .map(|b| {
            let mut r = paper_request(b, exact_params);
            r.grid =
                goal_grid(&r.grid, agent, goal, MapLimits::default().max_cells_per_side).unwrap();
            library_map(&base, &r)
        })
        .collect();
    let expected = select_behavior(&[("walk", &maps[0]), ("run", &maps[1])], agent, goal).unwrap();
    assert_eq!(response.best, expected.best_behavior().unwrap().behavior);
    assert_eq!(response.best, "run", "running gets there first");
    for (a, e) in response.costs.iter().zip(&expected.costs) {
        assert_eq!((a.behavior.as_str(), a.reachable), (e.behavior.as_str(), e.reachable));
        assert_eq!(a.seconds, e.seconds.unwrap_or(0.0));
    }
    server.stop().await;
}

/// One situation over the service: its answer, or the status.
async fn reach_over(
    channel: &Channel,
    situation: pb::ReachFirstRequest,
) -> Result<pb::ReachFirstAnswer, tonic::Status> {
    let mut client = QueryServiceClient::new(channel.clone());
    let mut answers = client.reach_first(tokio_stream::iter(vec![situation])).await?.into_inner();
    Ok(answers.message().await?.expect("one answer"))
}

/// A walking soldier (σ 0.45 s, the default) against a running one of a
/// steadier class (σ 0.1 s): every cell the walker reaches is listed with
/// the library's `p_first`, each actor's class spread read from the store.
async fn probabilistic_reach_first_uses_each_class_spread(store: Backend) {
    let (server, channel) = soldier_server(&store).await;
    let mut graphs = GraphServiceClient::new(channel.clone());
    let soldier = graphs.get_class(pb::GetClassRequest { name: "soldier".into() }).await.unwrap();
    assert_eq!(soldier.into_inner().arrival_spread_s, Some(DEFAULT_SPREAD_S));
    let ids: Vec<String> = soldier_clip_ids(&channel).await;
    for bad in [f64::NAN, -0.1, 10.5] {
        let steady =
            pb::AgentClass { arrival_spread_s: Some(bad), ..class("steady", &ids, vec![]) };
        let e = graphs.put_class(pb::PutClassRequest { class: Some(steady) }).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "{bad}: {e:?}");
        assert_eq!(field_of(&e).as_deref(), Some("class.arrival_spread_s"), "{bad}");
    }
    let steady = pb::AgentClass { arrival_spread_s: Some(0.1), ..class("steady", &ids, vec![]) };
    let put = pb::PutClassRequest { class: Some(steady) };
    let first = graphs.put_class(put.clone()).await.unwrap().into_inner();
    assert_eq!(graphs.put_class(put).await.unwrap().into_inner().version, first.version);
    assert_eq!(first.arrival_spread_s, Some(0.1));
    build_class(&channel, "steady").await;

    let (agent, opponent) = (GroundPose::new(0.0, 0.0, 0.0), GroundPose::new(6.0, 1.0, PI));
    let runner = pb::ModelRef { class_name: "steady".into(), ..model("run", "") };
    let situation = pb::ReachFirstRequest {
        id: 3,
        agent: Some(pb::Actor {
            model: Some(model("walk", "")),
            pose: Some(pb::Pose::default()),
            current: None,
            entity_id: String::new(),
        }),
        opponents: vec![pb::Actor {
            model: Some(runner),
            pose: Some(pb::Pose { x_m: 6.0, y_m: 1.0, heading_rad: PI }),
            current: None,
            entity_id: String::new(),
        }],
        action_time_s: 0.3,
        margin_s: 0.1,
        target: Some(pb::Point { x_m: 5.0, y_m: 0.0 }),
        options: Some(exact()),
        probabilistic: true,
        ..Default::default()
    };
    let answer = reach_over(&channel, situation.clone()).await.unwrap();

    let (base, _) = library_soldier();
    let mine = paper_request("walk", Algorithm::Exact(ExactParams::default()));
    let mine_map = library_map(&base, &mine);
    let mut theirs = paper_request("run", Algorithm::Exact(ExactParams::default()));
    theirs.grid =
        opponent_grid(&mine.grid, agent, opponent, MapLimits::default().max_cells_per_side)
            .unwrap();
    let their_map = library_map(&base, &theirs);
    let params = ReachParams {
        action_s: 0.3,
        margin_s: 0.1,
        scoring: Scoring::NearTarget { x: 5.0, y: 0.0 },
    };
    let me = Noisy { actor: Actor { map: &mine_map, pose: agent }, spread_s: DEFAULT_SPREAD_S };
    let them = [Noisy { actor: Actor { map: &their_map, pose: opponent }, spread_s: 0.1 }];
    let expected = reach_first_noisy(me, &them, &params, Rule::Probabilistic).unwrap();
    let reached = mine_map.frames.iter().filter(|f| f.is_finite()).count();
    assert_eq!((answer.cells.len(), expected.cells.len()), (reached, reached));
    for (a, e) in answer.cells.iter().zip(&expected.cells) {
        assert_eq!((a.col as usize, a.row as usize), (e.col, e.row));
        assert_eq!((a.self_s, a.score, a.p_first), (e.self_s, e.score, e.p_first));
    }
    let best = answer.best.as_ref().expect("the walker has a chance somewhere");
    assert_eq!((best.col as usize, best.row as usize, best.p_first), {
        let e = expected.best().unwrap();
        (e.col, e.row, e.p_first)
    });
    assert!(answer.cells.iter().any(|c| c.p_first < 0.01), "the runner takes some cells");

    // An override of 0 is eq. 3: the qualifying cells, each surely first.
    let still = pb::ReachFirstRequest {
        probabilistic: false,
        arrival_spread_s: Some(0.0),
        ..situation.clone()
    };
    let answer = reach_over(&channel, still).await.unwrap();
    let me = Actor { map: &mine_map, pose: agent };
    let plain = reach_first(me, &[Actor { map: &their_map, pose: opponent }], &params).unwrap();
    assert!(!plain.cells.is_empty());
    assert_eq!(answer.cells.len(), plain.cells.len());
    assert!(answer.cells.iter().all(|c| c.p_first == 1.0));

    // A bounded listing with its picture; a bad override names its field.
    let bounded = pb::ReachFirstRequest { max_cells: 4, png: true, ..situation.clone() };
    let answer = reach_over(&channel, bounded).await.unwrap();
    assert_eq!(answer.cells.len(), 4);
    assert_eq!(answer.best, answer.cells.first().cloned());
    assert!(answer.png.starts_with(b"\x89PNG"), "a PNG");
    let wild = pb::ReachFirstRequest { arrival_spread_s: Some(-1.0), ..situation };
    let e = reach_over(&channel, wild).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
    assert_eq!(field_of(&e).as_deref(), Some("arrival_spread_s"));
    server.stop().await;
}

/// The ids of the clips the soldier class uses.
async fn soldier_clip_ids(channel: &Channel) -> Vec<String> {
    let mut graphs = GraphServiceClient::new(channel.clone());
    let soldier = graphs.get_class(pb::GetClassRequest { name: "soldier".into() }).await.unwrap();
    soldier.into_inner().clips.into_iter().map(|c| c.clip_id).collect()
}

async fn a_restart_keeps_everything_and_maps_come_from_the_store(store: Backend) {
    let temp = tempfile::tempdir().unwrap();
    let server = TestServer::start_with(store.config(temp.path())).await;
    let channel = server.channel().await;
    let ids = upload_soldier(&channel).await;
    put_class(&channel, "soldier", &ids, vec![wounded()]).await;
    let (_, graph) = build_class(&channel, "soldier").await;
    let (_, first) = service_map(&channel, model("walk", "wounded"), exact()).await.unwrap();
    drop(channel);
    server.stop().await;

    let server = TestServer::start_with(store.config(temp.path())).await;
    let channel = server.channel().await;
    let mut graphs = GraphServiceClient::new(channel.clone());
    let got = graphs
        .get_graph(pb::GetGraphRequest { class_name: "soldier".into(), ..Default::default() })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(got.graphs[1].digest, graph.graphs[1].digest);
    let (_, again) = service_map(&channel, model("walk", "wounded"), exact()).await.unwrap();
    assert!(again.cached, "the map comes from the store");
    assert_eq!(again.seconds_f32, first.seconds_f32);
    assert_eq!(
        server.engine().counts().maps_computed.load(std::sync::atomic::Ordering::Relaxed),
        0
    );
    assert_eq!(server.engine().counts().builds_run.load(std::sync::atomic::Ordering::Relaxed), 0);
    let clips = pb::clip_service_client::ClipServiceClient::new(channel.clone())
        .list_clips(pb::ListClipsRequest { page_size: 100, page_token: String::new() })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(clips.clips.len(), 19);
    server.stop().await;
}

/// After an upgrade, nothing the old code made is served: a graph the
/// older clip reader built is rebuilt on first use, and a map an older map
/// version computed is computed again (and replaces it). The records are
/// rewritten as older code left them in the embedded store.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_upgrade_rebuilds_old_graphs_and_recomputes_old_maps() {
    use motioncost::digest::Digest;
    use motioncost::store::RedbStore;
    use std::sync::atomic::Ordering::Relaxed;
    let temp = tempfile::tempdir().unwrap();
    let config = Backend::Redb.config(temp.path());
    let server = TestServer::start_with(config.clone()).await;
    let channel = server.channel().await;
    let ids = upload_soldier(&channel).await;
    put_class(&channel, "soldier", &ids, vec![wounded()]).await;
    build_class(&channel, "soldier").await;
    let (_, first) = service_map(&channel, model("walk", "wounded"), exact()).await.unwrap();
    drop(channel);
    server.stop().await;

    let key = Digest::from_hex(&first.cache_key).expect("a hex key");
    {
        let store = RedbStore::open(temp.path()).unwrap();
        let mut graph = store.graph("soldier", 1).unwrap().expect("built");
        assert_eq!(graph.reader_version, motioncost::mocap::READER_VERSION);
        graph.reader_version = 1;
        store.put_graph(&graph).unwrap();
        // Version 1 stored the map bare: without the tag and version.
        let stored = store.map(&key).unwrap().expect("the map is stored");
        store.put_map(&key, &stored[8..]).unwrap();
    }
    let server = TestServer::start_with(config).await;
    let channel = server.channel().await;
    let (_, again) = service_map(&channel, model("walk", "wounded"), exact()).await.unwrap();
    assert!(!again.cached, "a version 1 map is not served");
    assert_eq!(again.seconds_f32, first.seconds_f32, "and the same code computes the same map");
    assert_eq!(server.engine().counts().builds_run.load(Relaxed), 1, "the old graph is rebuilt");
    assert_eq!(server.engine().counts().maps_computed.load(Relaxed), 1);
    let (_, third) = service_map(&channel, model("walk", "wounded"), exact()).await.unwrap();
    assert!(third.cached);
    drop(channel);
    server.stop().await;
    let store = RedbStore::open(temp.path()).unwrap();
    let graph = store.graph("soldier", 1).unwrap().expect("rebuilt");
    assert_eq!(graph.reader_version, motioncost::mocap::READER_VERSION);
    assert_eq!(&store.map(&key).unwrap().expect("stored again")[..4], b"mcm\0");
}

on_both_stores!(
    upload_define_build_with_progress_then_read_back,
    maps_equal_the_library_bit_for_bit,
    path_cost_answers_equal_embed,
    reach_first_and_select_equal_the_library,
    probabilistic_reach_first_uses_each_class_spread,
    a_restart_keeps_everything_and_maps_come_from_the_store,
);

/// Maps and queries conditioned on current motion answer as the library's
/// conditioned maps, and an impossible or malformed motion names its
/// field. The store plays no part here, so redb alone.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn conditioned_maps_and_queries_equal_the_library() {
    let (server, channel) = soldier_server(&Backend::Redb).await;
    let (base, _) = library_soldier();
    let exact_params = Algorithm::Exact(ExactParams::default());
    let running = pb::MotionState { speed_mps: 4.0, ..Default::default() };
    let conditioned = |behavior: &str, speed: f64| MapRequest {
        motion: Some(MotionState::at_speed(speed)),
        ..paper_request(behavior, exact_params)
    };

    let options = pb::MapOptions { current: Some(running), ..exact() };
    let (_, map) = service_map(&channel, model("run", ""), options.clone()).await.unwrap();
    let library = library_map(&base, &conditioned("run", 4.0));
    assert_same_map(&map, &library);
    let free = library_map(&base, &paper_request("run", exact_params));
    assert!(library.frames.iter().zip(&free.frames).any(|(c, f)| c > f), "conditioning tells");
    // Its floor, the map from any state, went through the cache.
    let (_, floor) = service_map(&channel, model("run", ""), exact()).await.unwrap();
    assert!(floor.cached, "the floor is served from the cache");
    assert_same_map(&floor, &free);

    let queries: Vec<pb::PathCostQuery> = [(-3.0, 0.0), (3.0, 0.0), (0.0, 4.0)]
        .iter()
        .enumerate()
        .map(|(id, &(x_m, y_m))| pb::PathCostQuery {
            id: id as u64,
            model: Some(model("run", "")),
            start: Some(pb::Pose::default()),
            target: Some(pb::Point { x_m, y_m }),
            start_entity: String::new(),
        })
        .collect();
    let batch =
        pb::PathCostBatch { queries: queries.clone(), options: Some(options), columns: None };
    let mut client = QueryServiceClient::new(channel.clone());
    let mut answers = client.path_cost(tokio_stream::iter([batch])).await.unwrap().into_inner();
    let answers = answers.message().await.unwrap().expect("answers").answers;
    for (a, q) in answers.iter().zip(&queries) {
        let t = q.target.unwrap();
        let expected = path_cost(&library, GroundPose::default(), (t.x_m, t.y_m)).unwrap();
        assert_eq!(Some(a.seconds).filter(|_| a.reachable), expected, "query {}", q.id);
    }

    // Reach first: each actor brings its own motion.
    let opponent = GroundPose::new(6.0, 1.0, std::f64::consts::PI);
    let actor = |behavior: &str, pose: pb::Pose, speed: f64| pb::Actor {
        model: Some(model(behavior, "")),
        pose: Some(pose),
        current: Some(pb::MotionState { speed_mps: speed, ..Default::default() }),
        entity_id: String::new(),
    };
    let situation = pb::ReachFirstRequest {
        id: 1,
        agent: Some(actor("run", pb::Pose::default(), 4.0)),
        opponents: vec![actor(
            "walk",
            pb::Pose { x_m: 6.0, y_m: 1.0, heading_rad: opponent.heading },
            1.4,
        )],
        action_time_s: 0.5,
        margin_s: 0.2,
        target: None,
        options: Some(exact()),
        ..Default::default()
    };
    let mut stream =
        client.reach_first(tokio_stream::iter([situation.clone()])).await.unwrap().into_inner();
    let answer = stream.message().await.unwrap().expect("an answer");
    let mut theirs = conditioned("walk", 1.4);
    theirs.grid = opponent_grid(
        &library.grid,
        GroundPose::default(),
        opponent,
        MapLimits::default().max_cells_per_side,
    )
    .unwrap();
    let their_map = library_map(&base, &theirs);
    let params = ReachParams { action_s: 0.5, margin_s: 0.2, scoring: Scoring::Uniform };
    let expected = reach_first(
        Actor { map: &library, pose: GroundPose::default() },
        &[Actor { map: &their_map, pose: opponent }],
        &params,
    )
    .unwrap();
    assert!(!expected.cells.is_empty());
    assert_eq!(
        answer.cells.iter().map(|c| (c.col as usize, c.row as usize)).collect::<Vec<_>>(),
        expected.cells.iter().map(|c| (c.col, c.row)).collect::<Vec<_>>()
    );

    // What cannot be: a motion in reach's shared options, a run at 12 m/s,
    // a negative tolerance.
    let shared = pb::ReachFirstRequest {
        options: Some(pb::MapOptions { current: Some(running), ..exact() }),
        ..situation
    };
    let status = match client.reach_first(tokio_stream::iter([shared])).await {
        Ok(response) => response.into_inner().message().await.unwrap_err(),
        Err(status) => status,
    };
    assert_eq!(status.code(), Code::InvalidArgument);
    assert!(status.message().contains("options.current"), "{}", status.message());
    let sprint = pb::MapOptions {
        current: Some(pb::MotionState { speed_mps: 12.0, ..Default::default() }),
        ..exact()
    };
    let status = service_map(&channel, model("run", ""), sprint).await.unwrap_err();
    assert_eq!(status.code(), Code::InvalidArgument);
    assert!(status.message().contains("its frames move at"), "{}", status.message());
    let sloppy = pb::MapOptions {
        current: Some(pb::MotionState {
            speed_mps: 4.0,
            speed_tolerance_mps: Some(-1.0),
            ..Default::default()
        }),
        ..exact()
    };
    let status = service_map(&channel, model("run", ""), sloppy).await.unwrap_err();
    assert_eq!(status.code(), Code::InvalidArgument);
    assert!(
        status.message().contains("options.current.speed_tolerance_mps"),
        "{}",
        status.message()
    );
    server.stop().await;
}
