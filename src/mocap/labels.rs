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

use super::text::{Lines, Token, parse_count, tokens};
use super::{Limits, ParseError, ParseErrorKind};
use crate::limit::LimitExceeded;

/// Labels of one clip, in source frames.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Labels {
    /// Labels of every frame.
    pub clip: Vec<String>,
    /// `(start, end, label)`: source frames `[start, end)`.
    pub ranges: Vec<(usize, usize, String)>,
}

impl Labels {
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

    /// Adds every label of `other`.
    pub fn merge(&mut self, other: Labels) {
        self.add_clip_labels(other.clip.iter().map(String::as_str));
        self.ranges.extend(other.ranges);
    }

    /// Checks labels that did not come from a sidecar (an upload's header)
    /// the way [`parse`] checks a sidecar's: names, ranges inside a clip of
    /// `frames` source frames, and the range limit.
    ///
    /// # Errors
    /// A whole-file [`ParseError`] naming the label or range at fault.
    pub fn check(&self, frames: usize, limits: &Limits) -> Result<(), ParseError> {
        let invalid = |why: String| Err(ParseError::whole_file(ParseErrorKind::Invalid(why)));
        let count = self.clip.len() + self.ranges.len();
        if count > limits.max_label_ranges {
            let e = LimitExceeded::new(
                "max_label_ranges",
                "labels",
                count as f64,
                limits.max_label_ranges as f64,
            );
            return Err(ParseError::whole_file(ParseErrorKind::Limit(e)));
        }
        if let Some(bad) = self.clip.iter().find(|l| !is_label(l)) {
            return invalid(format!("{bad:?} is not a label name"));
        }
        for (i, (start, end, label)) in self.ranges.iter().enumerate() {
            if !is_label(label) {
                return invalid(format!("label range {i}: {label:?} is not a label name"));
            }
            if let Err(why) = check_range(*start, *end, frames) {
                return invalid(format!("label range {i} ({label}): {why}"));
            }
        }
        Ok(())
    }

    /// The labels of every source frame `0..frames` as bits, `bit(name)`
    /// giving each label's bit.
    ///
    /// # Complexity
    /// `O(frames + r log r)` for `r` ranges: one sweep, not a scan of every
    /// range per frame.
    #[must_use]
    pub fn frame_bits(&self, frames: usize, bit: impl Fn(&str) -> u64) -> Vec<u64> {
        let base = self.clip.iter().fold(0, |acc, l| acc | bit(l));
        // (frame, bit index, +1 opens / -1 closes), applied in frame order.
        let mut events: Vec<(usize, u32, i32)> = Vec::with_capacity(2 * self.ranges.len());
        for (start, end, label) in &self.ranges {
            let b = bit(label);
            if b != 0 && start < end {
                events.push((*start, b.trailing_zeros(), 1));
                events.push((*end, b.trailing_zeros(), -1));
            }
        }
        events.sort_unstable();
        let mut open = [0i32; 64];
        let mut mask = 0u64;
        let mut next = events.iter().peekable();
        (0..frames)
            .map(|f| {
                while let Some(&&(at, b, step)) = next.peek().filter(|e| e.0 <= f) {
                    debug_assert!(at <= f);
                    open[b as usize] += step;
                    if open[b as usize] > 0 {
                        mask |= 1 << b;
                    } else {
                        mask &= !(1 << b);
                    }
                    next.next();
                }
                base | mask
            })
            .collect()
    }
}

/// Whether `label` is a valid label name.
#[must_use]
pub fn is_label(label: &str) -> bool {
    !label.is_empty()
        && label.len() <= 64
        && label.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '/'))
}

/// Every label a sidecar's `text` names, on whole-clip and range lines
/// alike, sorted; none for text that does not parse as a sidecar.
#[must_use]
pub fn names_in(text: &str, limits: &Limits) -> Vec<String> {
    parse(text.as_bytes(), usize::MAX, limits)
        .map(|labels| labels.names().into_iter().map(str::to_string).collect())
        .unwrap_or_default()
}

/// Words of a label that name moving forward on foot.
const FORWARD_GAITS: [&str; 9] =
    ["walk", "run", "jog", "sprint", "sneak", "dribble", "march", "stride", "locomotion"];

/// Words of a label that say the motion is not forward.
const NOT_FORWARD: [&str; 5] = ["back", "reverse", "retreat", "side", "strafe"];

/// Whether `label` names forward locomotion: one of its words (split at
/// `_`, `-` and `/`) starts with a gait such as `walk`, `run` or `dribble`
/// (`running`, `walks`), and none starts with a word for backward or
/// sideways (`walk_back`, `side-step` are not forward).
#[must_use]
pub fn is_forward_locomotion(label: &str) -> bool {
    let lower = label.to_ascii_lowercase();
    let words: Vec<&str> = lower.split(['_', '-', '/']).collect();
    let names = |list: &[&str]| words.iter().any(|w| list.iter().any(|g| w.starts_with(g)));
    names(&FORWARD_GAITS) && !names(&NOT_FORWARD)
}

