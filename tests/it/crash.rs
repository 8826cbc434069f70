//! `kill -9` loses nothing acknowledged. The real binary serves, takes
//! uploads, classes, builds and maps, dies without warning, and a new
//! process on the same data directory serves all of it: once after a
//! known sequence (the map from the store, not recomputed), and twenty
//! times at random moments while uploads and builds are in flight.

use std::time::{Duration, Instant};

use crate::support::client::{Client, Metadata};
use crate::support::process::Served;
use crate::support::server::{build, class, file_header, put_class, upload_amcs, upload_file};
use crate::support::{sample, sample_clips};
use motioncost::service::pb;
use motioncost::store::RedbStore;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tokio::sync::oneshot;
use tonic::Status;

fn map_request(class_name: &str, behavior: &str) -> pb::ComputeCostMapRequest {
    let model = pb::ModelRef {
        class_name: class_name.into(),
        variant: String::new(),
        behavior: behavior.into(),
    };
    pb::ComputeCostMapRequest { model: Some(model), options: None, png: false, start: None }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_9_loses_nothing_acknowledged() {
    let data = tempfile::tempdir().unwrap();
    let first = Served::start(data.path(), &[]);
    let channel = first.connect().await;
    let ids =
        upload_amcs(&channel, &sample("cmu-16/16.asf"), &sample_clips("cmu-16", Some("walk")))
            .await;
    put_class(&channel, "walker", &ids, vec![]).await;
    let (_, graph) = build(&channel, "walker").await;
    let mut client = Client::new(channel, Metadata::default());
    let map = client.map(map_request("walker", "walk")).await.expect("a map");
    assert!(!map.cached);
    first.kill();

    let second = Served::start(data.path(), &[]);
    let mut client = Client::new(second.connect().await, Metadata::default());
    let again = client.map(map_request("walker", "walk")).await.expect("a map");
    assert!(again.cached, "the acknowledged map is in the store");
    assert_eq!(again.seconds_f32, map.seconds_f32);
    let got = client.graph("walker").await.expect("the graph");
    assert_eq!(got.graphs[0].digest, graph.graphs[0].digest);
    let listed = client.clips.list_clips(pb::ListClipsRequest::default()).await;
    let listed = listed.expect("clips list").into_inner();
    assert_eq!(listed.clips.len(), ids.len() + 1, "every clip and the skeleton");
    second.kill();
}

const KILLS: usize = 20;
/// How long traffic runs on after a round's first build until the kill,
/// milliseconds.
const KILL_AFTER_MS: std::ops::Range<u64> = 150..900;
/// The two smallest bundled AMCs (runs), uploaded in turn with a comment
/// line that makes each upload new bytes and so a new clip. A pair of them
/// builds (one alone has no cycle of transitions).
const CLIPS: [&str; 2] = ["cmu-16/16_53.amc", "cmu-16/16_55.amc"];

/// What the server acknowledged: clips (id, bytes) whose upload returned
/// OK, and builds (class, graph digest) whose stream ended with the graph.
#[derive(Default)]
struct Acked {
    clips: Vec<(String, Vec<u8>)>,
    builds: Vec<(String, String)>,
}

/// Uploads distinct clips and builds a class of each new pair until a
/// call fails; says when the first build is acknowledged, and returns
/// what was acknowledged until the failure, and the failure.
async fn traffic(
    mut client: Client,
    skeleton_id: String,
    round: usize,
    first_build: oneshot::Sender<()>,
) -> (Acked, Status) {
    let mut first_build = Some(first_build);
    let bases = CLIPS.map(|clip| {
        let path = sample(clip);
        let header = file_header(&path, pb::ClipFormat::Amc, &skeleton_id);
        (header, std::fs::read(&path).expect("sample readable"))
    });
    let mut acked = Acked::default();
    for n in 0.. {
        let (header, base) = &bases[n % 2];
        let bytes = [format!("# crash test round {round}, upload {n}\n").as_bytes(), base].concat();
        let upload = pb::UploadHeader { name: format!("r{round}-{n}.amc"), ..header.clone() };
        match client.upload(upload, &bytes).await {
            Ok(response) => acked.clips.push((response.clip.expect("a clip").id, bytes)),
            Err(status) => return (acked, status),
        }
        if n % 2 == 1 {
            let name = format!("r{round}-c{n}");
            let pair: Vec<String> = acked.clips[n - 1..].iter().map(|(id, _)| id.clone()).collect();
            if let Err(status) = client.put_class(class(&name, &pair, vec![])).await {
                return (acked, status);
            }
            match client.build(&name).await {
                Ok(graph) => acked.builds.push((name, graph.graphs[0].digest.clone())),
                Err(status) => return (acked, status),
            }
            if let Some(tx) = first_build.take() {
                let _ = tx.send(());
            }
        }
    }
    unreachable!("uploads until a call fails")
}

/// Every acknowledged clip is in the store, byte for byte.
fn check_clips(data: &std::path::Path, acked: &Acked) {
    let store = RedbStore::open(data).expect("the store opens after kill -9");
    for (id, bytes) in &acked.clips {
        let stored = store.clip_bytes(id).expect("the store reads");
        let stored = stored.unwrap_or_else(|| panic!("acknowledged clip {id} is missing"));
        assert!(stored == *bytes, "acknowledged clip {id} changed");
    }
}

/// Every acknowledged build is served, and the newest answers a map.
async fn check_builds(client: &mut Client, acked: &Acked) {
    for (name, digest) in &acked.builds {
        let graph = client.graph(name).await.unwrap_or_else(|e| panic!("graph {name}: {e}"));
        assert_eq!(&graph.graphs[0].digest, digest, "class {name} serves its acknowledged graph");
    }
    if let Some((name, _)) = acked.builds.last() {
        let map = client.map(map_request(name, "run")).await;
        map.unwrap_or_else(|e| panic!("a map of {name}: {e}"));
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn twenty_random_kills_lose_nothing_acknowledged() {
    let seed = std::env::var("CRASH_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or_else(|| {
        let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap();
        now.as_nanos() as u64
    });
    eprintln!("crash test seed {seed} (CRASH_SEED={seed} repeats the kill times)");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let started = Instant::now();
    let data = tempfile::tempdir().unwrap();
    let mut server = Served::start(data.path(), &[]);
    let channel = server.connect().await;
    let skeleton = upload_file(&channel, &sample("cmu-16/16.asf"), pb::ClipFormat::Asf, "")
        .await
        .expect("the skeleton uploads");
    let skeleton_id = skeleton.clip.expect("a clip").id;
    let mut acked = Acked::default();
    for round in 0..KILLS {
        let client = Client::new(server.connect().await, Metadata::default());
        let (built, first_build) = oneshot::channel();
        let work = tokio::spawn(traffic(client, skeleton_id.clone(), round, built));
        // Each round acknowledges a build before its kill can land, so every
        // round has something to lose.
        if first_build.await.is_err() {
            let (_, status) = work.await.expect("traffic ran");
            panic!("round {round}: a call failed before the first build: {status}");
        }
        tokio::time::sleep(Duration::from_millis(rng.random_range(KILL_AFTER_MS))).await;
        if work.is_finished() {
            let (_, status) = work.await.expect("traffic ran");
            panic!("round {round}: a call failed before the kill: {status}");
        }
        server.kill();
        let (new, _) = work.await.expect("traffic ran");
        acked.clips.extend(new.clips);
        acked.builds.extend(new.builds);

        check_clips(data.path(), &acked);
        server = Served::start(data.path(), &[]);
        let mut client = Client::new(server.connect().await, Metadata::default());
        check_builds(&mut client, &acked).await;
    }
    eprintln!(
        "{KILLS} kills: {} acknowledged uploads and {} acknowledged builds all survived, in {:.1} s",
        acked.clips.len(),
        acked.builds.len(),
        started.elapsed().as_secs_f64()
    );
}
