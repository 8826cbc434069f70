//! BVH (Biovision Hierarchy) in and out, the format most mocap tools export.
//!
//! Uploads are untrusted, so parsing is iterative (an explicit stack, never
//! recursion), bounded by [`Limits`], and every failure says what and where.
//!
//! # Dialect
//! - Keywords are case-insensitive; tokens may be split across lines in any
//!   way (`{` alone or on the `JOINT` line), except that a joint's name is the
//!   rest of its keyword's line up to `{` (so names may contain spaces).
//! - Each joint has exactly one `OFFSET` and at most one `CHANNELS` with
//!   0..=6 distinct channels in any order, listed before its child joints.
//!   A missing `CHANNELS` means no channels.
//! - Exactly one `ROOT`: a second one is rejected as
//!   [`ParseErrorKind::Invalid`]. Joint names must be unique.
//! - `End Site` becomes a joint named `<parent>_end` (`<parent>_end2`, ...
//!   if taken) with no channels.
//! - After `Frame Time: T` each frame is one line of exactly
//!   `channel_count` numbers. Blank lines are skipped. A frame line beyond
//!   `Frames: N` is [`ParseErrorKind::Invalid`]; fewer is
//!   [`ParseErrorKind::Truncated`], reported at the file's last line.

use std::collections::{HashSet, VecDeque};
use std::io::Read;

use glam::{DMat3, DVec3};

mod write;

pub use write::write;

use super::text::{Lines, Token, parse_bounded, parse_count, parse_f64, tokens};
use super::{
    AngleUnit, Axis, Channel, Joint, Limits, Motion, OffsetFrame, ParseError, ParseErrorKind,
    Skeleton,
};
use crate::limit::LimitExceeded;

/// Frames reserved up front: a short clip never reallocates, and a lying
/// `Frames:` costs nothing; longer clips grow as their lines arrive.
const RESERVE_FRAMES: usize = 1024;

/// Parses a BVH clip (see the module docs for the accepted dialect).
///
/// Joints come out parents first, in file order, with
/// [`OffsetFrame::Parent`], identity `axis`, and `rotation_order` equal to
/// the rotation channels in file order (BVH's `M = R(c1)·R(c2)·R(c3)`).
/// Angles are degrees; the length unit is unknown (`meters_per_unit: None`).
///
/// # Errors
/// A [`ParseError`] with 1-based line and, where a token is at fault, its
/// column: `Empty`, `Truncated`, `Binary`, `Syntax` (unknown or misplaced
/// keyword), `BadNumber`, `NotFinite`, `ChannelCount`, `Limit` (from
/// `limits`: `Frames:` above `max_frames`, frames × joints above
/// `max_samples`, a frame rate outside `min_fps..=max_fps`) and `Invalid`
/// (second root, duplicate name or channel, no channels at all, frame time
/// not positive, too many frame lines).
pub fn parse(reader: impl Read, limits: &Limits) -> Result<Motion, ParseError> {
    let mut ts = TokenStream { lines: Lines::new(reader, limits), pending: VecDeque::new() };
    let joints = parse_hierarchy(&mut ts, limits)?;
    let skeleton = Skeleton { joints, angle_unit: AngleUnit::Degrees, meters_per_unit: None };

    let motion = ts.expect("MOTION")?;
    if motion.is("ROOT") {
        return Err(motion.error(ParseErrorKind::Invalid("only one ROOT is supported".into())));
    }
    if !motion.is("MOTION") {
        return Err(motion.unexpected("MOTION"));
    }
    let channels = skeleton.channel_count();
    if channels == 0 {
        return Err(motion.error(ParseErrorKind::Invalid("the skeleton has no channels".into())));
    }
    ts.keyword("Frames:")?;
    let count = ts.expect("the frame count")?;
    let frames =
        parse_bounded(count.token(), count.line, "max_frames", "Frames:", limits.max_frames)?;
    limits
        .check_samples(frames, skeleton.joints.len())
        .map_err(|e| count.error(ParseErrorKind::Limit(e)))?;
    ts.keyword("Frame")?;
    ts.keyword("Time:")?;
    let time = ts.expect("the frame time")?;
    let dt = parse_f64(time.token(), time.line)?;
    if dt <= 0.0 {
        let why = format!("frame time must be positive, found {}", time.text);
        return Err(time.error(ParseErrorKind::Invalid(why)));
    }
    let fps = 1.0 / dt;
    limits.check_fps(fps).map_err(|e| time.error(ParseErrorKind::Limit(e)))?;
    if let Some(extra) = ts.pending.pop_front() {
        return Err(extra.error(ParseErrorKind::Syntax(format!(
            "unexpected {:?} after the frame time; frames start on the next line",
            extra.text
        ))));
    }
    let values = parse_frames(&mut ts.lines, frames, channels)?;
    Ok(Motion { skeleton, fps, values })
}

