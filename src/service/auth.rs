//! Who may call what: bearer tokens from a file, each with a role, checked
//! on every call by a tower layer before the router sees it.
//!
//! Roles nest (`read` < `write` < `admin`), and a method's role follows from
//! its gRPC path alone ([`access`]), so one layer covers every service and
//! needs no decoded message. A path not in the table needs `admin`: a method
//! added later stays closed until someone decides otherwise. Health and
//! reflection are open, since probes and stock tools carry no token.
//!
//! The tokens file keeps SHA-256 hashes, never tokens, so a copy of the file
//! lets nobody in. [`Tokens`] can [`reload`](Tokens::reload) it while the
//! server runs (`motioncost serve` does on SIGHUP); calls already admitted
//! are not affected.

use std::fmt;
use std::future::Future;
use std::path::{Path, PathBuf};
use std::pin::Pin;
use std::str::FromStr;
use std::sync::{Arc, PoisonError, RwLock};
use std::task::{Context, Poll};

use base64::Engine as _;
use subtle::ConstantTimeEq;
use tonic::Status;
use tonic::codegen::http;
use tower::{Layer, Service};

use crate::digest::Digest;

/// What a token lets its holder do; each role includes the ones before it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Role {
    /// Queries, cost maps, getting and listing.
    Read,
    /// Uploads, classes and builds.
    Write,
    /// Deletes.
    Admin,
}

impl Role {
    pub const ALL: [Self; 3] = [Self::Read, Self::Write, Self::Admin];

    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Read => "read",
            Self::Write => "write",
            Self::Admin => "admin",
        }
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Role {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|r| r.as_str() == s)
            .ok_or_else(|| format!("unknown role {s:?} (read, write or admin)"))
    }
}

/// What a call needs before it reaches its handler.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// No token: health checks and reflection.
    Open,
    /// A token of this role or above.
    Needs(Role),
}

/// What the call at `path` (`/package.Service/Method`) needs; a path the
/// table does not list needs `admin`.
#[must_use]
pub fn access(path: &str) -> Access {
    listed(path).unwrap_or(Access::Needs(Role::Admin))
}

fn listed(path: &str) -> Option<Access> {
    if path.starts_with("/grpc.health.v1.Health/") || path.starts_with("/grpc.reflection.") {
        return Some(Access::Open);
    }
    let role = match path.strip_prefix("/motioncost.v1.")? {
        "ClipService/GetClip"
        | "ClipService/ListClips"
        | "GraphService/GetClass"
        | "GraphService/ListClasses"
        | "GraphService/GetGraph"
        | "CostMapService/ComputeCostMap"
        | "QueryService/PathCost"
        | "QueryService/ReachFirst"
        | "QueryService/SelectBehavior" => Role::Read,
        // Validation builds graphs (throwaway ones): as heavy as a build.
        "ClipService/Upload"
        | "GraphService/PutClass"
        | "GraphService/BuildGraph"
        | "GraphService/ValidateClass" => Role::Write,
        "ClipService/DeleteClip" => Role::Admin,
        _ => return None,
    };
    Some(Access::Needs(role))
}

/// One line of the tokens file: `ROLE sha256:HEX [LABEL…]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TokenEntry {
    pub role: Role,
    /// SHA-256 of the token.
    pub hash: Digest,
    /// Whose token it is, for people and logs; may be empty.
    pub label: String,
}

impl TokenEntry {
    /// The entry for `token` (which it does not keep).
    #[must_use]
    pub fn new(role: Role, token: &str, label: &str) -> Self {
        Self { role, hash: Digest::of(token.as_bytes()), label: label.trim().to_string() }
    }
}

impl fmt::Display for TokenEntry {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} sha256:{}", self.role, self.hash)?;
        if !self.label.is_empty() {
            write!(f, " {}", self.label)?;
        }
        Ok(())
    }
}

