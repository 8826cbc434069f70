//! Mixed traffic from many concurrent clients against the real binary,
//! for long enough to show what a day of it would: latency per method,
//! failures by gRPC code, and whether the server's memory stays flat.
//! `benches/soak.rs` runs it at full size (32 clients, 60 s) and
//! `tests/production/soak.rs` briefly in CI.
//!
//! Every client first makes each kind of call once (so every method is
//! answered however slow the machine), then picks calls at random until
//! the time is up:
//! - uploads: new bytes every time (a bundled run with a comment line
//!   naming the client and the upload), so every upload parses and
//!   commits a new clip;
//! - PutClass + BuildGraph of the client's two newest uploads, under one
//!   of two class names per client (so built graphs in memory stay
//!   bounded while every build is new work);
//! - ComputeCostMap, cached (one of a few requests computed while
//!   seeding) or new (a Monte Carlo map with a seed never asked before);
//! - PathCost and ReachFirst streams (several batches or situations on
//!   one stream, each timed from send to answer) and SelectBehavior.

use std::collections::BTreeMap;
use std::future::Future;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use motioncost::service::pb;
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Code, Status};

use super::client::{Client, Metadata};
use super::process::Served;
use super::server::{class, file_header, wounded};
use super::{sample, sample_clips};

/// How big a soak is.
#[derive(Debug, Clone)]
pub struct Plan {
    pub clients: usize,
    pub duration: Duration,
    /// Seeds every client's choice of calls.
    pub seed: u64,
}

/// The class every query asks about: all of subject 16 (walks and runs),
/// with the `wounded` variant.
const CLASS: &str = "soldier";
/// The uploads' bases: two small runs, which together make a class that
/// builds (see tests/crash.rs).
const UPLOADS: [&str; 2] = ["cmu-16/16_53.amc", "cmu-16/16_55.amc"];
const PATH_BATCHES: usize = 8;
const PATH_QUERIES: usize = 128;
const SITUATIONS: usize = 4;

/// Methods as the report names them, in the order each client's first
/// round makes them.
pub const METHODS: [&str; 8] = [
    "Upload",
    "PutClass",
    "BuildGraph",
    "ComputeCostMap cached",
    "ComputeCostMap new",
    "PathCost batch",
    "ReachFirst answer",
    "SelectBehavior",
];

/// Latencies (microseconds) and failures of calls.
#[derive(Default)]
pub struct Tally {
    latencies: BTreeMap<&'static str, Histogram<u64>>,
    errors: BTreeMap<(&'static str, i32), u64>,
}

impl Tally {
    /// Awaits `call`, counting its latency or its failure under `method`.
    async fn time<T>(
        &mut self,
        method: &'static str,
        call: impl Future<Output = Result<T, Status>>,
    ) -> Option<T> {
        let started = Instant::now();
        match call.await {
            Ok(value) => {
                let micros = started.elapsed().as_micros().try_into().unwrap_or(u64::MAX);
                self.latencies
                    .entry(method)
                    .or_insert_with(|| {
                        Histogram::new_with_bounds(1, 3_600_000_000, 3).expect("valid bounds")
                    })
                    .saturating_record(micros.max(1));
                Some(value)
            }
            Err(status) => {
                *self.errors.entry((method, status.code() as i32)).or_default() += 1;
                None
            }
        }
    }

    fn merge(&mut self, other: Tally) {
        for (method, histogram) in other.latencies {
            match self.latencies.get_mut(method) {
                Some(mine) => mine.add(&histogram).expect("histograms of one shape"),
                None => {
                    self.latencies.insert(method, histogram);
                }
            }
        }
        for (key, n) in other.errors {
            *self.errors.entry(key).or_default() += n;
        }
    }

    /// Answered calls of `method`.
    pub fn answered(&self, method: &str) -> u64 {
        self.latencies.get(method).map_or(0, Histogram::len)
    }

