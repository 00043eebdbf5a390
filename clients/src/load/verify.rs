//! Checks that an answer is well formed and belongs to the request it came back on.
//!
//! The service promises that every pixel the caller observed comes back bit-identical in the
//! composite, and it states the effective mask. A load generator that only counted 200s would
//! miss the failures that matter under concurrency (answers mixed up between requests, a frame
//! from another batch member); so every request carries a marker unique to (agent, request) in
//! known pixels, and every known pixel is compared.

use std::collections::BTreeSet;

use image::RgbImage;
use mapmae::grid::{PatchGrid, MAP_SIZE, NUM_PATCHES};
use mapmae::mapio::framing::FramingMode;

use crate::api::{InpaintReply, MaskReport, UncertaintyReply};

/// Identity of one request, written into two known pixels of its map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Marker {
    pub agent: u16,
    pub seq: u32,
}

impl Marker {
    /// The two pixel colours that carry the marker: six bytes, agent big-endian then seq.
    pub fn colours(self) -> [[u8; 3]; 2] {
        let a = self.agent.to_be_bytes();
        let s = self.seq.to_be_bytes();
        [[a[0], a[1], s[0]], [s[1], s[2], s[3]]]
    }

    pub fn from_colours(c: [[u8; 3]; 2]) -> Marker {
        Marker {
            agent: u16::from_be_bytes([c[0][0], c[0][1]]),
            seq: u32::from_be_bytes([c[0][2], c[1][0], c[1][1], c[1][2]]),
        }
    }

    /// Paints the marker at `(x, y)` and `(x + 1, y)`; the caller marks both known.
    pub fn paint(self, img: &mut RgbImage, (x, y): (u32, u32)) {
        let [a, b] = self.colours();
        img.put_pixel(x, y, image::Rgb(a));
        img.put_pixel(x + 1, y, image::Rgb(b));
    }

    pub fn read(img: &RgbImage, (x, y): (u32, u32)) -> Option<Marker> {
        let a = img.get_pixel_checked(x, y)?.0;
        let b = img.get_pixel_checked(x + 1, y)?.0;
        Some(Marker::from_colours([a, b]))
    }
}

/// What one request sent, kept by the agent to check the answer against.
#[derive(Debug, Clone)]
pub struct Sent {
    /// The map as sent (unknown pixels hold whatever; only `known` ones are compared).
    pub rgb: RgbImage,
    /// Pixels the server must paste back: known in the image and inside the requested patches.
    pub known: Vec<bool>,
    pub marker: Marker,
    pub marker_xy: (u32, u32),
    /// The patch mask the server must report.
    pub expected_visible: Vec<usize>,
}

/// Why an answer was refused.
#[derive(Debug, Clone, PartialEq)]
pub enum Mismatch {
    /// The answer carries another request's marker: answers were mixed up.
    MixedUp { expected: Marker, got: Marker },
    /// Known pixels differ from what was sent (not the marker).
    KnownPixels { differing: usize, first: (u32, u32) },
    /// Shape, size, decoding or mask report is wrong.
    Malformed(String),
}

impl Mismatch {
    pub fn is_mixed_up(&self) -> bool {
        matches!(self, Mismatch::MixedUp { .. })
    }
}

impl std::fmt::Display for Mismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Mismatch::MixedUp { expected, got } => write!(
                f,
                "answer for agent {} request {} came back on agent {} request {}",
                got.agent, got.seq, expected.agent, expected.seq
            ),
            Mismatch::KnownPixels { differing, first } => write!(
                f,
                "{differing} known pixels differ from the request, first at {first:?}"
            ),
            Mismatch::Malformed(m) => write!(f, "malformed answer: {m}"),
        }
    }
}

fn malformed(m: impl Into<String>) -> Mismatch {
    Mismatch::Malformed(m.into())
}

/// Decodes a base64 or raw PNG answer image and checks its size.
pub fn decode_png(bytes: &[u8], what: &str) -> Result<RgbImage, Mismatch> {
    let img = image::load_from_memory_with_format(bytes, image::ImageFormat::Png)
        .map_err(|e| malformed(format!("{what}: not a PNG: {e}")))?
        .to_rgb8();
    let side = MAP_SIZE as u32;
    if img.dimensions() != (side, side) {
        return Err(malformed(format!(
            "{what}: {:?}, expected {side}x{side}",
            img.dimensions()
        )));
    }
    Ok(img)
}

