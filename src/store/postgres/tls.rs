//! TLS to the PostgreSQL server: rustls (the `ring` provider, as tonic
//! uses) behind `tokio-postgres-rustls`, chosen by the URL's `sslmode`
//! as far as tokio-postgres knows it:
//!
//! - `disable`: plaintext; no TLS is attempted.
//! - `prefer` (the default): TLS when the server offers it, plaintext
//!   when it does not, and, as in libpq, the certificate is not checked:
//!   never weaker than the plaintext it replaces, and a server with a
//!   self-signed certificate (Debian's default) still connects.
//! - `require`: TLS or no connection, and the certificate must chain to
//!   the system's roots or to the operator's CA file and name the host
//!   (libpq's `verify-full`, which tokio-postgres does not parse).
//!
//! A CA file with any other mode than `require` is refused: it would not
//! be used, and the operator evidently meant the certificate to be checked.

use std::path::Path;
use std::sync::Arc;

use rustls::client::danger::{HandshakeSignatureValid, ServerCertVerified, ServerCertVerifier};
use rustls::crypto::WebPkiSupportedAlgorithms;
use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, ServerName, UnixTime};
use rustls::{ClientConfig, DigitallySignedStruct, RootCertStore, SignatureScheme};
use tokio_postgres::config::SslMode;
use tokio_postgres_rustls::MakeRustlsConnect;

use crate::store::StoreError;

/// The connector for `mode`, trusting the system's roots and those in
/// `ca` (PEM) when the mode checks certificates. `url` (redacted) is for
/// messages.
pub(super) fn connector(
    mode: SslMode,
    ca: Option<&Path>,
    url: &str,
) -> Result<MakeRustlsConnect, StoreError> {
    // ring's provider, never the process default: nothing else installed
    // in the process changes what the store trusts. ring, as tonic's
    // `tls-ring` already has it: rustls deprecates it for lacking
    // post-quantum key exchange, whose provider (aws-lc) we do not build.
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let builder = ClientConfig::builder_with_provider(provider.clone())
        .with_safe_default_protocol_versions()
        .map_err(|e| StoreError::Database(format!("TLS for {url}: {e}")))?;
    let mut config = match mode {
        SslMode::Require => builder.with_root_certificates(roots(ca)?).with_no_client_auth(),
        mode => {
            if let Some(ca) = ca {
                return Err(StoreError::Database(format!(
                    "a CA file ({}) is given, but {url} has sslmode={}: the server's \
                     certificate is checked only with sslmode=require",
                    ca.display(),
                    if mode == SslMode::Disable { "disable" } else { "prefer" },
                )));
            }
            let verifier = Unverified(provider.signature_verification_algorithms);
            builder
                .dangerous()
                .with_custom_certificate_verifier(Arc::new(verifier))
                .with_no_client_auth()
        }
    };
    // What libpq sends since PostgreSQL 17; needed with sslnegotiation=direct.
    config.alpn_protocols = vec![b"postgresql".to_vec()];
    Ok(MakeRustlsConnect::new(config))
}

/// The system's roots (as `rustls-native-certs` finds them, honouring
/// `SSL_CERT_FILE` and `SSL_CERT_DIR`) and every certificate in `ca`.
fn roots(ca: Option<&Path>) -> Result<RootCertStore, StoreError> {
    let mut roots = RootCertStore::empty();
    let native = rustls_native_certs::load_native_certs();
    for error in &native.errors {
        tracing::warn!(%error, "loading the system's CA certificates for PostgreSQL");
    }
    roots.add_parsable_certificates(native.certs);
    if let Some(path) = ca {
        let bad = |e: &dyn std::fmt::Display| {
            StoreError::Database(format!("PostgreSQL CA file {}: {e}", path.display()))
        };
        let mut added = 0;
        for cert in CertificateDer::pem_file_iter(path).map_err(|e| bad(&e))? {
            let cert = cert.map_err(|e| bad(&e))?;
            roots.add(cert).map_err(|e| bad(&format!("certificate {}: {e}", added + 1)))?;
            added += 1;
        }
        if added == 0 {
            return Err(bad(&"holds no PEM certificate"));
        }
    }
    Ok(roots)
}

/// Accepts any certificate, for `sslmode=prefer` only (see the module's
/// doc); the handshake's signatures are still checked, so the session's
/// keys belong to whoever holds the certificate's key.
#[derive(Debug)]
struct Unverified(WebPkiSupportedAlgorithms);

impl ServerCertVerifier for Unverified {
    fn verify_server_cert(
        &self,
        _end_entity: &CertificateDer<'_>,
        _intermediates: &[CertificateDer<'_>],
        _server_name: &ServerName<'_>,
        _ocsp_response: &[u8],
        _now: UnixTime,
    ) -> Result<ServerCertVerified, rustls::Error> {
        Ok(ServerCertVerified::assertion())
    }

    fn verify_tls12_signature(
        &self,
        message: &[u8],
        cert: &CertificateDer<'_>,
        dss: &DigitallySignedStruct,
    ) -> Result<HandshakeSignatureValid, rustls::Error> {
        rustls::crypto::verify_tls12_signature(message, cert, dss, &self.0)
    }

    fn verify_tls13_signature(
        &self,
        message: &[u8],
        cert: &CertificateDer<'_>,
        dss: &DigitallySignedStruct,
    ) -> Result<HandshakeSignatureValid, rustls::Error> {
        rustls::crypto::verify_tls13_signature(message, cert, dss, &self.0)
    }

    fn supported_verify_schemes(&self) -> Vec<SignatureScheme> {
        self.0.supported_schemes()
    }
}
