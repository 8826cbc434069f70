//! What a clip's posed frames say about the body it moves: its two legs,
//! the axis it faces along (and how sure that is), and how tall it stands.
//!
//! Nothing here trusts the zero pose or the leaves: exporters with joint
//! orients lay every bone along a local axis, and many end every chain in a
//! zero-length `End Site`. Every fact comes from frames as posed, from bones
//! that have length, so any two rigs of one global motion agree on it.
//!
//! # Facing
//! The forward axis is perpendicular to the hip line. Its sign comes from
//! the evidence, in this order:
//! 1. **the feet**: the last bone of each leg that has length (toe tip ←
//!    ball, or ball ← ankle when the toe's end site has zero length), when
//!    it lies nearer the ground plane than upright: toes point forward;
//! 2. **the knees**: a bent knee stands forward of its hip–ankle line;
//! 3. **nothing**: the axis nearest the file's local +z (the BVH and CMU
//!    convention), reported with [`FacingSource::Convention`] and zero
//!    confidence, so that the clip's report says the facing is a guess.
//!
//! A source counts when it agrees with itself: its signed agreement with
//! the axis over the sampled frames (a cosine, 1 for toes straight ahead)
//! is at least [`CONFIDENT`]. Feet and knees that confidently disagree
//! also fall to the convention: such a rig cannot be read either way.
//!
//! # Height
//! The standing height is the top of the head chain over the floor: the
//! highest leaf that is no leg's (the head tip, end sites included) less
//! the floor, the median over posed frames of the lowest leg joint. A clip
//! is measured at the height it stands at for a tenth of its frames (the
//! 90th percentile), so that a run's forward lean or a stoop now and then
//! does not shrink the performer, and a raised arm, not being the head,
//! does not make anyone taller. The body's length, head tip to the
//! farthest leg joint at the same quantile, is the same whether the body
//! stands or lies, so a crawl can be told from a child.

use glam::{DMat3, DVec3};

use super::Skeleton;
use crate::stats::{median, quantile};

/// Least agreement (a mean cosine) that lets a source pick the facing's
/// sign.
pub const CONFIDENT: f64 = 0.5;

/// Least mean length, as a fraction of the leg, of the evidence a source
/// rests on (a foot's ground projection, a knee's bend): less is noise.
const USABLE: f64 = 0.02;

/// What gave the facing its sign.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum FacingSource {
    /// The feet: toes point forward.
    Feet,
    /// The knees: a bent knee points forward.
    Knees,
    /// Nothing in the motion: the file's +z convention, a guess.
    Convention,
}

impl FacingSource {
    /// The name reports use: `feet`, `knees` or `convention`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            FacingSource::Feet => "feet",
            FacingSource::Knees => "knees",
            FacingSource::Convention => "convention",
        }
    }
}

/// Where a clip faces, and how sure that is.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Facing {
    pub source: FacingSource,
    /// The source's agreement with the axis, 0 to 1 (0 for the
    /// convention).
    pub confidence: f64,
}

impl Facing {
    /// Whether the sign is a guess: no source agreed with itself enough.
    #[must_use]
    pub fn is_ambiguous(&self) -> bool {
        self.source == FacingSource::Convention || self.confidence < CONFIDENT
    }
}

/// The body facts of one clip, in the file's length unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// The forward axis in the pelvis's own frame, unit length.
    pub forward: DVec3,
    pub facing: Facing,
    /// Standing height, file units; zero for a clip without frames.
    pub height: f64,
    /// Head tip to the farthest leg joint, file units, whatever the
    /// posture; zero without frames.
    pub length: f64,
}

/// Sampled frames posed in file units: positions and global rotations of
/// every joint, frame after frame.
pub(super) struct Posed {
    pub joints: usize,
    pub positions: Vec<DVec3>,
    pub rotations: Vec<DMat3>,
}

impl Posed {
    fn frames(&self) -> usize {
        self.positions.len().checked_div(self.joints).unwrap_or(0)
    }

