//! One module per endpoint family.
pub mod plan;
pub mod predict;
pub mod probe;
