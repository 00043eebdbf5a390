//! Reading the single-channel rasters every source is stored as: binary/ASCII PGM (P5/P2,
//! which the `image` build here does not decode) and PNG in any colour layout.

use std::path::Path;

use image::GrayImage;

use super::DatasetError;

fn pgm_err(path: &Path, reason: impl Into<String>) -> DatasetError {
    DatasetError::Pgm {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

/// Splits the next whitespace-delimited header token off `bytes[*pos..]`, skipping `#` comments.
fn next_token<'a>(bytes: &'a [u8], pos: &mut usize) -> Option<&'a [u8]> {
    loop {
        while *pos < bytes.len() && bytes[*pos].is_ascii_whitespace() {
            *pos += 1;
        }
        if *pos < bytes.len() && bytes[*pos] == b'#' {
            while *pos < bytes.len() && bytes[*pos] != b'\n' && bytes[*pos] != b'\r' {
                *pos += 1;
            }
            continue;
        }
        break;
    }
    let start = *pos;
    while *pos < bytes.len() && !bytes[*pos].is_ascii_whitespace() && bytes[*pos] != b'#' {
        *pos += 1;
    }
    (start < *pos).then(|| &bytes[start..*pos])
}

fn header_number(
    bytes: &[u8],
    pos: &mut usize,
    path: &Path,
    what: &str,
) -> Result<usize, DatasetError> {
    let tok = next_token(bytes, pos).ok_or_else(|| pgm_err(path, format!("missing {what}")))?;
    std::str::from_utf8(tok)
        .ok()
        .and_then(|s| s.parse::<usize>().ok())
        .ok_or_else(|| pgm_err(path, format!("{what} is not a number")))
}

/// Decodes a P5 (binary) or P2 (ASCII) greymap; samples with a `maxval` other than 255 are
/// rescaled to 0..=255 so thresholds mean the same for every file.
pub fn decode_pgm(bytes: &[u8], path: &Path) -> Result<GrayImage, DatasetError> {
    let mut pos = 0;
    let magic = next_token(bytes, &mut pos).ok_or_else(|| pgm_err(path, "empty file"))?;
    let binary = match magic {
        b"P5" => true,
        b"P2" => false,
        _ => return Err(pgm_err(path, "not a P5/P2 greymap")),
    };
    let w = header_number(bytes, &mut pos, path, "width")?;
    let h = header_number(bytes, &mut pos, path, "height")?;
    let maxval = header_number(bytes, &mut pos, path, "maxval")?;
    if w == 0 || h == 0 || w > 1 << 15 || h > 1 << 15 {
        return Err(pgm_err(path, format!("unsupported size {w}x{h}")));
    }
    if maxval == 0 || maxval > 65535 {
        return Err(pgm_err(path, format!("maxval {maxval} out of range")));
    }
    let n = w * h;
    let scale = |v: usize| -> u8 {
        if maxval == 255 {
            v as u8
        } else {
            ((v.min(maxval) * 255 + maxval / 2) / maxval) as u8
        }
    };
    let mut data = Vec::with_capacity(n);
    if binary {
        // Exactly one whitespace byte separates the header from the raster.
        pos += 1;
        let wide = maxval > 255;
        let need = if wide { 2 * n } else { n };
        let raster = bytes
            .get(pos..pos + need)
            .ok_or_else(|| pgm_err(path, format!("raster truncated: need {need} bytes")))?;
        if wide {
            data.extend(
                raster
                    .chunks_exact(2)
                    .map(|b| scale(((b[0] as usize) << 8) | b[1] as usize)),
            );
        } else {
            data.extend(raster.iter().map(|&b| scale(b as usize)));
        }
    } else {
        for i in 0..n {
            let tok = next_token(bytes, &mut pos)
                .ok_or_else(|| pgm_err(path, format!("raster truncated at sample {i}")))?;
            let v = std::str::from_utf8(tok)
                .ok()
                .and_then(|s| s.parse::<usize>().ok())
                .ok_or_else(|| pgm_err(path, format!("sample {i} is not a number")))?;
            data.push(scale(v));
        }
    }
    GrayImage::from_raw(w as u32, h as u32, data).ok_or_else(|| pgm_err(path, "size mismatch"))
}

/// Reads a PGM or PNG as gray. Colour channels are averaged (the ROS map_server rule) and
/// alpha is ignored, because map_server's trinary mode ignores it too.
pub fn read_gray(path: &Path) -> Result<GrayImage, DatasetError> {
    let bytes = std::fs::read(path).map_err(|e| DatasetError::io(path, e))?;
    if bytes.starts_with(b"P5") || bytes.starts_with(b"P2") {
        return decode_pgm(&bytes, path);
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
    fn binary_and_ascii_pgm_agree() {
        let p = Path::new("t.pgm");
        let mut p5 = b"P5\n# made by hand\n3 2\n255\n".to_vec();
        p5.extend([0u8, 205, 254, 255, 10, 100]);
        let p2 = b"P2\n3 2 255\n0 205 254\n255 10 100\n";
        let a = decode_pgm(&p5, p).unwrap();
        let b = decode_pgm(p2, p).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.dimensions(), (3, 2));
        assert_eq!(a.as_raw(), &vec![0, 205, 254, 255, 10, 100]);
    }

    #[test]
    fn maxval_is_rescaled() {
        let p = Path::new("t.pgm");
        let a = decode_pgm(b"P2 2 1 15 0 15", p).unwrap();
        assert_eq!(a.as_raw(), &vec![0, 255]);
        let mut p5 = b"P5 2 1 65535\n".to_vec();
        p5.extend([0xff, 0xff, 0x80, 0x00]);
        assert_eq!(decode_pgm(&p5, p).unwrap().as_raw(), &vec![255, 128]);
    }

    #[test]
    fn broken_pgm_is_an_error() {
        let p = Path::new("t.pgm");
        assert!(decode_pgm(b"P5\n3 2\n255\n\x00\x01", p).is_err());
        assert!(decode_pgm(b"P6\n1 1\n255\n\x00\x00\x00", p).is_err());
        assert!(decode_pgm(b"P2\n2 2\n255\n1 2 x 4", p).is_err());
        assert!(decode_pgm(b"P5\n0 2\n255\n", p).is_err());
        assert!(decode_pgm(b"", p).is_err());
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
