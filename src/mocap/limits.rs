//! Bounds every parser enforces, so no input can make us allocate or loop
//! without limit.

/// Upper bounds on what a clip or skeleton file may contain.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Bytes read from one file.
    pub max_bytes: u64,
    /// Frames in one clip.
    pub max_frames: usize,
    /// Joints (bones, end sites included) in one skeleton.
    pub max_joints: usize,
    /// Nesting depth of the joint hierarchy.
    pub max_depth: usize,
    /// Bytes on one line.
    pub max_line_bytes: usize,
}

impl Default for Limits {
    /// Generous for real capture (a CMU clip is < 1 MB, < 10k frames,
    /// 31 bones) and small enough that a hostile file cannot hurt the server.
    fn default() -> Self {
        Self {
            max_bytes: 256 << 20,
            max_frames: 1_000_000,
            max_joints: 1024,
            max_depth: 128,
            max_line_bytes: 1 << 20,
        }
    }
}