    /// Failures with codes other than RESOURCE_EXHAUSTED (a refusal the
    /// server means), as `(method, code, count)`.
    pub fn unexpected_errors(&self) -> Vec<(&'static str, Code, u64)> {
        self.errors
            .iter()
            .map(|(&(method, code), &n)| (method, Code::from(code), n))
            .filter(|&(_, code, _)| code != Code::ResourceExhausted)
            .collect()
    }
}

/// What a soak measured.
pub struct Report {
    pub plan: Plan,
    pub tally: Tally,
    pub seed_s: f64,
    pub traffic_s: f64,
    /// The server's resident memory (MiB) once a second from the start of
    /// traffic.
    pub rss_mib: Vec<f64>,
    /// The server's peak resident memory (`VmHWM`), MiB.
    pub peak_rss_mib: f64,
}

impl Report {
    /// The sample that ends the warm-up: a sixth of the run in.
    pub fn warm_rss_mib(&self) -> f64 {
        let at = self.rss_mib.len() / 6;
        self.rss_mib.get(at).copied().unwrap_or(f64::NAN)
    }

    pub fn end_rss_mib(&self) -> f64 {
        self.rss_mib.last().copied().unwrap_or(f64::NAN)
    }

    pub fn print(&self) {
        let Plan { clients, duration, seed } = &self.plan;
        println!(
            "\nsoak: {clients} clients × {} s of mixed traffic (seed {seed}) against the real \
             binary on 127.0.0.1; seeding took {:.1} s, traffic {:.1} s\n",
            duration.as_secs(),
            self.seed_s,
            self.traffic_s
        );
        println!("| method | answered | per s | p50 ms | p99 ms | max ms |");
        println!("| --- | --- | --- | --- | --- | --- |");
        let ms = |us: u64| us as f64 / 1000.0;
        for method in METHODS {
            let Some(h) = self.tally.latencies.get(method) else {
                println!("| {method} | 0 | 0 | - | - | - |");
                continue;
            };
            println!(
                "| {method} | {} | {:.1} | {:.2} | {:.2} | {:.1} |",
                h.len(),
                h.len() as f64 / self.traffic_s,
                ms(h.value_at_quantile(0.5)),
                ms(h.value_at_quantile(0.99)),
                ms(h.max()),
            );
        }
        if self.tally.errors.is_empty() {
            println!("\nerrors: none");
        } else {
            println!("\nerrors by code:");
            for (&(method, code), n) in &self.tally.errors {
                println!("- {method}: {:?} × {n}", Code::from(code));
            }
        }
        let every = (self.rss_mib.len() / 12).max(1);
        let series: Vec<String> =
            self.rss_mib.iter().step_by(every).map(|m| format!("{m:.0}")).collect();
        println!(
            "\nserver RSS: {:.1} MiB after warm-up ({} s in), {:.1} MiB at the end; \
             peak (VmHWM) {:.1} MiB\nRSS every {every} s, MiB: {}",
            self.warm_rss_mib(),
            self.rss_mib.len() / 6,
            self.end_rss_mib(),
            self.peak_rss_mib,
            series.join(" ")
        );
    }
}

/// Seeds `server` (subject 16 uploaded, the class put and built, the
/// cached maps computed), then runs `plan`'s traffic against it.
pub async fn run(server: &Served, plan: &Plan) -> Report {
    let channel = server.connect().await;
    let started = Instant::now();
    let mut client = Client::new(channel.clone(), Metadata::default());
    let skeleton_id = seed(&mut client).await;
    let seed_s = started.elapsed().as_secs_f64();

    let stop = Arc::new(AtomicBool::new(false));
    let sampler = tokio::spawn(sample_rss(server.pid(), Arc::clone(&stop)));
    let started = Instant::now();
    let deadline = started + plan.duration;
    let workers: Vec<_> = (0..plan.clients)
        .map(|index| {
            let worker = Worker {
                index,
                client: Client::new(channel.clone(), Metadata::default()),
                rng: ChaCha8Rng::seed_from_u64(plan.seed ^ (index as u64 + 1) << 32),
                skeleton_id: skeleton_id.clone(),
                uploads: vec![None; UPLOADS.len()],
                counter: 0,
                tally: Tally::default(),
            };
            tokio::spawn(worker.run(deadline))
        })
        .collect();
    let mut tally = Tally::default();
    for worker in workers {
        tally.merge(worker.await.expect("a soak client panicked"));
    }
    let traffic_s = started.elapsed().as_secs_f64();
    stop.store(true, Ordering::Relaxed);
    let rss_mib = sampler.await.expect("the sampler ran");
    let peak_rss_mib = server.memory_mib().map_or(f64::NAN, |(_, peak)| peak);
    Report { plan: plan.clone(), tally, seed_s, traffic_s, rss_mib, peak_rss_mib }
}

/// Uploads subject 16, builds the class and computes the maps
/// [`cached_map`] asks for; returns the skeleton's id.
async fn seed(client: &mut Client) -> String {
    let asf = sample("cmu-16/16.asf");
    let bytes = std::fs::read(&asf).expect("sample readable");
    let skeleton = client.upload(file_header(&asf, pb::ClipFormat::Asf, ""), &bytes).await;
    let skeleton_id = skeleton.expect("the skeleton uploads").clip.expect("a clip").id;
    let mut ids = Vec::new();
    for path in sample_clips("cmu-16", None) {
        let bytes = std::fs::read(&path).expect("sample readable");
        let header = file_header(&path, pb::ClipFormat::Amc, &skeleton_id);
        let uploaded = client.upload(header, &bytes).await;
        ids.push(uploaded.expect("a sample uploads").clip.expect("a clip").id);
    }
    client.put_class(class(CLASS, &ids, vec![wounded()])).await.expect("the class is stored");
    client.build(CLASS).await.expect("the class builds");
    for which in 0..CACHED_MAPS {
        client.map(cached_map(which)).await.expect("a map of the class");
    }
    // Opponents 1-3 m away (see `situation`) need one of two grown grids.
    let at = |x_m| Some(pb::Pose { x_m, ..Default::default() });
    let warm = pb::ReachFirstRequest {
        agent: Some(pb::Actor {
            model: Some(model("", "walk")),
            pose: at(0.0),
            current: None,
            entity_id: String::new(),
        }),
        opponents: [1.0, 2.99]
            .map(|x| pb::Actor {
                model: Some(model("", "run")),
                pose: at(x),
                current: None,
                entity_id: String::new(),
            })
            .into(),
        ..Default::default()
    };
    let mut queries = client.queries.clone();
    let open = |requests| async move { queries.reach_first(requests).await };
    let mut tally = Tally::default();
    exchange(&mut tally, "ReachFirst answer", vec![warm], open).await;
    assert_eq!(tally.answered("ReachFirst answer"), 1, "reach first answers: {:?}", tally.errors);
    skeleton_id
}

/// The server's RSS once a second until `stop`.
async fn sample_rss(pid: u32, stop: Arc<AtomicBool>) -> Vec<f64> {
    let pid = pid.to_string();
    let mut samples = Vec::new();
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    while !stop.load(Ordering::Relaxed) {
        tick.tick().await;
        samples.extend(super::status_mib(&pid, "VmRSS"));
    }
    samples
}

struct Worker {
    index: usize,
    client: Client,
    rng: ChaCha8Rng,
    skeleton_id: String,
    /// This client's newest uploads of each base, by base.
    uploads: Vec<Option<String>>,
    /// Numbers this client's uploads and new maps.
    counter: u64,
    tally: Tally,
}

/// The calls a client makes.
#[derive(Clone, Copy)]
enum Call {
    Upload,
    Build,
    CachedMap,
    NewMap,
    PathCost,
    ReachFirst,
    Select,
}

impl Call {
    /// Every call, in the order a client's first round makes them (two
    /// uploads, so that the build has its pair).
    const FIRST_ROUND: [Call; 8] = [
        Call::Upload,
        Call::Upload,
        Call::Build,
        Call::CachedMap,
        Call::NewMap,
        Call::PathCost,
        Call::ReachFirst,
        Call::Select,
    ];

