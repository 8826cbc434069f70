//! The gRPC service under load, client and server on this machine: the
//! real server on `127.0.0.1:0` (tests/it/support/server.rs) and the
//! generated clients over a real TCP channel, both on one multi-threaded
//! tokio runtime. Figures (DESIGN.md §4-5), each against its target:
//!
//! - path-cost answers/s over one bidirectional stream, batches of 1024
//!   random queries, pipelined (a task sends while the bench receives),
//!   best of 3 runs;
//! - one query's round trip on an open stream (send one, await its
//!   answer), 2000 samples after warm-up, p50 and p99;
//! - a cached 100×100 map's ComputeCostMap round trip (200 calls, each
//!   checked `cached`), p50 and mean;
//! - upload throughput of a ~80 MB AMC (a subject-16 run repeated),
//!   including parse and the durable commit, distinct bytes every run;
//! - the round-trip p99 while a graph build runs (every bundled sample
//!   and four more copies of each subject-16 clip), against the idle p99;
//! - a second caller's new small map (exact, 11 × 11 run cells, a new
//!   grid each time) while another caller floods the server with heavy
//!   reach-first contests, against its time alone (two tokens): the
//!   median and the worst of fifteen, with the server's compute time and
//!   the cores the process used, to tell waiting from sharing;
//! - PutWorld of a 1000 × 1000 ROS raster (PGM and YAML decoded on the
//!   server, stored durably), a new version each time, median of 5;
//! - ReachFirst in a world of 100 boxes, an agent and three opponents
//!   that all move every tick (so every map is new), and a tick where
//!   nobody moved (every map from the cache), per situation;
//! - replicas on PostgreSQL ([`replicas`]): answers/s and map requests/s
//!   for 1-3 replicas, and a store miss on redb against PostgreSQL.
//!
//! Run: `cargo bench --bench service` (release profile). About two minutes;
//! `SERVICE_BENCH=world` stops after the two world figures; `flood` runs
//! only the flood figure.

#[path = "service/replicas.rs"]
mod replicas;
#[path = "../tests/it/support/mod.rs"]
mod support;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime};

