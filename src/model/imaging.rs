//! RGB8 images to and from the model's tensors: ImageNet normalisation, and the (p, p, c)
//! patch-vector layout of MAE's logits (channel fastest, NOT the conv weight's (c, p, p)).

use super::error::{ModelError, Result};
use candle_core::Tensor;
use image::RgbImage;

pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

/// The unit-RGB value of every unknown pixel before the forward: the ImageNet mean, which the
/// normalisation maps to zero, the least informative input the network knows, instead of a
/// colour that looks like a map class.
pub const UNKNOWN_FILL: [f32; 3] = IMAGENET_MEAN;

/// [`UNKNOWN_FILL`] as an 8-bit colour (rounded), for the images that carry model inputs.
pub const UNKNOWN_FILL_RGB: [u8; 3] = [
    (UNKNOWN_FILL[0] * 255.0 + 0.5) as u8,
    (UNKNOWN_FILL[1] * 255.0 + 0.5) as u8,
    (UNKNOWN_FILL[2] * 255.0 + 0.5) as u8,
];

/// Normalised (C, H, W) values of one image, `(rgb / 255 - mean) / std`.
pub fn normalise(img: &RgbImage) -> Vec<f32> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let mut out = vec![0f32; 3 * w * h];
    for (i, p) in img.pixels().enumerate() {
        for c in 0..3 {
            out[c * w * h + i] = (p.0[c] as f32 / 255.0 - IMAGENET_MEAN[c]) / IMAGENET_STD[c];
        }
    }
    out
}

/// (B, C, H, W) -> (B, L, p*p*C) in the logits' (i, j, c) layout.
pub fn patchify(x: &Tensor, p: usize) -> Result<Tensor> {
    let (b, c, h, w) = x.dims4()?;
    if h % p != 0 || w % p != 0 {
        return Err(ModelError::Invalid(format!(
            "image {h}x{w} is not a multiple of patch {p}"
        )));
    }
    let (gh, gw) = (h / p, w / p);
    Ok(x.reshape((b, c, gh, p, gw, p))?
        .permute((0, 2, 4, 3, 5, 1))?
        .contiguous()?
        .reshape((b, gh * gw, p * p * c))?)
}

/// (B, L, p*p*C) -> (B, C, H, W), for a square grid of `grid` patches per side.
pub fn unpatchify(x: &Tensor, p: usize, grid: usize, channels: usize) -> Result<Tensor> {
    let (b, l, n) = x.dims3()?;
    if l != grid * grid || n != p * p * channels {
        return Err(ModelError::Invalid(format!(
            "logits of shape ({b}, {l}, {n}) do not fit a {grid}x{grid} grid of {p} px patches"
        )));
    }
    Ok(x.reshape((b, grid, grid, p, p, channels))?
        .permute((0, 5, 1, 3, 2, 4))?
        .contiguous()?
        .reshape((b, channels, grid * p, grid * p))?)
}

/// De-normalised values in [0, 1] (clamped), still as (B, C, H, W) f32: the float output the
/// uncertainty statistics are computed on.
pub fn denormalise_unit(x: &Tensor) -> Result<Tensor> {
    let dev = x.device();
    let mean = Tensor::new(&IMAGENET_MEAN, dev)?.reshape((1, 3, 1, 1))?;
    let std = Tensor::new(&IMAGENET_STD, dev)?.reshape((1, 3, 1, 1))?;
    Ok(x.broadcast_mul(&std)?
        .broadcast_add(&mean)?
        .clamp(0f32, 1f32)?)
}

/// Unit-range (C, H, W) values to an RGB8 image, rounding half away from zero (the MAE demo
/// truncates; rounding keeps a perfect prediction bit-exact). It runs on every answer's
/// prediction, so it rounds without a `roundf` library call per value.
pub fn unit_chw_to_rgb(data: &[f32], w: usize, h: usize) -> RgbImage {
    let hw = w * h;
    let (r, rest) = data.split_at(hw);
    let (g, b) = rest.split_at(hw);
    let mut raw = Vec::with_capacity(3 * hw);
    for ((&r, &g), &b) in r.iter().zip(g).zip(&b[..hw]) {
        raw.extend_from_slice(&[unit_to_u8(r), unit_to_u8(g), unit_to_u8(b)]);
    }
    RgbImage::from_raw(w as u32, h as u32, raw).expect("3 bytes per pixel of a w x h image")
}

/// `(v * 255).round().clamp(0, 255) as u8` by truncation: after the clamp `c - trunc(c)` is
/// exact, so comparing it with 0.5 rounds ties away from zero as `round` does; NaN gives 0.
fn unit_to_u8(v: f32) -> u8 {
    let c = (v * 255.0).clamp(0.0, 255.0);
    let t = c as u8;
    t + u8::from(c - t as f32 >= 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn patchify_uses_row_col_channel_layout_and_round_trips() {
        // 1 image, 3 channels, 4x4, patch 2: value encodes (c, y, x).
        let data: Vec<f32> = (0..3 * 16).map(|i| i as f32).collect();
        let x = Tensor::from_vec(data.clone(), (1, 3, 4, 4), &Device::Cpu).unwrap();
        let p = patchify(&x, 2).unwrap();
        assert_eq!(p.dims(), &[1, 4, 12]);
        let v = p.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        // patch 1 = row 0, col 1 -> pixels x in 2..4, y in 0..2; element (i=0, j=1, c=2)
        let (i, j, c) = (0usize, 1usize, 2usize);
        let idx = 12 + (i * 2 + j) * 3 + c;
        // channel 2, y = i (row 0 of patch row 0), x = 2 + j
        assert_eq!(v[idx], (c * 16 + i * 4 + 2 + j) as f32);
        let back = unpatchify(&p, 2, 2, 3).unwrap();
        assert_eq!(back.flatten_all().unwrap().to_vec1::<f32>().unwrap(), data);
    }

    #[test]
    fn normalise_then_denormalise_is_exact_on_rgb8() {
        let mut img = RgbImage::new(3, 2);
        for (i, p) in img.pixels_mut().enumerate() {
            *p = image::Rgb([i as u8 * 40, 255 - i as u8 * 30, 7 * i as u8]);
        }
        let t = Tensor::from_vec(normalise(&img), (1, 3, 2, 3), &Device::Cpu).unwrap();
        let u = denormalise_unit(&t).unwrap();
        let data = u.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert_eq!(unit_chw_to_rgb(&data, 3, 2), img);
    }

    /// The 8-bit fill is the unit fill rounded: within half a step of zero once normalised.
    #[test]
    fn the_unknown_fill_enters_the_network_as_zero() {
        assert_eq!(UNKNOWN_FILL_RGB, [124, 116, 104]);
        let img = RgbImage::from_pixel(1, 1, image::Rgb(UNKNOWN_FILL_RGB));
        for (c, v) in normalise(&img).into_iter().enumerate() {
            assert!(v.abs() <= 0.5 / 255.0 / IMAGENET_STD[c], "channel {c}: {v}");
        }
    }
}
