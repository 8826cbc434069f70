//! TLS on the gRPC port: clients that verify the server's certificate get
//! answers, plaintext gets nothing; with a client CA only clients with a
//! certificate it signed get in; health alone stays plaintext on its own
//! port for probes.

use motioncost::service::pb::{self, clip_service_client::ClipServiceClient};
use motioncost::service::{Config, Options};
use rcgen::{
    BasicConstraints, CertificateParams, CertifiedIssuer, DnType, ExtendedKeyUsagePurpose, IsCa,
    KeyPair,
};
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Identity, ServerTlsConfig};
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::{HealthCheckRequest, health_client::HealthClient};

use crate::support::process::motioncost;
use crate::support::server::TestServer;

/// A certificate (PEM) and its key (PEM).
pub struct Pair {
    pub cert: String,
    pub key: String,
}

/// A throwaway CA, a server certificate for `localhost` and a client
/// certificate, all signed by the CA.
pub struct Pki {
    pub ca: String,
    pub server: Pair,
    pub client: Pair,
}

pub fn new_pki() -> Pki {
    let mut ca = CertificateParams::new(Vec::new()).unwrap();
    ca.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    let ca = CertifiedIssuer::self_signed(ca, KeyPair::generate().unwrap()).unwrap();
    let leaf = |usage: ExtendedKeyUsagePurpose| {
        let names = vec!["localhost".to_string(), "127.0.0.1".to_string()];
        let mut params = CertificateParams::new(names).unwrap();
        params.distinguished_name.push(DnType::CommonName, "localhost");
        params.extended_key_usages.push(usage);
        let key = KeyPair::generate().unwrap();
        let cert = params.signed_by(&key, &ca).unwrap();
        Pair { cert: cert.pem(), key: key.serialize_pem() }
    };
    let server = leaf(ExtendedKeyUsagePurpose::ServerAuth);
    let client = leaf(ExtendedKeyUsagePurpose::ClientAuth);
    Pki { ca: ca.pem(), server, client }
}

async fn tls_server(pki: &Pki, client_ca: bool) -> (TestServer, tempfile::TempDir) {
    let temp = tempfile::tempdir().unwrap();
    let mut tls =
        ServerTlsConfig::new().identity(Identity::from_pem(&pki.server.cert, &pki.server.key));
    if client_ca {
        tls = tls.client_ca_root(Certificate::from_pem(&pki.ca));
    }
    let options = Options { tls: Some(tls), ..Options::default() };
    (TestServer::start_with_options(Config::new(temp.path()), &options).await, temp)
}

/// ListClips over TLS, with the client's certificate if given.
async fn list_over_tls(
    server: &TestServer,
    pki: &Pki,
    identity: Option<&Pair>,
) -> Result<(), tonic::Status> {
    let mut tls = ClientTlsConfig::new()
        .ca_certificate(Certificate::from_pem(&pki.ca))
        .domain_name("localhost");
    if let Some(pair) = identity {
        tls = tls.identity(Identity::from_pem(&pair.cert, &pair.key));
    }
    let url = format!("https://{}", server.addr());
    let channel = Channel::from_shared(url)
        .unwrap()
        .tls_config(tls)
        .unwrap()
        .connect()
        .await
        .map_err(|e| tonic::Status::unavailable(e.to_string()))?;
    ClipServiceClient::new(channel).list_clips(pb::ListClipsRequest::default()).await.map(drop)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tls_answers_verified_clients_only_and_health_stays_plaintext() {
    let pki = new_pki();
    let (mut server, _temp) = tls_server(&pki, false).await;
    list_over_tls(&server, &pki, None).await.expect("a TLS client is answered");

    let plaintext = async {
        let channel = Channel::from_shared(server.url()).unwrap().connect().await?;
        let answer =
            ClipServiceClient::new(channel).list_clips(pb::ListClipsRequest::default()).await;
        Ok::<_, tonic::transport::Error>(answer)
    };
    let plaintext = tokio::time::timeout(std::time::Duration::from_secs(20), plaintext).await;
    assert!(!matches!(plaintext, Ok(Ok(Ok(_)))), "plaintext is not answered on a TLS port");

    // A client that trusts another CA refuses the server.
    let stranger = new_pki();
    assert!(list_over_tls(&server, &stranger, None).await.is_err());

    let health_addr = server.serve_health().await;
    let channel =
        Channel::from_shared(format!("http://{health_addr}")).unwrap().connect().await.unwrap();
    let check = HealthCheckRequest { service: "motioncost.v1.QueryService".into() };
    let status = HealthClient::new(channel.clone()).check(check).await.unwrap().into_inner();
    assert_eq!(status.status(), ServingStatus::Serving);
    let e = ClipServiceClient::new(channel).list_clips(pb::ListClipsRequest::default()).await;
    assert_eq!(e.unwrap_err().code(), tonic::Code::Unimplemented, "only health is there");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mutual_tls_admits_clients_with_a_certificate_from_its_ca() {
    let pki = new_pki();
    let (server, _temp) = tls_server(&pki, true).await;
    list_over_tls(&server, &pki, Some(&pki.client)).await.expect("a client with a certificate");
    assert!(list_over_tls(&server, &pki, None).await.is_err(), "no certificate, no answer");
    let stranger = new_pki();
    let foreign = Pki { ca: pki.ca.clone(), server: stranger.server, client: stranger.client };
    assert!(
        list_over_tls(&server, &foreign, Some(&foreign.client)).await.is_err(),
        "a certificate from another CA is refused"
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_client_command_speaks_mutual_tls() {
    let pki = new_pki();
    let (server, temp) = tls_server(&pki, true).await;
    let file = |name: &str, text: &str| {
        let path = temp.path().join(name);
        std::fs::write(&path, text).unwrap();
        path.to_str().unwrap().to_string()
    };
    let ca = file("ca.pem", &pki.ca);
    let (cert, key) = (file("client.pem", &pki.client.cert), file("client.key", &pki.client.key));
    let url = format!("https://{}", server.addr());
    let run = |args: Vec<String>| {
        tokio::task::spawn_blocking(move || {
            let args: Vec<&str> = args.iter().map(String::as_str).collect();
            motioncost(&args).output().expect("runs")
        })
    };
    let base = vec!["client".into(), "--server".into(), url.clone(), "--tls-ca".into(), ca];
    let mut with_identity = base.clone();
    with_identity.extend(["--tls-cert".into(), cert, "--tls-key".into(), key]);
    with_identity.extend(["clips".into(), "--json".into()]);
    let out = run(with_identity).await.unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let mut without = base;
    without.extend(["clips".into()]);
    let out = run(without).await.unwrap();
    assert!(!out.status.success(), "no client certificate, no answer");
    server.stop().await;
}