use motioncost::service::pb::{
    self, cost_map_service_client::CostMapServiceClient, graph_service_client::GraphServiceClient,
    query_service_client::QueryServiceClient, world_service_client::WorldServiceClient,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use support::callers::TwoCallers;
use support::server::{TestServer, build, put_class, upload_amcs, upload_bytes, upload_file};
use support::{sample, sample_clips};
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::Streaming;
use tonic::transport::Channel;

const BATCH: usize = 1024;
const BATCHES: usize = 300;
const RUNS: usize = 3;
const WARMUP: usize = 200;
const SAMPLES: usize = 2000;
const MAP_CALLS: usize = 200;
/// Extra copies of each subject-16 clip in the class built under load.
const COPIES: usize = 4;
/// Size of the generated upload, about.
const UPLOAD_BYTES: usize = 80 << 20;

const TARGET_ANSWERS_PER_S: f64 = 1e6;
const TARGET_P50_MS: f64 = 0.2;
const TARGET_P99_MS: f64 = 1.0;
const TARGET_MAP_MS: f64 = 2.0;
const TARGET_UPLOAD_MB_S: f64 = 50.0;
const TARGET_BUILD_RATIO: f64 = 2.0;
/// Heavy reach-first contests the flooding caller keeps in the air: more
/// than issue 19's three, so that its one running map has others behind
/// it however long the measurement takes.
const FLOOD_CONTESTS: usize = 4;
/// Their field, meters of 1 m cells.
const FLOOD_FIELD_M: u32 = 30;
/// Seconds the flood runs before the first timed map: a search's first
/// levels are narrow and leave cores idle.
const FLOOD_WARMUP_S: f64 = 2.0;
/// Small maps timed alone, then again under the flood.
const SMALL_MAPS: usize = 15;
const TARGET_FLOOD_RATIO: f64 = 3.0;
/// PutWorld calls timed, each of a raster with one more wall.
const WORLD_PUTS: usize = 5;
const TARGET_PUT_WORLD_MS: f64 = 200.0;
/// Situations timed in a world, everyone moving on each.
const WORLD_TICKS: usize = 3;
const TARGET_WORLD_REACH_MS: f64 = 100.0;
const TARGET_WORLD_REACH_P99_MS: f64 = 250.0;

fn main() {
    let runtime =
        tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("tokio runtime");
    runtime.block_on(bench());
}

/// The server's default options but for the rate of a query stream: the
/// bench measures the pipeline at full speed, past the default limit of
/// 2000 batches a second.
fn bench_options() -> motioncost::service::Options {
    let mut options = motioncost::service::Options::default();
    options.stream.messages_per_s = f64::INFINITY;
    options
}

async fn bench() {
    if std::env::var("SERVICE_BENCH").is_ok_and(|v| v == "flood") {
        let mut rows = Vec::new();
        flood_row(&mut rows).await;
        return print_table(&rows);
    }
    let server = TestServer::start_empty(&bench_options()).await;
    let channel = server.channel().await;
    let started = Instant::now();
    let ids = upload_amcs(&channel, &sample("cmu-16/16.asf"), &sample_clips("cmu-16", None)).await;
    put_class(&channel, "soldier", &ids, Vec::new()).await;
    build(&channel, "soldier").await;
    eprintln!("soldier uploaded and built in {:.1} s", started.elapsed().as_secs_f64());

    let mut rows = Vec::new();

    let (median_ms, best_ms, bytes) = put_world_raster(&channel).await;
    eprintln!(
        "PutWorld of a 1000 × 1000 ROS raster: {median_ms:.1} ms median, {best_ms:.1} ms best"
    );
    rows.push(Row {
        figure: "PutWorld of a 1000 × 1000 ROS raster".into(),
        value: format!("{median_ms:.1} ms"),
        target: "≤ 200 ms".into(),
        met: median_ms <= TARGET_PUT_WORLD_MS,
        notes: format!(
            "median of {WORLD_PUTS} (best {best_ms:.1} ms); a {:.1} MB PGM and its YAML, decoded, \
             checked and durably stored, each a new version",
            bytes as f64 / 1e6
        ),
    });

    let (moving, still) = reach_first_in_world(&channel).await;
    let (p50, p99) =
        (percentile_ms(&mut moving.clone(), 0.5), percentile_ms(&mut moving.clone(), 0.99));
    rows.push(Row {
        figure: "ReachFirst in a world of 100 boxes, 1 agent and 3 opponents moving".into(),
        value: format!("{p50:.0} ms p50, {p99:.0} ms p99"),
        target: "≤ 100 ms, p99 ≤ 250 ms".into(),
        met: p50 <= TARGET_WORLD_REACH_MS && p99 <= TARGET_WORLD_REACH_P99_MS,
        notes: format!(
            "{WORLD_TICKS} ticks, run against run, 30 m of 1 m cells, exact; everyone 0.4 m on \
             each tick, so each tick makes 4 new maps at their poses; a tick where nobody moved: \
             {:.1} ms (all 4 maps cached)",
            still.as_secs_f64() * 1e3
        ),
    });

    if std::env::var("SERVICE_BENCH").is_ok_and(|v| v == "world") {
        return print_table(&rows);
    }

    let rates = answer_rates(&channel).await;
    let best = rates.iter().copied().fold(0.0, f64::max);
    let runs: Vec<String> = rates.iter().map(|r| format!("{:.2}M", r / 1e6)).collect();
    rows.push(Row {
        figure: "path-cost answers/s, one stream, batches of 1024".into(),
        value: format!("{:.2}M/s", best / 1e6),
        target: "≥ 1M/s".into(),
        met: best >= TARGET_ANSWERS_PER_S,
        notes: format!("best of {RUNS}: {}; {BATCHES} batches each", runs.join(", ")),
    });

    let mut stream = OneByOne::open(&channel).await;
    for _ in 0..WARMUP {
        stream.round_trip().await;
    }
    let mut idle = Vec::with_capacity(SAMPLES);
    for _ in 0..SAMPLES {
        idle.push(stream.round_trip().await);
    }
    let (p50, p99) = (percentile_ms(&mut idle, 0.50), percentile_ms(&mut idle, 0.99));
    rows.push(Row {
        figure: "one query's round trip, open stream, p50 / p99".into(),
        value: format!("{p50:.3} / {p99:.3} ms"),
        target: "≤ 0.2 / ≤ 1 ms".into(),
        met: p50 <= TARGET_P50_MS && p99 <= TARGET_P99_MS,
        notes: format!("{SAMPLES} samples after {WARMUP} warm-up"),
    });

    let (map_p50, map_mean, first_s) = cached_map(&channel).await;
    rows.push(Row {
        figure: "cached 100×100 map, ComputeCostMap round trip".into(),
        value: format!("{map_p50:.3} ms p50"),
        target: "≤ 2 ms".into(),
        met: map_p50 <= TARGET_MAP_MS,
        notes: format!(
            "mean {map_mean:.3} ms over {MAP_CALLS} cached calls; exact run 30 m, first call \
             {first_s:.1} s"
        ),
    });

    let (mb_s, all, mb) = upload_rate(&channel).await;
    let runs: Vec<String> = all.iter().map(|r| format!("{r:.0}")).collect();
    rows.push(Row {
        figure: "upload throughput (parse + durable commit)".into(),
        value: format!("{mb_s:.1} MB/s"),
        target: "≥ 50 MB/s".into(),
        met: mb_s >= TARGET_UPLOAD_MB_S,
        notes: format!("best of {RUNS} ({} MB/s); {mb:.0} MB AMC", runs.join(", ")),
    });

    let (busy_p99, samples, build_s) = p99_under_build(&channel, &mut stream).await;
    let ratio = busy_p99 / p99;
    rows.push(Row {
        figure: "path-cost p99 while a graph build runs".into(),
        value: format!("{busy_p99:.3} ms ({ratio:.1}× idle)"),
        target: "≤ 2× idle p99".into(),
        met: ratio <= TARGET_BUILD_RATIO,
        notes: format!("idle p99 {p99:.3} ms; {samples} samples over a {build_s:.1} s build"),
    });

    drop(stream);
    drop(channel);
    server.stop().await;

    flood_row(&mut rows).await;
    replicas::figures(&mut rows).await;
    print_table(&rows);

    store_round_trips().await;
}

/// The flood figure, on a server of its own.
async fn flood_row(rows: &mut Vec<Row>) {
    let f = second_caller_under_flood().await;
    let (median_ratio, worst_ratio) = (f.median / f.alone, f.worst / f.alone);
    rows.push(Row {
        figure: "a second caller's new small map while another floods".into(),
        value: format!(
            "{:.3} s median ({median_ratio:.1}× alone), {:.3} s worst ({worst_ratio:.1}×)",
            f.median, f.worst
        ),
        // "Its time": the median is the figure, the worst is shown beside it.
        target: "≤ 3× its time alone (median)".into(),
        met: median_ratio <= TARGET_FLOOD_RATIO,
        notes: format!(
            "alone {:.3} s (median), of {SMALL_MAPS} new 11×11 exact run maps each; flooded, the \
             server computed each in {:.3} s (median; the rest is waiting and the round trip), \
             the worst (map {} of {SMALL_MAPS}) in {:.3} s; \
             the flood: {FLOOD_CONTESTS} reach-first contests on {FLOOD_FIELD_M} m of 1 m cells, \
             both maps conditioned on motion, {FLOOD_WARMUP_S} s in the air before the first \
             timed map and {:.1} s when cut, the process using {:.2} cores while the flooded \
             maps ran ({:.2} alone); issue 19 measured 9.9 s (0.1 s alone)",
            f.alone,
            f.computed,
            f.worst_at + 1,
            f.worst_computed,
            f.flood_s,
            f.flood_cores,
            f.alone_cores
        ),
    });
}

struct Row {
    figure: String,
    value: String,
    target: String,
    met: bool,
    notes: String,
}

fn print_table(rows: &[Row]) {
    let cores = std::thread::available_parallelism().map_or(0, usize::from);
    println!("\nmotioncost service, client and server in one process on {cores} cores\n");
    println!("| figure | measured | target | met | notes |");
    println!("| --- | --- | --- | --- | --- |");
    for r in rows {
        let met = match (r.target.as_str(), r.met) {
            (replicas::NO_TARGET, _) => "—",
            (_, true) => "yes",
            (_, false) => "NO",
        };
        println!("| {} | {} | {} | {met} | {} |", r.figure, r.value, r.target, r.notes);
    }
}

fn run_model() -> pb::ModelRef {
    pb::ModelRef { class_name: "soldier".into(), variant: String::new(), behavior: "run".into() }
}

/// Random queries on the paper's run map (exact, 15.24 m, 10 cells), as
/// tests/it/service.rs asks them: starts within 20 m, targets within 25 m.
fn queries(rng: &mut ChaCha8Rng, first_id: u64, n: usize) -> Vec<pb::PathCostQuery> {
    (0..n as u64)
        .map(|i| pb::PathCostQuery {
            id: first_id + i,
            model: Some(run_model()),
            start: Some(pb::Pose {
                x_m: rng.random_range(-20.0..20.0),
                y_m: rng.random_range(-20.0..20.0),
                heading_rad: rng.random_range(-4.0..4.0),
            }),
            target: Some(pb::Point {
                x_m: rng.random_range(-25.0..25.0),
                y_m: rng.random_range(-25.0..25.0),
            }),
            start_entity: String::new(),
        })
        .collect()
}

fn batch(queries: Vec<pb::PathCostQuery>) -> pb::PathCostBatch {
    pb::PathCostBatch { queries, options: None, columns: None }
}

/// Answers/s of each run: batches made beforehand, sent from a task into
/// the stream while this task receives; the clock runs from the first send
/// to the last answer. A first stream computes (and caches) the map.
async fn answer_rates(channel: &Channel) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut client = QueryServiceClient::new(channel.clone());
    let warm = vec![batch(queries(&mut rng, 0, BATCH))];
    let mut answers =
        client.path_cost(tokio_stream::iter(warm)).await.expect("stream").into_inner();
    while answers.message().await.expect("answers").is_some() {}

    let mut rates = Vec::new();
    for _ in 0..RUNS {
        let batches: Vec<pb::PathCostBatch> =
            (0..BATCHES).map(|b| batch(queries(&mut rng, (b * BATCH) as u64, BATCH))).collect();
        let (tx, rx) = mpsc::channel(32);
        let started = Instant::now();
        let sender = tokio::spawn(async move {
            for b in batches {
                if tx.send(b).await.is_err() {
                    break;
                }
            }
        });
        let mut answers =
            client.path_cost(ReceiverStream::new(rx)).await.expect("stream").into_inner();
        let mut n = 0usize;
        while let Some(a) = answers.message().await.expect("answers") {
            n += a.answers.len();
        }
        let seconds = started.elapsed().as_secs_f64();
        sender.await.expect("sender");
        assert_eq!(n, BATCHES * BATCH, "every query answered");
        rates.push(n as f64 / seconds);
    }
    rates
}

