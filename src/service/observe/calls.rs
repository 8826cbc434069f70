//! Every call, seen from in front of the services: its request id, its
//! tracing span, and the gRPC metrics `grpc_server_started_total`,
//! `grpc_server_handled_total` and `grpc_server_handling_seconds`.
//!
//! A call ends with its response body, not its response headers: a stream
//! is counted when its trailers go out, with the code they carry. A call
//! whose body is dropped before it ends (the client cancelled or went
//! away) counts as CANCELLED. Errors sent before any message are
//! "trailers-only" responses, whose code is in the headers.

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll, ready};
use std::time::Instant;

use http::{HeaderMap, HeaderValue, Request, Response};
use http_body::{Body, Frame, SizeHint};
use tonic::Code;
use tonic::transport::server::{TcpConnectInfo, TlsConnectInfo};
use tower::{Layer, Service};
use tracing::Span;

use super::methods::{Method, Methods};
use super::{HANDLED, HANDLING_SECONDS, STARTED};

/// The header a call's id travels in, both ways.
pub const REQUEST_ID: &str = "x-request-id";
/// The longest request id taken from a caller.
const MAX_ID_LEN: usize = 128;

/// Observes every call of the services it wraps.
#[derive(Debug, Clone)]
pub struct ObserveLayer {
    methods: Arc<Methods>,
}

impl ObserveLayer {
    pub fn new(methods: Methods) -> Self {
        Self { methods: Arc::new(methods) }
    }
}

impl<S> Layer<S> for ObserveLayer {
    type Service = Observe<S>;

    fn layer(&self, inner: S) -> Observe<S> {
        Observe { inner, methods: Arc::clone(&self.methods) }
    }
}

#[derive(Debug, Clone)]
pub struct Observe<S> {
    inner: S,
    methods: Arc<Methods>,
}

impl<S, ReqBody, ResBody> Service<Request<ReqBody>> for Observe<S>
where
    S: Service<Request<ReqBody>, Response = Response<ResBody>>,
{
    type Response = Response<ObservedBody<ResBody>>;
    type Error = S::Error;
    type Future = ObservedFuture<S::Future>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, request: Request<ReqBody>) -> Self::Future {
        let id = request_id(request.headers());
        let extensions = request.extensions();
        let peer = extensions
            .get::<TcpConnectInfo>()
            .or_else(|| extensions.get::<TlsConnectInfo<TcpConnectInfo>>().map(|t| t.get_ref()))
            .and_then(TcpConnectInfo::remote_addr)
            .map(|a| a.to_string())
            .unwrap_or_default();
        let span = tracing::info_span!(
            "rpc",
            method = %request.uri().path(),
            peer = %peer,
            request_id = %id.to_str().unwrap_or_default(),
            // Auth fills in who called; the end of the call, its code.
            role = tracing::field::Empty,
            caller = tracing::field::Empty,
            code = tracing::field::Empty,
        );
        let call = Call::start(self.methods.find(request.uri().path()).clone(), span);
        let inner = call.span.in_scope(|| self.inner.call(request));
        ObservedFuture { inner, call: Some(call), id }
    }
}

/// The caller's `x-request-id` when it is a sensible one (1 to 128
/// printable ASCII characters), else a fresh random 128-bit hex id.
fn request_id(headers: &HeaderMap) -> HeaderValue {
    let given = headers.get(REQUEST_ID).filter(|v| {
        let bytes = v.as_bytes();
        (1..=MAX_ID_LEN).contains(&bytes.len()) && bytes.iter().all(u8::is_ascii_graphic)
    });
    match given {
        Some(id) => id.clone(),
        None => HeaderValue::try_from(format!("{:032x}", rand::random::<u128>()))
            .expect("hex digits make a valid header value"),
    }
}

/// A call in progress; it is counted as handled exactly once, when
/// [`Call::finish`] is first called or, failing that, when it is dropped.
struct Call {
    method: Method,
    started: Instant,
    span: Span,
    finished: bool,
}

impl Call {
    fn start(method: Method, span: Span) -> Self {
        metrics::counter!(
            STARTED,
            "grpc_service" => Arc::clone(&method.service),
            "grpc_method" => Arc::clone(&method.name),
            "grpc_type" => method.kind,
        )
        .increment(1);
        Self { method, started: Instant::now(), span, finished: false }
    }

    fn finish(&mut self, code: Code) {
        if std::mem::replace(&mut self.finished, true) {
            return;
        }
        let code = code_name(code);
        self.span.record("code", tracing::field::display(code));
        let Method { service, name, kind } = &self.method;
        metrics::counter!(
            HANDLED,
            "grpc_service" => Arc::clone(service),
            "grpc_method" => Arc::clone(name),
            "grpc_code" => code,
        )
        .increment(1);
        metrics::histogram!(
            HANDLING_SECONDS,
            "grpc_service" => Arc::clone(service),
            "grpc_method" => Arc::clone(name),
            "grpc_type" => *kind,
        )
        .record(self.started.elapsed());
    }
}