pub fn decode_b64_png(b64: &str, what: &str) -> Result<RgbImage, Mismatch> {
    let bytes = mapmae::mapio::encode::base64_decode(b64)
        .map_err(|e| malformed(format!("{what}: bad base64: {e}")))?;
    decode_png(&bytes, what)
}

/// The composite must carry this request's marker and every known pixel bit-identical.
pub fn check_composite(sent: &Sent, composite: &RgbImage) -> Result<(), Mismatch> {
    if composite.dimensions() != sent.rgb.dimensions() {
        return Err(malformed(format!(
            "composite is {:?}, the request was {:?}",
            composite.dimensions(),
            sent.rgb.dimensions()
        )));
    }
    let got = Marker::read(composite, sent.marker_xy)
        .ok_or_else(|| malformed("marker pixels outside the image"))?;
    if got != sent.marker {
        return Err(Mismatch::MixedUp {
            expected: sent.marker,
            got,
        });
    }
    let mut differing = 0;
    let mut first = None;
    for ((x, y, p), &k) in composite.enumerate_pixels().zip(&sent.known) {
        if k && *p != *sent.rgb.get_pixel(x, y) {
            differing += 1;
            first.get_or_insert((x, y));
        }
    }
    match first {
        Some(first) => Err(Mismatch::KnownPixels { differing, first }),
        None => Ok(()),
    }
}

/// The mask report must state exactly the mask the request implies.
pub fn check_mask_report(sent: &Sent, report: &MaskReport) -> Result<(), Mismatch> {
    let [frame] = report.frames.as_slice() else {
        return Err(malformed(format!(
            "{} frames reported for a 224x224 map",
            report.frames.len()
        )));
    };
    if frame.visible != sent.expected_visible {
        return Err(malformed(format!(
            "reported {} visible patches, expected {}",
            frame.visible.len(),
            sent.expected_visible.len()
        )));
    }
    let ratio = 1.0 - sent.expected_visible.len() as f32 / NUM_PATCHES as f32;
    if (frame.mask_ratio - ratio).abs() > 1e-4 {
        return Err(malformed(format!(
            "mask_ratio {} but {} of {NUM_PATCHES} patches are hidden",
            frame.mask_ratio,
            NUM_PATCHES - sent.expected_visible.len()
        )));
    }
    let ones = frame.grid_string.chars().filter(|&c| c == '1').count();
    let cells = frame.grid_string.chars().filter(|&c| c != '/').count();
    if ones != frame.visible.len() || cells != NUM_PATCHES {
        return Err(malformed(format!(
            "grid_string has {ones} visible of {cells} cells, visible lists {}",
            frame.visible.len()
        )));
    }
    let f = &report.framing;
    if f.mode != FramingMode::Letterbox
        || (f.map_width, f.map_height) != (MAP_SIZE, MAP_SIZE)
        || f.tiles.len() != 1
    {
        return Err(malformed(format!("unexpected framing {f:?}")));
    }
    let known = sent.known.iter().filter(|&&k| k).count();
    if report.known_pixels != known {
        return Err(malformed(format!(
            "known_pixels {} but the request knew {known}",
            report.known_pixels
        )));
    }
    Ok(())
}

/// Patches whose pixels are all known: the visible set under the default threshold of 1.
pub fn fully_known_patches(known: &[bool], restrict: Option<&BTreeSet<usize>>) -> Vec<usize> {
    let g = PatchGrid::default();
    let side = g.cols * g.patch;
    (0..g.len())
        .filter(|p| restrict.is_none_or(|r| r.contains(p)))
        .filter(|&p| {
            let (r, c) = g.row_col(p);
            (0..g.patch).all(|dy| {
                (0..g.patch).all(|dx| {
                    known
                        .get((r * g.patch + dy) * side + c * g.patch + dx)
                        .copied()
                        .unwrap_or(false)
                })
            })
        })
        .collect()
}

