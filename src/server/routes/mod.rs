//! One module per endpoint family.
pub mod predict;
pub mod probe;
