//! Image bytes to pixels, with the size checked before any pixel buffer exists.
//!
//! A 40-byte PNG header can promise a 100000x100000 image; decoding it first and checking after
//! would already have cost 30 GB. So the header is read on its own, its dimensions are checked
//! against [`DecodeLimits`], and only then is the image decoded, with `image`'s own allocation
//! limit as a second fence. PGM (what ROS map_server and map_saver write) is read by a small
//! reader here because the workspace builds `image` with PNG support only.

use std::io::Cursor;

use image::{DynamicImage, GrayImage, ImageFormat, ImageReader, Limits};

use super::error::{MapIoError, Result};

/// Largest side the service accepts by default, in pixels (a 4096x4096 map at 0.05 m/cell is
/// 205 m across: larger than any building the data README lists).
pub const DEFAULT_MAX_SIDE: u64 = 4096;

/// Limits on what one request may make us allocate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DecodeLimits {
    /// Maximum `width * height` of a decoded image.
    pub max_pixels: u64,
}

impl Default for DecodeLimits {
    fn default() -> Self {
        DecodeLimits {
            max_pixels: DEFAULT_MAX_SIDE * DEFAULT_MAX_SIDE,
        }
    }
}

impl DecodeLimits {
    /// Refuses zero-sized and oversized maps; the single place every decoder calls so the rule
    /// (and its message) is the same for PNG, PGM and occupancy grids.
    pub fn check(&self, width: u64, height: u64) -> Result<()> {
        if width == 0 || height == 0 {
            return Err(MapIoError::ZeroSize { width, height });
        }
        match width.checked_mul(height) {
            Some(n) if n <= self.max_pixels => Ok(()),
            _ => Err(MapIoError::TooLarge {
                width,
                height,
                max_pixels: self.max_pixels,
            }),
        }
    }

    /// Allocation budget handed to `image`: the largest decoded buffer (RGBA, 16 bits per
    /// channel) of an allowed image plus slack for the decoder's own state.
    fn image_limits(&self) -> Limits {
        let mut l = Limits::default();
        l.max_alloc = Some(self.max_pixels.saturating_mul(8).saturating_add(1 << 24));
        l
    }
}

/// Container formats we can read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageKind {
    Png,
    /// Binary PGM (`P5`).
    PgmBinary,
    /// ASCII PGM (`P2`).
    PgmAscii,
}

const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];

/// The format of `bytes`, from its magic number (file names and content types lie; bytes don't).
pub fn sniff(bytes: &[u8]) -> Result<ImageKind> {
    if bytes.starts_with(&PNG_SIGNATURE) {
        return Ok(ImageKind::Png);
    }
    if bytes.len() >= 3 && bytes[0] == b'P' && bytes[2].is_ascii_whitespace() {
        match bytes[1] {
            b'5' => return Ok(ImageKind::PgmBinary),
            b'2' => return Ok(ImageKind::PgmAscii),
            _ => {}
        }
    }
    if bytes.is_empty() {
        return Err(MapIoError::Truncated {
            format: "image",
            unit: "bytes",
            expected: 8,
            found: 0,
        });
    }
    Err(MapIoError::UnknownFormat {
        first_bytes: bytes
            .iter()
            .take(8)
            .map(|b| format!("{b:02x}"))
            .collect::<Vec<_>>()
            .join(" "),
    })
}

/// Width and height from the header alone, without decoding pixels.
pub fn dimensions(bytes: &[u8]) -> Result<(u32, u32)> {
    match sniff(bytes)? {
        ImageKind::Png => png_reader(bytes, &DecodeLimits::default())
            .into_dimensions()
            .map_err(|e| png_error(e, bytes.len())),
        ImageKind::PgmBinary | ImageKind::PgmAscii => {
            let h = PgmHeader::parse(bytes)?;
            Ok((h.width, h.height))
        }
    }
}