/// A line of a tokens file that does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("line {line}: {reason}")]
pub struct BadLine {
    /// 1-based.
    pub line: usize,
    pub reason: String,
}

/// Why a tokens file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum TokensError {
    #[error("reading the tokens file {}: {source}", path.display())]
    Read { path: PathBuf, source: std::io::Error },
    #[error("tokens file {}, {bad}", path.display())]
    Parse { path: PathBuf, bad: BadLine },
}

/// The entries of a tokens file's text. Blank lines and lines starting
/// with `#` are skipped; the label is the rest of the line.
///
/// # Errors
/// The first line that is not `ROLE sha256:HEX [LABEL]`, or that repeats
/// an earlier line's token.
pub fn parse_tokens(text: &str) -> Result<Vec<TokenEntry>, BadLine> {
    let mut entries: Vec<(usize, TokenEntry)> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let content = raw.trim();
        if content.is_empty() || content.starts_with('#') {
            continue;
        }
        let bad = |reason: String| BadLine { line, reason };
        let (role, rest) = first_word(content);
        let (hash, label) = first_word(rest);
        if hash.is_empty() {
            return Err(bad("expected `ROLE sha256:HEX [LABEL]`".into()));
        }
        let role = role.parse().map_err(bad)?;
        let hash = hash
            .strip_prefix("sha256:")
            .and_then(Digest::from_hex)
            .ok_or_else(|| bad(format!("{hash:?} is not `sha256:` and 64 hex digits")))?;
        if let Some((earlier, _)) = entries.iter().find(|(_, e)| e.hash == hash) {
            return Err(bad(format!("the same token as line {earlier}")));
        }
        entries.push((line, TokenEntry { role, hash, label: label.to_string() }));
    }
    Ok(entries.into_iter().map(|(_, e)| e).collect())
}

fn first_word(s: &str) -> (&str, &str) {
    s.split_once(char::is_whitespace).map_or((s, ""), |(word, rest)| (word, rest.trim()))
}

/// A fresh token: `mct_` and 32 bytes from the OS's RNG, base64url.
///
/// # Errors
/// The OS has no randomness to give.
pub fn new_token() -> Result<String, getrandom::Error> {
    let mut bytes = [0u8; 32];
    getrandom::fill(&mut bytes)?;
    Ok(format!("mct_{}", base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(bytes)))
}

/// How many tokens of each role a file holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RoleCounts {
    pub read: usize,
    pub write: usize,
    pub admin: usize,
}

impl RoleCounts {
    fn of(entries: &[TokenEntry]) -> Self {
        let count = |role| entries.iter().filter(|e| e.role == role).count();
        Self { read: count(Role::Read), write: count(Role::Write), admin: count(Role::Admin) }
    }

    #[must_use]
    pub fn total(&self) -> usize {
        self.read + self.write + self.admin
    }
}

impl fmt::Display for RoleCounts {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} read, {} write, {} admin", self.read, self.write, self.admin)
    }
}

/// Who is calling: the entry whose token came with the call. The auth
/// layer puts it in the request's extensions.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Caller {
    pub role: Role,
    pub label: String,
}

/// The tokens of one file, shared by every connection and swapped whole
/// on [`reload`](Self::reload).
#[derive(Clone)]
pub struct Tokens {
    path: Arc<Path>,
    // Readers clone the inner Arc and let go at once, so a reload never
    // waits on a call and a call never sees half a file.
    entries: Arc<RwLock<Arc<[TokenEntry]>>>,
}

impl Tokens {
    /// Reads the tokens file at `path`.
    ///
    /// # Errors
    /// The file cannot be read or has a bad line.
    pub fn load(path: impl Into<PathBuf>) -> Result<Self, TokensError> {
        let path: Arc<Path> = path.into().into();
        let entries = read(&path)?;
        Ok(Self { path, entries: Arc::new(RwLock::new(entries.into())) })
    }