/// An open PathCost stream asked one query at a time.
struct OneByOne {
    tx: mpsc::Sender<pb::PathCostBatch>,
    answers: Streaming<pb::PathCostAnswers>,
    queries: Vec<pb::PathCostQuery>,
    next: usize,
}

impl OneByOne {
    async fn open(channel: &Channel) -> Self {
        let (tx, rx) = mpsc::channel(1);
        let mut client = QueryServiceClient::new(channel.clone());
        let answers = client.path_cost(ReceiverStream::new(rx)).await.expect("stream").into_inner();
        let queries = queries(&mut ChaCha8Rng::seed_from_u64(2), 0, 4096);
        Self { tx, answers, queries, next: 0 }
    }

    /// Sends one query and waits for its answer.
    async fn round_trip(&mut self) -> Duration {
        let query = self.queries[self.next % self.queries.len()].clone();
        self.next += 1;
        let id = query.id;
        let started = Instant::now();
        self.tx.send(batch(vec![query])).await.expect("send");
        let answer = self.answers.message().await.expect("answer").expect("an answer");
        let elapsed = started.elapsed();
        assert_eq!(answer.answers.len(), 1);
        assert_eq!(answer.answers[0].id, id);
        elapsed
    }
}

/// Milliseconds at quantile `q` (nearest rank).
fn percentile_ms(samples: &mut [Duration], q: f64) -> f64 {
    samples.sort_unstable();
    let rank = ((samples.len() as f64 * q).ceil() as usize).clamp(1, samples.len());
    samples[rank - 1].as_secs_f64() * 1e3
}

