//! The OpenAPI document, generated from the handlers' annotations and the wire types;
//! `openapi.yaml` at the repository root is this document, kept current by a test.

use utoipa::openapi::header::HeaderBuilder;
use utoipa::openapi::path::Operation;
use utoipa::openapi::schema::{
    AllOfBuilder, ObjectBuilder, OneOfBuilder, Schema, SchemaType, Type,
};
use utoipa::openapi::{ContentBuilder, Ref, RefOr, ResponseBuilder};
use utoipa::OpenApi;

use super::routes::{plan, predict, probe};
use super::wire;

#[derive(OpenApi)]
#[openapi(
    info(
        title = "mapmae",
        description = "Map prediction for robot navigation: a masked autoencoder inpaints the unseen parts of top-down maps (RGB, semantic, binary, ROS occupancy grids), estimates per-pixel uncertainty, and plans with the prediction.",
        license(name = "Apache-2.0")
    ),
    paths(
        predict::inpaint,
        predict::uncertainty,
        predict::occupancy,
        plan::navigate,
        plan::explore,
        probe::health,
        probe::live,
        probe::info,
        probe::metrics,
    ),
    components(schemas(
        wire::ErrorBody,
        wire::ErrorKind,
        wire::MapRequest,
        wire::MapServerPayload,
        wire::OccupancyRequest,
        wire::GridAnswer,
        wire::InpaintResponse,
        wire::UncertaintyResponse,
        wire::MaskReport,
        wire::TimingsMs,
        wire::NavigateRequest,
        wire::NavigateResponse,
        wire::ExploreRequest,
        wire::ExploreResponse,
        wire::Coords,
        wire::UncertaintyOptions,
        wire::Status,
        wire::Info,
        wire::Limits,
        wire::ModelInfo,
    )),
    tags(
        (name = "predict", description = "Inpainting and uncertainty"),
        (name = "plan", description = "Navigation and exploration steps"),
        (name = "probe", description = "Health, info and metrics")
    )
)]
pub struct ApiDoc;

/// Request objects that take exactly one map source, and the sources they take. JSON Schema
/// states "exactly one" as a `oneOf` whose branches each require one source to be present and
/// not null; the derive cannot, so it is added to the generated component.
const ONE_SOURCE: &[(&str, &[(&str, Type)])] = &[
    (
        "MapRequest",
        &[
            ("image", Type::String),
            ("occupancy_grid", Type::Object),
            ("map_server", Type::Object),
        ],
    ),
    (
        "OccupancyRequest",
        &[
            ("occupancy_grid", Type::Object),
            ("map_server", Type::Object),
        ],
    ),
];

fn exactly_one_source(doc: &mut utoipa::openapi::OpenApi) {
    let Some(components) = doc.components.as_mut() else {
        return;
    };
    for (name, sources) in ONE_SOURCE {
        let Some(schema) = components.schemas.remove(*name) else {
            continue;
        };
        let mut one_of = OneOfBuilder::new();
        for (field, ty) in *sources {
            one_of = one_of.item(
                ObjectBuilder::new()
                    .property(
                        *field,
                        ObjectBuilder::new().schema_type(SchemaType::new(ty.clone())),
                    )
                    .required(*field),
            );
        }
        let combined: Schema = AllOfBuilder::new().item(schema).item(one_of).into();
        components
            .schemas
            .insert(name.to_string(), RefOr::T(combined));
    }
}

/// What the server's outer layers add to every operation, which no handler annotation sees:
/// the `x-request-id` header on every answer, 431 for oversized headers, and 408 for a body
/// that does not arrive in time on the operations that read one.
fn server_layers(doc: &mut utoipa::openapi::OpenApi) {
    let error = |description: &str| {
        RefOr::T(
            ResponseBuilder::new()
                .description(description)
                .content(
                    "application/json",
                    ContentBuilder::new()
                        .schema(Some(Ref::from_schema_name("ErrorBody")))
                        .build(),
                )
                .build(),
        )
    };
    let request_id = HeaderBuilder::new()
        .schema(Some(
            ObjectBuilder::new().schema_type(SchemaType::new(Type::String)),
        ))
        .description(Some(
            "the request's id: the caller's `x-request-id` if it sent one, else a generated UUID; \
             every log line of the request carries it",
        ))
        .build();
    for item in doc.paths.paths.values_mut() {
        let ops: [(&mut Option<Operation>, bool); 2] =
            [(&mut item.get, false), (&mut item.post, true)];
        for (op, reads_body) in ops {
            let Some(op) = op.as_mut() else { continue };
            let responses = &mut op.responses.responses;
            responses
                .entry("431".into())
                .or_insert_with(|| error("request line and headers over --max-header-bytes"));
            if reads_body {
                responses.entry("408".into()).or_insert_with(|| {
                    error("the body did not arrive within --body-read-timeout-ms")
                });
            }
            for response in responses.values_mut() {
                if let RefOr::T(r) = response {
                    r.headers
                        .insert("x-request-id".into(), RefOr::T(request_id.clone()));
                }
            }
        }
    }
}

pub fn document() -> utoipa::openapi::OpenApi {
    let mut doc = ApiDoc::openapi();
    exactly_one_source(&mut doc);
    server_layers(&mut doc);
    doc
}

/// The document as YAML, exactly as committed in `openapi.yaml`.
pub fn yaml() -> String {
    document()
        .to_yaml()
        .unwrap_or_else(|e| format!("# cannot render: {e}\n"))
}