    /// Reads the file again and swaps in its tokens.
    ///
    /// # Errors
    /// As [`load`](Self::load); the tokens in use stay as they were.
    pub fn reload(&self) -> Result<RoleCounts, TokensError> {
        let entries = read(&self.path)?;
        let counts = RoleCounts::of(&entries);
        *self.entries.write().unwrap_or_else(PoisonError::into_inner) = entries.into();
        Ok(counts)
    }

    #[must_use]
    pub fn path(&self) -> &Path {
        &self.path
    }

    #[must_use]
    pub fn counts(&self) -> RoleCounts {
        RoleCounts::of(&self.current())
    }

    /// Who holds `token`, if anyone. Every stored hash is compared in
    /// constant time, so the answer's timing tells nothing of the hashes.
    #[must_use]
    pub fn check(&self, token: &str) -> Option<Caller> {
        let presented = Digest::of(token.as_bytes());
        let entries = self.current();
        let mut found = None;
        for entry in entries.iter() {
            if bool::from(entry.hash.0.ct_eq(&presented.0)) {
                found = Some(Caller { role: entry.role, label: entry.label.clone() });
            }
        }
        found
    }

    fn current(&self) -> Arc<[TokenEntry]> {
        Arc::clone(&self.entries.read().unwrap_or_else(PoisonError::into_inner))
    }
}

impl fmt::Debug for Tokens {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Tokens({}: {})", self.path.display(), self.counts())
    }
}

fn read(path: &Path) -> Result<Vec<TokenEntry>, TokensError> {
    let text = std::fs::read_to_string(path)
        .map_err(|source| TokensError::Read { path: path.to_path_buf(), source })?;
    parse_tokens(&text).map_err(|bad| TokensError::Parse { path: path.to_path_buf(), bad })
}

/// Why the auth layer turned a call away.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refused {
    #[error("{path} needs a {needed} token, sent as `authorization: Bearer TOKEN`")]
    NoToken { path: String, needed: Role },
    #[error("the bearer token is not known to this server")]
    UnknownToken,
    #[error("{path} needs the {needed} role; this token has {has}")]
    Role { path: String, needed: Role, has: Role },
}

/// Who a call's headers say is calling (none for an open method).
///
/// # Errors
/// No bearer token, one the file does not hold, or one whose role is
/// below the one `path` needs.
pub fn authorize(
    tokens: &Tokens,
    path: &str,
    headers: &http::HeaderMap,
) -> Result<Option<Caller>, Refused> {
    let Access::Needs(needed) = access(path) else {
        return Ok(None);
    };
    let Some(token) = bearer(headers) else {
        return Err(Refused::NoToken { path: path.into(), needed });
    };
    let caller = tokens.check(token).ok_or(Refused::UnknownToken)?;
    if caller.role < needed {
        return Err(Refused::Role { path: path.into(), needed, has: caller.role });
    }
    Ok(Some(caller))
}

/// The token of an `authorization: Bearer TOKEN` header (the scheme in any
/// case, as HTTP allows).
fn bearer(headers: &http::HeaderMap) -> Option<&str> {
    let value = headers.get(http::header::AUTHORIZATION)?.to_str().ok()?;
    let (scheme, token) = value.split_once(' ')?;
    let token = token.trim();
    (scheme.eq_ignore_ascii_case("bearer") && !token.is_empty()).then_some(token)
}

/// Checks every call against [`Tokens`]; with none, lets every call by.
#[derive(Debug, Clone, Default)]
pub struct AuthLayer {
    tokens: Option<Tokens>,
}

impl AuthLayer {
    #[must_use]
    pub fn new(tokens: Option<Tokens>) -> Self {
        Self { tokens }
    }
}

impl<S> Layer<S> for AuthLayer {
    type Service = Auth<S>;

    fn layer(&self, inner: S) -> Self::Service {
        Auth { inner, tokens: self.tokens.clone() }
    }
}

