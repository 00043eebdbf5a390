//! The JSON shapes of the HTTP API, defined once and split by endpoint: the handlers answer
//! with them, the clients send and read them, and the OpenAPI document is generated from them
//! with the limits the server enforces. Optional request fields are left out when `None`, so a
//! client that serialises these gets the server's documented defaults.

pub mod error;
pub mod map;
pub mod plan;
pub mod predict;
pub mod probe;

pub use error::{ErrorBody, ErrorKind};
pub use map::{
    GridAnswer, HexColour, MapRequest, MapServerPayload, MaskReport, OccupancyAnswer,
    OccupancyBody, OccupancyRequest, TimingsMs,
};
pub use plan::{
    Coords, ExploreRequest, ExploreResponse, NavigateRequest, NavigateResponse, UncertaintyOptions,
};
pub use predict::{
    InpaintOutput, InpaintQuery, InpaintResponse, MapQuery, UncertaintyOutput, UncertaintyQuery,
    UncertaintyResponse,
};
pub use probe::{Info, Limits, ModelInfo, ProbeStatus, Status};

/// `schema` or `null`: what serde reads into an `Option` whose schema is written by hand.
pub(crate) fn nullable(
    schema: impl Into<utoipa::openapi::schema::Schema>,
) -> utoipa::openapi::schema::Schema {
    use utoipa::openapi::schema::{ObjectBuilder, OneOfBuilder, SchemaType, Type};
    OneOfBuilder::new()
        .item(schema.into())
        .item(ObjectBuilder::new().schema_type(SchemaType::new(Type::Null)))
        .into()
}
