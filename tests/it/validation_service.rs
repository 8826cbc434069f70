//! `GraphService.ValidateClass` over a real server on a real port: a class
//! of bundled walks cross-validated, each clip's result streamed as its
//! fold finishes, then the overall; bad requests refused by field; a
//! client that goes away stops the work.

use std::time::{Duration, Instant};

use crate::support::server::{TestServer, put_class, upload_amcs};
use crate::support::{sample, sample_clips};
use motioncost::service::pb::validate_class_event::Event;
use motioncost::service::pb::{self, graph_service_client::GraphServiceClient};
use tonic::Code;
use tonic_types::StatusExt;

fn request(class: &str, behavior: &str) -> pb::ValidateClassRequest {
    pb::ValidateClassRequest {
        class_name: class.into(),
        behavior: behavior.into(),
        folds: 0,
        grid: Some(pb::Grid { size_m: 12.0, cells: 24 }),
        exact: None,
        png: true,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_class_of_walks_validates_clip_by_clip() {
    let server = TestServer::start().await;
    let channel = server.channel().await;
    let mut walks: Vec<_> = ["16_15.amc", "16_16.amc", "16_12.amc"]
        .iter()
        .map(|n| sample(&format!("cmu-16/{n}")))
        .collect();
    let others = sample_clips("cmu-16", Some("walk")).into_iter().filter(|p| !walks.contains(p));
    walks.extend(others.collect::<Vec<_>>());
    let all = upload_amcs(&channel, &sample("cmu-16/16.asf"), &walks).await;
    let ids = &all[..3];
    put_class(&channel, "walkers", ids, Vec::new()).await;
    put_class(&channel, "all_walkers", &all, Vec::new()).await;
    let mut client = GraphServiceClient::new(channel.clone());

    let mut stream =
        client.validate_class(request("walkers", "walk")).await.expect("accepted").into_inner();
    let (mut progress, mut clips, mut summary) = (0, Vec::new(), None);
    while let Some(event) = stream.message().await.expect("the stream runs to its end") {
        match event.event.expect("an event") {
            Event::Progress(p) => {
                assert!(summary.is_none() && p.fold < p.folds.max(1), "{p:?}");
                progress += 1;
            }
            Event::Clip(c) => {
                assert!(summary.is_none(), "clips come before the summary");
                clips.push(c);
            }
            Event::Skipped(s) => panic!("no walk should be skipped: {s:?}"),
            Event::Summary(s) => summary = Some(s),
        }
    }
    assert!(progress >= 3, "at least one progress event a fold");
    let names: Vec<&str> = clips.iter().map(|c| c.clip.as_str()).collect();
    assert_eq!(names, ["16_15.amc", "16_16.amc", "16_12.amc"], "one fold each, in class order");
    let mut pooled = 0;
    for (c, id) in clips.iter().zip(ids) {
        assert_eq!(&c.clip_id, id);
        let f = c.figures.expect("figures");
        assert!(f.cells > 0);
        pooled += f.cells;
        for v in [f.violations, f.grassfire_violations] {
            assert!((0.0..=1.0).contains(&v), "{f:?}");
        }
        assert!(f.tightness.is_some_and(|t| t > 0.0), "{f:?}");
        let reader = png::Decoder::new(std::io::Cursor::new(&c.png)).read_info().expect("a PNG");
        assert!(reader.info().width > reader.info().height);
    }
    let summary = summary.expect("the overall comes last");
    assert_eq!((summary.folds, summary.clips_validated), (3, 3));
    let overall = summary.overall.expect("overall");
    assert_eq!(overall.cells, pooled, "overall pools every compared cell");
    assert!(summary.skipped.is_empty());

    // Nothing of the validation is kept: the class stays unbuilt.
    let built = client
        .get_graph(pb::GetGraphRequest { class_name: "walkers".into(), ..Default::default() })
        .await;
    assert_eq!(built.map(|_| ()).unwrap_err().code(), Code::FailedPrecondition);

    let refused = |status: tonic::Status| {
        let field = status
            .get_details_bad_request()
            .and_then(|b| b.field_violations.first().map(|v| v.field.clone()));
        (status.code(), field.unwrap_or_default())
    };
    let mut folds = request("walkers", "walk");
    folds.folds = 4;
    let status = client.validate_class(folds).await;
    let status = match status {
        Err(status) => status,
        Ok(response) => {
            let mut stream = response.into_inner();
            loop {
                match stream.message().await {
                    Err(status) => break status,
                    Ok(Some(_)) => {}
                    Ok(None) => panic!("4 folds of 3 clips validated"),
                }
            }
        }
    };
    assert_eq!(refused(status), (Code::InvalidArgument, "folds".to_string()));
    let status = client.validate_class(request("walkers", "")).await.unwrap_err();
    assert_eq!(refused(status), (Code::InvalidArgument, "behavior".to_string()));
    let status = client.validate_class(request("nobody", "walk")).await.unwrap_err();
    assert_eq!(status.code(), Code::NotFound);

    // A client that goes away mid-search stops the work: a graph of
    // eight walks takes seconds a map.
    let threads = server.engine().pool().idle();
    let mut slow = request("all_walkers", "walk");
    slow.grid = None;
    let mut stream = client.validate_class(slow).await.expect("accepted").into_inner();
    loop {
        let event = stream.message().await.expect("running").expect("not finished yet");
        if let Some(Event::Progress(pb::ValidationProgress { progress: Some(p), .. })) = event.event
            && p.phase == "search"
        {
            break;
        }
    }
    drop(stream);
    let started = Instant::now();
    while server.engine().pool().idle() < threads {
        assert!(started.elapsed() < Duration::from_secs(10), "the validation did not stop");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let stopped = started.elapsed();
    assert!(stopped < Duration::from_secs(2), "stopped {stopped:?} after the client went");
    server.stop().await;
}
