//! Worlds over the service: stored once (polygons, zones, ROS maps),
//! versioned, read back, listed, deleted; maps computed in them equal to
//! the same obstacles sent inline; a ROS map's wall makes the detour; and
//! oversized or broken worlds refused with the limit or field at fault.

use crate::on_both_stores;
use crate::support::server::{
    Backend, TestServer, build, field_of, put_class, seconds, upload_amcs,
};
use crate::support::{sample, sample_clips};
use motioncost::service::pb::{
    self, cost_map_service_client::CostMapServiceClient, query_service_client::QueryServiceClient,
    world_service_client::WorldServiceClient,
};
use tonic::Code;
use tonic::transport::Channel;

/// A server with class `walker` built: two of subject 16's walks, which
/// barely turn (quick to build), or with `turning` all nine.
async fn walker_server(store: &Backend, turning: bool) -> (TestServer, Channel) {
    let server = TestServer::on(store).await;
    let channel = server.channel().await;
    let walks = if turning {
        sample_clips("cmu-16", Some("walk"))
    } else {
        vec![sample("cmu-16/16_15.amc"), sample("cmu-16/16_16.amc")]
    };
    let ids = upload_amcs(&channel, &sample("cmu-16/16.asf"), &walks).await;
    put_class(&channel, "walker", &ids, Vec::new()).await;
    build(&channel, "walker").await;
    (server, channel)
}

fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> pb::Polygon {
    let p = |x_m, y_m| pb::Point { x_m, y_m };
    pb::Polygon { vertices: vec![p(x0, y0), p(x1, y0), p(x1, y1), p(x0, y1)] }
}

/// A binary PGM of `w × h` pixels, black (0) where `occupied(x, y)` holds
/// at the pixel's centre in world meters (resolution `r`, bottom-left
/// corner at `origin`), white elsewhere.
fn pgm(
    w: usize,
    h: usize,
    r: f64,
    origin: (f64, f64),
    occupied: impl Fn(f64, f64) -> bool,
) -> Vec<u8> {
    let mut bytes = format!("P5\n# a test map\n{w} {h}\n255\n").into_bytes();
    for j in 0..h {
        for i in 0..w {
            let x = origin.0 + r * (i as f64 + 0.5);
            let y = origin.1 + r * ((h - 1 - j) as f64 + 0.5);
            bytes.push(if occupied(x, y) { 0 } else { 255 });
        }
    }
    bytes
}

fn ros_yaml(resolution: f64, origin: (f64, f64)) -> String {
    format!(
        "image: map.pgm\nresolution: {resolution}\norigin: [{}, {}, 0.0]\n\
         occupied_thresh: 0.65\nfree_thresh: 0.196\nnegate: 0\n",
        origin.0, origin.1
    )
}

/// The wall of the ROS map tests: x in [2, 2.4], y in [-2, 2].
fn in_wall(x: f64, y: f64) -> bool {
    (2.0..2.4).contains(&x) && (-2.0..2.0).contains(&y)
}

fn wall_map() -> pb::RosMap {
    let origin = (-5.0, -5.0);
    pb::RosMap { yaml: ros_yaml(0.1, origin), image: pgm(100, 100, 0.1, origin, in_wall) }
}

fn put(name: &str, content: pb::WorldContent, ros_map: Option<pb::RosMap>) -> pb::PutWorldRequest {
    pb::PutWorldRequest { name: name.into(), content: Some(content), ros_map }
}

fn get(name: &str, version: Option<u64>) -> pb::GetWorldRequest {
    pb::GetWorldRequest { world: Some(pb::WorldRef { name: name.into(), version }), content: true }
}

fn walk() -> pb::ModelRef {
    pb::ModelRef { class_name: "walker".into(), variant: String::new(), behavior: "walk".into() }
}

/// An exact map of 10 m in 0.5 m cells.
fn options() -> pb::MapOptions {
    pb::MapOptions {
        grid: Some(pb::Grid { size_m: 10.0, cells: 20 }),
        algorithm: Some(pb::map_options::Algorithm::Exact(pb::Exact::default())),
        ..Default::default()
    }
}

