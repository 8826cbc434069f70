//! Behavior labels: a clip's default labels plus frame-range annotations.
//!
//! Sidecar format (`walk.amc.labels` beside `walk.amc`), one entry a line,
//! `#` starts a comment:
//! ```text
//! # whole clip
//! dribble
//! # source frames, 0-based, end exclusive
//! 162 213 dribble_cycle
//! ```
//! A line with one word labels the whole clip; `START END LABEL` labels the
//! source frames `[START, END)`. Labels are words of letters, digits, `_`,
//! `-` and `/`.

use std::io::Read;

use super::text::{Lines, parse_count, tokens};
use super::{Limits, ParseError, ParseErrorKind};

/// Labels of one clip, in source frames.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Labels {
    /// Labels of every frame.
    pub clip: Vec<String>,
    /// `(start, end, label)`: source frames `[start, end)`.
    pub ranges: Vec<(usize, usize, String)>,
}

impl Labels {
    /// Labels that apply to source frame `frame`, sorted and unique.
    #[must_use]
    pub fn at(&self, frame: usize) -> Vec<&str> {
        let mut out: Vec<&str> = self.clip.iter().map(String::as_str).collect();
        out.extend(
            self.ranges
                .iter()
                .filter(|(s, e, _)| (*s..*e).contains(&frame))
                .map(|(_, _, l)| l.as_str()),
        );
        out.sort_unstable();
        out.dedup();
        out
    }

    /// Every distinct label name.
    #[must_use]
    pub fn names(&self) -> Vec<&str> {
        let mut out: Vec<&str> = self.clip.iter().map(String::as_str).collect();
        out.extend(self.ranges.iter().map(|(_, _, l)| l.as_str()));
        out.sort_unstable();
        out.dedup();
        out
    }

    /// Adds clip-level labels, skipping ones already present.
    pub fn add_clip_labels<'a>(&mut self, labels: impl IntoIterator<Item = &'a str>) {
        for label in labels {
            if !self.clip.iter().any(|l| l == label) {
                self.clip.push(label.to_string());
            }
        }
    }
}

/// Whether `label` is a valid label name.
#[must_use]
pub fn is_label(label: &str) -> bool {
    !label.is_empty()
        && label.len() <= 64
        && label.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '/'))
}

/// Parses a sidecar labels file for a clip of `frames` source frames.
pub fn parse(reader: impl Read, frames: usize, limits: &Limits) -> Result<Labels, ParseError> {
    let mut lines = Lines::new(reader, limits);
    let mut labels = Labels::default();
    while let Some((number, line)) = lines.next_numbered()? {
        let content = line.split('#').next().unwrap_or("");
        let toks: Vec<_> = tokens(content).collect();
        let bad_label = |t: super::text::Token<'_>| {
            ParseError::new(
                ParseErrorKind::Syntax(format!("{:?} is not a label name", t.text)),
                number,
                Some(t.column),
            )
        };
        match toks.as_slice() {
            [] => {}
            [label] => {
                if !is_label(label.text) {
                    return Err(bad_label(*label));
                }
                labels.add_clip_labels([label.text]);
            }
            [start, end, label] => {
                let past = |tok: super::text::Token<'_>, what: &str| {
                    let value = parse_count(tok, number)?;
                    match usize::try_from(value) {
                        Ok(v) if v <= frames => Ok(v),
                        _ => Err(ParseError::new(
                            ParseErrorKind::Invalid(format!(
                                "{what} {value} is past the clip's {frames} frames"
                            )),
                            number,
                            Some(tok.column),
                        )),
                    }
                };
                let s = past(*start, "start frame")?;
                let e = past(*end, "end frame")?;
                if e <= s {
                    return Err(ParseError::new(
                        ParseErrorKind::Invalid(format!("empty frame range [{s}, {e})")),
                        number,
                        Some(end.column),
                    ));
                }
                if !is_label(label.text) {
                    return Err(bad_label(*label));
                }
                labels.ranges.push((s, e, label.text.to_string()));
            }
            [.., extra] => {
                return Err(ParseError::new(
                    ParseErrorKind::Syntax("expected `LABEL` or `START END LABEL`".into()),
                    number,
                    Some(extra.column),
                ));
            }
        }
    }
    Ok(labels)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sidecar_with_clip_and_range_labels() {
        let text = "# dribble take\r\ndribble\n162 213 cycle  # first\n\n270 321 cycle\n";
        let labels = parse(text.as_bytes(), 721, &Limits::default()).unwrap();
        assert_eq!(labels.clip, vec!["dribble"]);
        assert_eq!(labels.ranges.len(), 2);
        assert_eq!(labels.at(162), vec!["cycle", "dribble"]);
        assert_eq!(labels.at(213), vec!["dribble"]);
        assert_eq!(labels.names(), vec!["cycle", "dribble"]);
    }

    #[test]
    fn sidecar_errors_say_where() {
        let limits = Limits::default();
        let err = parse("walk\n10 5 run\n".as_bytes(), 100, &limits).unwrap_err();
        assert_eq!((err.line, err.column), (2, Some(4)));
        let err = parse("0 500 run\n".as_bytes(), 100, &limits).unwrap_err();
        assert!(matches!(err.kind, ParseErrorKind::Invalid(_)));
        assert_eq!((err.line, err.column), (1, Some(3)));
        let err = parse("1 2 3 4\n".as_bytes(), 100, &limits).unwrap_err();
        assert!(matches!(err.kind, ParseErrorKind::Syntax(_)));
        let err = parse("ru$n\n".as_bytes(), 100, &limits).unwrap_err();
        assert_eq!((err.line, err.column), (1, Some(1)));
    }
}
