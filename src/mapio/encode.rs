//! Model outputs to bytes a caller can view or store: PNG, a heatmap for float maps, base64.

use std::io::Cursor;

use base64::engine::general_purpose::STANDARD;
use base64::Engine;
use image::{GrayImage, Rgb, RgbImage};

use super::error::{MapIoError, Result};

/// Fast deflate with the Sub filter: maps are large flat regions, which compress well even at
/// the fastest level, and encoding sits on the request path. (Chosen for speed; the saving
/// against the default level has not been measured here.)
fn png_raw(
    data: &[u8],
    width: u32,
    height: u32,
    color: image::ExtendedColorType,
) -> Result<Vec<u8>> {
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    use image::ImageEncoder;
    let mut buf = Vec::new();
    PngEncoder::new_with_quality(
        Cursor::new(&mut buf),
        CompressionType::Fast,
        FilterType::Sub,
    )
    .write_image(data, width, height, color)
    .map_err(|e| MapIoError::Encode {
        format: "PNG",
        detail: e.to_string(),
    })?;
    Ok(buf)
}

pub fn encode_png_rgb(img: &RgbImage) -> Result<Vec<u8>> {
    png_raw(
        img.as_raw(),
        img.width(),
        img.height(),
        image::ExtendedColorType::Rgb8,
    )
}

pub fn encode_png_gray(img: &GrayImage) -> Result<Vec<u8>> {
    png_raw(
        img.as_raw(),
        img.width(),
        img.height(),
        image::ExtendedColorType::L8,
    )
}

/// Anchor colours of the heatmap ramp, dark violet to yellow. Chosen by hand so that luminance
/// rises strictly from one anchor to the next: a heatmap whose brightness is not monotone in the
/// value (the rainbow problem) makes mid-range uncertainty look like a peak.
const RAMP: [[u8; 3]; 5] = [
    [20, 10, 40],
    [60, 40, 130],
    [30, 140, 140],
    [120, 200, 70],
    [250, 230, 40],
];

/// Colour of `t` in [0, 1] on the ramp (linear between anchors); out-of-range is clamped.
pub fn ramp_colour(t: f32) -> [u8; 3] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let pos = t * (RAMP.len() - 1) as f32;
    let i = (pos.floor() as usize).min(RAMP.len() - 2);
    let f = pos - i as f32;
    let mut c = [0u8; 3];
    for (k, v) in c.iter_mut().enumerate() {
        let a = RAMP[i][k] as f32;
        let b = RAMP[i + 1][k] as f32;
        *v = (a + (b - a) * f).round() as u8;
    }
    c
}