fn in_world(name: &str) -> pb::MapOptions {
    pb::MapOptions { world: Some(pb::WorldRef { name: name.into(), version: None }), ..options() }
}

async fn map(
    channel: &Channel,
    request: pb::ComputeCostMapRequest,
) -> Result<pb::CostMap, tonic::Status> {
    use pb::cost_map_event::Event;
    let mut client = CostMapServiceClient::new(channel.clone());
    let mut events = client.compute_cost_map(request).await?.into_inner();
    while let Some(event) = events.message().await? {
        if let Some(Event::Map(m)) = event.event {
            return Ok(m);
        }
    }
    panic!("map stream ended without a map")
}

fn request(options: pb::MapOptions, start: Option<pb::Pose>) -> pb::ComputeCostMapRequest {
    pb::ComputeCostMapRequest { model: Some(walk()), options: Some(options), png: false, start }
}

async fn put_get_list_delete_with_versions(store: Backend) {
    let server = TestServer::on(&store).await;
    let mut worlds = WorldServiceClient::new(server.channel().await);
    let content = pb::WorldContent {
        obstacles: vec![rect(1.0, 1.0, 2.0, 2.0)],
        zones: vec![pb::TerrainZone {
            polygon: Some(rect(4.0, -1.0, 5.0, 1.0)),
            behaviors: vec!["jump".into()],
        }],
        raster: None,
    };
    let first = worlds.put_world(put("town", content.clone(), None)).await.unwrap().into_inner();
    assert_eq!((first.version, first.obstacles, first.zones, first.raster_cells), (1, 1, 1, 0));
    assert_eq!(first.id.len(), 64);
    let again = worlds.put_world(put("town", content.clone(), None)).await.unwrap().into_inner();
    assert_eq!((again.version, again.id.as_str()), (1, first.id.as_str()), "same content");
    // A 1000 × 1000 ROS raster fits the default limits.
    let origin = (-50.0, -50.0);
    let big = pb::RosMap {
        yaml: ros_yaml(0.1, origin),
        image: pgm(1000, 1000, 0.1, origin, |x, y| x.abs() < 1.0 && y > 0.0),
    };
    let second = worlds.put_world(put("town", content.clone(), Some(big))).await.unwrap();
    let second = second.into_inner();
    assert_eq!((second.version, second.raster_cells), (2, 1_000_000));
    assert_eq!(second.occupied_cells, 20 * 500);
    assert_ne!(second.id, first.id);

    let read = worlds.get_world(get("town", Some(1))).await.unwrap().into_inner();
    assert_eq!((read.version, read.id.as_str()), (1, first.id.as_str()));
    let sent = read.content.expect("content");
    assert_eq!((sent.obstacles, sent.zones), (content.obstacles.clone(), content.zones.clone()));
    let current = worlds.get_world(get("town", None)).await.unwrap().into_inner();
    assert_eq!(current.version, 2);
    let raster = current.content.and_then(|c| c.raster).expect("the raster comes back");
    assert_eq!((raster.cols, raster.rows, raster.occupied.len()), (1000, 1000, 125_000));
    let missing = worlds.get_world(get("town", Some(3))).await.unwrap_err();
    assert_eq!(missing.code(), Code::NotFound, "{missing:?}");

    worlds.put_world(put("arena", pb::WorldContent::default(), None)).await.unwrap();
    let listed = worlds.list_worlds(pb::ListWorldsRequest {}).await.unwrap().into_inner().worlds;
    let names: Vec<_> = listed.iter().map(|w| (w.name.as_str(), w.version)).collect();
    assert_eq!(names, [("arena", 1), ("town", 2)]);
    assert!(listed.iter().all(|w| w.content.is_none()), "lists carry no content");

    let deleted = worlds
        .delete_world(pb::DeleteWorldRequest { name: "town".into() })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(deleted.versions, 2);
    assert_eq!(worlds.get_world(get("town", None)).await.unwrap_err().code(), Code::NotFound);
    let again = worlds.delete_world(pb::DeleteWorldRequest { name: "town".into() }).await;
    assert_eq!(again.unwrap_err().code(), Code::NotFound);
    let fresh = worlds.put_world(put("town", content, None)).await.unwrap().into_inner();
    assert_eq!(fresh.version, 1, "a deleted name starts again");
}

