//! Client side of the mapmae service: the typed HTTP client every binary shares ([`api`]) and
//! the concurrent-agent load generator ([`load`]).

pub mod api;
pub mod load;
pub mod studies;

pub use api::{ClientError, MapRequestBody, MapmaeClient, RetryPolicy};