/// Smallest and largest value, refusing NaN and infinities (they would make the normalisation
/// meaningless and usually mean a numerical bug upstream worth surfacing).
pub fn finite_range(values: &[f32], what: &'static str) -> Result<(f32, f32)> {
    let mut lo = f32::INFINITY;
    let mut hi = f32::NEG_INFINITY;
    for (index, &v) in values.iter().enumerate() {
        if !v.is_finite() {
            return Err(MapIoError::NonFiniteValue { what, index });
        }
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if values.is_empty() {
        return Ok((0.0, 0.0));
    }
    Ok((lo, hi))
}

/// A float map (e.g. per-pixel variance) drawn min-max normalised on the ramp; a constant map
/// is drawn entirely in the lowest colour.
pub fn heatmap(values: &[f32], width: usize, height: usize) -> Result<RgbImage> {
    if values.len() != width * height {
        return Err(MapIoError::LengthMismatch {
            what: "heatmap values",
            expected: width * height,
            got: values.len(),
        });
    }
    let (lo, hi) = finite_range(values, "heatmap values")?;
    let mut img = RgbImage::new(width as u32, height as u32);
    for (p, &v) in img.pixels_mut().zip(values) {
        let t = if hi > lo { (v - lo) / (hi - lo) } else { 0.0 };
        *p = Rgb(ramp_colour(t));
    }
    Ok(img)
}

pub fn encode_png_heatmap(values: &[f32], width: usize, height: usize) -> Result<Vec<u8>> {
    encode_png_rgb(&heatmap(values, width, height)?)
}

pub fn base64_encode(bytes: &[u8]) -> String {
    STANDARD.encode(bytes)
}

/// Standard base64, tolerating a `data:...;base64,` prefix and line breaks (what browsers and
/// `base64` CLI output produce).
pub fn base64_decode(text: &str) -> Result<Vec<u8>> {
    let body = match text.find(";base64,") {
        Some(i) if text.starts_with("data:") => &text[i + ";base64,".len()..],
        _ => text,
    };
    let clean: String = body.chars().filter(|c| !c.is_ascii_whitespace()).collect();
    STANDARD.decode(clean).map_err(|e| MapIoError::Base64 {
        detail: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapio::decode::{decode_image, DecodeLimits};

    fn luma(c: [u8; 3]) -> f32 {
        0.299 * c[0] as f32 + 0.587 * c[1] as f32 + 0.114 * c[2] as f32
    }

    #[test]
    fn ramp_luminance_rises_monotonically() {
        let mut prev = -1.0;
        for i in 0..=100 {
            let l = luma(ramp_colour(i as f32 / 100.0));
            assert!(l > prev, "luminance not rising at {i}: {l} <= {prev}");
            prev = l;
        }
        assert_eq!(ramp_colour(0.0), RAMP[0]);
        assert_eq!(ramp_colour(1.0), RAMP[4]);
        assert_eq!(ramp_colour(7.0), RAMP[4]);
    }

    #[test]
    fn heatmap_is_min_max_normalised() {
        let h = heatmap(&[5.0, 7.0, 6.0, 5.0], 2, 2).unwrap();
        assert_eq!(h.get_pixel(0, 0).0, RAMP[0]);
        assert_eq!(h.get_pixel(1, 0).0, RAMP[4]);
        assert_eq!(h.get_pixel(0, 1).0, ramp_colour(0.5));
        let flat = heatmap(&[2.0; 4], 2, 2).unwrap();
        assert!(flat.pixels().all(|p| p.0 == RAMP[0]));
        assert!(matches!(
            heatmap(&[0.0, f32::INFINITY, 0.0, 0.0], 2, 2),
            Err(MapIoError::NonFiniteValue { index: 1, .. })
        ));
        assert!(matches!(
            heatmap(&[0.0; 3], 2, 2),
            Err(MapIoError::LengthMismatch { .. })
        ));
    }

    #[test]
    fn png_and_base64_round_trip() {
        let mut img = RgbImage::new(3, 2);
        img.put_pixel(2, 1, Rgb([9, 8, 7]));
        let png = encode_png_rgb(&img).unwrap();
        let b64 = base64_encode(&png);
        let back = base64_decode(&format!("data:image/png;base64,{b64}")).unwrap();
        assert_eq!(back, png);
        let decoded = decode_image(&back, &DecodeLimits::default()).unwrap();
        assert_eq!(decoded.to_rgb8(), img);
        let g = GrayImage::from_raw(2, 1, vec![3, 250]).unwrap();
        let d = decode_image(&encode_png_gray(&g).unwrap(), &DecodeLimits::default()).unwrap();
        assert_eq!(d.to_luma8(), g);
        let hm = encode_png_heatmap(&[0.0, 1.0], 2, 1).unwrap();
        assert_eq!(
            decode_image(&hm, &DecodeLimits::default())
                .unwrap()
                .to_rgb8()
                .get_pixel(1, 0)
                .0,
            RAMP[4]
        );
        assert!(matches!(
            base64_decode("not base64!!"),
            Err(MapIoError::Base64 { .. })
        ));
        assert_eq!(base64_decode("aGk=\n").unwrap(), b"hi");
    }
}
