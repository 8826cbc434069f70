//! Acclaim ASF skeletons (as the CMU database ships them) read onto the
//! shared [`Skeleton`] model, and written back out, so forward kinematics
//! needs to know only one model.
//!
//! # Mapping
//! - Joint 0 is `root`: `offset` is `:root position`, `axis` is C built from
//!   `orientation` with the root `axis` order, `channels` follow `order`.
//! - Every bone is one joint *at the bone's end*: `parent` is the joint of
//!   its parent bone in `:hierarchy` (0 for root's children), `offset` is
//!   the normalized `direction` × `length` in rest-pose global axes, and
//!   [`OffsetFrame::Own`]: `R_bone = R_parent · C·M·Cᵀ`, `end = start +
//!   R_bone · offset`. Bones without `dof` have no channels.
//! - `axis ax ay az ORDER` gives one angle per axis X, Y, Z; the order string
//!   (any permutation) says which is applied first: `XYZ` means
//!   `C = Rz(az)·Ry(ay)·Rx(ax)`. Angles are in the `:units angle` unit.
//! - `dof` (any subset and order of `rx ry rz tx ty tz`; `l` is rejected)
//!   is applied in listed order too, so `rotation_order` holds the rotation
//!   dofs reversed: `rx ry rz` gives `M = Rz·Ry·Rx`, stored `[Z, Y, X]`.
//! - Joints are stored depth-first pre-order from root, children in
//!   `:hierarchy` order (CMU files list `:bonedata` in that order too).
//! - Acclaim's length unit is the inch scaled by `:units length`: CMU's
//!   `length 0.45` makes one unit 1/0.45 inch, so `meters_per_unit` is
//!   `0.0254 / length` (default `length 1`, one inch). `angle` is `deg`
//!   (the default) or `rad`; `mass` is read and ignored.
//! - `limits` are checked for syntax (pairs in parentheses, over any number
//!   of lines, `inf`/`-inf` allowed) and for one pair per dof, then dropped:
//!   motion is never clamped to them.
//! - Unknown `:sections` (e.g. `:skin`) are skipped; `#` lines are comments.

use std::collections::HashMap;
use std::io::Read;

use glam::{DMat3, DVec3};

mod write;

pub(super) use write::is_token;
pub use write::write;

use super::text::{Lines, Token, parse_f64, tokens};
use super::{AngleUnit, Axis, Channel, Joint, Limits, OffsetFrame, ParseError};
use super::{ParseErrorKind as K, Skeleton};
use crate::limit::LimitExceeded;

/// Meters per inch, Acclaim's base length unit.
pub const INCH: f64 = 0.0254;

/// Returns a [`ParseError`] `K::$kind(message)` at token `$tok` of line `$n`.
macro_rules! bail {
    ($kind:ident, $n:expr, $tok:expr, $($msg:tt)+) => {
        return Err(ParseError::new(K::$kind(format!($($msg)+)), $n, Some($tok.column)))
    };
}
pub(super) use bail;

/// Reads an ASF skeleton; see the module doc for how it maps.
pub fn parse(reader: impl Read, limits: &Limits) -> Result<Skeleton, ParseError> {
    let mut lines = Lines::new(reader, limits);
    let mut parser = Parser { limits: *limits, ..Parser::default() };
    let mut text = String::new();
    while next_line(&mut lines, &mut text)? {
        let toks: Vec<Token> = tokens(&text).collect();
        parser.line(&toks, lines.number())?;
    }
    parser.finish()
}

/// Copies the next line into `text`, so that the reader is free to report
/// the line number while the copy is parsed; false at end of file.
pub(super) fn next_line(
    lines: &mut Lines<impl Read>,
    text: &mut String,
) -> Result<bool, ParseError> {
    text.clear();
    let Some(line) = lines.next_line()? else {
        return Ok(false);
    };
    text.push_str(line);
    Ok(true)
}

fn fail<T>(kind: K, line: usize) -> Result<T, ParseError> {
    Err(ParseError::new(kind, line, None))
}

#[derive(Debug, Default, Clone, Copy, PartialEq)]
enum Section {
    #[default]
    None,
    Units,
    Root,
    Bonedata,
    Hierarchy,
    /// `:version`, `:name`, `:documentation` and unknown sections.
    Skipped,
}

