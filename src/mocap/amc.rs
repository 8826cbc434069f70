//! Acclaim AMC motion files read into a [`Motion`] over a skeleton from
//! [`super::asf`], and written back out.
//!
//! An AMC file is a header (`#` comments, `:FULLY-SPECIFIED`, `:DEGREES` or
//! `:RADIANS`) and then frames: a line with the frame number (1, 2, 3, …,
//! no gaps), then one line per bone, `name v1 v2 …`, bones in any order,
//! each with exactly its dof count of values in `dof` order. Every bone with
//! channels must appear once per frame; bones without channels may appear
//! (with no values) or not.
//!
//! AMC carries no frame rate: callers pass it ([`CMU_FPS`] for CMU).
//! Values are stored as written. `:DEGREES`/`:RADIANS` (else the ASF's
//! unit) sets `angle_unit` of the returned motion's copy of the skeleton,
//! which is all the unit affects there (axis matrices are already
//! unit-free), so no value is converted or rounded.

use std::collections::HashMap;
use std::io::{self, Read, Write};

use super::asf::{bail, is_token, next_line};
use super::text::{Lines, Token, parse_bounded, parse_f64, tokens};
use super::{AngleUnit, Limits, Motion, ParseError, ParseErrorKind as K, Skeleton};

/// Frame rate of the CMU motion capture database.
pub const CMU_FPS: f64 = 120.0;

/// Reads AMC frames for `skeleton`; see the module doc for the format.
pub fn parse(
    reader: impl Read,
    skeleton: &Skeleton,
    fps: f64,
    limits: &Limits,
) -> Result<Motion, ParseError> {
    limits.check_fps(fps).map_err(|e| ParseError::whole_file(K::Limit(e)))?;
    let width = skeleton.channel_count();
    let rooted = skeleton.joints.first().is_some_and(|j| j.parent.is_none());
    if !rooted || width == 0 {
        let msg = "the skeleton has no root or no channels for AMC values";
        return Err(ParseError::whole_file(K::MissingSkeleton(msg.into())));
    }
    let names = skeleton.joints.iter().enumerate().map(|(i, j)| (j.name.as_str(), i));
    let mut frames = Frames {
        skeleton,
        names: names.collect(),
        columns: skeleton.channel_offsets().0,
        width,
        values: Vec::new(),
        frame: None,
        seen: vec![false; skeleton.joints.len()],
        angle_unit: skeleton.angle_unit,
        limits: *limits,
        content: false,
    };
    let mut lines = Lines::new(reader, limits);
    let mut text = String::new();
    while next_line(&mut lines, &mut text)? {
        let toks: Vec<Token> = tokens(&text).collect();
        frames.line(&toks, lines.number())?;
    }
    frames.finish(fps)
}

struct Frames<'s> {
    skeleton: &'s Skeleton,
    names: HashMap<&'s str, usize>,
    /// First data column of each joint.
    columns: Vec<usize>,
    width: usize,
    values: Vec<f64>,
    /// Number and line of the frame being read.
    frame: Option<(usize, usize)>,
    /// Joints given a line in the current frame.
    seen: Vec<bool>,
    angle_unit: AngleUnit,
    limits: Limits,
    content: bool,
}

