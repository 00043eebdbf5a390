//! PNG/PGM bytes through format sniffing, header-first size checks, decoding and every
//! modality's reading (palette detection included).
#![no_main]
use libfuzzer_sys::fuzz_target;
use mapmae::mapio::decode::dimensions;
use mapmae::mapio::modality::map_from_image;
use mapmae::mapio::{decode_image, DecodeLimits, Modality, ModalityOptions};
use mapmae_fuzz::assert_within;

/// 64x64: the size checks run on the header whatever the limit, and each of the four
/// modalities walks every pixel, so a small limit buys many more executions per second.
const LIMITS: DecodeLimits = DecodeLimits {
    max_pixels: 64 * 64,
};

fuzz_target!(|data: &[u8]| {
    let Ok(img) = decode_image(data, &LIMITS) else {
        return;
    };
    let (w, h) = (img.width(), img.height());
    assert_within(w, h, &LIMITS);
    // The header-only size is the size of what was decoded.
    assert_eq!(
        dimensions(data).expect("header of a decodable image"),
        (w, h)
    );
    let n = w as usize * h as usize;
    let max_palette = 1 + (data.len() % 40);
    for modality in [
        Modality::Rgb,
        Modality::Semantic,
        Modality::Binary,
        Modality::Occupancy,
    ] {
        let opts = ModalityOptions {
            palette: None,
            max_palette,
        };
        let Ok(d) = map_from_image(&img, modality, &opts) else {
            // Only a semantic map can fail here: more distinct visible colours than allowed.
            assert_eq!(
                modality,
                Modality::Semantic,
                "{modality:?} refused a decoded image"
            );
            continue;
        };
        assert_eq!(
            (d.input.width(), d.input.height()),
            (w as usize, h as usize)
        );
        assert_eq!(d.input.known.len(), n);
        assert_eq!(d.modality, modality);
        match (modality, &d.palette) {
            (Modality::Rgb, p) => assert!(p.is_none()),
            (Modality::Semantic, Some(p)) => {
                assert!(
                    !p.is_empty() && p.len() <= max_palette,
                    "palette of {}",
                    p.len()
                )
            }
            (_, Some(p)) => assert!(!p.is_empty()),
            (m, None) => panic!("{m:?} map without a palette"),
        }
        if matches!(modality, Modality::Binary | Modality::Occupancy) {
            let c = d.classes().expect("labelled modality has classes");
            assert_eq!(
                (c.width, c.height, c.data.len()),
                (w as usize, h as usize, n)
            );
        }
    }
});