/// The service [`AuthLayer`] makes: a refused call is answered here with
/// its status and never reaches `S`.
#[derive(Debug, Clone)]
pub struct Auth<S> {
    inner: S,
    tokens: Option<Tokens>,
}

impl<S, B, ResBody> Service<http::Request<B>> for Auth<S>
where
    S: Service<http::Request<B>, Response = http::Response<ResBody>> + Clone + Send + 'static,
    S::Future: Send,
    B: Send + 'static,
    ResBody: Default,
{
    type Response = S::Response;
    type Error = S::Error;
    type Future = Pin<Box<dyn Future<Output = Result<Self::Response, Self::Error>> + Send>>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, mut request: http::Request<B>) -> Self::Future {
        // The service polled ready serves this call; its clone waits for
        // the next poll_ready (tower's rule for calls made in a future).
        let clone = self.inner.clone();
        let mut inner = std::mem::replace(&mut self.inner, clone);
        let tokens = self.tokens.clone();
        // The check runs inside the future because tonic enters the call's
        // span only while polling it: refusals and the role land in it.
        Box::pin(async move {
            if let Some(tokens) = tokens {
                match authorize(&tokens, request.uri().path(), request.headers()) {
                    Ok(None) => {}
                    Ok(Some(caller)) => {
                        let span = tracing::Span::current();
                        span.record("role", caller.role.as_str());
                        span.record("caller", caller.label.as_str());
                        request.extensions_mut().insert(caller);
                    }
                    Err(refused) => {
                        tracing::info!(reason = %refused, "refused");
                        return Ok(Status::from(refused).into_http());
                    }
                }
            }
            inner.call(request).await
        })
    }
}

#[cfg(test)]
mod tests {
    use prost::Message as _;

    use super::*;

    const HASH: &str = "sha256:9f86d081884c7d659a2feaa0c55ad015a3bf4f1b2b0b822cd15d6c15b0f00a08";

    #[test]
    fn parses_roles_hashes_labels_comments_and_blanks() {
        let text = format!("# who may call\n\nread {HASH}\n  admin\t{}  ops team  \n", &HASH);
        let err = parse_tokens(&text).unwrap_err();
        assert_eq!(err, BadLine { line: 4, reason: "the same token as line 3".into() });
        let other = format!("sha256:{}", Digest::of(b"other").hex());
        let text = format!("# who may call\n\nread {HASH}\n  admin\t{other}  ops team  \n");
        let entries = parse_tokens(&text).unwrap();
        assert_eq!(entries.len(), 2);
        assert_eq!(entries[0], TokenEntry::new(Role::Read, "test", ""));
        assert_eq!(entries[1].role, Role::Admin);
        assert_eq!(entries[1].label, "ops team");
    }

    #[test]
    fn bad_lines_are_named() {
        let cases = [
            ("read\n", 1, "expected `ROLE sha256:HEX [LABEL]`"),
            ("\nroot sha256:00\n", 2, "unknown role \"root\" (read, write or admin)"),
            ("write sha256:abc\n", 1, "\"sha256:abc\" is not `sha256:` and 64 hex digits"),
            ("write 9f86d081\n", 1, "\"9f86d081\" is not `sha256:` and 64 hex digits"),
        ];
        for (text, line, reason) in cases {
            assert_eq!(
                parse_tokens(text),
                Err(BadLine { line, reason: reason.into() }),
                "{text:?}"
            );
        }
    }

    #[test]
    fn an_entry_line_parses_back_without_the_token() {
        let token = new_token().unwrap();
        assert!(token.starts_with("mct_") && token.len() == 4 + 43, "{token}");
        assert_ne!(token, new_token().unwrap());
        let entry = TokenEntry::new(Role::Write, &token, " sim rig 3 ");
        let line = entry.to_string();
        assert!(!line.contains(&token[4..]), "{line}");
        assert_eq!(parse_tokens(&line).unwrap(), vec![entry]);
    }