#[derive(Default)]
struct Parser {
    limits: Limits,
    section: Section,
    /// Sections entered, with their lines.
    seen: Vec<(Section, usize)>,
    content: bool,
    angle_unit: Option<AngleUnit>,
    length: Option<f64>,
    root: Part,
    bones: Vec<Bone>,
    names: HashMap<String, usize>,
    open: Option<Bone>,
    hierarchy: Hierarchy,
}

/// What the root and a bone both turn into a [`Joint`].
#[derive(Default)]
struct Part {
    offset: DVec3,
    /// Angles about X, Y, Z in the file's unit.
    angles: [f64; 3],
    /// `None` for the default `XYZ`.
    order: Option<[Axis; 3]>,
    channels: Vec<Channel>,
}

impl Part {
    fn joint(&self, name: &str, parent: Option<usize>, unit: AngleUnit) -> Joint {
        let order = self.order.unwrap_or([Axis::X, Axis::Y, Axis::Z]);
        // C: the first axis of the order string is applied first.
        let axis = order.iter().fold(DMat3::IDENTITY, |c, &a| {
            a.rotation(unit.to_radians(self.angles[a as usize])) * c
        });
        Joint {
            name: name.into(),
            parent,
            offset: self.offset,
            offset_frame: OffsetFrame::Own,
            axis,
            channels: self.channels.clone(),
            rotation_order: rotation_order(&self.channels),
            end_site: false,
        }
    }
}

#[derive(Default)]
struct Bone {
    name: String,
    line: usize,
    part: Part,
    /// Keys given so far, to reject repeats and find missing ones.
    keys: Vec<String>,
    direction: (DVec3, usize),
    length: f64,
    /// Line of `limits` and the pairs closed so far.
    limits: Option<(usize, usize)>,
    /// Values read inside a still-open `(`.
    pair: Option<usize>,
    /// The last key was `limits`, so a line opening with `(`, or any line
    /// while a pair is open, continues it.
    in_limits: bool,
}

#[derive(Default)]
struct Hierarchy {
    begin: Option<usize>,
    closed: bool,
    /// Per node (0 = root, i + 1 = bone i): children in listed order.
    children: Vec<Vec<usize>>,
    /// Per node: line and column where it is listed as a child.
    listed: Vec<Option<(usize, usize)>>,
}

impl Parser {
    fn line(&mut self, toks: &[Token], n: usize) -> Result<(), ParseError> {
        let Some(first) = toks.first() else {
            return Ok(());
        };
        if first.text.starts_with('#') {
            return Ok(());
        }
        self.content = true;
        let Some(key) = first.text.strip_prefix(':') else {
            return self.section_line(first, &toks[1..], n);
        };
        self.enter(key, first, n)?;
        match toks.get(1) {
            Some(next) => self.section_line(next, &toks[2..], n),
            None => Ok(()),
        }
    }

    fn enter(&mut self, key: &str, tok: &Token, n: usize) -> Result<(), ParseError> {
        let h = &self.hierarchy;
        if self.open.is_some() || (h.begin.is_some() && !h.closed) {
            bail!(Syntax, n, tok, "{:?} inside a `begin` block", tok.text);
        }
        let section = match key.to_ascii_lowercase().as_str() {
            "units" => Section::Units,
            "root" => Section::Root,
            "bonedata" => Section::Bonedata,
            "hierarchy" => Section::Hierarchy,
            _ => Section::Skipped,
        };
        if section != Section::Skipped && self.seen_at(section).is_some() {
            bail!(Syntax, n, tok, "second {:?} section", tok.text);
        }
        if section == Section::Hierarchy {
            if self.seen_at(Section::Bonedata).is_none() {
                bail!(Syntax, n, tok, "`:hierarchy` before `:bonedata`");
            }
            let nodes = self.bones.len() + 1;
            self.hierarchy.children = vec![Vec::new(); nodes];
            self.hierarchy.listed = vec![None; nodes];
        }
        self.seen.push((section, n));
        self.section = section;
        Ok(())
    }

    fn seen_at(&self, section: Section) -> Option<usize> {
        self.seen.iter().find(|s| s.0 == section).map(|s| s.1)
    }

