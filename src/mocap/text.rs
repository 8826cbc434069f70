//! Bounded line-and-token reading shared by the text parsers: CRLF and LF,
//! byte and line-length limits, binary detection, and number parsing that
//! reports line and column.

use std::io::{BufRead, BufReader, Read};

use super::{Limits, ParseError, ParseErrorKind};
use crate::limit::LimitExceeded;

/// One token of a line with its 1-based byte column.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Token<'a> {
    pub text: &'a str,
    pub column: usize,
}

/// Reads a text file line by line without ever holding more than one line,
/// and never more than `limits.max_bytes` in all.
pub(crate) struct Lines<R: Read> {
    reader: BufReader<std::io::Take<R>>,
    buf: Vec<u8>,
    line: String,
    number: usize,
    bytes: u64,
    limits: Limits,
}

impl<R: Read> Lines<R> {
    pub fn new(reader: R, limits: &Limits) -> Self {
        // One byte past the limit lets us tell "exactly at" from "over".
        let take = reader.take(limits.max_bytes.saturating_add(1));
        Self {
            reader: BufReader::with_capacity(64 << 10, take),
            buf: Vec::new(),
            line: String::new(),
            number: 0,
            bytes: 0,
            limits: *limits,
        }
    }

    /// 1-based number of the line last returned (0 before the first).
    pub fn number(&self) -> usize {
        self.number
    }

    /// The next line without its line ending, or `None` at end of file.
    pub fn next_line(&mut self) -> Result<Option<&str>, ParseError> {
        self.buf.clear();
        let max_line = self.limits.max_line_bytes as u64 + 2;
        let n = (&mut self.reader)
            .take(max_line)
            .read_until(b'\n', &mut self.buf)
            .map_err(|e| self.error(ParseErrorKind::Io(e.to_string()), None))?;
        if n == 0 {
            return Ok(None);
        }
        self.number += 1;
        self.bytes += n as u64;
        if self.bytes > self.limits.max_bytes {
            let max = self.limits.max_bytes as f64;
            let limit = LimitExceeded::new("max_bytes", "the file's size in bytes", max + 1.0, max);
            return Err(self.error(ParseErrorKind::Limit(limit), None));
        }
        if self.buf.last() == Some(&b'\n') {
            self.buf.pop();
            if self.buf.last() == Some(&b'\r') {
                self.buf.pop();
            }
        } else if n as u64 == max_line {
            let max = self.limits.max_line_bytes as f64;
            let limit =
                LimitExceeded::new("max_line_bytes", "a line's length in bytes", n as f64, max);
            return Err(self.error(ParseErrorKind::Limit(limit), None));
        }
        if let Some(pos) = self
            .buf
            .iter()
            .position(|&b| b == 0 || (b < 0x20 && b != b'\t' && b != b'\r' && b != 0x0c))
        {
            return Err(self.error(
                ParseErrorKind::Binary(format!("control byte 0x{:02x}", self.buf[pos])),
                Some(pos + 1),
            ));
        }
        let text = std::str::from_utf8(&self.buf).map_err(|e| {
            ParseError::new(
                ParseErrorKind::Binary("invalid UTF-8".into()),
                self.number,
                Some(e.valid_up_to() + 1),
            )
        })?;
        self.line.clear();
        self.line.push_str(text);
        Ok(Some(&self.line))
    }

    /// Like [`next_line`](Self::next_line), with the line's 1-based number.
    pub fn next_numbered(&mut self) -> Result<Option<(usize, &str)>, ParseError> {
        let number = self.number + 1;
        Ok(self.next_line()?.map(|line| (number, line)))
    }

    /// An error at the current line.
    pub fn error(&self, kind: ParseErrorKind, column: Option<usize>) -> ParseError {
        ParseError::new(kind, self.number, column)
    }
}

/// Whitespace-separated tokens of `line` with their columns.
pub(crate) fn tokens(line: &str) -> impl Iterator<Item = Token<'_>> {
    let base = line.as_ptr() as usize;
    line.split_ascii_whitespace()
        .map(move |t| Token { text: t, column: t.as_ptr() as usize - base + 1 })
}

/// Parses a finite decimal number in any float form (`1`, `-.5`, `1e-07`,
/// `7.62852e-016`).
pub(crate) fn parse_f64(tok: Token<'_>, line: usize) -> Result<f64, ParseError> {
    let value: f64 = tok.text.parse().map_err(|_| {
        ParseError::new(ParseErrorKind::BadNumber(tok.text.to_string()), line, Some(tok.column))
    })?;
    if !value.is_finite() {
        return Err(ParseError::new(
            ParseErrorKind::NotFinite(tok.text.to_string()),
            line,
            Some(tok.column),
        ));
    }
    Ok(value)
}

/// Parses a non-negative integer count (any size; callers bound it).
pub(crate) fn parse_count(tok: Token<'_>, line: usize) -> Result<u64, ParseError> {
    tok.text.parse().map_err(|_| {
        ParseError::new(ParseErrorKind::BadNumber(tok.text.to_string()), line, Some(tok.column))
    })
}

/// Parses a count that a configured limit bounds: `what` at `tok`, at most
/// `max` (the value of limit `limit`).
pub(crate) fn parse_bounded(
    tok: Token<'_>,
    line: usize,
    limit: &'static str,
    what: &str,
    max: usize,
) -> Result<usize, ParseError> {
    let value = parse_count(tok, line)?;
    match usize::try_from(value) {
        Ok(v) if v <= max => Ok(v),
        _ => {
            let e = LimitExceeded::new(limit, what, value as f64, max as f64);
            Err(ParseError::new(ParseErrorKind::Limit(e), line, Some(tok.column)))
        }
    }
}
