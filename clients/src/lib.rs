//! Everything around the mapmae service that the server never runs: the typed HTTP client every
//! binary shares ([`api`]), the concurrent-agent load generator ([`load`]), the studies, and the
//! offline pipeline behind the weights: map datasets ([`dataset`]), the floor-plan generator
//! ([`procgen`]), the trainer ([`train`]), evaluation ([`eval`], [`scoring`]) and the fit of
//! the served label rule ([`labels_fit`]) and of a class model's calibration ([`calibration`]).

pub mod api;
pub mod calibration;
pub mod dataset;
pub mod eval;
pub mod labels_fit;
pub mod load;
pub mod procgen;
pub mod scoring;
pub mod studies;
pub mod train;

pub use api::{ClientError, MapRequestBody, MapmaeClient, RetryPolicy};