fn map_request() -> pb::ComputeCostMapRequest {
    pb::ComputeCostMapRequest {
        model: Some(run_model()),
        options: Some(pb::MapOptions {
            grid: Some(pb::Grid { size_m: 30.0, cells: 100 }),
            algorithm: Some(pb::map_options::Algorithm::Exact(pb::Exact::default())),
            ..Default::default()
        }),
        png: false,
        start: None,
    }
}

/// One ComputeCostMap call to its map event.
async fn compute_map(client: &mut CostMapServiceClient<Channel>) -> pb::CostMap {
    use pb::cost_map_event::Event;
    let mut events = client.compute_cost_map(map_request()).await.expect("map").into_inner();
    while let Some(event) = events.message().await.expect("events") {
        if let Some(Event::Map(map)) = event.event {
            return map;
        }
    }
    panic!("the map stream ended without a map")
}

/// p50 and mean ms of cached calls, and the first call's seconds.
async fn cached_map(channel: &Channel) -> (f64, f64, f64) {
    let mut client = CostMapServiceClient::new(channel.clone());
    let started = Instant::now();
    let first = compute_map(&mut client).await;
    let first_s = started.elapsed().as_secs_f64();
    assert_eq!((first.cells_x, first.cells_y), (100, 100));
    let mut times = Vec::with_capacity(MAP_CALLS);
    for _ in 0..MAP_CALLS {
        let started = Instant::now();
        let map = compute_map(&mut client).await;
        times.push(started.elapsed());
        assert!(map.cached, "the map comes from the cache");
        assert_eq!(map.seconds_f32.len(), 100 * 100 * 4);
    }
    let mean = times.iter().sum::<Duration>().as_secs_f64() * 1e3 / times.len() as f64;
    (percentile_ms(&mut times, 0.5), mean, first_s)
}

/// A valid AMC of about `bytes`: the header of `source` (plus a comment
/// line naming `nonce`, so every upload is new content) and its frames
/// repeated, renumbered from 1.
fn big_amc(source: &str, bytes: usize, nonce: &str) -> Vec<u8> {
    let lines: Vec<&str> = source.lines().collect();
    let is_frame = |l: &str| !l.is_empty() && l.trim().bytes().all(|b| b.is_ascii_digit());
    let first = lines.iter().position(|l| is_frame(l)).expect("AMC frames");
    let (header, body) = lines.split_at(first);
    let frames: Vec<&[&str]> = {
        let starts: Vec<usize> = (0..body.len()).filter(|&i| is_frame(body[i])).collect();
        let ends = starts.iter().skip(1).copied().chain([body.len()]);
        starts.iter().zip(ends).map(|(&s, e)| &body[s + 1..e]).collect()
    };
    let mut out = String::with_capacity(bytes + (1 << 20));
    out.push_str(&format!("# motioncost service bench upload {nonce}\n"));
    for l in header {
        out.push_str(l);
        out.push('\n');
    }
    let mut number = 0usize;
    loop {
        for frame in &frames {
            number += 1;
            out.push_str(&number.to_string());
            out.push('\n');
            for l in *frame {
                out.push_str(l);
                out.push('\n');
            }
        }
        if out.len() >= bytes {
            return out.into_bytes();
        }
    }
}

