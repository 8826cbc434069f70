//! The crate's one error type. Each layer has its own error enum (what a
//! parser, a build or a cost map can get wrong); [`Error`] holds any of
//! them, and [`Error::kind`] sorts them into the few kinds a caller acts
//! on. A server maps kinds to statuses in one place; the CLI prints the
//! message.

use crate::control::Interrupted;
use crate::costmap::embed::QueryError;
use crate::costmap::render::RenderError;
use crate::costmap::unroll::CostMapError;
use crate::graph::build::BuildError;
use crate::graph::distance::DistanceError;
use crate::graph::edit::EditError;
use crate::graph::format::FormatError;
use crate::limit::LimitExceeded;
use crate::mocap::{ParseError, ParseErrorKind};
use crate::store::StoreError;
use crate::validation::ValidationError;
use crate::world::WorldError;

/// What a caller can do about an error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ErrorKind {
    /// The request or upload is wrong; [`Error::field`] says where.
    InvalidArgument,
    /// Something the request names does not exist.
    NotFound,
    /// The request is well formed but the data cannot answer it (a graph
    /// with no transitions, a behavior with no cycle).
    FailedPrecondition,
    /// A configured limit was hit.
    ResourceExhausted,
    Cancelled,
    DeadlineExceeded,
    /// A bug or an environment failure, not the caller's doing.
    Internal,
    /// Something the crate depends on (the store's database server) cannot
    /// be reached now; the same request may succeed later.
    Unavailable,
}

/// Any error of the crate.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    #[error(transparent)]
    Parse(#[from] ParseError),
    #[error(transparent)]
    Build(#[from] BuildError),
    #[error(transparent)]
    Format(#[from] FormatError),
    #[error(transparent)]
    Edit(#[from] EditError),
    #[error(transparent)]
    CostMap(#[from] CostMapError),
    #[error(transparent)]
    Query(#[from] QueryError),
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error(transparent)]
    Limit(#[from] LimitExceeded),
    #[error(transparent)]
    Interrupted(#[from] Interrupted),
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error(transparent)]
    Validation(#[from] ValidationError),
    #[error(transparent)]
    World(#[from] WorldError),
}

impl Error {
    /// The kind of failure.
    #[must_use]
    pub fn kind(&self) -> ErrorKind {
        use ErrorKind as K;
        match self {
            Error::Parse(e) => match &e.kind {
                ParseErrorKind::Limit(_) => K::ResourceExhausted,
                ParseErrorKind::Io(_) => K::Internal,
                _ => K::InvalidArgument,
            },
            Error::Build(e) => build_kind(e),
            Error::Format(_) | Error::Edit(_) | Error::Query(_) => K::InvalidArgument,
            Error::CostMap(e) => cost_map_kind(e),
            Error::Render(e) => match e {
                RenderError::TooLarge { .. } => K::ResourceExhausted,
                RenderError::Png(_) => K::Internal,
                _ => K::InvalidArgument,
            },
            Error::Limit(_) => K::ResourceExhausted,
            Error::Interrupted(i) => interrupted(*i),
            Error::Store(e) => match e {
                StoreError::NotFound { .. } | StoreError::UnknownClip { .. } => K::NotFound,
                StoreError::InUse { .. } => K::FailedPrecondition,
                StoreError::Corrupt { .. } | StoreError::Database(_) => K::Internal,
                StoreError::Unavailable(_) => K::Unavailable,
            },
            Error::Validation(e) => match e {
                ValidationError::InvalidParameter { .. } => K::InvalidArgument,
                ValidationError::Build(e) => build_kind(e),
                ValidationError::CostMap(e) => cost_map_kind(e),
                ValidationError::Interrupted(i) => interrupted(*i),
            },
            Error::World(e) => match e {
                WorldError::Limit { .. } => K::ResourceExhausted,
                WorldError::Invalid { .. } | WorldError::File { .. } => K::InvalidArgument,
            },
        }
    }

    /// Why the work stopped early, when that is the error: cancelled, past
    /// its deadline or over its budget, in whichever layer it stopped.
    #[must_use]
    pub fn interruption(&self) -> Option<Interrupted> {
        match self {
            Error::Interrupted(i)
            | Error::CostMap(CostMapError::Interrupted(i))
            | Error::Validation(
                ValidationError::Interrupted(i)
                | ValidationError::CostMap(CostMapError::Interrupted(i)),
            ) => Some(*i),
            Error::Build(e) | Error::Validation(ValidationError::Build(e)) => match e {
                BuildError::Interrupted(i)
                | BuildError::Distance(DistanceError::Interrupted(i)) => Some(*i),
                _ => None,
            },
            _ => None,
        }
    }

    /// The request field or upload part at fault, where there is one
    /// (`grid.cells_x`, `fps`, `environment.obstacles[2]`).
    #[must_use]
    pub fn field(&self) -> Option<&str> {
        match self {
            Error::Build(e) | Error::Validation(ValidationError::Build(e)) => build_field(e),
            Error::CostMap(e) | Error::Validation(ValidationError::CostMap(e)) => cost_map_field(e),
            Error::Validation(ValidationError::InvalidParameter { field, .. }) => Some(field),
            Error::Parse(e) => e.file.as_deref(),
            Error::World(e) => e.field(),
            _ => None,
        }
    }
}

fn build_kind(e: &BuildError) -> ErrorKind {
    match e {
        BuildError::Limit(_) => ErrorKind::ResourceExhausted,
        BuildError::Interrupted(i) => interrupted(*i),
        BuildError::Distance(d) => distance_kind(d),
        BuildError::Empty => ErrorKind::FailedPrecondition,
        _ => ErrorKind::InvalidArgument,
    }
}

fn cost_map_kind(e: &CostMapError) -> ErrorKind {
    match e {
        CostMapError::Limit(_) => ErrorKind::ResourceExhausted,
        CostMapError::Interrupted(i) => interrupted(*i),
        CostMapError::EmptyBehavior(_) => ErrorKind::FailedPrecondition,
        CostMapError::InvalidGraph { .. } => ErrorKind::Internal,
        _ => ErrorKind::InvalidArgument,
    }
}

fn build_field(e: &BuildError) -> Option<&str> {
    match e {
        BuildError::InvalidParameter { field, .. } => Some(field),
        BuildError::Mirror { .. } => Some("mirror"),
        _ => None,
    }
}

fn cost_map_field(e: &CostMapError) -> Option<&str> {
    match e {
        CostMapError::InvalidParameter { field, .. } => Some(field),
        CostMapError::UnknownBehavior { .. } | CostMapError::EmptyBehavior(_) => Some("behavior"),
        _ => None,
    }
}

fn interrupted(i: Interrupted) -> ErrorKind {
    match i {
        Interrupted::Cancelled => ErrorKind::Cancelled,
        Interrupted::DeadlineExceeded => ErrorKind::DeadlineExceeded,
        Interrupted::OverBudget => ErrorKind::ResourceExhausted,
    }
}

fn distance_kind(e: &DistanceError) -> ErrorKind {
    match e {
        DistanceError::Interrupted(i) => interrupted(*i),
        DistanceError::NotFinite { .. } => ErrorKind::InvalidArgument,
        _ => ErrorKind::Internal,
    }
}

/// A `Result` with the crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