async fn oversized_and_broken_worlds_are_refused(store: Backend) {
    let server = TestServer::on(&store).await;
    let mut worlds = WorldServiceClient::new(server.channel().await);
    let refused = |r: Result<tonic::Response<pb::World>, tonic::Status>| r.unwrap_err();
    // 10⁸ cells, refused from the header before anything is allocated.
    let huge =
        pb::RosMap { yaml: ros_yaml(0.05, (0.0, 0.0)), image: b"P5 10000 10000 255\n".to_vec() };
    let e = refused(worlds.put_world(put("w", pb::WorldContent::default(), Some(huge))).await);
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    for part in ["ros_map.image", "max_raster_cells", "100000000", "10000 × 10000"] {
        assert!(e.message().contains(part), "{part:?} in {:?}", e.message());
    }
    let decoded = pb::Occupancy {
        cols: 20_000,
        rows: 20_000,
        resolution_m: 0.1,
        origin: None,
        occupied: Vec::new(),
    };
    let content = pb::WorldContent { raster: Some(decoded), ..Default::default() };
    let e = refused(worlds.put_world(put("w", content, None)).await);
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    assert!(e.message().contains("content.raster") && e.message().contains("max_raster_cells"));
    let many =
        pb::WorldContent { obstacles: vec![rect(0.0, 0.0, 1.0, 1.0); 1025], ..Default::default() };
    let e = refused(worlds.put_world(put("w", many, None)).await);
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    assert!(e.message().contains("max_polygons = 1024"), "{}", e.message());

    let invalid = |e: tonic::Status| {
        assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
        field_of(&e).unwrap_or_default()
    };
    let mut nan = rect(0.0, 0.0, 1.0, 1.0);
    nan.vertices[1].y_m = f64::NAN;
    let bad = pb::WorldContent { obstacles: vec![nan], ..Default::default() };
    let e = refused(worlds.put_world(put("w", bad, None)).await);
    assert_eq!(invalid(e), "content.obstacles[0].vertices");
    let mut cut = wall_map();
    cut.image.truncate(cut.image.len() - 10);
    let e = refused(worlds.put_world(put("w", pb::WorldContent::default(), Some(cut))).await);
    assert_eq!(invalid(e), "ros_map.image");
    let mut bad_yaml = wall_map();
    bad_yaml.yaml = bad_yaml.yaml.replace("resolution: 0.1", "resolution: fine");
    let e = refused(worlds.put_world(put("w", pb::WorldContent::default(), Some(bad_yaml))).await);
    assert_eq!(invalid(e), "ros_map.yaml.resolution");
    let e = refused(worlds.put_world(put("no spaces", pb::WorldContent::default(), None)).await);
    assert_eq!(invalid(e), "name");
    let nothing = worlds.list_worlds(pb::ListWorldsRequest {}).await.unwrap().into_inner();
    assert!(nothing.worlds.is_empty(), "nothing refused was stored");
}