/// Best MB/s of the runs, every run's, and the upload's MB. Each upload
/// is content the server has not seen (its id is a content hash).
async fn upload_rate(channel: &Channel) -> (f64, Vec<f64>, f64) {
    let asf = sample("cmu-16/16.asf");
    let skeleton = upload_file(channel, &asf, pb::ClipFormat::Asf, "").await.expect("ASF");
    let skeleton_id = skeleton.clip.expect("clip").id;
    let source = std::fs::read_to_string(sample("cmu-16/16_35.amc")).expect("sample");
    let epoch = SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).unwrap_or_default();
    let mut rates = Vec::new();
    let mut mb = 0.0;
    for run in 0..RUNS {
        let bytes = big_amc(&source, UPLOAD_BYTES, &format!("{} {run}", epoch.as_nanos()));
        mb = bytes.len() as f64 / 1e6;
        let header = pb::UploadHeader {
            name: format!("bench_{run}.amc"),
            format: pb::ClipFormat::Amc as i32,
            unit: "auto".into(),
            skeleton_id: skeleton_id.clone(),
            labels: vec!["run".into()],
            ..Default::default()
        };
        let started = Instant::now();
        let response = upload_bytes(channel, header, &bytes).await.expect("upload");
        let seconds = started.elapsed().as_secs_f64();
        assert!(response.created, "a new upload, parsed and stored");
        rates.push(mb / seconds);
    }
    (rates.iter().copied().fold(0.0, f64::max), rates, mb)
}

/// Round-trip p99 (ms) while a class of every bundled sample and
/// [`COPIES`] more of each subject-16 clip builds, the
/// samples taken, and the build's seconds.
/// A 1000 × 1000 PGM of 5 cm cells: a grid of walls every 2 m, with
/// `extra` more wall columns so that each call stores new content.
fn raster_pgm(extra: usize) -> Vec<u8> {
    let n = 1000;
    let mut bytes = format!("P5\n{n} {n}\n255\n").into_bytes();
    for j in 0..n {
        for i in 0..n {
            let wall = i % 40 == 0 || (j % 40 == 0 && i % 40 > 8) || i == 500 + extra;
            bytes.push(if wall { 0 } else { 254 });
        }
    }
    bytes
}

/// A world of 100 random boxes of 0.3-3 m over 50 m, as the costmap
/// bench's path-cost rows have it, stored as `boxes`.
async fn put_boxes(channel: &Channel) {
    let mut rng = ChaCha8Rng::seed_from_u64(20);
    let obstacles = (0..100)
        .map(|_| {
            let (x, y) = (rng.random_range(-25.0..25.0), rng.random_range(-25.0..25.0));
            let (w, h) = (rng.random_range(0.3..3.0), rng.random_range(0.3..3.0));
            let corners = [[x, y], [x + w, y], [x + w, y + h], [x, y + h]];
            pb::Polygon { vertices: corners.map(|[x_m, y_m]| pb::Point { x_m, y_m }).to_vec() }
        })
        .collect();
    let request = pb::PutWorldRequest {
        name: "boxes".into(),
        content: Some(pb::WorldContent { obstacles, ..Default::default() }),
        ros_map: None,
    };
    WorldServiceClient::new(channel.clone()).put_world(request).await.expect("PutWorld");
}

/// ReachFirst in the world of boxes: the round trip of each of
/// [`WORLD_TICKS`] situations where all four actors moved, then of one
/// where nobody did.
async fn reach_first_in_world(channel: &Channel) -> (Vec<Duration>, Duration) {
    put_boxes(channel).await;
    let mut client = QueryServiceClient::new(channel.clone());
    // Starts in the open between the boxes (a start inside one is refused).
    let starts = [[-14.0, -2.0, 0.3], [0.0, 9.0, -1.6], [9.0, -6.0, 2.5], [-6.0, -11.0, 1.2]];
    let situation = |tick: usize| {
        let actor = |[x, y, heading]: [f64; 3]| {
            let moved = 0.4 * tick as f64;
            pb::Actor {
                model: Some(run_model()),
                pose: Some(pb::Pose {
                    x_m: x + moved * heading.cos(),
                    y_m: y + moved * heading.sin(),
                    heading_rad: heading,
                }),
                current: None,
                entity_id: String::new(),
            }
        };
        pb::ReachFirstRequest {
            id: tick as u64,
            agent: Some(actor(starts[0])),
            opponents: starts[1..].iter().map(|&s| actor(s)).collect(),
            action_time_s: 0.5,
            margin_s: 0.2,
            options: Some(pb::MapOptions {
                grid: Some(pb::Grid { size_m: 30.0, cells: 30 }),
                world: Some(pb::WorldRef { name: "boxes".into(), version: None }),
                ..Default::default()
            }),
            ..Default::default()
        }
    };
    let mut timed = async |tick| {
        let began = Instant::now();
        let requests = tokio_stream::iter(vec![situation(tick)]);
        let mut answers = client.reach_first(requests).await.expect("ReachFirst").into_inner();
        let answer = answers.message().await.expect("ReachFirst in a world").expect("an answer");
        assert_eq!(answer.id, tick as u64);
        began.elapsed()
    };
    let mut moving = Vec::with_capacity(WORLD_TICKS);
    for tick in 0..WORLD_TICKS {
        moving.push(timed(tick).await);
        eprintln!("ReachFirst in a world, tick {tick}: {:?}", moving[tick]);
    }
    let still = timed(WORLD_TICKS - 1).await;
    (moving, still)
}