/// Checks a JSON inpainting answer; returns the composite for the agent's next move.
pub fn check_inpaint(sent: &Sent, reply: &InpaintReply) -> Result<RgbImage, Mismatch> {
    if reply.model.is_empty() {
        return Err(malformed("empty model id"));
    }
    if (reply.width, reply.height) != (MAP_SIZE, MAP_SIZE) {
        return Err(malformed(format!("size {}x{}", reply.width, reply.height)));
    }
    let composite = decode_b64_png(&reply.composite_png, "composite_png")?;
    check_composite(sent, &composite)?;
    decode_b64_png(&reply.prediction_png, "prediction_png")?;
    let labels = reply
        .labels_png
        .as_deref()
        .ok_or_else(|| malformed("no labels_png for an occupancy map"))?;
    decode_b64_png(labels, "labels_png")?;
    let palette = reply.palette.as_deref().unwrap_or_default();
    let want: Vec<String> = mapmae::grid::Class::ALL
        .iter()
        .map(|c| mapmae::mapio::palette::hex(c.rgb()))
        .collect();
    if palette != want.as_slice() {
        return Err(malformed(format!("palette {palette:?}, expected {want:?}")));
    }
    check_mask_report(sent, &reply.mask)?;
    if !(reply.timings_ms.queue >= 0.0 && reply.timings_ms.inference >= 0.0) {
        return Err(malformed("negative or NaN timings"));
    }
    Ok(composite)
}