    /// The random mix, by weight: queries dominate, as with simulators;
    /// writes are rarer.
    const MIX: [(Call, u32); 7] = [
        (Call::Upload, 10),
        (Call::Build, 5),
        (Call::CachedMap, 15),
        (Call::NewMap, 5),
        (Call::PathCost, 25),
        (Call::ReachFirst, 20),
        (Call::Select, 20),
    ];

    /// A call drawn by weight.
    fn pick(rng: &mut impl Rng) -> Call {
        let total = Self::MIX.iter().map(|&(_, w)| w).sum::<u32>();
        let mut pick = rng.random_range(0..total);
        for (call, weight) in Self::MIX {
            match pick.checked_sub(weight) {
                Some(rest) => pick = rest,
                None => return call,
            }
        }
        unreachable!("a pick below the total weight")
    }
}

impl Worker {
    async fn run(mut self, deadline: Instant) -> Tally {
        // Every method once first, so that each is answered however slow
        // the machine; then a random mix until the deadline.
        for call in Call::FIRST_ROUND {
            self.call(call).await;
        }
        while Instant::now() < deadline {
            let call = Call::pick(&mut self.rng);
            self.call(call).await;
        }
        self.tally
    }

    async fn call(&mut self, call: Call) {
        match call {
            Call::Upload => self.upload().await,
            Call::Build => self.build().await,
            Call::CachedMap => self.cached_map().await,
            Call::NewMap => self.new_map().await,
            Call::PathCost => self.path_costs().await,
            Call::ReachFirst => self.reach_first().await,
            Call::Select => self.select().await,
        }
    }