/// Why `[start, end)` is not a range of a clip of `frames` frames.
fn check_range(start: usize, end: usize, frames: usize) -> Result<(), String> {
    if end <= start {
        Err(format!("empty frame range [{start}, {end})"))
    } else if end > frames {
        Err(format!("frame range [{start}, {end}) is past the clip's {frames} frames"))
    } else {
        Ok(())
    }
}

/// Parses a sidecar labels file for a clip of `frames` source frames.
pub fn parse(reader: impl Read, frames: usize, limits: &Limits) -> Result<Labels, ParseError> {
    let mut lines = Lines::new(reader, limits);
    let mut labels = Labels::default();
    let mut entries = 0usize;
    while let Some((number, line)) = lines.next_numbered()? {
        let content = line.split('#').next().unwrap_or("");
        let toks: Vec<_> = tokens(content).collect();
        let at = |kind, t: Token<'_>| ParseError::new(kind, number, Some(t.column));
        let bad_label = |t: Token<'_>| {
            at(ParseErrorKind::Syntax(format!("{:?} is not a label name", t.text)), t)
        };
        if let Some(&first) = toks.first() {
            entries += 1;
            if entries > limits.max_label_ranges {
                let max = limits.max_label_ranges as f64;
                let e = LimitExceeded::new("max_label_ranges", "labels", entries as f64, max);
                return Err(at(ParseErrorKind::Limit(e), first));
            }
        }
        match toks.as_slice() {
            [] => {}
            [label] => {
                if !is_label(label.text) {
                    return Err(bad_label(*label));
                }
                labels.add_clip_labels([label.text]);
            }
            [start, end, label] => {
                let frame = |tok: Token<'_>| {
                    let value = parse_count(tok, number)?;
                    // Past any clip: report it as past this one.
                    Ok::<_, ParseError>(usize::try_from(value).unwrap_or(usize::MAX))
                };
                let (s, e) = (frame(*start)?, frame(*end)?);
                if let Err(why) = check_range(s, e, frames) {
                    let culprit = if s >= frames && e > s { *start } else { *end };
                    return Err(at(ParseErrorKind::Invalid(why), culprit));
                }
                if !is_label(label.text) {
                    return Err(bad_label(*label));
                }
                labels.ranges.push((s, e, label.text.to_string()));
            }
            [.., extra] => {
                return Err(at(
                    ParseErrorKind::Syntax("expected `LABEL` or `START END LABEL`".into()),
                    *extra,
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
    fn forward_locomotion_by_its_words() {
        for yes in ["walk", "run", "Running", "jog_fast", "sneak", "dribble", "soldier/march"] {
            assert!(is_forward_locomotion(yes), "{yes}");
        }
        for no in ["walk_back", "backward-run", "side-step", "strafe_run", "jump", "idle", ""] {
            assert!(!is_forward_locomotion(no), "{no}");
        }
    }

    #[test]
    fn sidecar_with_clip_and_range_labels() {
        let text = "# dribble take\r\ndribble\n162 213 cycle  # first\n\n270 321 cycle\n";
        let labels = parse(text.as_bytes(), 721, &Limits::default()).unwrap();
        assert_eq!(labels.clip, vec!["dribble"]);
        assert_eq!(labels.ranges.len(), 2);
        assert_eq!(labels.names(), vec!["cycle", "dribble"]);
        let bit = |name: &str| match name {
            "dribble" => 1,
            "cycle" => 2,
            _ => 0,
        };
        let bits = labels.frame_bits(721, bit);
        assert_eq!((bits[0], bits[161], bits[162], bits[212], bits[213]), (1, 1, 3, 3, 1));
        assert_eq!((bits[269], bits[270], bits[320], bits[321], bits[720]), (1, 3, 3, 1, 1));
    }

    #[test]
    fn overlapping_ranges_of_one_label_keep_it_until_the_last_closes() {
        let labels = Labels {
            clip: vec![],
            ranges: vec![(0, 10, "a".into()), (5, 20, "a".into()), (15, 16, "b".into())],
        };
        let bits = labels.frame_bits(25, |n| if n == "a" { 1 } else { 4 });
        let expected: Vec<u64> =
            (0..25).map(|f| u64::from(f < 20) | if f == 15 { 4 } else { 0 }).collect();
        assert_eq!(bits, expected);
    }

    #[test]
    fn header_labels_are_checked_like_a_sidecar() {
        let limits = Limits::default();
        let ok = Labels { clip: vec!["run".into()], ranges: vec![(0, 100, "turn".into())] };
        assert!(ok.check(100, &limits).is_ok());
        let past = Labels { clip: vec![], ranges: vec![(50, 101, "turn".into())] };
        assert!(past.check(100, &limits).unwrap_err().to_string().contains("range 0 (turn)"));
        let name = Labels { clip: vec!["a b".into()], ranges: vec![] };
        assert!(name.check(100, &limits).is_err());
        let many = Labels { clip: vec![], ranges: vec![(0, 1, "x".into()); 3] };
        let small = Limits { max_label_ranges: 2, ..limits };
        let err = many.check(100, &small).unwrap_err();
        assert!(err.to_string().contains("max_label_ranges = 2"), "{err}");
        let text = "a\nb\nc\n";
        let err = parse(text.as_bytes(), 10, &small).unwrap_err();
        assert_eq!(err.line, 3);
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