/// One joint block still open, innermost last.
struct Open {
    joint: usize,
    has_offset: bool,
    has_channels: bool,
    has_children: bool,
}

/// The hierarchy under construction.
struct Builder<'l> {
    joints: Vec<Joint>,
    names: HashSet<String>,
    stack: Vec<Open>,
    limits: &'l Limits,
}

fn parse_hierarchy<R: Read>(
    ts: &mut TokenStream<R>,
    limits: &Limits,
) -> Result<Vec<Joint>, ParseError> {
    let Some(first) = ts.next()? else {
        return Err(ParseError::whole_file(ParseErrorKind::Empty));
    };
    if !first.is("HIERARCHY") {
        return Err(first.unexpected("HIERARCHY"));
    }
    let root = ts.keyword("ROOT")?;
    let mut b = Builder { joints: Vec::new(), names: HashSet::new(), stack: Vec::new(), limits };
    let name = ts.name(&root)?;
    b.open(ts, &root, name, false)?;

    while let Some(top) = b.stack.last_mut() {
        let tok = ts.expect("OFFSET, CHANNELS, JOINT, End Site or }")?;
        let current = top.joint;
        let end_site = b.joints[current].end_site;
        if tok.is("OFFSET") {
            if top.has_offset {
                return Err(tok.syntax("a second OFFSET in one joint"));
            }
            top.has_offset = true;
            let mut xyz = [0.0; 3];
            for v in &mut xyz {
                let t = ts.expect("an OFFSET value")?;
                *v = parse_f64(t.token(), t.line)?;
            }
            b.joints[current].offset = DVec3::from_array(xyz);
        } else if tok.is("CHANNELS") && !end_site {
            if top.has_channels || top.has_children {
                return Err(tok.syntax("CHANNELS must come once, before child joints"));
            }
            top.has_channels = true;
            read_channels(ts, &mut b.joints[current])?;
        } else if tok.is("JOINT") && !end_site {
            top.has_children = true;
            let name = ts.name(&tok)?;
            b.open(ts, &tok, name, false)?;
        } else if tok.is("End") && !end_site {
            top.has_children = true;
            ts.keyword("Site")?;
            b.open(ts, &tok, String::new(), true)?;
        } else if tok.text == "}" {
            if !top.has_offset {
                let place = b.place(current);
                return Err(tok.syntax(&format!("{place} has no OFFSET")));
            }
            b.stack.pop();
        } else {
            let place = b.place(current);
            return Err(tok.syntax(&format!("unexpected {:?} in {place}", tok.text)));
        }
    }
    name_end_sites(&mut b.joints, b.names);
    Ok(b.joints)
}

/// Names each end site `<parent>_end`, or `<parent>_end2`, ... if taken.
/// Done last, so a later joint's real name always wins.
fn name_end_sites(joints: &mut [Joint], mut names: HashSet<String>) {
    for i in 0..joints.len() {
        let Some(parent) = joints[i].parent.filter(|_| joints[i].end_site) else {
            continue;
        };
        let base = format!("{}_end", joints[parent].name);
        let (mut name, mut k) = (base.clone(), 1);
        while names.contains(&name) {
            k += 1;
            name = format!("{base}{k}");
        }
        names.insert(name.clone());
        joints[i].name = name;
    }
}