    async fn upload(&mut self) {
        self.counter += 1;
        let base = self.counter as usize % UPLOADS.len();
        let path = sample(UPLOADS[base]);
        let comment = format!("# soak client {}, upload {}\n", self.index, self.counter);
        let bytes = [comment.as_bytes(), &std::fs::read(&path).expect("sample readable")].concat();
        let mut header = file_header(&path, pb::ClipFormat::Amc, &self.skeleton_id);
        header.name = format!("soak-{}-{}.amc", self.index, self.counter);
        let uploaded = self.tally.time("Upload", self.client.upload(header, &bytes)).await;
        if let Some(clip) = uploaded.and_then(|u| u.clip) {
            self.uploads[base] = Some(clip.id);
        }
    }

    /// Puts a class of this client's newest pair of uploads and builds it.
    async fn build(&mut self) {
        let Some(ids) = self.uploads.iter().cloned().collect::<Option<Vec<String>>>() else {
            return self.upload().await;
        };
        let name = format!("soak-{}-{}", self.index, self.rng.random_range(0..2));
        let put = self.client.put_class(class(&name, &ids, vec![]));
        if self.tally.time("PutClass", put).await.is_some() {
            self.tally.time("BuildGraph", self.client.build(&name)).await;
        }
    }

    async fn cached_map(&mut self) {
        let request = cached_map(self.rng.random_range(0..CACHED_MAPS));
        self.tally.time("ComputeCostMap cached", self.client.map(request)).await;
    }

    /// A Monte Carlo map of a seed nobody asked for before.
    async fn new_map(&mut self) {
        self.counter += 1;
        let walks = pb::MonteCarlo {
            seed: (self.index as u64) << 32 | self.counter,
            max_walks: Some(500),
            ..Default::default()
        };
        let options = pb::MapOptions {
            algorithm: Some(pb::map_options::Algorithm::MonteCarlo(walks)),
            ..Default::default()
        };
        let request = map_request(model("", "walk"), Some(options));
        self.tally.time("ComputeCostMap new", self.client.map(request)).await;
    }

    async fn path_costs(&mut self) {
        let batches = (0..PATH_BATCHES).map(|_| path_batch(&mut self.rng)).collect();
        let mut queries = self.client.queries.clone();
        let open = |requests| async move { queries.path_cost(requests).await };
        exchange(&mut self.tally, "PathCost batch", batches, open).await;
    }

    async fn reach_first(&mut self) {
        let situations = (0..SITUATIONS as u64).map(|id| situation(&mut self.rng, id)).collect();
        let mut queries = self.client.queries.clone();
        let open = |requests| async move { queries.reach_first(requests).await };
        exchange(&mut self.tally, "ReachFirst answer", situations, open).await;
    }