/// Decodes a PNG or PGM after checking its header against `limits`.
pub fn decode_image(bytes: &[u8], limits: &DecodeLimits) -> Result<DynamicImage> {
    match sniff(bytes)? {
        ImageKind::Png => {
            // PNG requires IHDR first, so its size is known from bytes 16..24 before any decoder
            // runs: a claimed size over the pixel limit is then refused as too large, not as a
            // decoder allocation failure. A stream without IHDR there is refused by the decoder.
            if let Some(ihdr) = bytes.get(12..24).filter(|h| h.starts_with(b"IHDR")) {
                let side = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]) as u64;
                limits.check(side(&ihdr[4..8]), side(&ihdr[8..12]))?;
            }
            png_reader(bytes, limits)
                .decode()
                .map_err(|e| png_error(e, bytes.len()))
        }
        ImageKind::PgmBinary | ImageKind::PgmAscii => {
            decode_pgm(bytes, limits).map(DynamicImage::ImageLuma8)
        }
    }
}

fn png_reader<'a>(bytes: &'a [u8], limits: &DecodeLimits) -> ImageReader<Cursor<&'a [u8]>> {
    let mut r = ImageReader::with_format(Cursor::new(bytes), ImageFormat::Png);
    r.limits(limits.image_limits());
    r
}

/// Turns `image`'s errors into ones that tell a caller what to do; an unexpected end of file is
/// by far the most common real-world failure (an upload cut short), so it gets its own message.
fn png_error(e: image::ImageError, len: usize) -> MapIoError {
    use image::ImageError;
    let text = e.to_string();
    let eof = match &e {
        ImageError::IoError(io) => io.kind() == std::io::ErrorKind::UnexpectedEof,
        _ => false,
    } || text.contains("end of")
        || text.contains("EOF")
        || text.contains("unexpected end");
    match e {
        ImageError::Limits(_) => MapIoError::Decode {
            format: "PNG",
            detail: format!("decoding would exceed the memory limit ({text}); send a smaller map"),
        },
        _ if eof => MapIoError::Decode {
            format: "PNG",
            detail: format!(
                "the file ends early after {len} bytes ({text}); the upload looks truncated, send the complete file"
            ),
        },
        _ => MapIoError::Decode {
            format: "PNG",
            detail: format!("{text}; send a valid PNG"),
        },
    }
}

/// The fields of a PGM header and where its pixel data starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct PgmHeader {
    ascii: bool,
    width: u32,
    height: u32,
    maxval: u32,
    data_start: usize,
}

impl PgmHeader {
    /// Reads `P5|P2 <ws> width <ws> height <ws> maxval <one ws>`, with `#` comments allowed
    /// between fields as netpbm (and GIMP, which wrote several ROS maps) does.
    fn parse(bytes: &[u8]) -> Result<PgmHeader> {
        let ascii = match sniff(bytes)? {
            ImageKind::PgmAscii => true,
            ImageKind::PgmBinary => false,
            ImageKind::Png => return Err(pgm_err("not a PGM file")),
        };
        let mut pos = 2;
        let mut fields = [0u32; 3];
        for (i, name) in ["width", "height", "maxval"].iter().enumerate() {
            pos = skip_ws_and_comments(bytes, pos);
            let (v, next) = read_uint(bytes, pos).ok_or_else(|| {
                if pos >= bytes.len() {
                    MapIoError::Truncated {
                        format: "PGM",
                        unit: "header fields",
                        expected: 3,
                        found: i as u64,
                    }
                } else {
                    pgm_err(&format!("header field {name} is not a decimal number"))
                }
            })?;
            fields[i] = v;
            pos = next;
        }
        let [width, height, maxval] = fields;
        if maxval == 0 || maxval > 65535 {
            return Err(pgm_err(&format!("maxval {maxval} must be in 1..=65535")));
        }
        // Exactly one whitespace byte separates the header from binary data.
        match bytes.get(pos) {
            Some(b) if b.is_ascii_whitespace() => pos += 1,
            Some(_) => return Err(pgm_err("maxval must be followed by one whitespace byte")),
            None if ascii => {}
            None => {
                return Err(MapIoError::Truncated {
                    format: "PGM",
                    unit: "pixels",
                    expected: width as u64 * height as u64,
                    found: 0,
                })
            }
        }
        Ok(PgmHeader {
            ascii,
            width,
            height,
            maxval,
            data_start: pos,
        })
    }
}

