//! The one error type of the mocap layer: what went wrong and where.

use std::fmt;

use crate::limit::LimitExceeded;

/// What kind of problem a clip or skeleton file has.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ParseErrorKind {
    #[error("file is empty")]
    Empty,
    #[error("unexpected end of file: {0}")]
    Truncated(String),
    #[error("not text: {0}")]
    Binary(String),
    #[error("syntax: {0}")]
    Syntax(String),
    #[error("bad number {0:?}")]
    BadNumber(String),
    #[error("value is not finite: {0}")]
    NotFinite(String),
    #[error("wrong channel count: {0}")]
    ChannelCount(String),
    #[error("unknown bone {0:?}")]
    UnknownBone(String),
    #[error("missing skeleton: {0}")]
    MissingSkeleton(String),
    #[error(transparent)]
    Limit(LimitExceeded),
    #[error("invalid: {0}")]
    Invalid(String),
    /// No person could have made this capture (a wrong unit, a doubled
    /// skeleton): refused unless accepted as it is.
    #[error("{0}")]
    Implausible(String),
    #[error("i/o: {0}")]
    Io(String),
}

/// A parse failure with its 1-based line and, where it applies, column.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct ParseError {
    pub kind: ParseErrorKind,
    /// 1-based line; 0 when the problem is not tied to a line.
    pub line: usize,
    /// 1-based column (in bytes), when the problem is at a token.
    pub column: Option<usize>,
    /// The file the error is in, once known (set by [`in_file`](Self::in_file)).
    pub file: Option<String>,
}

impl ParseError {
    pub fn new(kind: ParseErrorKind, line: usize, column: Option<usize>) -> Self {
        Self { kind, line, column, file: None }
    }

    /// An error tied to a whole file rather than one place in it.
    pub fn whole_file(kind: ParseErrorKind) -> Self {
        Self::new(kind, 0, None)
    }

    #[must_use]
    pub fn in_file(mut self, file: impl Into<String>) -> Self {
        self.file = Some(file.into());
        self
    }
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(file) = &self.file {
            write!(f, "{file}:")?;
        }
        match (self.line, self.column) {
            (0, _) => {}
            (l, Some(c)) => write!(f, "{l}:{c}: ")?,
            (l, None) => write!(f, "{l}: ")?,
        }
        if self.file.is_some() && self.line == 0 {
            write!(f, " ")?;
        }
        write!(f, "{}", self.kind)
    }
}
