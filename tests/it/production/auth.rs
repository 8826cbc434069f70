//! Bearer tokens end to end: a real server checking a tokens file, callers
//! with no token, unknown ones and one of each role; reloads through the
//! API and by SIGHUP to the real binary; `motioncost token add` and
//! `motioncost client --token` as a person runs them.

use std::path::Path;
use std::process::{Command, Output};

use motioncost::Digest;
use motioncost::service::auth::{Role, RoleCounts, TokenEntry, new_token};
use motioncost::service::pb::{
    self, clip_service_client::ClipServiceClient, cost_map_service_client::CostMapServiceClient,
    graph_service_client::GraphServiceClient,
};
use motioncost::service::{Options, Tokens};
use tonic::metadata::{Ascii, MetadataValue};
use tonic::service::Interceptor;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;
use tonic::{Code, Status};

use crate::support::process::{Served, motioncost};
use crate::support::server::{TestServer, file_upload};
use crate::support::{sample, sample_clips};

/// Sends `authorization: VALUE` with every request, or nothing.
#[derive(Clone)]
struct Authorization(Option<MetadataValue<Ascii>>);

impl Interceptor for Authorization {
    fn call(&mut self, mut request: tonic::Request<()>) -> Result<tonic::Request<()>, Status> {
        if let Some(value) = &self.0 {
            request.metadata_mut().insert("authorization", value.clone());
        }
        Ok(request)
    }
}

type Caller = InterceptedService<Channel, Authorization>;

fn with_header(channel: &Channel, value: Option<&str>) -> Caller {
    let value = value.map(|v| v.parse().expect("ASCII header"));
    InterceptedService::new(channel.clone(), Authorization(value))
}

fn bearer(channel: &Channel, token: &str) -> Caller {
    with_header(channel, Some(&format!("Bearer {token}")))
}

/// A tokens file's text: a comment, then one line per `(role, token)`.
fn tokens_text(entries: &[(Role, &str)]) -> String {
    let mut text = String::from("# motioncost tokens\n\n");
    for (role, token) in entries {
        text.push_str(&format!("{}\n", TokenEntry::new(*role, token, &format!("{role} tester"))));
    }
    text
}

/// A server checking a file of one fresh token per role.
struct Fixture {
    server: TestServer,
    channel: Channel,
    tokens: Tokens,
    dir: tempfile::TempDir,
    read: String,
    write: String,
    admin: String,
}

impl Fixture {
    async fn start() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let [read, write, admin] = [(); 3].map(|()| new_token().unwrap());
        let text =
            tokens_text(&[(Role::Read, &read), (Role::Write, &write), (Role::Admin, &admin)]);
        std::fs::write(dir.path().join("tokens"), text).unwrap();
        let tokens = Tokens::load(dir.path().join("tokens")).unwrap();
        let options = Options { auth: Some(tokens.clone()), ..Options::default() };
        let server = TestServer::start_empty(&options).await;
        let channel = server.channel().await;
        Self { server, channel, tokens, dir, read, write, admin }
    }

    fn file(&self) -> std::path::PathBuf {
        self.dir.path().join("tokens")
    }

    fn as_(&self, token: &str) -> Caller {
        bearer(&self.channel, token)
    }
}

async fn upload(
    caller: Caller,
    path: &Path,
    format: pb::ClipFormat,
    skeleton: &str,
) -> Result<String, Status> {
    let mut clips = ClipServiceClient::new(caller);
    let messages = file_upload(path, format, skeleton);
    let response = clips.upload(tokio_stream::iter(messages)).await?.into_inner();
    Ok(response.clip.expect("the stored clip").id)
}

async fn upload_skeleton(caller: Caller) -> Result<String, Status> {
    upload(caller, &sample("cmu-16/16.asf"), pb::ClipFormat::Asf, "").await
}

async fn list_clips(caller: Caller) -> Result<usize, Status> {
    let mut clips = ClipServiceClient::new(caller);
    Ok(clips.list_clips(pb::ListClipsRequest::default()).await?.into_inner().clips.len())
}

