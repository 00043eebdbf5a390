//! The hand-written PGM reader (P2 and P5, any maxval, comments): a decoded image has the size
//! its header claims, and writing its pixels back as a plain P5 reads back identically.
#![no_main]
use libfuzzer_sys::fuzz_target;
use mapmae::mapio::decode::{decode_pgm, dimensions};
use mapmae_fuzz::{assert_within, LIMITS};

fuzz_target!(|data: &[u8]| {
    let Ok(img) = decode_pgm(data, &LIMITS) else {
        return;
    };
    let (w, h) = img.dimensions();
    assert_within(w, h, &LIMITS);
    assert_eq!(img.as_raw().len(), w as usize * h as usize);
    assert_eq!(dimensions(data).expect("header of a decodable PGM"), (w, h));
    let mut p5 = format!("P5\n{w} {h}\n255\n").into_bytes();
    p5.extend_from_slice(img.as_raw());
    let again = decode_pgm(&p5, &LIMITS).expect("a plain P5 of a decoded image decodes");
    assert_eq!(again, img, "P5 round trip changed pixels");
});