impl Drop for Call {
    fn drop(&mut self) {
        self.finish(Code::Cancelled);
    }
}

/// The code a `grpc-status` in `headers` (or trailers) names, if any.
fn status_in(headers: &HeaderMap) -> Option<Code> {
    headers.get("grpc-status").map(|v| Code::from_bytes(v.as_bytes()))
}

pin_project_lite::pin_project! {
    /// The response on its way: it gains the request id, and its body
    /// carries the call on to its end.
    pub struct ObservedFuture<F> {
        #[pin]
        inner: F,
        call: Option<Call>,
        id: HeaderValue,
    }
}

impl<F, B, E> Future for ObservedFuture<F>
where
    F: Future<Output = Result<Response<B>, E>>,
{
    type Output = Result<Response<ObservedBody<B>>, E>;

    fn poll(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Self::Output> {
        let this = self.project();
        let result = {
            let _entered = this.call.as_ref().map(|c| c.span.enter());
            ready!(this.inner.poll(cx))
        };
        let mut call = this.call.take().expect("ObservedFuture polled after it completed");
        Poll::Ready(match result {
            Ok(mut response) => {
                response.headers_mut().insert(REQUEST_ID, this.id.clone());
                // Trailers-only: the code is final now, and the server may
                // drop the empty body without polling it.
                if let Some(code) = status_in(response.headers()) {
                    call.finish(code);
                }
                Ok(response.map(|inner| ObservedBody { inner, call }))
            }
            Err(e) => {
                call.finish(Code::Unknown);
                Err(e)
            }
        })
    }
}

pin_project_lite::pin_project! {
    /// A response body that finishes its call when the trailers go out.
    pub struct ObservedBody<B> {
        #[pin]
        inner: B,
        call: Call,
    }
}

impl<B: Body> Body for ObservedBody<B> {
    type Data = B::Data;
    type Error = B::Error;

    fn poll_frame(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Self::Data>, Self::Error>>> {
        let this = self.project();
        let frame = {
            let _entered = this.call.span.enter();
            ready!(this.inner.poll_frame(cx))
        };
        match &frame {
            Some(Ok(frame)) => {
                if let Some(trailers) = frame.trailers_ref() {
                    this.call.finish(status_in(trailers).unwrap_or(Code::Unknown));
                }
            }
            // The server resets the stream; clients report INTERNAL.
            Some(Err(_)) => this.call.finish(Code::Internal),
            // Ended with no status anywhere: clients report UNKNOWN.
            None => this.call.finish(Code::Unknown),
        }
        Poll::Ready(frame)
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.inner.size_hint()
    }
}

/// The code as the gRPC spec spells it.
fn code_name(code: Code) -> &'static str {
    match code {
        Code::Ok => "OK",
        Code::Cancelled => "CANCELLED",
        Code::Unknown => "UNKNOWN",
        Code::InvalidArgument => "INVALID_ARGUMENT",
        Code::DeadlineExceeded => "DEADLINE_EXCEEDED",
        Code::NotFound => "NOT_FOUND",
        Code::AlreadyExists => "ALREADY_EXISTS",
        Code::PermissionDenied => "PERMISSION_DENIED",
        Code::ResourceExhausted => "RESOURCE_EXHAUSTED",
        Code::FailedPrecondition => "FAILED_PRECONDITION",
        Code::Aborted => "ABORTED",
        Code::OutOfRange => "OUT_OF_RANGE",
        Code::Unimplemented => "UNIMPLEMENTED",
        Code::Internal => "INTERNAL",
        Code::Unavailable => "UNAVAILABLE",
        Code::DataLoss => "DATA_LOSS",
        Code::Unauthenticated => "UNAUTHENTICATED",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id_for(given: &str) -> String {
        let mut headers = HeaderMap::new();
        headers.insert(REQUEST_ID, HeaderValue::from_str(given).unwrap());
        request_id(&headers).to_str().unwrap().to_string()
    }

    #[test]
    fn a_sensible_request_id_is_kept_and_any_other_replaced() {
        assert_eq!(id_for("abc-123"), "abc-123");
        assert_eq!(id_for(&"x".repeat(128)), "x".repeat(128));
        for bad in ["", "has space", &"x".repeat(129)] {
            let made = id_for(bad);
            assert_eq!(made.len(), 32, "{bad:?} gave {made:?}");
            assert!(made.bytes().all(|b| b.is_ascii_hexdigit()));
        }
        let (a, b) = (request_id(&HeaderMap::new()), request_id(&HeaderMap::new()));
        assert_ne!(a, b, "made ids are random");
    }
}
