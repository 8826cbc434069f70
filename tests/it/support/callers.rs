//! Two callers of one server, each with a token of its own (the limits per
//! caller tell callers apart by token), and the soldier class of every
//! bundled subject-16 clip, uploaded and built by the first.

use motioncost::service::auth::{Role, TokenEntry, new_token};
use motioncost::service::pb;
use motioncost::service::{Config, Options, Tokens};

use super::client::{Client, Metadata};
use super::server::{TestServer, class, file_header};
use super::{sample, sample_clips};

pub struct TwoCallers {
    pub server: TestServer,
    /// A write token's: it uploaded and built the class.
    pub first: Client,
    /// A read token's.
    pub second: Client,
    _dirs: [tempfile::TempDir; 2],
}

impl TwoCallers {
    /// A server on a fresh store with `configure`'s changes to the
    /// defaults, checking a file of the two callers' tokens.
    pub async fn start(configure: impl FnOnce(&mut Config)) -> Self {
        let (data, tokens_dir) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let (first, second) = (new_token().unwrap(), new_token().unwrap());
        let file = tokens_dir.path().join("tokens");
        let text = format!(
            "{}\n{}\n",
            TokenEntry::new(Role::Write, &first, "first"),
            TokenEntry::new(Role::Read, &second, "second")
        );
        std::fs::write(&file, text).unwrap();
        let options = Options { auth: Some(Tokens::load(&file).unwrap()), ..Options::default() };
        let mut config = Config::new(data.path());
        configure(&mut config);
        let server = TestServer::start_with_options(config, &options).await;
        let client = |token| Metadata { token: Some(token) };
        let mut first = Client::new(server.channel().await, client(first));
        let second = Client::new(server.channel().await, client(second));
        let ids = upload_subject_16(&mut first).await;
        first.put_class(class("soldier", &ids, Vec::new())).await.expect("class stored");
        first.build("soldier").await.expect("the class builds");
        Self { server, first, second, _dirs: [data, tokens_dir] }
    }
}

/// Uploads every bundled subject-16 clip, its skeleton first; their ids.
async fn upload_subject_16(client: &mut Client) -> Vec<String> {
    let read = |path: &std::path::Path| std::fs::read(path).expect("sample readable");
    let asf = sample("cmu-16/16.asf");
    let header = file_header(&asf, pb::ClipFormat::Asf, "");
    let skeleton = client.upload(header, &read(&asf)).await.expect("ASF uploads");
    let skeleton = skeleton.clip.expect("the stored clip").id;
    let mut ids = Vec::new();
    for amc in sample_clips("cmu-16", None) {
        let header = file_header(&amc, pb::ClipFormat::Amc, &skeleton);
        let clip = client.upload(header, &read(&amc)).await.expect("AMC uploads");
        ids.push(clip.clip.expect("the stored clip").id);
    }
    ids
}