    fn section_line(&mut self, key: &Token, rest: &[Token], n: usize) -> Result<(), ParseError> {
        let lower = key.text.to_ascii_lowercase();
        let root = &mut self.root;
        match (self.section, lower.as_str()) {
            (Section::None, _) => bail!(Syntax, n, key, "text before the first `:` keyword"),
            (Section::Skipped, _) => {}
            (Section::Units, "mass") => drop(parse_f64(exactly(key, rest, 1, n)?[0], n)?),
            (Section::Units, "length") => {
                let tok = exactly(key, rest, 1, n)?[0];
                let length = parse_f64(tok, n)?;
                if length <= 0.0 {
                    bail!(Invalid, n, tok, "length unit {length} is not positive");
                }
                self.length = Some(length);
            }
            (Section::Units, "angle") => {
                let tok = exactly(key, rest, 1, n)?[0];
                self.angle_unit = Some(match tok.text.to_ascii_lowercase().as_str() {
                    "deg" | "degree" | "degrees" => AngleUnit::Degrees,
                    "rad" | "radian" | "radians" => AngleUnit::Radians,
                    _ => bail!(Syntax, n, tok, "angle unit is not deg or rad"),
                });
            }
            (Section::Root, "order") => root.channels = channels(rest, n, true)?,
            (Section::Root, "axis") => {
                root.order = Some(axis_order(exactly(key, rest, 1, n)?[0], n)?)
            }
            (Section::Root, "position") => root.offset = vec3(key, rest, n)?,
            (Section::Root, "orientation") => root.angles = vec3(key, rest, n)?.to_array(),
            (Section::Bonedata, _) => return self.bone_line(key, rest, n),
            (Section::Hierarchy, _) => return self.hierarchy_line(key, rest, n),
            _ => bail!(Syntax, n, key, "unknown key {:?}", key.text),
        }
        Ok(())
    }

    fn bone_line(&mut self, key: &Token, rest: &[Token], n: usize) -> Result<(), ParseError> {
        let Some(bone) = &mut self.open else {
            if !key.text.eq_ignore_ascii_case("begin") {
                bail!(Syntax, n, key, "expected `begin`, found {:?}", key.text);
            }
            exactly(key, rest, 0, n)?;
            let (joints, max) = (self.bones.len() + 2, self.limits.max_joints);
            if joints > max {
                let e = LimitExceeded::new("max_joints", "joints", joints as f64, max as f64);
                return Err(ParseError::new(K::Limit(e), n, Some(key.column)));
            }
            self.open = Some(Bone { line: n, ..Bone::default() });
            return Ok(());
        };
        if bone.in_limits && (key.text.starts_with('(') || bone.pair.is_some()) {
            return bone.limit_tokens(std::slice::from_ref(key).iter().chain(rest), n);
        }
        bone.in_limits = false;
        let lower = key.text.to_ascii_lowercase();
        if bone.keys.contains(&lower) {
            bail!(Syntax, n, key, "second {lower:?} in one bone");
        }
        bone.keys.push(lower.clone());
        match lower.as_str() {
            "end" => {
                exactly(key, rest, 0, n)?;
                let bone = self.open.take().unwrap_or_default();
                return self.close_bone(bone, key, n);
            }
            "id" => drop(exactly(key, rest, 1, n)?),
            "bodymass" | "cofmass" => {}
            "name" => {
                let name = exactly(key, rest, 1, n)?[0];
                if name.text == "root" || self.names.contains_key(name.text) {
                    bail!(Invalid, n, name, "bone name {:?} is taken", name.text);
                }
                bone.name = name.text.into();
            }
            "direction" => bone.direction = (vec3(key, rest, n)?, n),
            "length" => {
                let tok = exactly(key, rest, 1, n)?[0];
                bone.length = parse_f64(tok, n)?;
                if bone.length < 0.0 {
                    bail!(Invalid, n, tok, "negative bone length");
                }
            }
            "axis" => {
                let v = exactly(key, rest, 4, n)?;
                bone.part.angles = vec3(key, &v[..3], n)?.to_array();
                bone.part.order = Some(axis_order(v[3], n)?);
            }
            "dof" => bone.part.channels = channels(rest, n, false)?,
            "limits" => {
                bone.limits = Some((n, 0));
                bone.in_limits = true;
                return bone.limit_tokens(rest.iter(), n);
            }
            _ => bail!(Syntax, n, key, "unknown bone key {:?}", key.text),
        }
        Ok(())
    }