async fn a_map_in_a_world_is_the_inline_map_and_delete_evicts_it(store: Backend) {
    let (server, channel) = walker_server(&store, false).await;
    let mut worlds = WorldServiceClient::new(channel.clone());
    let obstacles = vec![rect(2.0, -1.0, 2.5, 3.0), rect(-3.0, -4.0, -1.0, -3.5)];
    let zones = vec![pb::TerrainZone {
        polygon: Some(rect(-2.0, 1.0, 0.0, 2.0)),
        behaviors: vec!["walk".into()],
    }];
    let content =
        pb::WorldContent { obstacles: obstacles.clone(), zones: zones.clone(), raster: None };
    worlds.put_world(put("yard", content, None)).await.unwrap();
    for start in [pb::Pose::default(), pb::Pose { x_m: 0.5, y_m: -0.5, heading_rad: 2.0 }] {
        let there = map(&channel, request(in_world("yard"), Some(start))).await.unwrap();
        let environment = pb::Environment {
            start: Some(start),
            obstacles: obstacles.clone(),
            zones: zones.clone(),
        };
        let inline_options = pb::MapOptions { environment: Some(environment), ..options() };
        let inline = map(&channel, request(inline_options, None)).await.unwrap();
        assert_eq!(seconds(&there), seconds(&inline), "start {start:?}");
        assert_eq!(there.cache_key, inline.cache_key, "the same content is the same map");
        assert_eq!(there.anchor, Some(start));
    }
    // A world and an environment at once, or a start without a world.
    let both = pb::MapOptions { environment: Some(pb::Environment::default()), ..in_world("yard") };
    let e = map(&channel, request(both, None)).await.unwrap_err();
    assert_eq!((e.code(), field_of(&e).as_deref()), (Code::InvalidArgument, Some("options.world")));
    let e = map(&channel, request(options(), Some(pb::Pose::default()))).await.unwrap_err();
    assert_eq!((e.code(), field_of(&e).as_deref()), (Code::InvalidArgument, Some("start")));
    let inside = pb::Pose { x_m: 2.2, y_m: 0.0, heading_rad: 0.0 };
    let e = map(&channel, request(in_world("yard"), Some(inside))).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "a start inside a wall: {e:?}");

    let (held, _) = server.engine().cache_usage();
    let deleted = worlds
        .delete_world(pb::DeleteWorldRequest { name: "yard".into() })
        .await
        .unwrap()
        .into_inner();
    // Two maps were computed in the world (the inline ones share their keys).
    assert_eq!(deleted.maps_evicted, 2);
    assert_eq!(server.engine().cache_usage().0, held - 2);
    let e = map(&channel, request(in_world("yard"), None)).await.unwrap_err();
    assert_eq!(e.code(), Code::NotFound, "{e:?}");
}

/// A path cost in a world is the value at its target's cell of the map the
/// options make at the query's own start there: each query of one batch
/// from a different pose, against ComputeCostMap at that pose.
#[tokio::test]
async fn a_path_cost_in_a_world_is_the_map_at_its_own_start() {
    use motioncost::costmap::GridSpec;
    use motioncost::costmap::embed::local_point;
    use motioncost::graph::GroundPose;
    let (_server, channel) = walker_server(&Backend::Redb, false).await;
    let mut worlds = WorldServiceClient::new(channel.clone());
    let obstacles =
        vec![rect(1.0, -2.0, 1.5, 2.0), rect(-3.0, 1.5, 0.5, 2.0), rect(-2.0, -3.0, -1.5, -0.5)];
    let content = pb::WorldContent { obstacles, zones: vec![], raster: None };
    worlds.put_world(put("town", content, None)).await.unwrap();
    let grid = GridSpec::square(10.0, 20);
    let (mut queries, mut want) = (Vec::new(), Vec::new());
    for i in 0..8u32 {
        let f = f64::from(i);
        let start =
            pb::Pose { x_m: -1.0 + 0.37 * f, y_m: 0.8 - 0.29 * f, heading_rad: 0.9 * f - 3.0 };
        let Ok(there) = map(&channel, request(in_world("town"), Some(start))).await else {
            continue; // a start inside a wall
        };
        let cells = seconds(&there);
        for (j, (tx, ty)) in [(3.0, 0.5), (-2.5, 2.5), (0.5, -3.5)].into_iter().enumerate() {
            let pose = GroundPose::new(start.x_m, start.y_m, start.heading_rad);
            let (x, y) = local_point(pose, (tx, ty));
            let (col, row) = grid.cell_of(x, y).expect("on the map");
            want.push(cells[grid.index(col, row)]);
            let id = u64::from(i) * 10 + j as u64;
            let target = Some(pb::Point { x_m: tx, y_m: ty });
            queries.push(pb::PathCostQuery {
                id,
                model: Some(walk()),
                start: Some(start),
                target,
                start_entity: String::new(),
            });
        }
    }
    assert!(queries.len() >= 15, "{} queries", queries.len());
    let batch = pb::PathCostBatch { queries, options: Some(in_world("town")), columns: None };
    let mut client = QueryServiceClient::new(channel);
    let mut answers = client.path_cost(tokio_stream::iter(vec![batch])).await.unwrap().into_inner();
    let answers = answers.message().await.unwrap().expect("answers").answers;
    assert_eq!(answers.len(), want.len());
    for (a, w) in answers.iter().zip(&want) {
        let got = a.reachable.then_some(a.seconds as f32);
        assert_eq!(got, *w, "query {}", a.id);
    }
    assert!(want.iter().any(Option::is_some));
}