impl Builder<'_> {
    /// A joint for messages; end sites are named only at the end.
    fn place(&self, joint: usize) -> String {
        let j = &self.joints[joint];
        match j.parent.filter(|_| j.end_site) {
            Some(p) => format!("the End Site of {:?}", self.joints[p].name),
            None => format!("joint {:?}", j.name),
        }
    }

    /// Starts a joint at `keyword`, checking limits, then reads its `{`.
    fn open<R: Read>(
        &mut self,
        ts: &mut TokenStream<R>,
        keyword: &Tok,
        name: String,
        end_site: bool,
    ) -> Result<(), ParseError> {
        let (joints, depth) = (self.joints.len() + 1, self.stack.len() + 1);
        let max_joints = self.limits.max_joints;
        let max_depth = self.limits.max_depth;
        if joints > max_joints {
            let e = LimitExceeded::new("max_joints", "joints", joints as f64, max_joints as f64);
            return Err(keyword.error(ParseErrorKind::Limit(e)));
        }
        if depth > max_depth {
            let e =
                LimitExceeded::new("max_depth", "hierarchy depth", depth as f64, max_depth as f64);
            return Err(keyword.error(ParseErrorKind::Limit(e)));
        }
        if !end_site && !self.names.insert(name.clone()) {
            let why = format!("a second joint named {name:?}");
            return Err(keyword.error(ParseErrorKind::Invalid(why)));
        }
        let brace = ts.expect("{")?;
        if brace.text != "{" {
            return Err(brace.unexpected("{"));
        }
        self.stack.push(Open {
            joint: self.joints.len(),
            has_offset: false,
            has_channels: false,
            has_children: false,
        });
        self.joints.push(Joint {
            name,
            parent: self.stack.iter().rev().nth(1).map(|o| o.joint),
            offset: DVec3::ZERO,
            offset_frame: OffsetFrame::Parent,
            axis: DMat3::IDENTITY,
            channels: Vec::new(),
            rotation_order: Vec::new(),
            end_site,
        });
        Ok(())
    }
}

/// Reads `n name...` after `CHANNELS` into `joint`.
fn read_channels<R: Read>(ts: &mut TokenStream<R>, joint: &mut Joint) -> Result<(), ParseError> {
    let count = ts.expect("the channel count")?;
    let n = parse_count(count.token(), count.line)?;
    if n > 6 {
        let why = format!("a joint has at most 6 channels, found {n}");
        return Err(count.error(ParseErrorKind::Invalid(why)));
    }
    for _ in 0..n {
        let tok = ts.expect("a channel name")?;
        let Some(channel) = channel_from_name(&tok.text) else {
            return Err(tok.unexpected("a channel name such as Xrotation"));
        };
        if joint.channels.contains(&channel) {
            let why = format!("channel {} listed twice", tok.text);
            return Err(tok.error(ParseErrorKind::Invalid(why)));
        }
        joint.channels.push(channel);
        if let Channel::Rotation(axis) = channel {
            joint.rotation_order.push(axis);
        }
    }
    Ok(())
}

/// BVH's six channel names; matched case-insensitively when reading.
const CHANNEL_NAMES: [(Channel, &str); 6] = [
    (Channel::Translation(Axis::X), "Xposition"),
    (Channel::Translation(Axis::Y), "Yposition"),
    (Channel::Translation(Axis::Z), "Zposition"),
    (Channel::Rotation(Axis::X), "Xrotation"),
    (Channel::Rotation(Axis::Y), "Yrotation"),
    (Channel::Rotation(Axis::Z), "Zrotation"),
];

fn channel_from_name(name: &str) -> Option<Channel> {
    CHANNEL_NAMES.iter().find(|(_, n)| n.eq_ignore_ascii_case(name)).map(|&(c, _)| c)
}

pub(super) fn channel_name(channel: Channel) -> &'static str {
    CHANNEL_NAMES.iter().find(|(c, _)| *c == channel).map_or("", |&(_, n)| n)
}

