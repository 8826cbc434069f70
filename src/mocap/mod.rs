//! Motion capture in: parsers for BVH and Acclaim ASF/AMC, one skeleton
//! model both map onto, forward kinematics to global joint positions in
//! meters, the root's ground trajectory, resampling to the graph rate and
//! behavior labels. [`ingest`] is the entry point: bytes in, a clip in
//! meters out; nothing here opens a file.
//!
//! # Conventions
//! - Mocap space is y-up, as both formats are. Positions from [`fk`] are in
//!   meters in that space.
//! - The ground plane is `(x, y) = (x_m, -z_m)`; heading is measured
//!   counter-clockwise from ground +x. A positive rotation about mocap +y is
//!   therefore a left turn on the ground, as it is in the data.
//! - Angles inside the crate are radians; times are seconds.
//!
//! # Exporters
//! What a file leaves implicit is read from the clip itself, never from
//! its zero pose or its leaves: whether a joint's translation channels add
//! to its offset or replace it ([`TranslationRule`]), where the figure
//! faces and how tall it stands ([`Body`]), and whether a person could
//! have made it at all ([`plausible`]).

pub mod amc;
pub mod asf;
mod body;
pub mod bvh;
mod error;
pub mod files;
pub mod fk;
mod ground;
pub mod ingest;
pub mod labels;
mod limits;
pub mod mirror;
pub mod plausible;
pub mod resample;
mod skeleton;
mod text;

pub use body::{Body, Facing, FacingSource};
pub use error::{ParseError, ParseErrorKind};
pub use fk::{Poses, Rig, Trajectory, TranslationRule};
pub use ground::{GroundPose, PoseFrame, WINDOW_S, window_half_frames, wrap_angle};
pub use ingest::{
    Clip, ClipFormat, ClipHeader, LengthUnit, TYPICAL_HEIGHT_M, infer_unit, read_clip,
};
pub use labels::Labels;
pub use limits::Limits;
pub use mirror::MirrorError;
pub use plausible::{ClipWarning, Figure};
/// The version of how clips are read into motion (units, forward
/// kinematics, facing, height). Bump it whenever the poses a clip reads as
/// may change: graphs built under an older reader are then rebuilt.
/// Version 2 decides translation channels by what they hold and takes the
/// facing from the feet.
pub const READER_VERSION: u32 = 2;

pub use skeleton::{AngleUnit, Axis, Channel, Joint, Motion, OffsetFrame, Skeleton};