    fn at(&self, frame: usize, joint: usize) -> DVec3 {
        self.positions[frame * self.joints + joint]
    }

    fn rotation(&self, frame: usize, joint: usize) -> DMat3 {
        self.rotations[frame * self.joints + joint]
    }

    /// The median over frames of `value(frame)`; zero without frames.
    fn median(&self, value: impl Fn(usize) -> f64) -> f64 {
        median((0..self.frames()).map(value)).unwrap_or(0.0)
    }
}

fn flat(v: DVec3) -> DVec3 {
    DVec3::new(v.x, 0.0, v.z)
}

impl Body {
    /// The body facts of `posed`, frames of a motion of `skeleton` whose
    /// translation `pelvis` carries.
    pub(super) fn of(skeleton: &Skeleton, posed: &Posed, pelvis: usize) -> Self {
        let legs = Leg::find(skeleton, posed, pelvis);
        let (forward, facing) = facing(posed, &legs, pelvis);
        let (height, length) = stature(skeleton, posed, &legs);
        Self { forward, facing, height, length }
    }
}

/// One leg: its joints from the lowest leaf up to the child of the joint
/// both legs branch from.
struct Leg {
    chain: Vec<usize>,
    /// The joint both legs hang from (the pelvis, or one below it).
    branch: usize,
    /// The last bone with length, as (lower joint, upper joint), and
    /// whether it lies nearer the ground than upright (a foot).
    lowest_bone: Option<(usize, usize, bool)>,
    /// (ankle, knee, hip): the knee is the joint nearest half the hip's
    /// height, the others the next joints apart from it.
    knee: Option<(usize, usize, usize)>,
    /// Sum of the chain's bone lengths (median over frames).
    length: f64,
}

impl Leg {
    /// The two legs: the two lowest leaves (in the median posed frame)
    /// under the pelvis whose chains part at or below it.
    fn find(skeleton: &Skeleton, posed: &Posed, pelvis: usize) -> Vec<Leg> {
        let n = skeleton.joints.len();
        let leaf = skeleton.leaves();
        let up_to_pelvis = |leaf: usize| -> Option<Vec<usize>> {
            let mut chain = vec![leaf];
            let mut j = leaf;
            while let Some(p) = skeleton.joints[j].parent {
                chain.push(p);
                if p == pelvis {
                    return Some(chain);
                }
                j = p;
            }
            None
        };
        let y: Vec<f64> = (0..n).map(|j| posed.median(|f| posed.at(f, j).y)).collect();
        let mut leaves: Vec<Vec<usize>> =
            (0..n).filter(|&j| leaf[j] && j != pelvis).filter_map(up_to_pelvis).collect();
        leaves.sort_by(|a, b| y[a[0]].total_cmp(&y[b[0]]).then(a[0].cmp(&b[0])));
        let mut leaves = leaves.into_iter();
        let Some(first) = leaves.next() else { return Vec::new() };
        // Two leaves of one foot (toe and heel) part at the ankle: legs
        // part at least half way up from the floor to the pelvis.
        let high = y[first[0]] + 0.5 * (y[pelvis] - y[first[0]]);
        for second in leaves {
            // Both chains end at the pelvis; they part below their last
            // shared joint.
            let shared = first.iter().rev().zip(second.iter().rev()).take_while(|(a, b)| a == b);
            let depth = shared.count();
            let branch = first[first.len() - depth];
            let (a, b) = (&first[..first.len() - depth], &second[..second.len() - depth]);
            if a.is_empty() || b.is_empty() || y[branch] < high {
                continue;
            }
            return [a, b]
                .into_iter()
                .map(|chain| Leg::new(chain.to_vec(), branch, posed))
                .collect();
        }
        Vec::new()
    }

