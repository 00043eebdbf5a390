//! Mask requests in every form a caller can send them: the query syntax (`visible:1,2`,
//! `grid:...`, `fov_rings:2`, ...), bare 14x14 grid strings, the JSON object, and pixel-mask
//! images; each accepted mask is then applied to a single-frame and a tiled map. Input layout:
//! one selector byte, one threshold byte, then the text or bytes.
#![no_main]
use std::collections::BTreeSet;
use std::str::FromStr;
use std::sync::OnceLock;

use image::{Rgb, RgbImage};
use libfuzzer_sys::fuzz_target;
use mapmae::grid::NUM_PATCHES;
use mapmae::mapio::encode::base64_encode;
use mapmae::mapio::mask::{grid_string, parse_grid};
use mapmae::mapio::{prepare, MapInput, MaskSpec, PrepareOptions};
use mapmae_fuzz::LIMITS;

/// A 224x224 map (one frame) and a 300x100 map (two frames), each with an unknown region.
fn maps() -> &'static [MapInput; 2] {
    static MAPS: OnceLock<[MapInput; 2]> = OnceLock::new();
    MAPS.get_or_init(|| {
        let make = |w: u32, h: u32| {
            let rgb = RgbImage::from_fn(w, h, |x, y| Rgb([x as u8, y as u8, 7]));
            let known = (0..w * h)
                .map(|i| (i % w) < w * 3 / 4 || i % 5 == 0)
                .collect();
            MapInput::new(rgb, known).unwrap()
        };
        [make(224, 224), make(300, 100)]
    })
}

fn threshold(b: u8) -> f32 {
    match b {
        0 => 0.0,
        1 => f32::NAN,
        2 => -1.0,
        3 => 1.5,
        b => b as f32 / 255.0,
    }
}

fn apply(spec: &MaskSpec, map: &MapInput, threshold: f32) {
    let opts = PrepareOptions {
        threshold,
        limits: LIMITS,
        ..PrepareOptions::default()
    };
    let Ok(p) = prepare(map, spec, &opts) else {
        return;
    };
    assert!(
        threshold > 0.0 && threshold <= 1.0,
        "accepted threshold {threshold}"
    );
    assert_eq!(p.masks.len(), p.framed.tiles.len());
    assert_eq!(p.input.known.len(), map.known.len());
    for (i, (&now, &before)) in p.input.known.iter().zip(&map.known).enumerate() {
        assert!(!now || before, "pixel {i} became known");
    }
    let requested = spec.requested_patches().expect("prepare accepted the spec");
    for (tile, m) in p.framed.tiles.iter().zip(&p.masks) {
        assert_eq!(tile.known.len(), 224 * 224);
        assert_eq!(m.known, tile.known);
        assert!(
            m.visible.windows(2).all(|w| w[0] < w[1]),
            "visible not ascending"
        );
        assert!(m.visible.iter().all(|&v| v < NUM_PATCHES));
        if let Some(r) = &requested {
            assert!(
                m.visible.iter().all(|v| r.contains(v)),
                "a patch outside the request"
            );
        }
        assert_eq!(m.visible.len() + m.masked().len(), NUM_PATCHES);
        let ratio = 1.0 - m.visible.len() as f32 / NUM_PATCHES as f32;
        assert!(
            (m.mask_ratio - ratio).abs() < 1e-5,
            "mask_ratio {}",
            m.mask_ratio
        );
        assert_eq!(parse_grid(&m.grid_string).unwrap(), m.visible_set());
    }
}

fuzz_target!(|data: &[u8]| {
    let [sel, t, rest @ ..] = data else {
        return;
    };
    let t = threshold(*t);
    let text = String::from_utf8_lossy(rest);
    let spec = match sel % 4 {
        0 => match MaskSpec::from_str(&text) {
            Ok(s) => {
                s.validate().expect("a parsed query mask validates");
                s
            }
            Err(_) => return,
        },
        1 => {
            let Ok(set) = parse_grid(&text) else {
                return;
            };
            assert!(set.iter().all(|&p| p < NUM_PATCHES));
            let back: BTreeSet<usize> = parse_grid(&grid_string(&set)).unwrap();
            assert_eq!(back, set, "grid string round trip");
            MaskSpec::Grid {
                grid: text.into_owned(),
            }
        }
        2 => match serde_json::from_slice::<MaskSpec>(rest) {
            Ok(s) => s,
            Err(_) => return,
        },
        _ => MaskSpec::PixelMask {
            png: base64_encode(rest),
        },
    };
    for map in maps() {
        apply(&spec, map, t);
    }
});