async fn delete_clip(caller: Caller, id: &str) -> Result<(), Status> {
    let mut clips = ClipServiceClient::new(caller);
    clips.delete_clip(pb::DeleteClipRequest { id: id.into() }).await.map(drop)
}

fn assert_refused<T: std::fmt::Debug>(result: Result<T, Status>, code: Code, says: &str) {
    let status = result.expect_err("refused");
    assert_eq!(status.code(), code, "{status:?}");
    assert!(status.message().contains(says), "{:?} should say {says:?}", status.message());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn no_token_or_an_unknown_one_is_unauthenticated() {
    let f = Fixture::start().await;
    let read_hash = Digest::of(f.read.as_bytes()).hex();
    let unknown = [
        "Bearer mct_not_a_token".to_string(),
        // The file's content is no key: a hash from it is not a token.
        format!("Bearer {read_hash}"),
        format!("Bearer sha256:{read_hash}"),
    ];
    for header in &unknown {
        let caller = with_header(&f.channel, Some(header));
        assert_refused(list_clips(caller.clone()).await, Code::Unauthenticated, "not known");
        assert_refused(upload_skeleton(caller).await, Code::Unauthenticated, "not known");
    }
    let missing = [None, Some("Basic cmVhZDpyZWFk"), Some("Bearer "), Some(f.read.as_str())];
    for header in missing {
        let caller = with_header(&f.channel, header);
        let needs_read = "ClipService/ListClips needs a read token";
        assert_refused(list_clips(caller.clone()).await, Code::Unauthenticated, needs_read);
        let needs_write = "ClipService/Upload needs a write token";
        assert_refused(upload_skeleton(caller).await, Code::Unauthenticated, needs_write);
    }
    assert_eq!(list_clips(f.as_(&f.read)).await.unwrap(), 0, "nothing got in");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn write_uploads_and_builds_and_read_queries_but_cannot_write() {
    let f = Fixture::start().await;
    let write = f.as_(&f.write);
    let skeleton = upload_skeleton(write.clone()).await.expect("write uploads");
    let mut ids = Vec::new();
    for amc in sample_clips("cmu-16", Some("walk")) {
        ids.push(upload(write.clone(), &amc, pb::ClipFormat::Amc, &skeleton).await.unwrap());
    }
    let class = pb::AgentClass {
        name: "walker".into(),
        clips: ids.iter().map(|id| pb::ClassClip { clip_id: id.clone(), labels: vec![] }).collect(),
        ..Default::default()
    };
    let put = pb::PutClassRequest { class: Some(class) };
    let build = pb::BuildGraphRequest { class_name: "walker".into(), full: false };
    let mut graphs = GraphServiceClient::new(write);
    graphs.put_class(put.clone()).await.expect("write defines a class");
    let mut events = graphs.build_graph(build.clone()).await.expect("write builds").into_inner();
    while events.message().await.expect("the build streams").is_some() {}

    let read = f.as_(&f.read);
    assert_eq!(list_clips(read.clone()).await.unwrap(), ids.len() + 1);
    let model = pb::ModelRef {
        class_name: "walker".into(),
        variant: String::new(),
        behavior: "walk".into(),
    };
    let request =
        pb::ComputeCostMapRequest { model: Some(model), options: None, png: false, start: None };
    let mut maps = CostMapServiceClient::new(read.clone());
    let mut events = maps.compute_cost_map(request).await.expect("read maps").into_inner();
    let mut cells = 0;
    while let Some(event) = events.message().await.expect("the map streams") {
        if let Some(pb::cost_map_event::Event::Map(map)) = event.event {
            cells = map.seconds_f32.len();
        }
    }
    assert!(cells > 0, "a map came back");

    let denied = "needs the write role; this token has read";
    assert_refused(upload_skeleton(read.clone()).await, Code::PermissionDenied, denied);
    let mut graphs = GraphServiceClient::new(read);
    assert_refused(graphs.put_class(put).await, Code::PermissionDenied, denied);
    assert_refused(graphs.build_graph(build).await, Code::PermissionDenied, denied);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_admin_deletes() {
    let f = Fixture::start().await;
    let id = upload_skeleton(f.as_(&f.write)).await.unwrap();
    for (token, role) in [(&f.read, "read"), (&f.write, "write")] {
        let denied = format!("DeleteClip needs the admin role; this token has {role}");
        assert_refused(delete_clip(f.as_(token), &id).await, Code::PermissionDenied, &denied);
    }
    assert_eq!(list_clips(f.as_(&f.admin)).await.unwrap(), 1, "nothing deleted yet");
    delete_clip(f.as_(&f.admin), &id).await.expect("admin deletes");
    assert_eq!(list_clips(f.as_(&f.read)).await.unwrap(), 0);
    upload_skeleton(f.as_(&f.admin)).await.expect("admin writes too");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_and_reflection_need_no_token() {
    use tonic_health::pb::health_check_response::ServingStatus;
    use tonic_health::pb::{HealthCheckRequest, health_client::HealthClient};
    use tonic_reflection::pb::v1::ServerReflectionRequest;
    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;
    let f = Fixture::start().await;
    let mut health = HealthClient::new(f.channel.clone());
    for service in ["", "motioncost.v1.ClipService"] {
        let status = health.check(HealthCheckRequest { service: service.into() }).await.unwrap();
        assert_eq!(status.into_inner().status(), ServingStatus::Serving, "{service:?}");
    }
    let mut reflection = ServerReflectionClient::new(f.channel.clone());
    let request = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let mut responses = reflection
        .server_reflection_info(tokio_stream::iter([request]))
        .await
        .unwrap()
        .into_inner();
    let response = responses.message().await.unwrap().expect("an answer");
    let Some(MessageResponse::ListServicesResponse(list)) = response.message_response else {
        panic!("{response:?}")
    };
    assert!(list.service.iter().any(|s| s.name == "motioncost.v1.ClipService"), "{list:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reload_admits_added_tokens_and_drops_removed_ones() {
    let f = Fixture::start().await;
    let newer = new_token().unwrap();
    std::fs::write(f.file(), tokens_text(&[(Role::Write, &f.write), (Role::Read, &newer)]))
        .unwrap();
    assert_refused(list_clips(f.as_(&newer)).await, Code::Unauthenticated, "not known");
    assert_eq!(f.tokens.reload().unwrap(), RoleCounts { read: 1, write: 1, admin: 0 });
    assert_eq!(list_clips(f.as_(&newer)).await.unwrap(), 0);
    upload_skeleton(f.as_(&f.write)).await.expect("a kept token still works");
    for removed in [&f.read, &f.admin] {
        assert_refused(list_clips(f.as_(removed)).await, Code::Unauthenticated, "not known");
    }

    std::fs::write(f.file(), "write sha256:12\n").unwrap();
    let err = f.tokens.reload().unwrap_err();
    assert!(err.to_string().contains("line 1:"), "{err}");
    assert_eq!(list_clips(f.as_(&newer)).await.unwrap(), 1, "a bad file keeps the tokens");
    f.server.stop().await;
}

/// Runs a command off the runtime's threads (an in-process server may be
/// on them).
async fn output(mut command: Command) -> Output {
    tokio::task::spawn_blocking(move || command.output().expect("runs")).await.unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sighup_reloads_the_tokens_file() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("tokens");
    let [old, newer] = [(); 2].map(|()| new_token().unwrap());
    std::fs::write(&file, tokens_text(&[(Role::Read, &old)])).unwrap();
    let mut served = Served::start(&dir.path().join("data"), &["--tokens", file.to_str().unwrap()]);
    assert!(served.said("auth is on: 1 read, 0 write, 0 admin tokens from"), "{:?}", served.said);
    let channel = Channel::from_shared(served.url.clone()).unwrap().connect().await.unwrap();
    assert_eq!(list_clips(bearer(&channel, &old)).await.unwrap(), 0);

    std::fs::write(&file, tokens_text(&[(Role::Write, &newer)])).unwrap();
    served.signal("HUP");
    let reloaded = served.wait_for("tokens reloaded");
    assert!(reloaded.contains("0 read, 1 write, 0 admin"), "{reloaded}");
    upload_skeleton(bearer(&channel, &newer)).await.expect("the added token works");
    assert_refused(list_clips(bearer(&channel, &old)).await, Code::Unauthenticated, "not known");

    std::fs::write(&file, "superuser sha256:00\n").unwrap();
    served.signal("HUP");
    let kept = served.wait_for("tokens not reloaded");
    assert!(kept.contains("line 1: unknown role \"superuser\""), "{kept}");
    assert_eq!(list_clips(bearer(&channel, &newer)).await.unwrap(), 1, "the tokens in use stay");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serve_without_tokens_listens_on_loopback_only() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let mut exposed = motioncost(&["serve", "--no-samples", "--listen", "0.0.0.0:0", "--data"]);
    exposed.arg(&data);
    let out = output(exposed).await;
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(
            "--listen 0.0.0.0:0 is reachable from other machines, which needs --tokens FILE"
        ),
        "{err}"
    );

    let served = Served::start(&data, &[]);
    let off = "auth is off (no --tokens): only this machine can connect";
    assert!(served.said(off), "{:?}", served.said);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn token_add_appends_a_hash_the_server_accepts() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("tokens");
    let add = |role: &str, label: &str| {
        let mut command = motioncost(&["token", "add", "--role", role, "--label", label]);
        command.arg("--tokens").arg(&file);
        command
    };
    let mut tokens = Vec::new();
    for (role, label) in [("write", "sim rig 3"), ("read", "")] {
        let out = output(add(role, label)).await;
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let token = String::from_utf8(out.stdout).unwrap().trim().to_string();
        assert!(token.starts_with("mct_") && token.len() > 40, "{token}");
        tokens.push(token);
    }
    let text = std::fs::read_to_string(&file).unwrap();
    for token in &tokens {
        assert!(!text.contains(&token["mct_".len()..]), "the file holds no token: {text}");
    }
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 2, "{text}");
    assert!(lines[0].starts_with("write sha256:") && lines[0].ends_with(" sim rig 3"), "{text}");
    assert!(lines[1].starts_with("read sha256:"), "{text}");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(&file).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o600);
    }

    let loaded = Tokens::load(&file).unwrap();
    let options = Options { auth: Some(loaded), ..Options::default() };
    let server = TestServer::start_empty(&options).await;
    let channel = server.channel().await;
    upload_skeleton(bearer(&channel, &tokens[0])).await.expect("the write token uploads");
    assert_eq!(list_clips(bearer(&channel, &tokens[1])).await.unwrap(), 1);

    std::fs::write(&file, "admin nothex\n").unwrap();
    let out = output(add("admin", "")).await;
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("line 1:"));
    assert!(out.stdout.is_empty(), "no token is handed out");
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "admin nothex\n", "nothing appended");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_client_sends_its_token_from_the_flag_or_the_environment() {
    let f = Fixture::start().await;
    upload_skeleton(f.as_(&f.write)).await.unwrap();
    let url = f.server.url();
    let clips = || motioncost(&["client", "--server", &url, "clips", "--json"]);
    let count = |out: &Output| {
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
        json["clips"].as_array().expect("clips").len()
    };

    let out = output(clips()).await;
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("Unauthenticated"));
    let mut flag = clips();
    flag.args(["--token", &f.read]);
    assert_eq!(count(&output(flag).await), 1);
    let mut env = clips();
    env.env("MOTIONCOST_TOKEN", &f.read);
    assert_eq!(count(&output(env).await), 1);
    let mut wrong = clips();
    wrong.env("MOTIONCOST_TOKEN", "mct_wrong");
    assert!(String::from_utf8_lossy(&output(wrong).await.stderr).contains("not known"));

    let tls = [
        ("https://127.0.0.1:1", None, "an https:// --server needs --tls-ca FILE"),
        (url.as_str(), Some("ca.pem"), "--tls-ca and --tls-cert need an https:// --server"),
    ];
    for (server, ca, says) in tls {
        let mut command = motioncost(&["client", "--server", server, "clips"]);
        command.args(ca.map(|ca| ["--tls-ca", ca]).iter().flatten());
        let out = output(command).await;
        assert!(!out.status.success());
        assert!(String::from_utf8_lossy(&out.stderr).contains(says), "{says}");
    }
}
