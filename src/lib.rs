//! mapmae: predict the unseen parts of top-down robot maps with a masked autoencoder.
//!
//! Data path of one request, one module per arrow: bytes -> [`mapio`] (decoding, validation,
//! masks) -> [`engine`] (queue, batching) -> [`model`] (the MAE forward) -> labels / composite /
//! variance -> [`planning`] (optional) -> encoded response ([`server`]).
pub mod engine;
pub mod grid;
pub mod inference;
pub mod labels;
pub mod mapio;
pub mod model;
pub mod nearest;
mod offload;
pub mod planning;
pub mod predictor;
pub mod server;