/// PutWorld round trips of a 1000 × 1000 ROS map: median and best, ms,
/// and the image's bytes.
async fn put_world_raster(channel: &Channel) -> (f64, f64, usize) {
    let mut client = WorldServiceClient::new(channel.clone())
        .max_encoding_message_size(64 << 20)
        .max_decoding_message_size(64 << 20);
    let yaml = "image: arena.pgm\nresolution: 0.05\norigin: [-25.0, -25.0, 0.0]\n\
                occupied_thresh: 0.65\nfree_thresh: 0.196\nnegate: 0\n";
    let mut times = Vec::new();
    let mut bytes = 0;
    for k in 0..=WORLD_PUTS {
        let image = raster_pgm(k);
        bytes = image.len();
        let request = pb::PutWorldRequest {
            name: "arena".into(),
            content: None,
            ros_map: Some(pb::RosMap { yaml: yaml.into(), image }),
        };
        let started = Instant::now();
        let world = client.put_world(request).await.expect("PutWorld").into_inner();
        let elapsed = started.elapsed();
        assert_eq!((world.raster_cells, world.version), (1_000_000, k as u64 + 1));
        // The first call warms the connection and the store's tables.
        if k > 0 {
            times.push(elapsed);
        }
    }
    let median = percentile_ms(&mut times, 0.5);
    let best = times.iter().min().map_or(0.0, |d| d.as_secs_f64() * 1e3);
    (median, best, bytes)
}

async fn p99_under_build(channel: &Channel, stream: &mut OneByOne) -> (f64, usize, f64) {
    let mut ids =
        upload_amcs(channel, &sample("cmu-16/16.asf"), &sample_clips("cmu-16", None)).await;
    for (asf, folder) in
        [("cmu-06-dribble/06.asf", "cmu-06-dribble"), ("cmu-17-sneak/17.asf", "cmu-17-sneak")]
    {
        ids.extend(upload_amcs(channel, &sample(asf), &sample_clips(folder, None)).await);
    }
    // More of the same capture, as distinct clips: every subject-16 clip
    // again COPIES times (a comment line apart), with its labels.
    let skeleton =
        upload_file(channel, &sample("cmu-16/16.asf"), pb::ClipFormat::Asf, "").await.expect("ASF");
    let skeleton_id = skeleton.clip.expect("clip").id;
    for path in sample_clips("cmu-16", None) {
        let text = std::fs::read_to_string(&path).expect("sample");
        let sidecar = motioncost::mocap::files::sidecar_path(&path);
        let label_ranges = std::fs::read_to_string(&sidecar).unwrap_or_default();
        for copy in 0..COPIES {
            let bytes = big_amc(&text, 0, &format!("copy {copy}"));
            let header = pb::UploadHeader {
                name: format!("copy{copy}_{}", path.file_name().unwrap().to_string_lossy()),
                format: pb::ClipFormat::Amc as i32,
                unit: "auto".into(),
                skeleton_id: skeleton_id.clone(),
                label_ranges: label_ranges.clone(),
                ..Default::default()
            };
            let clip = upload_bytes(channel, header, &bytes).await.expect("copy uploads");
            ids.push(clip.clip.expect("clip").id);
        }
    }
    let class = pb::AgentClass {
        name: "everyone".into(),
        clips: ids
            .iter()
            .map(|id| pb::ClassClip { clip_id: id.clone(), labels: Vec::new() })
            .collect(),
        build: Some(pb::BuildSettings {
            threshold: Some(pb::build_settings::Threshold::ThresholdPercentile(2.0)),
            ..Default::default()
        }),
        ..Default::default()
    };
    GraphServiceClient::new(channel.clone())
        .put_class(pb::PutClassRequest { class: Some(class) })
        .await
        .expect("class stored");

    let done = Arc::new(AtomicBool::new(false));
    let started = Instant::now();
    let builder = {
        let (channel, done) = (channel.clone(), Arc::clone(&done));
        tokio::spawn(async move {
            build(&channel, "everyone").await;
            done.store(true, Ordering::Release);
        })
    };
    let mut busy = Vec::new();
    while !done.load(Ordering::Acquire) {
        busy.push(stream.round_trip().await);
    }
    let build_s = started.elapsed().as_secs_f64();
    builder.await.expect("build");
    let n = busy.len();
    (percentile_ms(&mut busy, 0.99), n, build_s)
}

