//! The DIS gateway's figures (issue 21), printed, each against its target:
//!
//! - Entity State PDUs ingested per second on one core: 200,000
//!   distinct-position PDUs of 1,000 entities through the gateway's path
//!   (the header checks, `dis-rs`'s parse, the rule, the table insert),
//!   on this thread, best of 3 (target ≥ 200k/s); then the same over
//!   loopback UDP into the running gateway (the kernel's share added);
//! - from a PDU's arrival to its entity answering ReachFirst: a new
//!   entity's PDU sent, then ReachFirst by its id asked on one open
//!   stream until it answers (maps warm: the speed is one the warm-up
//!   used), 200 samples, p50 and p99 (target ≤ 5 ms).
//!
//! Run: `cargo bench --bench dis` (release profile). Under a minute after
//! the soldier class builds.

#[path = "../tests/it/support/mod.rs"]
mod support;

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use motioncost::dis::geodesy::Geodetic;
use motioncost::dis::pdu::decode;
use motioncost::dis::reckon::Algorithm;
use motioncost::dis::send::{Outgoing, encode};
use motioncost::dis::table::TableConfig;
use motioncost::dis::{Entities, EntityId, Gateway, GatewayConfig, LocalFrame, PduResult, Rules};
use motioncost::service::pb::{self, query_service_client::QueryServiceClient};
use support::server::{TestServer, build, put_class, upload_amcs};
use support::{sample, sample_clips};
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;

const PDUS: usize = 200_000;
const ENTITIES: u16 = 1_000;
const SAMPLES: usize = 200;

fn origin() -> Geodetic {
    Geodetic::try_new(36.595, -121.874, 12.0).unwrap()
}

fn table_config() -> TableConfig {
    TableConfig {
        frame: LocalFrame::new(origin()),
        rules: Rules(vec!["3:1:225:*=soldier".parse().unwrap()]),
        timeout: Duration::from_secs(600),
        max_entities: 100_000,
    }
}

fn pdu(entity: u16, k: usize, speed_mps: f64) -> Vec<u8> {
    let at = Geodetic {
        lat_deg: origin().lat_deg + (k % 97) as f64 * 1e-6,
        lon_deg: origin().lon_deg + (k % 89) as f64 * 1e-6,
        ..origin()
    };
    encode(&Outgoing {
        id: EntityId { site: 1, application: 3101, entity },
        entity_type: "3:1:225:1".parse().unwrap(),
        exercise: 1,
        version: 7,
        at,
        heading_rad: (k % 360) as f64 * 0.0174,
        speed_mps,
        turn_rate_rad_s: 0.0,
        // Moving at speed but reckoned still: the agent and opponent of
        // the latency samples keep their distance, so their maps (whose
        // grids grow with it) stay the warm ones.
        algorithm: Algorithm::Static,
        deactivated: false,
        marking: String::new(),
    })
    .unwrap()
}

fn main() {
    let packets: Vec<Vec<u8>> =
        (0..PDUS).map(|k| pdu((k % usize::from(ENTITIES)) as u16, k, 1.5)).collect();
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let table = Entities::new(table_config());
        let began = Instant::now();
        for bytes in &packets {
            let now = Instant::now();
            decode(bytes, Some(1), |r| {
                let r = r.map(|u| table.apply(u, now));
                assert_eq!(r, Ok(PduResult::Accepted));
            });
        }
        best = best.min(began.elapsed().as_secs_f64());
        assert_eq!(table.len(), usize::from(ENTITIES));
    }
    println!(
        "DIS ingest, one core: {:.0} ESPDUs/s ({PDUS} PDUs of {ENTITIES} entities in {:.3} s; \
         target >= 200000)",
        PDUS as f64 / best,
        best
    );
    let runtime =
        tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("tokio runtime");
    runtime.block_on(served(&packets));
}

