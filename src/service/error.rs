//! The service's errors and the one place they become gRPC statuses.
//!
//! Handlers return [`ServiceError`]: a request that is wrong before the
//! library sees it (a missing field, an unknown class), or any library
//! error. Both sort into the crate's [`ErrorKind`], which maps to a status
//! code here and nowhere else; INVALID_ARGUMENT carries the field at fault
//! as a `google.rpc.BadRequest` violation. The auth layer's refusals
//! become UNAUTHENTICATED or PERMISSION_DENIED here too.

use tonic::{Code, Status};
use tonic_types::{ErrorDetails, StatusExt};

use super::account::CallerId;
use super::auth::Refused;
use crate::control::Interrupted;
use crate::costmap::CostMapError;
use crate::error::{Error, ErrorKind};
use crate::limit::LimitExceeded;
use crate::store::StoreError;

/// Why a call failed.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// A request field is missing or out of range.
    #[error("{field}: {reason}")]
    Invalid { field: String, reason: String },
    #[error("{what} {name:?} not found")]
    NotFound { what: &'static str, name: String },
    /// The class exists but its current version has no built graph.
    #[error("class {class:?} version {version} is not built; call BuildGraph")]
    NotBuilt { class: String, version: u64 },
    /// Every worker is busy and the queue behind them is full.
    #[error(
        "the server is at capacity ({threads} heavy jobs running and {queued} waiting); retry later"
    )]
    Overloaded { threads: usize, queued: usize },
    /// One caller already holds as many places in the work pool as one
    /// caller may, so that it cannot crowd the others out.
    #[error(
        "{caller} already has {limit} heavy jobs running or waiting, the limit \
         max_heavy_per_caller (--max-heavy-per-caller); retry when one ends"
    )]
    CallerBusy { caller: CallerId, limit: usize },
    /// The request's maps cost more work than one request may spend.
    #[error(
        "the request's work is {spent} units, over the limit max_request_work = {limit} \
         (--max-request-work; a unit is about one state the exact search expands); ask for \
         fewer or smaller maps"
    )]
    OverBudget { limit: u64, spent: u64 },
    /// The call's deadline, or one of the server's timeouts, passed.
    #[error("{0}")]
    TimedOut(String),
    /// The server is shutting down or the work pool went away.
    #[error("unavailable: {0}")]
    Unavailable(String),
    /// A bug: work that panicked, data that cannot be encoded. Never worth
    /// a retry, so never UNAVAILABLE.
    #[error("internal error: {0}")]
    Internal(String),
    /// A DIS entity id the gateway does not hold.
    #[error(transparent)]
    Entity(#[from] crate::dis::Missing),
    #[error(transparent)]
    Core(#[from] Error),
    /// The error of work several callers shared (single flight).
    #[error(transparent)]
    Shared(std::sync::Arc<ServiceError>),
}

pub type ServiceResult<T> = Result<T, ServiceError>;

/// Where a map's request came from in the message, so that an error the
/// core names by its own field (`behavior`, `current`, `grid.cells`) names
/// the message's instead (`queries[2].model.behavior`, `agent.current`).
#[derive(Debug, Clone, Copy)]
pub struct Places<'a> {
    /// The field that named the behavior.
    pub behavior: &'a str,
    /// The field that gave the current motion.
    pub current: &'a str,
    /// The map options the rest came from.
    pub options: &'a str,
}

impl Places<'_> {
    fn of(&self, core: &str) -> String {
        let (head, rest) = core.split_once('.').map_or((core, ""), |(h, r)| (h, r));
        let joined =
            |base: &str| if rest.is_empty() { base.to_string() } else { format!("{base}.{rest}") };
        match head {
            "behavior" => joined(self.behavior),
            "current" => joined(self.current),
            _ => format!("{}.{core}", self.options),
        }
    }
}