on_both_stores!(
    put_get_list_delete_with_versions,
    oversized_and_broken_worlds_are_refused,
    a_map_in_a_world_is_the_inline_map_and_delete_evicts_it,
);

/// ReachFirst and SelectBehavior in a world: every actor's map is the one
/// at its own pose there. A selection's cost is the path cost from that
/// start, and more than on open ground behind a wall; a situation asked
/// again (a still opponent, the next tick) computes no map.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reach_first_and_select_in_a_world_use_each_actors_map_at_its_pose() {
    let (server, channel) = walker_server(&Backend::Redb, true).await;
    let mut worlds = WorldServiceClient::new(channel.clone());
    let content = pb::WorldContent {
        obstacles: vec![rect(1.0, -1.0, 1.5, 1.0)],
        zones: vec![],
        raster: None,
    };
    worlds.put_world(put("yard", content, None)).await.unwrap();
    let mut queries = QueryServiceClient::new(channel);
    // Cells of 1 m, so that the turning walker's maps stay small.
    let coarse =
        |o: pb::MapOptions| pb::MapOptions { grid: Some(pb::Grid { size_m: 8.0, cells: 8 }), ..o };
    let goal = pb::Point { x_m: 3.0, y_m: 0.0 };
    let select = |options: pb::MapOptions| pb::SelectBehaviorRequest {
        class_name: "walker".into(),
        variant: String::new(),
        start: Some(pb::Pose::default()),
        goal: Some(goal),
        behaviors: vec!["walk".into()],
        options: Some(options),
        start_entity: String::new(),
    };
    let walled =
        queries.select_behavior(select(coarse(in_world("yard")))).await.unwrap().into_inner();
    let open = queries.select_behavior(select(coarse(options()))).await.unwrap().into_inner();
    let (walled, open) = (&walled.costs[0], &open.costs[0]);
    assert!(walled.reachable && open.reachable);
    assert!(walled.seconds > open.seconds + 0.2, "{walled:?} vs {open:?}");
    let query = pb::PathCostQuery {
        id: 1,
        model: Some(walk()),
        start: Some(pb::Pose::default()),
        target: Some(goal),
        start_entity: String::new(),
    };
    let batch = pb::PathCostBatch {
        queries: vec![query],
        options: Some(coarse(in_world("yard"))),
        columns: None,
    };
    let mut answers =
        queries.path_cost(tokio_stream::iter(vec![batch])).await.unwrap().into_inner();
    let cost = answers.message().await.unwrap().expect("answers").answers[0];
    assert_eq!(cost.seconds, walled.seconds, "select and path cost agree in a world");

    let situation = pb::ReachFirstRequest {
        agent: Some(pb::Actor {
            model: Some(walk()),
            pose: Some(pb::Pose::default()),
            current: None,
            entity_id: String::new(),
        }),
        opponents: vec![pb::Actor {
            model: Some(walk()),
            pose: Some(pb::Pose { x_m: 2.5, y_m: 1.0, heading_rad: 3.0 }),
            current: None,
            entity_id: String::new(),
        }],
        options: Some(coarse(in_world("yard"))),
        ..Default::default()
    };
    let ask = |s: pb::ReachFirstRequest| {
        let mut queries = queries.clone();
        async move {
            let mut answers = queries.reach_first(tokio_stream::iter(vec![s])).await?.into_inner();
            answers.message().await.map(|a| a.expect("an answer"))
        }
    };
    let first = ask(situation.clone()).await.unwrap();
    assert!(!first.cells.is_empty());
    let held = server.engine().cache_usage().0;
    let again = ask(situation.clone()).await.unwrap();
    assert_eq!(again.cells, first.cells);
    assert_eq!(server.engine().cache_usage().0, held, "the next tick computes no map");
    // Open ground answers otherwise: the wall matters to the contest.
    let open = pb::ReachFirstRequest { options: Some(coarse(options())), ..situation };
    assert_ne!(ask(open).await.unwrap().cells, first.cells);
}

