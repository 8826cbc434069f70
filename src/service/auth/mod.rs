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
use std::pin::Pin;
use std::str::FromStr;
use std::task::{Context, Poll};

use tonic::Status;
use tonic::codegen::http;
use tower::{Layer, Service};

mod tokens;

pub use tokens::{BadLine, RoleCounts, TokenEntry, Tokens, TokensError, new_token, parse_tokens};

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
        | "QueryService/SelectBehavior"
        | "WorldService/GetWorld"
        | "WorldService/ListWorlds"
        | "EntityService/ListEntities"
        | "EntityService/WatchEntities" => Role::Read,
        // Validation builds graphs (throwaway ones): as heavy as a build.
        "ClipService/Upload"
        | "GraphService/PutClass"
        | "GraphService/BuildGraph"
        | "GraphService/ValidateClass"
        | "WorldService/PutWorld" => Role::Write,
        "ClipService/DeleteClip" | "WorldService/DeleteWorld" => Role::Admin,
        _ => return None,
    };
    Some(Access::Needs(role))
}

/// Who is calling: the entry whose token came with the call. The auth
/// layer puts it in the request's extensions.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Caller {
    pub role: Role,
    pub label: String,
    /// The token's SHA-256: the caller's identity for the limits per
    /// caller (labels may repeat or be empty).
    pub token: crate::digest::Digest,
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

    pub(super) const HASH: &str =
        "sha256:9f86d081884c7d659a2feaa0c55ad015a3bf4f1b2b0b822cd15d6c15b0f00a08";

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
            ("/motioncost.v1.WorldService/GetWorld", Access::Needs(Role::Read)),
            ("/motioncost.v1.WorldService/ListWorlds", Access::Needs(Role::Read)),
            ("/motioncost.v1.WorldService/PutWorld", Access::Needs(Role::Write)),
            ("/motioncost.v1.WorldService/DeleteWorld", Access::Needs(Role::Admin)),
            ("/motioncost.v1.EntityService/ListEntities", Access::Needs(Role::Read)),
            ("/motioncost.v1.EntityService/WatchEntities", Access::Needs(Role::Read)),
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
        assert_eq!(methods, 20);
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