    fn close_bone(&mut self, mut bone: Bone, end: &Token, n: usize) -> Result<(), ParseError> {
        let given = |k: &&str| bone.keys.iter().any(|g| g == k);
        if let Some(key) = ["name", "direction", "length"].iter().find(|k| !given(k)) {
            bail!(Syntax, n, end, "the bone from line {} has no `{key}`", bone.line);
        }
        let dofs = bone.part.channels.len();
        if let Some((line, pairs)) = bone.limits.filter(|&(_, p)| p != dofs) {
            let msg = format!("bone {} has {dofs} dofs but {pairs} limits", bone.name);
            return fail(K::Invalid(msg), line);
        }
        let (direction, line) = bone.direction;
        let Some(unit) = direction.try_normalize().or((bone.length == 0.0).then_some(DVec3::X))
        else {
            return fail(K::Invalid(format!("bone {} has no direction", bone.name)), line);
        };
        bone.part.offset = unit * bone.length;
        self.names.insert(bone.name.clone(), self.bones.len());
        self.bones.push(bone);
        Ok(())
    }

    fn hierarchy_line(&mut self, key: &Token, rest: &[Token], n: usize) -> Result<(), ParseError> {
        let h = &mut self.hierarchy;
        match (h.begin, h.closed, key.text.to_ascii_lowercase().as_str()) {
            (None, _, "begin") => h.begin = Some(n),
            (Some(_), false, "end") => h.closed = true,
            (Some(_), false, _) => return self.hierarchy_entry(key, rest, n),
            _ => bail!(Syntax, n, key, "unexpected {:?} in `:hierarchy`", key.text),
        }
        exactly(key, rest, 0, n).map(drop)
    }

    fn hierarchy_entry(&mut self, key: &Token, rest: &[Token], n: usize) -> Result<(), ParseError> {
        let node = |t: &Token| match self.names.get(t.text) {
            _ if t.text == "root" => Ok(0),
            Some(&i) => Ok(i + 1),
            None => bail!(UnknownBone, n, t, "{}", t.text),
        };
        let parent = node(key)?;
        let h = &mut self.hierarchy;
        for child in rest {
            let c = node(child)?;
            if c == 0 || c == parent {
                bail!(Invalid, n, child, "{} cannot be a child here (cycle)", child.text);
            }
            if let Some((line, _)) = h.listed[c] {
                bail!(Invalid, n, child, "a second parent; the first is on line {line}");
            }
            h.listed[c] = Some((n, child.column));
            h.children[parent].push(c);
        }
        Ok(())
    }

    fn finish(self) -> Result<Skeleton, ParseError> {
        let h = &self.hierarchy;
        if !self.content {
            return Err(ParseError::whole_file(K::Empty));
        } else if let Some(bone) = &self.open {
            return fail(K::Truncated("bone without `end`".into()), bone.line);
        } else if let (Some(begin), false) = (h.begin, h.closed) {
            return fail(K::Truncated("`:hierarchy` without `end`".into()), begin);
        }
        let sections = (self.seen_at(Section::Root), self.seen_at(Section::Bonedata), h.begin);
        let (Some(_), Some(bonedata), Some(_)) = sections else {
            let msg = "needs `:root`, `:bonedata` and `:hierarchy`".into();
            return Err(ParseError::whole_file(K::MissingSkeleton(msg)));
        };
        if self.bones.is_empty() {
            return fail(K::MissingSkeleton("`:bonedata` has no bones".into()), bonedata);
        }
        let unit = self.angle_unit.unwrap_or(AngleUnit::Degrees);
        let mut joints = vec![self.root.joint("root", None, unit)];
        // Iterative depth-first walk, so no input can overflow the stack.
        // Each node has at most one parent and root none: a tree, no revisits.
        let mut stack: Vec<_> = h.children[0].iter().rev().map(|&c| (c, 0, 2)).collect();
        let mut reached = vec![false; h.children.len()];
        while let Some((node, parent, depth)) = stack.pop() {
            if depth > self.limits.max_depth {
                let (line, column) = h.listed[node].unwrap_or_default();
                let max = self.limits.max_depth as f64;
                let e = LimitExceeded::new("max_depth", "hierarchy depth", depth as f64, max);
                return Err(ParseError::new(K::Limit(e), line, Some(column)));
            }
            reached[node] = true;
            let bone = &self.bones[node - 1];
            let index = joints.len();
            joints.push(bone.part.joint(&bone.name, Some(parent), unit));
            stack.extend(h.children[node].iter().rev().map(|&c| (c, index, depth + 1)));
        }
        if let Some(node) = (1..reached.len()).find(|&i| !reached[i]) {
            let bone = &self.bones[node - 1];
            let msg = format!("bone {} is not connected to root", bone.name);
            let (line, column) = h.listed[node].map_or((bone.line, None), |(l, c)| (l, Some(c)));
            return Err(ParseError::new(K::Invalid(msg), line, column));
        }
        let meters_per_unit = Some(INCH / self.length.unwrap_or(1.0));
        Ok(Skeleton { joints, angle_unit: unit, meters_per_unit })
    }
}

