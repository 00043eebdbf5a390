//! Paste-back and neutral fill: the two rules that keep observed data sacred.

use image::{Rgb, RgbImage};

use super::error::{MapIoError, Result};

/// Colour given to unknown pixels in the model input: the ImageNet mean (0.485, 0.456, 0.406)
/// x 255, rounded. The MAE normalises by that mean, so these pixels enter the network as zeros,
/// the least informative value it knows, instead of a colour that looks like a map class.
pub const NEUTRAL_FILL: [u8; 3] = crate::model::imaging::UNKNOWN_FILL_RGB;

fn check(what: &'static str, w: usize, h: usize, got: &RgbImage) -> Result<()> {
    let (gw, gh) = (got.width() as usize, got.height() as usize);
    if (gw, gh) != (w, h) {
        return Err(MapIoError::SizeMismatch {
            what,
            width: w,
            height: h,
            got_width: gw,
            got_height: gh,
        });
    }
    Ok(())
}

fn check_known(known: &[bool], n: usize) -> Result<()> {
    if known.len() != n {
        return Err(MapIoError::LengthMismatch {
            what: "known mask",
            expected: n,
            got: known.len(),
        });
    }
    Ok(())
}

/// The prediction with every known pixel replaced by the input's, bit for bit.
pub fn composite(input: &RgbImage, known: &[bool], prediction: &RgbImage) -> Result<RgbImage> {
    let (w, h) = (input.width() as usize, input.height() as usize);
    check("prediction", w, h, prediction)?;
    check_known(known, w * h)?;
    let mut out = prediction.clone();
    for ((o, i), &k) in out.pixels_mut().zip(input.pixels()).zip(known) {
        if k {
            *o = *i;
        }
    }
    Ok(out)
}

/// What the model is fed: the input with unknown pixels set to [`NEUTRAL_FILL`], so hidden
/// content can never leak into a visible patch.
pub fn neutral_filled(input: &RgbImage, known: &[bool]) -> Result<RgbImage> {
    let (w, h) = (input.width() as usize, input.height() as usize);
    check_known(known, w * h)?;
    let mut out = input.clone();
    for (o, &k) in out.pixels_mut().zip(known) {
        if !k {
            *o = Rgb(NEUTRAL_FILL);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_pixels_are_bit_identical_and_the_rest_is_predicted() {
        let mut input = RgbImage::new(4, 2);
        for (x, y, p) in input.enumerate_pixels_mut() {
            *p = Rgb([x as u8 * 50 + 1, y as u8 * 70 + 3, 7]);
        }
        let pred = RgbImage::from_pixel(4, 2, Rgb([200, 201, 202]));
        let known: Vec<bool> = (0..8).map(|i| i % 3 == 0).collect();
        let c = composite(&input, &known, &pred).unwrap();
        for (i, (x, y, p)) in c.enumerate_pixels().enumerate() {
            if known[i] {
                assert_eq!(p, input.get_pixel(x, y));
            } else {
                assert_eq!(p.0, [200, 201, 202]);
            }
        }
        let f = neutral_filled(&input, &known).unwrap();
        assert_eq!(f.get_pixel(1, 0).0, NEUTRAL_FILL);
        assert_eq!(f.get_pixel(0, 0), input.get_pixel(0, 0));
        assert!(composite(&input, &known, &RgbImage::new(4, 3)).is_err());
        assert!(composite(&input, &known[..7], &pred).is_err());
    }
}