/// A new small map the second caller asks for: exact, 11 × 11 run cells,
/// on a grid a centimeter wider each time, so never one computed before.
fn small_map(i: usize) -> pb::ComputeCostMapRequest {
    pb::ComputeCostMapRequest {
        model: Some(run_model()),
        options: Some(pb::MapOptions {
            grid: Some(pb::Grid { size_m: 15.24 + 0.01 * i as f64, cells: 11 }),
            algorithm: Some(pb::map_options::Algorithm::Exact(pb::Exact::default())),
            ..Default::default()
        }),
        png: false,
        start: None,
    }
}

/// A heavy contest: a runner at 3.5 m/s (0.1 m/s slower each time)
/// against one at 3 m/s (a meter further off each time), so that every
/// contest's two maps are new, on 30 m of 1 m cells: tens of seconds of
/// search, within the default work budget.
fn heavy_contest(i: usize) -> pb::ReachFirstRequest {
    let actor = |pose, speed_mps| pb::Actor {
        model: Some(run_model()),
        pose: Some(pose),
        current: Some(pb::MotionState { speed_mps, ..Default::default() }),
        entity_id: String::new(),
    };
    let opponent = pb::Pose { x_m: 6.0 + i as f64, y_m: 1.0, heading_rad: std::f64::consts::PI };
    pb::ReachFirstRequest {
        id: i as u64,
        agent: Some(actor(pb::Pose::default(), 3.5 - 0.1 * i as f64)),
        opponents: vec![actor(opponent, 3.0)],
        action_time_s: 0.5,
        margin_s: 0.2,
        options: Some(pb::MapOptions {
            grid: Some(pb::Grid { size_m: f64::from(FLOOD_FIELD_M), cells: FLOOD_FIELD_M }),
            algorithm: Some(pb::map_options::Algorithm::Exact(pb::Exact::default())),
            ..Default::default()
        }),
        ..Default::default()
    }
}

/// The second caller's small map `i`, timed from the call to the map.
async fn timed_small_map(callers: &mut TwoCallers, i: usize) -> (Duration, pb::CostMap) {
    let started = Instant::now();
    let map = callers.second.map(small_map(i)).await.expect("the second caller's map");
    assert!(!map.cached, "a new map");
    (started.elapsed(), map)
}

/// The flood figure's parts, seconds but for the cores.
struct Flooded {
    /// The second caller's small maps alone, median.
    alone: f64,
    /// The same under the flood, median and worst.
    median: f64,
    worst: f64,
    /// The server's own time computing each flooded map, median.
    computed: f64,
    /// Which flooded map was the worst (from 0), and the server's time
    /// computing it.
    worst_at: usize,
    worst_computed: f64,
    /// How long the flood was in the air when cut.
    flood_s: f64,
    /// CPU seconds the process used per second while the small maps ran,
    /// alone and under the flood: a flood that keeps both cores busy shows
    /// about 2 on 2 cores (less when other work shares the machine).
    alone_cores: f64,
    flood_cores: f64,
}

