//! What reading a world can get wrong, and where: every error names the
//! field (or the file's part) at fault, and a bound names its limit and
//! value, so that the caller can fix the input or ask for a higher limit.

use crate::limit::LimitExceeded;

/// Why a world cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorldError {
    /// A value is wrong: not finite, too few vertices, a threshold out of
    /// range, an image cut short.
    #[error("{field}: {reason}")]
    Invalid { field: String, reason: String },
    /// The world is bigger than its limits allow (counted before anything
    /// is allocated for it).
    #[error("{field}: {source}")]
    Limit {
        field: String,
        #[source]
        source: LimitExceeded,
    },
    /// A file of a local world could not be read.
    #[error("{path}: {reason}")]
    File { path: String, reason: String },
}

impl WorldError {
    pub(crate) fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Invalid { field: field.into(), reason: reason.into() }
    }

    /// `Err` naming `field` when `value > max` of `limit`.
    pub(crate) fn check(
        limit: &'static str,
        field: &str,
        what: &str,
        value: u64,
        max: u64,
    ) -> Result<(), Self> {
        LimitExceeded::check(limit, what, value as f64, max as f64)
            .map_err(|source| Self::Limit { field: field.to_string(), source })
    }

    /// The field at fault.
    #[must_use]
    pub fn field(&self) -> Option<&str> {
        match self {
            Self::Invalid { field, .. } | Self::Limit { field, .. } => Some(field),
            Self::File { .. } => None,
        }
    }
}