impl ServiceError {
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Invalid { field: field.into(), reason: reason.into() }
    }

    /// This error of a map's request, its field named where `places` says
    /// the request's parts are (also when the map's computation, shared
    /// with other callers, found it); any other error unchanged.
    #[must_use]
    pub fn placed(self, places: &Places<'_>) -> Self {
        let core = match &self {
            Self::Core(e) => Some(e),
            Self::Shared(shared) => match &**shared {
                Self::Core(e) => Some(e),
                _ => None,
            },
            _ => None,
        };
        let renamed = match core {
            Some(Error::CostMap(CostMapError::InvalidParameter { field, reason })) => {
                Some(Self::invalid(places.of(field), reason.clone()))
            }
            Some(Error::CostMap(e @ CostMapError::UnknownBehavior { .. })) => {
                Some(Self::invalid(places.behavior, e.to_string()))
            }
            _ => None,
        };
        renamed.unwrap_or(self)
    }

    fn kind(&self) -> Option<ErrorKind> {
        match self {
            Self::Invalid { .. } => Some(ErrorKind::InvalidArgument),
            Self::NotFound { .. } | Self::Entity(_) => Some(ErrorKind::NotFound),
            Self::NotBuilt { .. } => Some(ErrorKind::FailedPrecondition),
            Self::Overloaded { .. } | Self::CallerBusy { .. } | Self::OverBudget { .. } => {
                Some(ErrorKind::ResourceExhausted)
            }
            Self::TimedOut(_) => Some(ErrorKind::DeadlineExceeded),
            Self::Unavailable(_) => None,
            Self::Internal(_) => Some(ErrorKind::Internal),
            Self::Core(e) => Some(e.kind()),
            Self::Shared(e) => e.kind(),
        }
    }

    /// Why the work behind this error stopped early, if that is what it
    /// is (a single flight's error included).
    pub fn interruption(&self) -> Option<Interrupted> {
        match self {
            Self::Core(e) => e.interruption(),
            Self::Shared(e) => e.interruption(),
            _ => None,
        }
    }

    fn field(&self) -> Option<&str> {
        match self {
            Self::Invalid { field, .. } => Some(field),
            Self::Core(e) => e.field(),
            Self::Shared(e) => e.field(),
            _ => None,
        }
    }
}

impl From<StoreError> for ServiceError {
    fn from(e: StoreError) -> Self {
        Self::Core(e.into())
    }
}

impl From<LimitExceeded> for ServiceError {
    fn from(e: LimitExceeded) -> Self {
        Self::Core(e.into())
    }
}

impl From<ServiceError> for Status {
    fn from(e: ServiceError) -> Self {
        let code = match e.kind() {
            Some(ErrorKind::InvalidArgument) => Code::InvalidArgument,
            Some(ErrorKind::NotFound) => Code::NotFound,
            Some(ErrorKind::FailedPrecondition) => Code::FailedPrecondition,
            Some(ErrorKind::ResourceExhausted) => Code::ResourceExhausted,
            Some(ErrorKind::Cancelled) => Code::Cancelled,
            Some(ErrorKind::DeadlineExceeded) => Code::DeadlineExceeded,
            Some(ErrorKind::Internal) => Code::Internal,
            Some(ErrorKind::Unavailable) | None => Code::Unavailable,
        };
        let message = e.to_string();
        if code == Code::Internal {
            tracing::error!(error = %message, "internal error");
        }
        match (code, e.field()) {
            (Code::InvalidArgument, field) => {
                let details =
                    ErrorDetails::with_bad_request_violation(field.unwrap_or("request"), &message);
                Status::with_error_details(code, message, details)
            }
            _ => Status::new(code, message),
        }
    }
}

impl From<Refused> for Status {
    fn from(e: Refused) -> Self {
        let code = match e {
            Refused::NoToken { .. } | Refused::UnknownToken => Code::Unauthenticated,
            Refused::Role { .. } => Code::PermissionDenied,
        };
        Status::new(code, e.to_string())
    }
}