fn pgm_err(detail: &str) -> MapIoError {
    MapIoError::Decode {
        format: "PGM",
        detail: format!("{detail}; send a P5 or P2 PGM as map_saver writes it"),
    }
}

fn skip_ws_and_comments(bytes: &[u8], mut pos: usize) -> usize {
    loop {
        match bytes.get(pos) {
            Some(b) if b.is_ascii_whitespace() => pos += 1,
            Some(b'#') => {
                while let Some(&b) = bytes.get(pos) {
                    pos += 1;
                    if b == b'\n' || b == b'\r' {
                        break;
                    }
                }
            }
            _ => return pos,
        }
    }
}

/// A decimal number starting at `pos` and the position after it; `None` if there is none or it
/// overflows `u32`.
fn read_uint(bytes: &[u8], pos: usize) -> Option<(u32, usize)> {
    let mut end = pos;
    let mut v: u32 = 0;
    while let Some(&b) = bytes.get(end) {
        if !b.is_ascii_digit() {
            break;
        }
        v = v.checked_mul(10)?.checked_add((b - b'0') as u32)?;
        end += 1;
    }
    (end > pos).then_some((v, end))
}

/// Decodes a P5 or P2 PGM to 8-bit gray. Other maxvals are rescaled to 0..=255 (rounded) so the
/// map_server probability rule, defined on 8-bit values, applies unchanged.
pub fn decode_pgm(bytes: &[u8], limits: &DecodeLimits) -> Result<GrayImage> {
    let h = PgmHeader::parse(bytes)?;
    limits.check(h.width as u64, h.height as u64)?;
    let n = h.width as usize * h.height as usize;
    let scale = |v: u32| -> u8 {
        if h.maxval == 255 {
            v as u8
        } else {
            ((v as u64 * 255 + h.maxval as u64 / 2) / h.maxval as u64) as u8
        }
    };
    let data = bytes.get(h.data_start..).unwrap_or(&[]);
    let mut out = Vec::with_capacity(n);
    if h.ascii {
        let mut pos = 0;
        while out.len() < n {
            pos = skip_ws_and_comments(data, pos);
            let Some((v, next)) = read_uint(data, pos) else {
                if pos >= data.len() {
                    return Err(MapIoError::Truncated {
                        format: "PGM",
                        unit: "pixels",
                        expected: n as u64,
                        found: out.len() as u64,
                    });
                }
                return Err(pgm_err(&format!(
                    "pixel {} is not a decimal number",
                    out.len()
                )));
            };
            if v > h.maxval {
                return Err(pgm_err(&format!(
                    "pixel {} is {v}, above maxval {}",
                    out.len(),
                    h.maxval
                )));
            }
            out.push(scale(v));
            pos = next;
        }
    } else {
        let bps = if h.maxval < 256 { 1 } else { 2 };
        let need = n * bps;
        if data.len() < need {
            return Err(MapIoError::Truncated {
                format: "PGM",
                unit: "pixels",
                expected: n as u64,
                found: (data.len() / bps) as u64,
            });
        }
        for (i, chunk) in data[..need].chunks_exact(bps).enumerate() {
            let v = if bps == 1 {
                chunk[0] as u32
            } else {
                u16::from_be_bytes([chunk[0], chunk[1]]) as u32
            };
            if v > h.maxval {
                return Err(pgm_err(&format!(
                    "pixel {i} is {v}, above maxval {}",
                    h.maxval
                )));
            }
            out.push(scale(v));
        }
    }
    GrayImage::from_raw(h.width, h.height, out).ok_or_else(|| pgm_err("internal size mismatch"))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use image::{Rgb, RgbImage};

    pub(crate) fn png_bytes(img: &RgbImage) -> Vec<u8> {
        let mut buf = Vec::new();
        img.write_to(&mut Cursor::new(&mut buf), ImageFormat::Png)
            .expect("encode test png");
        buf
    }

    /// CRC-32 (IEEE) of a PNG chunk's type and data, written here so the test can forge headers.
    fn crc32(bytes: &[u8]) -> u32 {
        let mut crc = 0xffff_ffffu32;
        for &b in bytes {
            crc ^= b as u32;
            for _ in 0..8 {
                crc = if crc & 1 != 0 {
                    (crc >> 1) ^ 0xedb8_8320
                } else {
                    crc >> 1
                };
            }
        }
        !crc
    }

    /// A valid small PNG whose IHDR is rewritten to claim `w x h` (with a correct CRC), so only a
    /// header check can tell it apart from a real huge image.
    fn forged_png(w: u32, h: u32) -> Vec<u8> {
        let mut b = png_bytes(&RgbImage::new(4, 4));
        // Signature (8) + length (4) + "IHDR" (4): width at 16, height at 20, CRC at 29.
        b[16..20].copy_from_slice(&w.to_be_bytes());
        b[20..24].copy_from_slice(&h.to_be_bytes());
        let crc = crc32(&b[12..29]);
        b[29..33].copy_from_slice(&crc.to_be_bytes());
        b
    }

    #[test]
    fn png_round_trips_pixels() {
        let mut img = RgbImage::new(5, 3);
        img.put_pixel(4, 2, Rgb([1, 2, 3]));
        img.put_pixel(0, 1, Rgb([200, 100, 50]));
        let d = decode_image(&png_bytes(&img), &DecodeLimits::default()).unwrap();
        assert_eq!(d.to_rgb8(), img);
        assert_eq!(dimensions(&png_bytes(&img)).unwrap(), (5, 3));
    }

    #[test]
    fn forged_crc_is_accepted_by_the_header_reader() {
        // Guards the bomb test below: the forged header must parse, or it would prove nothing.
        assert_eq!(dimensions(&forged_png(7, 9)).unwrap(), (7, 9));
    }

    #[test]
    fn decompression_bomb_header_is_refused_before_decoding() {
        let bomb = forged_png(100_000, 100_000);
        match decode_image(&bomb, &DecodeLimits::default()) {
            Err(MapIoError::TooLarge {
                width,
                height,
                max_pixels,
            }) => {
                assert_eq!((width, height), (100_000, 100_000));
                assert_eq!(max_pixels, 4096 * 4096);
            }
            other => panic!("expected TooLarge, got {other:?}"),
        }
        // A real image above a caller-chosen limit is refused the same way.
        let real = png_bytes(&RgbImage::new(300, 300));
        let small = DecodeLimits {
            max_pixels: 200 * 200,
        };
        assert!(matches!(
            decode_image(&real, &small),
            Err(MapIoError::TooLarge { width: 300, .. })
        ));
        assert!(decode_image(&real, &DecodeLimits::default()).is_ok());
    }

    #[test]
    fn garbage_empty_and_truncated_inputs_are_clear_errors() {
        let e = decode_image(b"hello world, not an image", &DecodeLimits::default());
        match e {
            Err(MapIoError::UnknownFormat { first_bytes }) => {
                assert!(first_bytes.starts_with("68 65 6c"), "{first_bytes}")
            }
            other => panic!("expected UnknownFormat, got {other:?}"),
        }
        assert!(matches!(
            decode_image(b"", &DecodeLimits::default()),
            Err(MapIoError::Truncated { found: 0, .. })
        ));
        let mut img = RgbImage::new(64, 64);
        for (x, y, p) in img.enumerate_pixels_mut() {
            *p = Rgb([(x * 4) as u8, (y * 4) as u8, (x ^ y) as u8]);
        }
        let full = png_bytes(&img);
        for cut in [full.len() / 2, 40, 12] {
            match decode_image(&full[..cut], &DecodeLimits::default()) {
                Err(MapIoError::Decode { format, detail }) => {
                    assert_eq!(format, "PNG");
                    assert!(!detail.is_empty());
                }
                other => panic!("cut at {cut}: expected Decode error, got {other:?}"),
            }
        }
        // Signature followed by junk.
        let mut junk = PNG_SIGNATURE.to_vec();
        junk.extend_from_slice(&[0xab; 50]);
        assert!(matches!(
            decode_image(&junk, &DecodeLimits::default()),
            Err(MapIoError::Decode { .. })
        ));
    }

    #[test]
    fn pgm_p5_with_comment_and_p2_decode_the_same_pixels() {
        let p5 = b"P5\n# CREATOR: test\n3 2\n255\n\x00\xcd\xfe\x01\x02\x03".to_vec();
        let g = decode_pgm(&p5, &DecodeLimits::default()).unwrap();
        assert_eq!(g.dimensions(), (3, 2));
        assert_eq!(g.as_raw(), &vec![0, 205, 254, 1, 2, 3]);
        let p2 = b"P2 3 2 255\n0 205 254\n# row two\n1 2 3\n".to_vec();
        let g2 = decode_pgm(&p2, &DecodeLimits::default()).unwrap();
        assert_eq!(g2, g);
        // Through the generic entry point too.
        assert_eq!(
            decode_image(&p5, &DecodeLimits::default())
                .unwrap()
                .to_luma8(),
            g
        );
    }

    #[test]
    fn pgm_maxval_other_than_255_is_rescaled() {
        let p2 = b"P2\n2 1\n15\n0 15\n";
        assert_eq!(
            decode_pgm(p2, &DecodeLimits::default()).unwrap().as_raw(),
            &vec![0, 255]
        );
        let mut p5 = b"P5 2 1 1000\n".to_vec();
        p5.extend_from_slice(&500u16.to_be_bytes());
        p5.extend_from_slice(&1000u16.to_be_bytes());
        assert_eq!(
            decode_pgm(&p5, &DecodeLimits::default()).unwrap().as_raw(),
            &vec![128, 255]
        );
    }

    #[test]
    fn pgm_errors_truncation_zero_size_bomb_and_bad_values() {
        let lim = DecodeLimits::default();
        assert!(matches!(
            decode_pgm(b"P5\n4 4\n255\n\x00\x00\x00", &lim),
            Err(MapIoError::Truncated {
                expected: 16,
                found: 3,
                ..
            })
        ));
        assert!(matches!(
            decode_pgm(b"P5\n4 4", &lim),
            Err(MapIoError::Truncated { .. })
        ));
        assert!(matches!(
            decode_pgm(b"P5\n0 4\n255\n", &lim),
            Err(MapIoError::ZeroSize {
                width: 0,
                height: 4
            })
        ));
        assert!(matches!(
            decode_pgm(b"P5\n100000 100000\n255\n\x00", &lim),
            Err(MapIoError::TooLarge { .. })
        ));
        assert!(matches!(
            decode_pgm(b"P5\n99999999999 1\n255\n\x00", &lim),
            Err(MapIoError::Decode { .. })
        ));
        assert!(matches!(
            decode_pgm(b"P2 2 1 10\n3 11\n", &lim),
            Err(MapIoError::Decode { .. })
        ));
        assert!(matches!(
            decode_pgm(b"P2 2 1 10\n3 x\n", &lim),
            Err(MapIoError::Decode { .. })
        ));
        assert!(matches!(
            decode_pgm(b"P5 2 1 0\n\x00\x00", &lim),
            Err(MapIoError::Decode { .. })
        ));
        assert!(matches!(
            decode_image(b"P6 2 1 255\n\x00\x00\x00", &lim),
            Err(MapIoError::UnknownFormat { .. })
        ));
    }
}
