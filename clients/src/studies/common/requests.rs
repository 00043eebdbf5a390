//! The known map in the API's terms, and the classes and images of the server's replies.

use image::{Rgba, RgbaImage};
use mapmae::grid::{Class, ClassMap};
use mapmae::mapio::{encode, MaskSpec, Modality};
use mapmae::planning::KnownMap;

use crate::api::MapRequestBody;
use crate::studies::StudyError;

/// The known map in the API's terms: a PNG in the class colours with every unobserved pixel
/// fully transparent, read by the server as `unknown_cells`.
pub fn known_request(known: &KnownMap) -> Result<MapRequestBody, StudyError> {
    let (w, h) = (known.width(), known.height());
    let mut img = RgbaImage::new(w as u32, h as u32);
    for (i, p) in img.pixels_mut().enumerate() {
        let seen = known.known.get(i).copied().unwrap_or(false);
        let c = known.map.data.get(i).copied().unwrap_or(Class::Free).rgb();
        *p = Rgba([c[0], c[1], c[2], if seen { 255 } else { 0 }]);
    }
    let mut bytes = Vec::new();
    image::DynamicImage::ImageRgba8(img)
        .write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .map_err(|e| StudyError::Image {
            what: "known map".into(),
            source: e,
        })?;
    Ok(MapRequestBody {
        image: Some(encode::base64_encode(&bytes)),
        modality: Some(Modality::Occupancy),
        mask: Some(MaskSpec::UnknownCells),
        ..MapRequestBody::default()
    })
}

/// A fully known map with a given mask (the FoV study's request).
pub fn masked_request(map: &ClassMap, mask: MaskSpec) -> Result<MapRequestBody, StudyError> {
    let png = encode::encode_png_rgb(&map.to_rgb())?;
    Ok(MapRequestBody {
        image: Some(encode::base64_encode(&png)),
        modality: Some(Modality::Occupancy),
        mask: Some(mask),
        ..MapRequestBody::default()
    })
}

/// Decodes a base64 PNG of the server's reply, checking it has the map's size.
pub fn decode_rgb(
    b64: &str,
    width: usize,
    height: usize,
    endpoint: &'static str,
) -> Result<image::RgbImage, StudyError> {
    let bytes = encode::base64_decode(b64)?;
    let img = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
        .map_err(|e| StudyError::Image {
            what: format!("{endpoint} reply"),
            source: e,
        })?
        .to_rgb8();
    if (img.width() as usize, img.height() as usize) != (width, height) {
        return Err(StudyError::Reply {
            endpoint,
            detail: format!(
                "image is {}x{}, expected {width}x{height}",
                img.width(),
                img.height()
            ),
        });
    }
    Ok(img)
}

/// The classes the server assigned in an inpaint reply: its `labels_png` (labelled with the
/// served model's fitted rule) when present, else the composite by nearest class colour.
pub fn reply_classes(
    reply: &crate::api::InpaintReply,
    width: usize,
    height: usize,
    endpoint: &'static str,
) -> Result<ClassMap, StudyError> {
    let png = reply.labels_png.as_deref().unwrap_or(&reply.composite_png);
    decode_classes(png, width, height, endpoint)
}

/// Decodes a class-colour PNG of a reply into classes (nearest class colour).
pub fn decode_classes(
    b64: &str,
    width: usize,
    height: usize,
    endpoint: &'static str,
) -> Result<ClassMap, StudyError> {
    Ok(ClassMap::from_rgb_nearest(&decode_rgb(
        b64, width, height, endpoint,
    )?))
}

#[cfg(test)]
mod tests {
    use super::*;
    use mapmae::planning::Cell;

    #[test]
    fn known_maps_go_out_transparent_where_unobserved() {
        let mut truth = ClassMap::filled(8, 8, Class::Free);
        truth.set(1, 1, Class::Occupied);
        let mut k = KnownMap::unknown(8, 8);
        mapmae::planning::sense(&truth, &mut k, Cell::new(1, 1), 3).unwrap();
        let req = known_request(&k).unwrap();
        let bytes = encode::base64_decode(req.image.as_deref().unwrap()).unwrap();
        let img = image::load_from_memory(&bytes).unwrap().to_rgba8();
        assert_eq!(img.get_pixel(1, 1).0, [255, 0, 0, 255]);
        assert_eq!(img.get_pixel(0, 0).0, [0, 255, 0, 255]);
        assert_eq!(img.get_pixel(5, 5).0[3], 0);
        assert_eq!(img.pixels().filter(|p| p.0[3] == 255).count(), 9);
    }
}
