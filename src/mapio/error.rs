//! The one error type of the map I/O layer.
//!
//! Every message is written for the caller who sent the bytes: it says what was wrong and what to
//! send instead, because the HTTP layer forwards it verbatim in a 4xx body.

use thiserror::Error;

/// What can go wrong while turning caller bytes into model inputs, or model outputs back.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MapIoError {
    #[error("unrecognised image format (first bytes {first_bytes}): send a PNG or a binary (P5) or ASCII (P2) PGM")]
    UnknownFormat { first_bytes: String },

    #[error("image has a zero dimension ({width}x{height}): send a map with at least one pixel")]
    ZeroSize { width: u64, height: u64 },

    #[error("image of {width}x{height} pixels exceeds the limit of {max_pixels} pixels: crop or downsample the map")]
    TooLarge {
        width: u64,
        height: u64,
        max_pixels: u64,
    },

    #[error("{format} data is truncated: expected {expected} {unit}, found {found}; send the complete file")]
    Truncated {
        format: &'static str,
        unit: &'static str,
        expected: u64,
        found: u64,
    },

    #[error("cannot decode {format}: {detail}")]
    Decode {
        format: &'static str,
        detail: String,
    },

    #[error("cannot encode {format}: {detail}")]
    Encode {
        format: &'static str,
        detail: String,
    },

    #[error("invalid base64: {detail}; send standard base64 (optionally as a data: URL)")]
    Base64 { detail: String },

    #[error("{what} is {got_width}x{got_height} but must be {width}x{height} to match the map")]
    SizeMismatch {
        what: &'static str,
        width: usize,
        height: usize,
        got_width: usize,
        got_height: usize,
    },

    #[error("{what} has {got} entries but must have {expected}")]
    LengthMismatch {
        what: &'static str,
        expected: usize,
        got: usize,
    },

    #[error("palette is empty: give at least one label colour")]
    EmptyPalette,

    #[error("palette has {len} colours, more than the maximum of {max}: merge labels or use modality \"rgb\"")]
    PaletteTooLarge { len: usize, max: usize },

    #[error("palette lists colour {colour} twice (entries {first} and {second}): each label needs its own colour")]
    DuplicateColour {
        colour: String,
        first: usize,
        second: usize,
    },

    #[error("the visible part of the semantic map has more than {max} distinct colours: pass an explicit palette, or use modality \"rgb\" for photographs and anti-aliased images")]
    TooManyColours { max: usize },

    #[error("cannot parse colour {text:?}: write colours as \"#rrggbb\" or \"rrggbb\"")]
    BadColour { text: String },

    #[error("label {label} at pixel {index} is outside the palette of {len} colours")]
    LabelOutOfPalette { label: u8, index: usize, len: usize },

    #[error("planning needs a labelled map: modality `occupancy` (3-class colours), `binary`, or an occupancy grid, not `{modality}`")]
    NotLabelled { modality: &'static str },

    #[error("unknown modality {text:?}: use one of rgb, semantic, binary, occupancy")]
    UnknownModality { text: String },

    #[error("occupancy grid data has {len} cells but info says {width}x{height} = {expected}: send row-major data of exactly width*height cells")]
    GridLength {
        len: usize,
        width: u32,
        height: u32,
        expected: u64,
    },

    #[error("occupancy grid cell {index} holds {value}: values must be -1 (unknown) or 0..=100")]
    GridValue { index: usize, value: i8 },

    #[error("occupancy grid cell {index} holds {value} but the 0/1 convention was requested: use 0 (free), 1 (occupied) or -1 (unknown), or ask for the 0..100 convention")]
    BinaryGridValue { index: usize, value: i8 },

    #[error("{field} must be a finite number greater than zero, got {value}")]
    NotPositive { field: &'static str, value: f64 },

    #[error("{field} must be a finite number, got {value}")]
    NotFinite { field: &'static str, value: f64 },

    #[error("{field} = {value} is out of range: {expected}")]
    OutOfRange {
        field: &'static str,
        value: f64,
        expected: &'static str,
    },

    #[error("map_server YAML is invalid: {detail}")]
    Yaml { detail: String },

    #[error("map_server YAML field {field}: {detail}")]
    YamlField { field: &'static str, detail: String },

    #[error("mode raw: pixel {index} has gray value {value}, which is not an occupancy (0..=100) nor unknown (255)")]
    RawValue { index: usize, value: u8 },

    #[error("patch index {index} is out of range: a 14x14 grid has patches 0..={max}")]
    PatchIndex { index: usize, max: usize },

    #[error("patch index {index} is listed twice: list each patch once")]
    DuplicatePatch { index: usize },

    #[error("mask grid has {found} rows: give 14 rows of 14 characters ('1'/'#' visible, '0'/'.' masked) separated by newlines or '/'")]
    MaskGridRows { found: usize },

    #[error("mask grid row {row} has {len} characters: each of the 14 rows needs 14 characters")]
    MaskGridRowLength { row: usize, len: usize },

    #[error("mask grid row {row}, column {col} holds {ch:?}: use '1' or '#' for visible and '0' or '.' for masked")]
    MaskGridChar { row: usize, col: usize, ch: char },

    #[error("fov rings = {rings}: choose 1, 2 or 3 masked border rings")]
    FovRings { rings: usize },

    #[error("visibility threshold {value} is invalid: it is the known-pixel fraction a patch needs to be visible, in (0, 1]")]
    Threshold { value: f32 },

    #[error("a patch mask ({spec}) addresses one 224x224 frame but the map is {width}x{height} and is tiled: use a pixel mask or \"unknown_cells\" for maps larger than 224x224")]
    PatchMaskOnTiledMap {
        spec: &'static str,
        width: usize,
        height: usize,
    },

    #[error("cannot parse mask {text:?}: {detail}")]
    MaskParse { text: String, detail: String },

    #[error("tile overlap {overlap} must be smaller than the tile size {tile}")]
    Overlap { overlap: usize, tile: usize },

    #[error("invalid framing: {detail}; pass back the framing that frame() returned")]
    BadFraming { detail: String },

    #[error("{count} tile predictions given but the framing has {expected} tiles")]
    TileCount { count: usize, expected: usize },

    #[error("value {index} of the {what} is not a finite number: send finite values")]
    NonFiniteValue { what: &'static str, index: usize },
}

impl MapIoError {
    /// Whether the caller's input caused this error (4xx) rather than the service itself (5xx).
    /// Only encoding our own outputs is the service's fault.
    pub fn is_caller_error(&self) -> bool {
        !matches!(self, MapIoError::Encode { .. })
    }
}

/// Result alias of the map I/O layer.
pub type Result<T> = std::result::Result<T, MapIoError>;