/// Reads exactly `frames` lines of `channels` numbers each, line by line.
fn parse_frames<R: Read>(
    lines: &mut Lines<R>,
    frames: usize,
    channels: usize,
) -> Result<Vec<f64>, ParseError> {
    let mut values = Vec::with_capacity(frames.min(RESERVE_FRAMES) * channels);
    let mut read = 0;
    loop {
        // `next_line` borrows the reader, so the number is taken beforehand.
        let line = lines.number() + 1;
        let Some(text) = lines.next_line()? else {
            break;
        };
        let Some(first) = tokens(text).next() else {
            continue;
        };
        let at = |kind, column| ParseError::new(kind, line, column);
        if read == frames {
            let why = format!("more frame lines than Frames: {frames}");
            return Err(at(ParseErrorKind::Invalid(why), Some(first.column)));
        }
        let mut found = 0;
        for tok in tokens(text) {
            if found == channels {
                let why = format!("expected {channels} values, found {}", tokens(text).count());
                return Err(at(ParseErrorKind::ChannelCount(why), Some(tok.column)));
            }
            values.push(parse_f64(tok, line)?);
            found += 1;
        }
        if found < channels {
            let why = format!("expected {channels} values, found {found}");
            return Err(at(ParseErrorKind::ChannelCount(why), None));
        }
        read += 1;
    }
    if read < frames {
        let why = format!("Frames: {frames} but only {read} frame lines");
        return Err(lines.error(ParseErrorKind::Truncated(why), None));
    }
    Ok(values)
}

/// An owned token with its place: hierarchy tokens outlive their line.
struct Tok {
    text: String,
    line: usize,
    column: usize,
}

impl Tok {
    fn is(&self, keyword: &str) -> bool {
        self.text.eq_ignore_ascii_case(keyword)
    }

    fn token(&self) -> Token<'_> {
        Token { text: &self.text, column: self.column }
    }

    fn error(&self, kind: ParseErrorKind) -> ParseError {
        ParseError::new(kind, self.line, Some(self.column))
    }

    fn syntax(&self, why: &str) -> ParseError {
        self.error(ParseErrorKind::Syntax(why.to_string()))
    }

    fn unexpected(&self, expected: &str) -> ParseError {
        self.syntax(&format!("expected {expected}, found {:?}", self.text))
    }
}

/// Tokens across line boundaries; `pending` holds the rest of the current line.
struct TokenStream<R: Read> {
    lines: Lines<R>,
    pending: VecDeque<Tok>,
}

impl<R: Read> TokenStream<R> {
    fn next(&mut self) -> Result<Option<Tok>, ParseError> {
        while self.pending.is_empty() {
            let line = self.lines.number() + 1;
            let Some(text) = self.lines.next_line()? else {
                return Ok(None);
            };
            // A UTF-8 byte order mark is not part of the first keyword.
            let body = if line == 1 { text.trim_start_matches('\u{feff}') } else { text };
            let shift = text.len() - body.len();
            self.pending.extend(tokens(body).map(|t| Tok {
                text: t.text.to_string(),
                line,
                column: t.column + shift,
            }));
        }
        Ok(self.pending.pop_front())
    }

    /// The next token; end of file here means the file was cut short.
    fn expect(&mut self, what: &str) -> Result<Tok, ParseError> {
        match self.next()? {
            Some(tok) => Ok(tok),
            None => {
                Err(self.lines.error(ParseErrorKind::Truncated(format!("expected {what}")), None))
            }
        }
    }

    fn keyword(&mut self, keyword: &str) -> Result<Tok, ParseError> {
        let tok = self.expect(keyword)?;
        if tok.is(keyword) { Ok(tok) } else { Err(tok.unexpected(keyword)) }
    }

    /// A joint name: the rest of `keyword`'s line up to `{`.
    fn name(&mut self, keyword: &Tok) -> Result<String, ParseError> {
        let mut words = Vec::new();
        while self.pending.front().is_some_and(|t| t.text != "{") {
            words.extend(self.pending.pop_front().map(|t| t.text));
        }
        if words.is_empty() {
            return Err(keyword.syntax(&format!("{} needs a name on its line", keyword.text)));
        }
        Ok(words.join(" "))
    }
}