    #[test]
    fn reload_swaps_tokens_and_keeps_them_on_a_bad_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tokens");
        std::fs::write(&path, format!("{}\n", TokenEntry::new(Role::Read, "old", "a"))).unwrap();
        let tokens = Tokens::load(&path).unwrap();
        assert_eq!(tokens.check("old"), Some(Caller { role: Role::Read, label: "a".into() }));
        assert_eq!(tokens.check("new"), None);

        std::fs::write(&path, format!("{}\n", TokenEntry::new(Role::Admin, "new", ""))).unwrap();
        let counts = tokens.reload().unwrap();
        assert_eq!(counts, RoleCounts { read: 0, write: 0, admin: 1 });
        assert_eq!(tokens.check("old"), None);
        assert_eq!(tokens.check("new").map(|c| c.role), Some(Role::Admin));

        std::fs::write(&path, "admin sha256:nothex\n").unwrap();
        let err = tokens.reload().unwrap_err();
        assert!(
            err.to_string()
                .ends_with("line 1: \"sha256:nothex\" is not `sha256:` and 64 hex digits"),
            "{err}"
        );
        assert_eq!(tokens.check("new").map(|c| c.role), Some(Role::Admin), "the old tokens stay");
    }

    #[test]
    fn methods_need_their_roles() {
        let cases = [
            ("/motioncost.v1.QueryService/PathCost", Access::Needs(Role::Read)),
            ("/motioncost.v1.CostMapService/ComputeCostMap", Access::Needs(Role::Read)),
            ("/motioncost.v1.ClipService/ListClips", Access::Needs(Role::Read)),
            ("/motioncost.v1.ClipService/Upload", Access::Needs(Role::Write)),
            ("/motioncost.v1.GraphService/BuildGraph", Access::Needs(Role::Write)),
            ("/motioncost.v1.GraphService/ValidateClass", Access::Needs(Role::Write)),
            ("/motioncost.v1.ClipService/DeleteClip", Access::Needs(Role::Admin)),
            ("/motioncost.v1.GraphService/DeleteClass", Access::Needs(Role::Admin)),
            ("/motioncost.v1.ClipService/Upload/x", Access::Needs(Role::Admin)),
            ("/other.Service/Get", Access::Needs(Role::Admin)),
            ("/grpc.health.v1.Health/Check", Access::Open),
            ("/grpc.reflection.v1.ServerReflection/ServerReflectionInfo", Access::Open),
            ("/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo", Access::Open),
        ];
        for (path, expected) in cases {
            assert_eq!(access(path), expected, "{path}");
        }
    }

    /// A method added to the proto must be given its role on purpose.
    #[test]
    fn every_method_of_the_proto_is_listed() {
        let set = prost_types::FileDescriptorSet::decode(crate::service::pb::FILE_DESCRIPTOR_SET)
            .unwrap();
        let mut methods = 0;
        for file in &set.file {
            for service in &file.service {
                for method in &service.method {
                    let path = format!("/{}.{}/{}", file.package(), service.name(), method.name());
                    assert!(listed(&path).is_some(), "{path} is not in the role table");
                    methods += 1;
                }
            }
        }
        assert_eq!(methods, 14);
    }

    #[test]
    fn bearer_headers() {
        let headers = |value: &str| {
            let mut h = http::HeaderMap::new();
            h.insert(http::header::AUTHORIZATION, value.parse().unwrap());
            h
        };
        assert_eq!(bearer(&headers("Bearer mct_x")), Some("mct_x"));
        assert_eq!(bearer(&headers("bearer  mct_x ")), Some("mct_x"));
        assert_eq!(bearer(&headers("Basic mct_x")), None);
        assert_eq!(bearer(&headers("Bearer ")), None);
        assert_eq!(bearer(&headers("mct_x")), None);
        assert_eq!(bearer(&http::HeaderMap::new()), None);
    }
}