impl Bone {
    /// Reads `(lo hi)` pairs, parentheses attached to the numbers or not.
    fn limit_tokens<'t, 'a: 't>(
        &mut self,
        toks: impl Iterator<Item = &'t Token<'a>>,
        n: usize,
    ) -> Result<(), ParseError> {
        for tok in toks {
            let mut core = tok.text;
            while let Some(rest) = core.strip_prefix('(') {
                if self.pair.replace(0).is_some() {
                    bail!(Syntax, n, tok, "`(` inside a limits pair");
                }
                core = rest;
            }
            let closes = core.len() - core.trim_end_matches(')').len();
            core = core.trim_end_matches(')');
            if !core.is_empty() {
                let Some(count) = self.pair.as_mut().filter(|c| **c < 2) else {
                    bail!(Syntax, n, tok, "limits need pairs `(lo hi)`");
                };
                *count += 1;
                if !matches!(core.to_ascii_lowercase().as_str(), "inf" | "+inf" | "-inf") {
                    parse_f64(Token { text: core, ..*tok }, n)?;
                }
            }
            for _ in 0..closes {
                let pairs = self.limits.map_or(0, |(_, p)| p);
                if self.pair.take() != Some(2) || pairs >= 6 {
                    bail!(Syntax, n, tok, "limits need up to six pairs `(lo hi)`");
                }
                self.limits = self.limits.map(|(l, p)| (l, p + 1));
            }
        }
        Ok(())
    }
}

fn exactly<'t, 'a>(
    key: &Token,
    rest: &'t [Token<'a>],
    count: usize,
    n: usize,
) -> Result<&'t [Token<'a>], ParseError> {
    if rest.len() != count {
        let at = rest.get(count).unwrap_or(key);
        bail!(Syntax, n, at, "{:?} takes {count} values", key.text);
    }
    Ok(rest)
}

fn vec3(key: &Token, rest: &[Token], n: usize) -> Result<DVec3, ParseError> {
    let v: Result<Vec<f64>, _> =
        exactly(key, rest, 3, n)?.iter().map(|t| parse_f64(*t, n)).collect();
    Ok(DVec3::from_slice(&v?))
}

fn axis_of(letter: u8) -> Option<Axis> {
    match letter.to_ascii_lowercase() {
        b'x' => Some(Axis::X),
        b'y' => Some(Axis::Y),
        b'z' => Some(Axis::Z),
        _ => None,
    }
}

fn axis_order(tok: Token, n: usize) -> Result<[Axis; 3], ParseError> {
    let axes: Option<Vec<Axis>> = tok.text.bytes().map(axis_of).collect();
    match axes.as_deref() {
        Some(&[a, b, c]) if a != b && b != c && a != c => Ok([a, b, c]),
        _ => bail!(Syntax, n, tok, "axis order {:?} is not like XYZ", tok.text),
    }
}

/// `TX RY …` (root `order`) or `tx ry …` (`dof`), without repeats.
fn channels(toks: &[Token], n: usize, root: bool) -> Result<Vec<Channel>, ParseError> {
    let mut out = Vec::new();
    for tok in toks {
        let channel = match tok.text.to_ascii_lowercase().as_bytes() {
            [b't', a] => axis_of(*a).map(Channel::Translation),
            [b'r', a] => axis_of(*a).map(Channel::Rotation),
            b"l" if !root => bail!(Syntax, n, tok, "the length dof `l` is not supported"),
            _ => None,
        };
        match channel {
            Some(c) if !out.contains(&c) => out.push(c),
            _ => bail!(Syntax, n, tok, "unknown or repeated channel {:?}", tok.text),
        }
    }
    Ok(out)
}

pub(super) fn rotation_order(channels: &[Channel]) -> Vec<Axis> {
    let rotation = |c: &Channel| match *c {
        Channel::Rotation(a) => Some(a),
        Channel::Translation(_) => None,
    };
    channels.iter().rev().filter_map(rotation).collect()
}
