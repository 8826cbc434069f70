//! (in progress)
pub struct Poses;
pub struct Trajectory;
