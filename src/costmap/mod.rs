//! Cost maps: a motion graph unrolled over the ground into seconds to reach
//! every cell (Sukthankar et al. 2004, §3), and the planning queries on
//! top of them.

pub mod grid;

pub use grid::{CostMap, GridSpec};

// Queries over finished maps, and their pictures.
pub mod embed;
pub mod reach;
pub mod render;
pub mod select;