impl Frames<'_> {
    fn line(&mut self, toks: &[Token], n: usize) -> Result<(), ParseError> {
        let Some(first) = toks.first() else {
            return Ok(());
        };
        if first.text.starts_with('#') {
            return Ok(());
        }
        self.content = true;
        if let Some(keyword) = first.text.strip_prefix(':') {
            return self.keyword(keyword, first, n);
        }
        if toks.len() == 1 && first.text.bytes().all(|b| b.is_ascii_digit()) {
            return self.start_frame(*first, n);
        }
        self.bone(first, &toks[1..], n)
    }

    fn keyword(&mut self, keyword: &str, tok: &Token, n: usize) -> Result<(), ParseError> {
        if self.frame.is_some() {
            bail!(Syntax, n, tok, "header keyword {:?} among frames", tok.text);
        }
        match keyword.to_ascii_uppercase().as_str() {
            "FULLY-SPECIFIED" => {}
            "DEGREES" => self.angle_unit = AngleUnit::Degrees,
            "RADIANS" => self.angle_unit = AngleUnit::Radians,
            _ => bail!(Syntax, n, tok, "unknown AMC keyword {:?}", tok.text),
        }
        Ok(())
    }

    fn start_frame(&mut self, tok: Token, n: usize) -> Result<(), ParseError> {
        self.check_complete(false)?;
        let expected = self.frame.map_or(1, |(f, _)| f + 1);
        let number =
            parse_bounded(tok, n, "max_frames", "the frame number", self.limits.max_frames)?;
        if number != expected {
            bail!(Syntax, n, tok, "expected frame {expected}, found {number}");
        }
        let joints = self.skeleton.joints.len();
        self.limits
            .check_samples(number, joints)
            .map_err(|e| ParseError::new(K::Limit(e), n, Some(tok.column)))?;
        self.frame = Some((number, n));
        self.seen.fill(false);
        // Bounded: at most `max_samples / joints` frames, each announced by
        // a line, of at most 6 channels per joint.
        self.values.resize(self.values.len() + self.width, 0.0);
        Ok(())
    }

    fn bone(&mut self, name: &Token, values: &[Token], n: usize) -> Result<(), ParseError> {
        let Some((number, _)) = self.frame else {
            bail!(Syntax, n, name, "bone {:?} before frame 1", name.text);
        };
        let Some(&joint) = self.names.get(name.text) else {
            bail!(UnknownBone, n, name, "{}", name.text);
        };
        if std::mem::replace(&mut self.seen[joint], true) {
            bail!(Invalid, n, name, "bone {} twice in frame {number}", name.text);
        }
        let count = self.skeleton.joints[joint].channels.len();
        if values.len() != count {
            let at = values.get(count).unwrap_or(name);
            bail!(ChannelCount, n, at, "bone {} has {count}, not {}", name.text, values.len());
        }
        let start = self.values.len() - self.width + self.columns[joint];
        for (slot, tok) in self.values[start..start + count].iter_mut().zip(values) {
            *slot = parse_f64(*tok, n)?;
        }
        Ok(())
    }

    /// Every joint with channels has had its line in the current frame.
    fn check_complete(&self, at_end: bool) -> Result<(), ParseError> {
        let Some((number, line)) = self.frame else {
            return Ok(());
        };
        let joints = self.skeleton.joints.iter().zip(&self.seen);
        let Some((joint, _)) = joints.filter(|(j, _)| !j.channels.is_empty()).find(|(_, s)| !**s)
        else {
            return Ok(());
        };
        let msg = format!("frame {number} has no line for bone {}", joint.name);
        // Cut off by the end of the file, the file is truncated; cut off by
        // the next frame, this frame is short of channels.
        let kind = if at_end { K::Truncated(msg) } else { K::ChannelCount(msg) };
        Err(ParseError::new(kind, line, None))
    }

    fn finish(self, fps: f64) -> Result<Motion, ParseError> {
        if !self.content {
            return Err(ParseError::whole_file(K::Empty));
        }
        if self.frame.is_none() {
            return Err(ParseError::whole_file(K::Truncated("no frames".into())));
        }
        self.check_complete(true)?;
        let skeleton = Skeleton { angle_unit: self.angle_unit, ..self.skeleton.clone() };
        Ok(Motion { skeleton, fps, values: self.values })
    }
}

/// Writes `motion` as AMC that [`parse`] reads back to equal values with
/// `motion.skeleton` (values are written in shortest round-trip form).
///
/// Preconditions, checked (an `InvalidInput` error): the skeleton has
/// channels, `values` holds whole frames of finite numbers, and joint
/// names are unique single tokens. The unit keyword is the skeleton's.
pub fn write(motion: &Motion, mut w: impl Write) -> io::Result<()> {
    let bad = |msg: &str| Err(io::Error::new(io::ErrorKind::InvalidInput, msg.to_string()));
    let skeleton = &motion.skeleton;
    let width = skeleton.channel_count();
    if width == 0 || !motion.values.len().is_multiple_of(width) {
        return bad("values do not fill whole frames of the skeleton's channels");
    }
    if motion.values.iter().any(|v| !v.is_finite()) {
        return bad("values must be finite");
    }
    let mut names = std::collections::HashSet::new();
    if !skeleton.joints.iter().all(|j| is_token(&j.name) && names.insert(&j.name)) {
        return bad("joint names must be unique single tokens");
    }
    let unit = match skeleton.angle_unit {
        AngleUnit::Degrees => ":DEGREES",
        AngleUnit::Radians => ":RADIANS",
    };
    writeln!(w, "# AMC written by motioncost\n:FULLY-SPECIFIED\n{unit}")?;
    for (f, frame) in motion.values.chunks_exact(width).enumerate() {
        writeln!(w, "{}", f + 1)?;
        let mut values = frame.iter();
        for joint in &skeleton.joints {
            if joint.channels.is_empty() {
                continue;
            }
            write!(w, "{}", joint.name)?;
            for v in values.by_ref().take(joint.channels.len()) {
                write!(w, " {v}")?;
            }
            writeln!(w)?;
        }
    }
    Ok(())
}