/// Checks an uncertainty answer; returns the mean composite for the agent's next move.
pub fn check_uncertainty(
    sent: &Sent,
    reply: &UncertaintyReply,
    n: usize,
    seed: u64,
) -> Result<RgbImage, Mismatch> {
    if (reply.width, reply.height) != (MAP_SIZE, MAP_SIZE) {
        return Err(malformed(format!("size {}x{}", reply.width, reply.height)));
    }
    if reply.n != n || reply.seed != seed {
        return Err(malformed(format!(
            "echoed n={} seed={}, the request asked n={n} seed={seed}",
            reply.n, reply.seed
        )));
    }
    let mean = decode_b64_png(&reply.mean_png, "mean_png")?;
    check_composite(sent, &mean)?;
    decode_b64_png(&reply.heatmap_png, "heatmap_png")?;
    let var = reply
        .variance_values()
        .map_err(|e| malformed(e.to_string()))?;
    if let Some(i) = var.iter().position(|v| !v.is_finite() || *v < 0.0) {
        return Err(malformed(format!("variance[{i}] = {}", var[i])));
    }
    if let Some(i) = var
        .iter()
        .zip(&sent.known)
        .position(|(v, &k)| k && *v != 0.0)
    {
        return Err(malformed(format!(
            "variance {} at known pixel {i} (must be 0)",
            var[i]
        )));
    }
    let max = var.iter().copied().fold(0f32, f32::max);
    if (max - reply.variance_max).abs() > 1e-6 * max.max(1.0) {
        return Err(malformed(format!(
            "variance_max {} but the values peak at {max}",
            reply.variance_max
        )));
    }
    check_mask_report(sent, &reply.mask)?;
    Ok(mean)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::api::{EffectiveMask, Framing};
    use image::Rgb;
    use mapmae::grid::GRID;

    fn sent() -> Sent {
        let mut rgb = RgbImage::from_pixel(224, 224, Rgb([0, 255, 0]));
        let mut known = vec![false; 224 * 224];
        // Patch (1, 1) fully known, plus a stray known pixel and the marker at (0, 0).
        for y in 16..32 {
            for x in 16..32 {
                known[y * 224 + x] = true;
            }
        }
        known[100 * 224 + 100] = true;
        rgb.put_pixel(100, 100, Rgb([255, 0, 0]));
        let marker = Marker {
            agent: 513,
            seq: 70_000,
        };
        marker.paint(&mut rgb, (0, 0));
        known[0] = true;
        known[1] = true;
        let expected_visible = fully_known_patches(&known, None);
        Sent {
            rgb,
            known,
            marker,
            marker_xy: (0, 0),
            expected_visible,
        }
    }

    fn report(s: &Sent) -> MaskReport {
        let visible: BTreeSet<usize> = s.expected_visible.iter().copied().collect();
        MaskReport {
            frames: vec![EffectiveMask {
                visible: s.expected_visible.clone(),
                known: vec![],
                mask_ratio: 1.0 - visible.len() as f32 / 196.0,
                grid_string: mapmae::mapio::mask::grid_string(&visible),
            }],
            framing: serde_json::from_value::<Framing>(serde_json::json!({
                "mode": "letterbox", "map_width": 224, "map_height": 224, "tile_size": 224,
                "overlap": 32, "xs": [0], "ys": [0], "tiles": [{"x": 0, "y": 0}]
            }))
            .unwrap(),
            known_pixels: s.known.iter().filter(|&&k| k).count(),
        }
    }

    #[test]
    fn marker_round_trips_through_pixels() {
        let mut img = RgbImage::new(4, 1);
        let m = Marker {
            agent: 999,
            seq: 0xdead_beef,
        };
        m.paint(&mut img, (1, 0));
        assert_eq!(Marker::read(&img, (1, 0)), Some(m));
        assert_eq!(Marker::read(&img, (3, 0)), None);
        assert_ne!(Marker::read(&img, (0, 0)), Some(m));
    }

    #[test]
    fn fully_known_patches_is_the_threshold_one_rule() {
        let s = sent();
        assert_eq!(s.expected_visible, vec![GRID + 1]);
        let restricted: BTreeSet<usize> = [0, 1].into_iter().collect();
        assert!(fully_known_patches(&s.known, Some(&restricted)).is_empty());
    }

    #[test]
    fn composite_with_pasted_back_pixels_passes() {
        let s = sent();
        let mut c = RgbImage::from_pixel(224, 224, Rgb([7, 7, 7]));
        for (i, (x, y, p)) in c.enumerate_pixels_mut().enumerate() {
            if s.known[i] {
                *p = *s.rgb.get_pixel(x, y);
            }
        }
        assert_eq!(check_composite(&s, &c), Ok(()));
        // One flipped known pixel is caught and located.
        c.put_pixel(100, 100, Rgb([0, 255, 0]));
        assert_eq!(
            check_composite(&s, &c),
            Err(Mismatch::KnownPixels {
                differing: 1,
                first: (100, 100)
            })
        );
    }

    #[test]
    fn another_requests_marker_is_reported_as_mixed_up() {
        let s = sent();
        let mut c = s.rgb.clone();
        let other = Marker {
            agent: 513,
            seq: 70_001,
        };
        other.paint(&mut c, (0, 0));
        let e = check_composite(&s, &c).unwrap_err();
        assert!(e.is_mixed_up(), "{e}");
        assert!(e.to_string().contains("70001"), "{e}");
    }

    #[test]
    fn mask_report_must_state_the_implied_mask() {
        let s = sent();
        let good = report(&s);
        assert_eq!(check_mask_report(&s, &good), Ok(()));
        let mut r = good.clone();
        r.known_pixels += 1;
        assert!(check_mask_report(&s, &r).is_err());
        let mut r = good.clone();
        r.frames[0].visible.push(5);
        assert!(check_mask_report(&s, &r).is_err());
        let mut r = good.clone();
        r.frames[0].mask_ratio = 0.5;
        assert!(check_mask_report(&s, &r).is_err());
        let mut r = good.clone();
        r.frames.push(r.frames[0].clone());
        assert!(check_mask_report(&s, &r).is_err());
    }

    #[test]
    fn non_png_and_wrong_size_answers_are_malformed() {
        assert!(matches!(
            decode_png(b"junk", "x"),
            Err(Mismatch::Malformed(_))
        ));
        let small = mapmae::mapio::encode::encode_png_rgb(&RgbImage::new(10, 10)).unwrap();
        assert!(matches!(
            decode_png(&small, "x"),
            Err(Mismatch::Malformed(_))
        ));
        let ok = mapmae::mapio::encode::encode_png_rgb(&RgbImage::new(224, 224)).unwrap();
        assert!(decode_png(&ok, "x").is_ok());
    }
}