    async fn select(&mut self) {
        let start = pose(&mut self.rng, 3.0);
        let request = pb::SelectBehaviorRequest {
            class_name: CLASS.into(),
            variant: String::new(),
            start: Some(start),
            goal: Some(near(&mut self.rng, &start, 1.0..5.0)),
            behaviors: vec!["walk".into(), "run".into()],
            options: None,
            start_entity: String::new(),
        };
        let call = async { Ok(self.client.queries.select_behavior(request).await?.into_inner()) };
        self.tally.time("SelectBehavior", call).await;
    }
}

/// Sends `requests` one at a time on a bidirectional stream that `open`
/// starts, timing each from its send to its answer under `method` (the
/// first one's time includes opening the stream). Stops at a failure.
async fn exchange<Q, A, F, Fut>(tally: &mut Tally, method: &'static str, requests: Vec<Q>, open: F)
where
    F: FnOnce(ReceiverStream<Q>) -> Fut,
    Fut: Future<Output = Result<tonic::Response<tonic::Streaming<A>>, Status>>,
{
    let (tx, rx) = mpsc::channel(1);
    let mut opening = Some((open, rx));
    let mut answers = None;
    for request in requests {
        let step = async {
            tx.send(request).await.map_err(|_| Status::aborted("the request stream closed"))?;
            if let Some((open, rx)) = opening.take() {
                answers = Some(open(ReceiverStream::new(rx)).await?.into_inner());
            }
            let answers = answers.as_mut().expect("the stream is open");
            answers.message().await?.ok_or_else(|| Status::aborted("the answers ended early"))
        };
        if tally.time(method, step).await.is_none() {
            return;
        }
    }
}

fn path_batch(rng: &mut impl Rng) -> pb::PathCostBatch {
    let queries = (0..PATH_QUERIES as u64)
        .map(|id| pb::PathCostQuery {
            id,
            model: Some(model("", if id % 2 == 0 { "walk" } else { "run" })),
            start: Some(pose(rng, 3.0)),
            target: Some(point(rng, 7.0)),
            start_entity: String::new(),
        })
        .collect();
    pb::PathCostBatch { queries, options: None, columns: None }
}

/// An agent walking among one or two running opponents, near a target.
fn situation(rng: &mut impl Rng, id: u64) -> pb::ReachFirstRequest {
    let agent = pose(rng, 3.0);
    let opponent = |rng: &mut _| {
        let at = near(rng, &agent, 1.0..3.0);
        let pose = pb::Pose { x_m: at.x_m, y_m: at.y_m, heading_rad: agent.heading_rad };
        pb::Actor {
            model: Some(model("", "run")),
            pose: Some(pose),
            current: None,
            entity_id: String::new(),
        }
    };
    pb::ReachFirstRequest {
        id,
        agent: Some(pb::Actor {
            model: Some(model("", "walk")),
            pose: Some(agent),
            current: None,
            entity_id: String::new(),
        }),
        opponents: (0..rng.random_range(1..=2)).map(|_| opponent(rng)).collect(),
        action_time_s: 0.5,
        margin_s: 0.2,
        target: Some(point(rng, 5.0)),
        ..Default::default()
    }
}

/// How many requests [`cached_map`] knows.
const CACHED_MAPS: usize = 5;

/// One of the maps computed while seeding, so that asking for it again
/// finds it cached: the default maps path costs read, a finer grid, the
/// variant's, and a grassfire.
fn cached_map(which: usize) -> pb::ComputeCostMapRequest {
    let (variant, behavior, options) = match which % CACHED_MAPS {
        0 => ("", "walk", None),
        1 => ("", "run", None),
        2 => ("", "run", Some(grid(12.0, 12))),
        3 => ("wounded", "walk", None),
        _ => {
            let grassfire = pb::map_options::Algorithm::Grassfire(pb::Grassfire {});
            ("", "walk", Some(pb::MapOptions { algorithm: Some(grassfire), ..grid(20.0, 16) }))
        }
    };
    map_request(model(variant, behavior), options)
}

fn model(variant: &str, behavior: &str) -> pb::ModelRef {
    pb::ModelRef { class_name: CLASS.into(), variant: variant.into(), behavior: behavior.into() }
}

fn map_request(model: pb::ModelRef, options: Option<pb::MapOptions>) -> pb::ComputeCostMapRequest {
    pb::ComputeCostMapRequest { model: Some(model), options, png: false, start: None }
}

fn grid(size_m: f64, cells: u32) -> pb::MapOptions {
    pb::MapOptions { grid: Some(pb::Grid { size_m, cells }), ..Default::default() }
}

fn pose(rng: &mut impl Rng, within_m: f64) -> pb::Pose {
    pb::Pose {
        x_m: rng.random_range(-within_m..within_m),
        y_m: rng.random_range(-within_m..within_m),
        heading_rad: rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
    }
}

fn point(rng: &mut impl Rng, within_m: f64) -> pb::Point {
    pb::Point {
        x_m: rng.random_range(-within_m..within_m),
        y_m: rng.random_range(-within_m..within_m),
    }
}

/// A point `distance_m` from `pose` in a random direction. Queries keep
/// their goals and opponents within a few meters, as simulators do, so that
/// the maps they grow to cover them are a few, computed once.
fn near(rng: &mut impl Rng, pose: &pb::Pose, distance_m: std::ops::Range<f64>) -> pb::Point {
    let r = rng.random_range(distance_m);
    let (sin, cos) = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI).sin_cos();
    pb::Point { x_m: pose.x_m + r * cos, y_m: pose.y_m + r * sin }
}