/// The second caller's small maps alone, then again while the first
/// caller's [`FLOOD_CONTESTS`] heavy contests are in the air (past their
/// first [`FLOOD_WARMUP_S`] seconds, whose searches are still narrow).
async fn second_caller_under_flood() -> Flooded {
    let mut callers = TwoCallers::start(|_| {}).await;
    let (mut alone, mut flooded, mut computed) = (Vec::new(), Vec::new(), Vec::new());
    let mut cores = Cores::start();
    for i in 0..SMALL_MAPS {
        alone.push(timed_small_map(&mut callers, i).await.0);
    }
    let alone_cores = cores.since();
    let flood: Vec<_> = (0..FLOOD_CONTESTS)
        .map(|i| {
            let mut queries = callers.first.queries.clone();
            tokio::spawn(async move {
                let situations = tokio_stream::iter([heavy_contest(i)]);
                let mut answers = queries.reach_first(situations).await?.into_inner();
                answers.message().await
            })
        })
        .collect();
    let flooding = Instant::now();
    while callers.server.engine().stats().await.maps_in_flight == 0 {
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    tokio::time::sleep(Duration::from_secs_f64(FLOOD_WARMUP_S)).await;
    cores = Cores::start();
    for i in SMALL_MAPS..2 * SMALL_MAPS {
        let (took, map) = timed_small_map(&mut callers, i).await;
        flooded.push(took);
        computed.push(Duration::from_secs_f64(map.stats.map_or(0.0, |s| s.compute_s)));
    }
    let flood_cores = cores.since();
    let flood_s = flooding.elapsed().as_secs_f64();
    for contest in &flood {
        assert!(!contest.is_finished(), "the flood lasted the measurement");
        contest.abort();
    }
    let pool = callers.server.engine().pool().clone();
    while pool.running() + pool.waiting() > 0 {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    callers.server.stop().await;
    let worst_at = (0..flooded.len()).max_by_key(|&i| flooded[i]).unwrap_or(0);
    let worst_computed = computed[worst_at].as_secs_f64();
    let quantile = |samples: &mut Vec<Duration>, q| percentile_ms(samples, q) / 1e3;
    Flooded {
        alone: quantile(&mut alone, 0.5),
        median: quantile(&mut flooded, 0.5),
        worst: quantile(&mut flooded, 1.0),
        computed: quantile(&mut computed, 0.5),
        worst_at,
        worst_computed,
        flood_s,
        alone_cores,
        flood_cores,
    }
}

/// CPU seconds the process uses per wall second from a start.
struct Cores {
    cpu: f64,
    wall: Instant,
}

impl Cores {
    fn start() -> Self {
        Self { cpu: support::cpu_seconds().unwrap_or(0.0), wall: Instant::now() }
    }

    fn since(&self) -> f64 {
        let cpu = support::cpu_seconds().unwrap_or(0.0) - self.cpu;
        cpu / self.wall.elapsed().as_secs_f64()
    }
}

/// The store alone, per backend: p50 and p99 over [`CALLS`] calls each of
/// `class(name)` (the version check every request makes), `map(key)` of
/// a 1 MB stored map (a cache miss served by the store) and `put_map` of
/// 1 MB, replacing one key (a durable commit). RedbStore in a temporary
/// directory; PgStore on a fresh database of `MOTIONCOST_TEST_POSTGRES`,
/// skipped when it is unset.
async fn store_round_trips() {
    use motioncost::digest::Digest;
    use motioncost::store::{
        BuildSettings, ClassClip, ClassDefinition, ClipRecord, DEFAULT_CACHE_BYTES, Store,
        ThresholdSetting,
    };
    const CALLS: usize = 2000;
    const MAP_BYTES: usize = 1 << 20;

    let dir = tempfile::tempdir().expect("temporary directory");
    let redb = Store::open_embedded(dir.path(), DEFAULT_CACHE_BYTES).await.expect("redb store");
    let mut stores: Vec<(&str, Store)> = vec![("redb", redb)];
    if support::postgres::available() {
        let url = support::postgres::fresh_database();
        let pg = Store::connect_postgres(&url, 4, None).await.expect("PostgreSQL store");
        stores.push(("postgres", pg));
    } else {
        println!("\nstore round trips: PostgreSQL skipped (MOTIONCOST_TEST_POSTGRES unset)")
    }

    // Incompressible bytes (xorshift), so that no engine stores less.
    let mut x = 0x9e37_79b9_7f4a_7c15_u64;
    let map: Vec<u8> = (0..MAP_BYTES / 8)
        .flat_map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x.to_le_bytes()
        })
        .collect();
    let clip = ClipRecord {
        id: "c".into(),
        name: "c.bvh".into(),
        format: motioncost::mocap::ClipFormat::Bvh,
        unit: "auto".into(),
        meters_per_unit: 0.01,
        unit_inferred: true,
        skeleton: None,
        labels: vec!["walk".into()],
        label_ranges: String::new(),
        frames: 120,
        fps: 120.0,
        duration_s: 1.0,
        joints: 31,
        height_m: 1.75,
        size_bytes: 5,
        ..ClipRecord::default()
    };
    let class = ClassDefinition {
        name: "walker".into(),
        clips: vec![ClassClip { clip_id: "c".into(), labels: vec!["walk".into()] }],
        build: BuildSettings {
            fps: 30.0,
            window: 10,
            threshold: ThresholdSetting::Percentile(0.2),
            mirror: false,
            endurance: None,
        },
        variants: vec![],
        arrival_spread_s: motioncost::costmap::reach::DEFAULT_SPREAD_S,
    };
    let show =
        |ms: f64| if ms < 1.0 { format!("{:.0} µs", ms * 1e3) } else { format!("{ms:.2} ms") };
    // One timing loop per call, since each awaits a different future.
    macro_rules! time {
        ($call:expr) => {{
            for _ in 0..20 {
                $call; // warm-up: pooled connections, prepared statements, caches
            }
            let mut samples = Vec::with_capacity(CALLS);
            for _ in 0..CALLS {
                let started = Instant::now();
                $call;
                samples.push(started.elapsed());
            }
            let p50 = percentile_ms(&mut samples, 0.5);
            format!("{} / {}", show(p50), show(percentile_ms(&mut samples, 0.99)))
        }};
    }

    println!("\nstore round trips, {CALLS} calls each, p50 / p99\n");
    println!("| store | class(name) | map(key), 1 MB | put_map, 1 MB |");
    println!("| --- | --- | --- | --- |");
    for (name, store) in &stores {
        let key = Digest::of(b"bench map");
        store.put_clip(&clip, b"bytes".to_vec()).await.expect("put_clip");
        store.put_class(&class).await.expect("put_class");
        store.put_map(&key, map.clone()).await.expect("put_map");
        let class = time!(store.class("walker").await.expect("class").expect("stored class"));
        let read = time!({
            let bytes = store.map(&key).await.expect("map").expect("stored map");
            assert_eq!(bytes.len(), MAP_BYTES);
        });
        let write = time!(store.put_map(&key, map.clone()).await.expect("put_map"));
        println!("| {name} | {class} | {read} | {write} |");
    }
}