async fn served(packets: &[Vec<u8>]) {
    let gateway = Gateway::bind(GatewayConfig {
        listen: "127.0.0.1:0".parse().unwrap(),
        exercise: Some(1),
        table: table_config(),
    })
    .await
    .expect("gateway");
    let to = gateway.local_addr();
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let began = Instant::now();
    for bytes in packets {
        socket.send_to(bytes, to).unwrap();
    }
    let sent_s = began.elapsed().as_secs_f64();
    let accepted = || {
        gateway
            .entities()
            .counts()
            .iter()
            .find(|(r, _)| *r == PduResult::Accepted)
            .map_or(0, |c| c.1)
    };
    let deadline = Instant::now() + Duration::from_secs(5);
    let mut last = (accepted(), Instant::now());
    while Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(50)).await;
        let now = accepted();
        if now == last.0 {
            break;
        }
        last = (now, Instant::now());
    }
    let took = (last.1 - began).as_secs_f64().max(sent_s);
    println!(
        "DIS ingest over loopback UDP: {:.0} ESPDUs/s accepted ({} of {} sent in {sent_s:.3} s; \
         the rest the socket buffer dropped)",
        last.0 as f64 / took,
        last.0,
        packets.len()
    );

    // Arrival to answer.
    let options = motioncost::service::Options {
        entities: Some(gateway.entities().clone()),
        stream: motioncost::service::stream::StreamLimits {
            idle: Duration::from_secs(60),
            messages_per_s: f64::INFINITY,
        },
        ..Default::default()
    };
    let server = TestServer::start_empty(&options).await;
    let channel = server.channel().await;
    let ids = upload_amcs(&channel, &sample("cmu-16/16.asf"), &sample_clips("cmu-16", None)).await;
    put_class(&channel, "soldier", &ids, Vec::new()).await;
    build(&channel, "soldier").await;
    let mut client = QueryServiceClient::new(channel.clone());
    let ask = |agent: u16, opponent: u16| {
        let actor = |e: u16| pb::Actor {
            model: Some(pb::ModelRef { behavior: "walk".into(), ..Default::default() }),
            entity_id: format!("1:3101:{e}"),
            ..Default::default()
        };
        pb::ReachFirstRequest {
            agent: Some(actor(agent)),
            opponents: vec![actor(opponent)],
            max_cells: 8,
            ..Default::default()
        }
    };
    // Warm: the maps of a walker at 1.5 m/s, computed once.
    socket.send_to(&pdu(20_000, 0, 1.5), to).unwrap();
    socket.send_to(&pdu(20_001, 1, 1.5), to).unwrap();
    let warm = Instant::now();
    until_answered(&mut client, || ask(20_000, 20_001)).await;
    println!("DIS warm-up (the walker's maps): {:.2} s", warm.elapsed().as_secs_f64());
    let mut samples = Vec::with_capacity(SAMPLES);
    for i in 0..SAMPLES as u16 {
        let entity = 30_000 + i;
        // Where the warm-up agent stood: the opponent's grid (which grows
        // with their distance) is the warm one.
        socket.send_to(&pdu(entity, 0, 1.5), to).unwrap();
        let sent = Instant::now();
        // The PDU is in flight: ask until its entity answers.
        until_answered(&mut client, || ask(entity, 20_001)).await;
        samples.push(sent.elapsed().as_secs_f64() * 1e3);
    }
    samples.sort_by(f64::total_cmp);
    let q = |p: f64| samples[((samples.len() - 1) as f64 * p).round() as usize];
    println!(
        "DIS PDU arrival -> its entity answering ReachFirst: p50 {:.2} ms, p99 {:.2} ms \
         ({SAMPLES} new entities, warm maps; target <= 5 ms)",
        q(0.5),
        q(0.99)
    );
    server.stop().await;
}

/// Asks `request()` until it answers; a NOT_FOUND (the entity's PDU not
/// applied yet) ends its stream, so each try is a stream of its own.
async fn until_answered(
    client: &mut QueryServiceClient<tonic::transport::Channel>,
    request: impl Fn() -> pb::ReachFirstRequest,
) {
    loop {
        let (tx, rx) = mpsc::channel(1);
        tx.send(request()).await.unwrap();
        drop(tx);
        let mut one = client.reach_first(ReceiverStream::new(rx)).await.unwrap().into_inner();
        match one.message().await {
            Ok(Some(_)) => return,
            Err(status) if status.code() == tonic::Code::NotFound => continue,
            other => panic!("{other:?}"),
        }
    }
}
