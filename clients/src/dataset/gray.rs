//! Reading the single-channel rasters every source is stored as: binary/ASCII PGM (P5/P2, by
//! the server's decoder, since the `image` build here does not decode them) and PNG in any
//! colour layout.

use std::path::Path;

use image::GrayImage;

use super::DatasetError;
use mapmae::mapio::decode::{decode_pgm, DecodeLimits};

/// The largest raster read (the IPA and KTH maps are at most a few megapixels).
const LIMITS: DecodeLimits = DecodeLimits {
    max_pixels: 64 << 20,
};

/// Reads a PGM or PNG as gray. Colour channels are averaged (the ROS map_server rule) and
/// alpha is ignored, because map_server's trinary mode ignores it too.
pub fn read_gray(path: &Path) -> Result<GrayImage, DatasetError> {
    let bytes = std::fs::read(path).map_err(|e| DatasetError::io(path, e))?;
    if bytes.starts_with(b"P5") || bytes.starts_with(b"P2") {
        // The server's own PGM reader, so both read a map_saver file the same way.
        return decode_pgm(&bytes, &LIMITS).map_err(|e| DatasetError::Pgm {
            path: path.to_path_buf(),
            reason: e.to_string(),
        });
    }
    let img =
        image::load_from_memory_with_format(&bytes, image::ImageFormat::Png).map_err(|e| {
            DatasetError::Image {
                path: path.to_path_buf(),
                source: e,
            }
        })?;
    Ok(average_channels(&img))
}

/// Gray = rounded mean of the colour channels (alpha dropped).
pub fn average_channels(img: &image::DynamicImage) -> GrayImage {
    use image::DynamicImage as D;
    match img {
        D::ImageLuma8(g) => g.clone(),
        D::ImageLumaA8(_) | D::ImageLuma16(_) | D::ImageLumaA16(_) => img.to_luma8(),
        _ => {
            let rgb = img.to_rgb8();
            let (w, h) = rgb.dimensions();
            let data = rgb
                .pixels()
                .map(|p| ((p.0[0] as u16 + p.0[1] as u16 + p.0[2] as u16 + 1) / 3) as u8)
                .collect();
            // Same size as the source, so from_raw cannot fail.
            GrayImage::from_raw(w, h, data).unwrap_or_else(|| GrayImage::new(w, h))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pgm_files_read_through_the_server_decoder_and_errors_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.pgm");
        std::fs::write(&p, b"P2\n3 2 255\n0 205 254\n255 10 100\n").unwrap();
        let g = read_gray(&p).unwrap();
        assert_eq!(g.dimensions(), (3, 2));
        assert_eq!(g.as_raw(), &vec![0, 205, 254, 255, 10, 100]);
        std::fs::write(&p, b"P5\n3 2\n255\n\x00\x01").unwrap();
        let e = read_gray(&p).unwrap_err().to_string();
        assert!(e.contains("t.pgm"), "{e}");
    }

    #[test]
    fn colour_is_averaged() {
        let mut rgb = image::RgbImage::new(2, 1);
        rgb.put_pixel(0, 0, image::Rgb([255, 0, 0]));
        rgb.put_pixel(1, 0, image::Rgb([200, 210, 205]));
        let g = average_channels(&image::DynamicImage::ImageRgb8(rgb));
        assert_eq!(g.as_raw(), &vec![85, 205]);
    }
}
