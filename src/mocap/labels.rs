//! (in progress)
pub struct Labels;