    fn new(chain: Vec<usize>, branch: usize, posed: &Posed) -> Self {
        let upper = |i: usize| chain.get(i + 1).copied().unwrap_or(branch);
        let bone = |lower: usize, upper: usize| {
            posed.median(|f| (posed.at(f, lower) - posed.at(f, upper)).length())
        };
        let lengths: Vec<f64> = (0..chain.len()).map(|i| bone(chain[i], upper(i))).collect();
        let length: f64 = lengths.iter().sum();
        let lowest_bone = (0..chain.len()).find(|&i| lengths[i] > USABLE * length).map(|i| {
            let (lower, up) = (chain[i], upper(i));
            let lying = posed.median(|f| {
                let v = posed.at(f, lower) - posed.at(f, up);
                flat(v).length() / v.length().max(f64::MIN_POSITIVE)
            });
            (lower, up, lying >= std::f64::consts::FRAC_1_SQRT_2)
        });
        Self { knee: knee(&chain, branch, posed, length), chain, branch, lowest_bone, length }
    }

    /// The foot's direction on the ground in frame `f`: zero when the
    /// leg's last bone with length is no foot.
    fn foot(&self, posed: &Posed, f: usize) -> DVec3 {
        match self.lowest_bone {
            Some((lower, upper, true)) => flat(posed.at(f, lower) - posed.at(f, upper)),
            _ => DVec3::ZERO,
        }
    }

    /// How far the knee stands off its hip–ankle line, on the ground, in
    /// frame `f`.
    fn bend(&self, posed: &Posed, f: usize) -> DVec3 {
        let Some((ankle, knee, hip)) = self.knee else { return DVec3::ZERO };
        let (a, k, h) = (posed.at(f, ankle), posed.at(f, knee), posed.at(f, hip));
        let Some(line) = (h - a).try_normalize() else { return DVec3::ZERO };
        let off_line = (k - a) - line * (k - a).dot(line);
        flat(off_line)
    }
}

/// The knee of a leg chain and the joints beside it: the joint whose
/// median height is nearest half the way from the lowest joint to the
/// branch, then the nearest joints below and above it that stand apart
/// from it (twist joints share a knee's position).
fn knee(
    chain: &[usize],
    branch: usize,
    posed: &Posed,
    length: f64,
) -> Option<(usize, usize, usize)> {
    let y = |j: usize| posed.median(|f| posed.at(f, j).y);
    let (low, top) = (y(chain[0]), y(branch));
    let half = 0.5 * (low + top);
    let (k, &knee) = chain
        .iter()
        .enumerate()
        .skip(1)
        .min_by(|a, b| (y(*a.1) - half).abs().total_cmp(&(y(*b.1) - half).abs()))?;
    let apart = |j: usize| {
        posed.median(|f| (posed.at(f, j) - posed.at(f, knee)).length()) > USABLE * length
    };
    let ankle = chain[..k].iter().rev().copied().find(|&j| apart(j))?;
    let hip = chain[k + 1..].iter().copied().chain([branch]).find(|&j| apart(j))?;
    Some((ankle, knee, hip))
}

/// The horizontal line from one hip to the other in frame `f`: each hip is
/// the joint of its leg nearest the branch that sits clearly beside it
/// (more than 5% of the leg's height away on the ground).
fn hip_line(posed: &Posed, f: usize, a: &Leg, b: &Leg) -> Option<DVec3> {
    let hip = |leg: &Leg| {
        let root = posed.at(f, leg.branch);
        let height = (root.y - posed.at(f, leg.chain[0]).y).abs();
        leg.chain
            .iter()
            .rev()
            .copied()
            .find(|&j| flat(posed.at(f, j) - root).length() > 0.05 * height)
    };
    let (ha, hb) = (hip(a)?, hip(b)?);
    Some(flat(posed.at(f, ha) - posed.at(f, hb)))
}

/// The signed agreement of some evidence with an axis over frames: a
/// length-weighted mean cosine.
#[derive(Default)]
struct Vote {
    along: f64,
    total: f64,
    frames: usize,
}

impl Vote {
    fn add(&mut self, axis: DVec3, evidence: DVec3) {
        self.along += axis.dot(evidence);
        self.total += evidence.length();
        self.frames += 1;
    }

