//! What the fuzz targets share: limits small enough that one execution stays fast (a fuzzer
//! that spends a second per input finds nothing), and the checks every decoded map must pass.

use mapmae::mapio::DecodeLimits;

/// 256x256: the largest map a target decodes, so that no input costs more than a few
/// milliseconds; big enough for tiled maps (more than one 224 px frame).
pub const LIMITS: DecodeLimits = DecodeLimits {
    max_pixels: 256 * 256,
};

/// A decoded image claims its size in the header; the buffer must agree with it and with the
/// limits the decoder was given.
pub fn assert_within(width: u32, height: u32, limits: &DecodeLimits) {
    assert!(width > 0 && height > 0, "decoded a {width}x{height} image");
    assert!(
        width as u64 * height as u64 <= limits.max_pixels,
        "decoded {width}x{height}, over the {} pixel limit",
        limits.max_pixels
    );
}
