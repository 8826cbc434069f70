//! The one skeleton model BVH and ASF/AMC both map onto, and a clip's raw
//! channel data. Forward kinematics ([`super::fk`]) reads only these types.

use glam::{DMat3, DVec3};

/// A coordinate axis of mocap space.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    /// The rotation by `angle` radians about this axis.
    #[must_use]
    pub fn rotation(self, angle: f64) -> DMat3 {
        match self {
            Axis::X => DMat3::from_rotation_x(angle),
            Axis::Y => DMat3::from_rotation_y(angle),
            Axis::Z => DMat3::from_rotation_z(angle),
        }
    }

    #[must_use]
    pub fn unit(self) -> DVec3 {
        match self {
            Axis::X => DVec3::X,
            Axis::Y => DVec3::Y,
            Axis::Z => DVec3::Z,
        }
    }
}

/// One column of a clip's per-frame data.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// Translation along an axis, in the skeleton's length unit.
    Translation(Axis),
    /// Rotation about an axis, in the skeleton's angle unit.
    Rotation(Axis),
}

/// Which rotation turns a joint's rest offset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OffsetFrame {
    /// BVH: the offset is fixed in the parent's frame, so the parent's global
    /// rotation turns it; the joint's own channels turn its children.
    Parent,
    /// ASF: the offset is the bone itself (direction × length), turned by the
    /// bone's own global rotation.
    Own,
}

/// Unit of rotation channel values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AngleUnit {
    Degrees,
    Radians,
}

impl AngleUnit {
    #[must_use]
    pub fn to_radians(self, value: f64) -> f64 {
        match self {
            AngleUnit::Degrees => value.to_radians(),
            AngleUnit::Radians => value,
        }
    }
}

/// One joint. Joints are stored parents first, so one pass computes FK.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    pub name: String,
    /// Index of the parent joint; `None` for a root.
    pub parent: Option<usize>,
    /// Rest offset in the skeleton's length unit (see [`OffsetFrame`]). For
    /// a root, its rest position.
    pub offset: DVec3,
    pub offset_frame: OffsetFrame,
    /// ASF `axis`: the joint's local frame relative to the rest pose, so the
    /// local rotation is `axis · M · axisᵀ`. Identity for BVH.
    pub axis: DMat3,
    /// Data columns of this joint, in file order.
    pub channels: Vec<Channel>,
    /// Rotation axes in matrix-product order, left to right:
    /// `M = R(order[0]) · R(order[1]) · R(order[2])`. BVH lists channels in
    /// this order; ASF lists dofs in application order, so its parser stores
    /// them reversed.
    pub rotation_order: Vec<Axis>,
    /// A BVH `End Site` or an ASF bone end: it carries no channels.
    pub end_site: bool,
}

/// A joint hierarchy with its units.
#[derive(Debug, Clone, PartialEq)]
pub struct Skeleton {
    pub joints: Vec<Joint>,
    pub angle_unit: AngleUnit,
    /// Meters per length unit when the file says (ASF `:units length`);
    /// `None` for BVH, whose unit the uploader gives or AUTO infers.
    pub meters_per_unit: Option<f64>,
}

impl Skeleton {
    /// Index of the first data column of each joint, and the total count.
    #[must_use]
    pub fn channel_offsets(&self) -> (Vec<usize>, usize) {
        let mut offsets = Vec::with_capacity(self.joints.len());
        let mut total = 0;
        for joint in &self.joints {
            offsets.push(total);
            total += joint.channels.len();
        }
        (offsets, total)
    }

    #[must_use]
    pub fn channel_count(&self) -> usize {
        self.joints.iter().map(|j| j.channels.len()).sum()
    }

    /// Whether each joint is a leaf (has no child).
    #[must_use]
    pub fn leaves(&self) -> Vec<bool> {
        let mut leaf = vec![true; self.joints.len()];
        for joint in &self.joints {
            if let Some(p) = joint.parent {
                leaf[p] = false;
            }
        }
        leaf
    }

    #[must_use]
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }
}

/// A parsed clip: skeleton plus raw channel values per frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    pub skeleton: Skeleton,
    /// Source frame rate, frames per second.
    pub fps: f64,
    /// Row-major `frames × skeleton.channel_count()` channel values, in the
    /// file's units.
    pub values: Vec<f64>,
}

impl Motion {
    #[must_use]
    pub fn frame_count(&self) -> usize {
        self.values.len().checked_div(self.skeleton.channel_count()).unwrap_or(0)
    }

    /// The channel values of one frame.
    #[must_use]
    pub fn frame(&self, f: usize) -> &[f64] {
        let c = self.skeleton.channel_count();
        &self.values[f * c..(f + 1) * c]
    }
}