    /// The agreement in `[-1, 1]`, when the evidence's mean length is at
    /// least `usable`.
    fn agreement(&self, usable: f64) -> Option<f64> {
        let mean = self.total / self.frames.max(1) as f64;
        (self.frames > 0 && mean >= usable && mean > 0.0).then(|| self.along / self.total)
    }
}

/// The forward axis in the pelvis's frame and where its sign came from.
fn facing(posed: &Posed, legs: &[Leg], pelvis: usize) -> (DVec3, Facing) {
    let (mut axis, mut feet, mut knees) = (DVec3::ZERO, Vote::default(), Vote::default());
    let mut leg_length = 0.0;
    if let [a, b] = legs {
        leg_length = 0.5 * (a.length + b.length);
        for f in 0..posed.frames() {
            let Some(across) =
                hip_line(posed, f, a, b).and_then(|l| l.cross(DVec3::Y).try_normalize())
            else {
                continue;
            };
            axis += posed.rotation(f, pelvis).transpose() * across;
            feet.add(across, a.foot(posed, f) + b.foot(posed, f));
            knees.add(across, a.bend(posed, f) + b.bend(posed, f));
        }
    }
    let usable = USABLE * leg_length;
    let confident = |vote: Option<f64>| vote.filter(|v| v.abs() >= CONFIDENT);
    let (feet, knees) = (feet.agreement(usable), knees.agreement(usable));
    let chosen = match (confident(feet), confident(knees)) {
        (Some(f), Some(k)) if f.signum() != k.signum() => None,
        (Some(f), _) => Some((FacingSource::Feet, f)),
        (None, Some(k)) => Some((FacingSource::Knees, k)),
        (None, None) => None,
    };
    let Some(axis) = axis.try_normalize() else {
        return (DVec3::Z, Facing { source: FacingSource::Convention, confidence: 0.0 });
    };
    match chosen {
        Some((source, vote)) => (axis * vote.signum(), Facing { source, confidence: vote.abs() }),
        None => {
            let sign = if axis.z < 0.0 { -1.0 } else { 1.0 };
            (axis * sign, Facing { source: FacingSource::Convention, confidence: 0.0 })
        }
    }
}

/// Share of frames a figure must stand at least as tall as its measured
/// height (see the module docs).
const STANDING_QUANTILE: f64 = 0.9;

/// The standing height and the body's length, file units (see the module
/// docs).
fn stature(skeleton: &Skeleton, posed: &Posed, legs: &[Leg]) -> (f64, f64) {
    let n = skeleton.joints.len();
    if posed.frames() == 0 || n == 0 {
        return (0.0, 0.0);
    }
    let leaf = skeleton.leaves();
    let in_leg = |j: usize| legs.iter().any(|leg| leg.chain.contains(&j));
    let head = (0..n)
        .filter(|&j| leaf[j] && !in_leg(j))
        .map(|j| (posed.median(|f| posed.at(f, j).y), j))
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, j)| j);
    let leg_joints: Vec<usize> = if legs.is_empty() {
        (0..n).collect()
    } else {
        legs.iter().flat_map(|leg| leg.chain.iter().copied()).collect()
    };
    let top = |f: usize| match head {
        Some(j) => posed.at(f, j),
        None => {
            (0..n).map(|j| posed.at(f, j)).max_by(|a, b| a.y.total_cmp(&b.y)).unwrap_or_default()
        }
    };
    let floor = posed
        .median(|f| leg_joints.iter().map(|&j| posed.at(f, j).y).fold(f64::INFINITY, f64::min));
    let frames = 0..posed.frames();
    let height = quantile(frames.clone().map(|f| top(f).y - floor), STANDING_QUANTILE);
    let length = quantile(
        frames.map(|f| {
            leg_joints.iter().map(|&j| (top(f) - posed.at(f, j)).length()).fold(0.0, f64::max)
        }),
        STANDING_QUANTILE,
    );
    (height.unwrap_or(0.0).max(0.0), length.unwrap_or(0.0))
}