/// Runs the binary off the runtime's threads (the server runs on them),
/// and reads its JSON.
async fn cli_json(args: Vec<String>) -> serde_json::Value {
    let out = tokio::task::spawn_blocking(move || {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_motioncost"))
            .args(&args)
            .output()
            .expect("runs");
        assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
        out
    })
    .await
    .expect("joins");
    serde_json::from_slice(&out.stdout).expect("JSON")
}

fn args(list: &[&str]) -> Vec<String> {
    list.iter().map(|a| a.to_string()).collect()
}

/// `client world put/get`, `client worlds`, `client costmap --world`, and
/// the local `costmap --world FILE` on the same ROS map: the same map.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_cli_puts_lists_and_maps_in_worlds_as_the_local_command_does() {
    let (server, _channel) = walker_server(&Backend::Redb, false).await;
    let dir = tempfile::tempdir().unwrap();
    let yaml = dir.path().join("map.yaml");
    let ros = wall_map();
    std::fs::write(&yaml, &ros.yaml).unwrap();
    std::fs::write(dir.path().join("map.pgm"), &ros.image).unwrap();
    let yaml = yaml.to_str().unwrap().to_string();
    let url = server.url();
    let client = |rest: &[&str]| {
        let mut all = args(&["client", "--server", &url]);
        all.extend(args(rest));
        all
    };
    let put = cli_json(client(&[
        "world",
        "put",
        "yard",
        "--obstacle",
        "1,1,2,2",
        "--polygon",
        "4,0;5,0;4.5,1",
        "--zone",
        "-2,1;0,1;0,2;-2,2=walk",
        "--json",
    ]))
    .await;
    let keys: Vec<&str> = put.as_object().unwrap().keys().map(String::as_str).collect();
    // The keys, in its order (JSON keeps the order written).
    assert_eq!(keys, ["name", "version", "id", "obstacles", "zones", "raster_cells"]);
    assert_eq!(
        (&put["name"], &put["version"], &put["obstacles"]),
        (&"yard".into(), &1.into(), &2.into())
    );
    assert_eq!(put["zones"], 1);
    let ros_put = cli_json(client(&["world", "put", "ros", "--ros-map", &yaml, "--json"])).await;
    assert_eq!((&ros_put["raster_cells"], &ros_put["version"]), (&10_000.into(), &1.into()));
    let listed = cli_json(client(&["worlds", "--json"])).await;
    let names: Vec<_> =
        listed["worlds"].as_array().unwrap().iter().map(|w| w["name"].clone()).collect();
    assert_eq!(names, ["ros", "yard"]);
    let got = cli_json(client(&["world", "get", "ros@1", "--json"])).await;
    assert_eq!((&got["id"], &got["occupied_cells"]), (&ros_put["id"], &(4 * 40).into()));

    let png = dir.path().join("ros.png");
    let map_args = ["--behavior", "walk", "--size-m", "10", "--cells", "20", "--from", "0,0,0"];
    let mut remote = client(&["costmap", "walker", "--world", "ros", "--json", "--png"]);
    remote.push(png.to_str().unwrap().into());
    remote.extend(args(&map_args));
    let remote = cli_json(remote).await;
    assert!(std::fs::metadata(&png).unwrap().len() > 0, "the picture is written");
    let graph = dir.path().join("walker.mcgraph");
    let graph = graph.to_str().unwrap();
    let mut build = args(&["graph", "build", "--class", "walker", "--json", "--out", graph]);
    for t in ["15", "16"] {
        build.push(sample(&format!("cmu-16/16_{t}.amc")).to_str().unwrap().into());
    }
    cli_json(build).await;
    let mut local = args(&["costmap", graph, "--world", &yaml, "--json"]);
    local.extend(args(&map_args));
    let local = cli_json(local).await;
    assert_eq!(
        remote["seconds"], local["seconds"],
        "the server's map in the world is the local one"
    );
    assert_eq!(remote["stats"]["cells_reached"], local["stats"]["cells_reached"]);
}
