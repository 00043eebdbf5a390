//! From the decoder's per-patch outputs to a map's unit-range (3, H, W) pixels in one pass:
//! colours for RGB models, class probabilities (softmax over the three slots after the
//! nearest-known prior) for class-logit models. Why not candle's ops: unpatchify, the prior's
//! add, a channel softmax and the copy out were five passes over the image with an allocation
//! each, and under the noise uncertainty (eight maps per request) they cost about as much as
//! the forward's matrix products.

use super::PredictInput;
use crate::grid::Class;
use crate::model::gelu::exp_neg;
use crate::model::imaging::{IMAGENET_MEAN, IMAGENET_STD};
use crate::model::MaeConfig;

/// The image pixel of output `k` of patch `j`, for every (patch, pixel) in patch order.
fn pixels(cfg: &MaeConfig) -> impl Iterator<Item = (usize, usize)> + '_ {
    let (p, g, s) = (cfg.patch_size, cfg.grid(), cfg.image_size);
    (0..g * g).flat_map(move |j| {
        let (base_y, base_x) = (j / g * p, j % g * p);
        (0..p * p).map(move |k| (j * p * p + k, (base_y + k / p) * s + base_x + k % p))
    })
}

/// RGB models: denormalised, clamped colours.
pub(super) fn colours(cfg: &MaeConfig, z: &[f32], out: &mut [f32]) {
    let hw = cfg.image_size * cfg.image_size;
    for (at, i) in pixels(cfg) {
        for c in 0..3 {
            let v = z[at * 3 + c] * IMAGENET_STD[c] + IMAGENET_MEAN[c];
            out[c * hw + i] = v.clamp(0.0, 1.0);
        }
    }
}

/// The class slot of each known pixel of `item` that some pixel's nearest-known entry names
/// (255 elsewhere): the nearest class colour of its rounded RGB, as [`Class::nearest`] reads
/// it. For the three class colours that is the largest channel, ties to the class listed first
/// in [`Class::ALL`].
pub(super) fn slots(item: &PredictInput, table: &[Option<usize>], size: usize) -> Vec<u8> {
    let hw = size * size;
    let mut out = vec![u8::MAX; hw];
    let byte = |v: f32| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
    for &j in table.iter().flatten() {
        if out[j] != u8::MAX {
            continue;
        }
        let (r, g, b) = (
            byte(item.pixels[j]),
            byte(item.pixels[hw + j]),
            byte(item.pixels[2 * hw + j]),
        );
        let mut class = Class::Free;
        let mut best = g;
        if r > best {
            (class, best) = (Class::Occupied, r);
        }
        if b > best {
            class = Class::Outside;
        }
        out[j] = class.slot() as u8;
    }
    out
}

/// The nearest-known prior of one map: each pixel's nearest known pixel and the prior's
/// weight there ([`weights`]), and the class slot of each known pixel ([`slots`]).
pub(super) struct Prior<'a> {
    pub table: &'a [Option<usize>],
    pub weights: &'a [f32],
    pub slots: Vec<u8>,
}

/// The prior's weight at each pixel, by its distance to the nearest known pixel.
pub(super) fn weights(cfg: &MaeConfig, table: &[Option<usize>]) -> Vec<f32> {
    let s = cfg.image_size;
    table
        .iter()
        .enumerate()
        .map(|(i, n)| n.map_or(0.0, |j| cfg.prior_weight(crate::nearest::distance(i, j, s))))
        .collect()
}

/// Class-logit models: per pixel, the softmax over the three slots of the logits plus, with a
/// prior, its weight on the slot of the nearest known pixel's class.
pub(super) fn probabilities(cfg: &MaeConfig, z: &[f32], prior: Option<Prior>, out: &mut [f32]) {
    let (p, g, s) = (cfg.patch_size, cfg.grid(), cfg.image_size);
    let hw = s * s;
    let mut bias = vec![[0f32; 3]; p];
    // One patch row (p pixels, contiguous in the image) at a time, so the softmax runs
    // across the row's pixels and its writes are three contiguous runs.
    for j in 0..g * g {
        for r in 0..p {
            let row = (j / g * p + r) * s + j % g * p;
            let zr = &z[(j * p + r) * p * 3..(j * p + r + 1) * p * 3];
            if let Some(pr) = &prior {
                let cells = pr.table[row..row + p].iter().zip(&pr.weights[row..row + p]);
                for (b, (t, &w)) in bias.iter_mut().zip(cells) {
                    *b = [0.0; 3];
                    if let Some(k) = *t {
                        b[(pr.slots[k] as usize).min(2)] = w;
                    }
                }
            }
            let (o0, rest) = out.split_at_mut(hw);
            let (o1, o2) = rest.split_at_mut(hw);
            softmax_row(
                zr,
                &bias,
                [
                    &mut o0[row..row + p],
                    &mut o1[row..row + p],
                    &mut o2[row..row + p],
                ],
            );
        }
    }
}

/// Softmax over the 3 interleaved slots of each pixel of `z` (plus `bias`), written
/// channel-major into `out`.
fn softmax_row(z: &[f32], bias: &[[f32; 3]], out: [&mut [f32]; 3]) {
    let [o0, o1, o2] = out;
    for (((zp, b), a0), (a1, a2)) in z
        .chunks_exact(3)
        .zip(bias)
        .zip(o0.iter_mut())
        .zip(o1.iter_mut().zip(o2.iter_mut()))
    {
        let v = [zp[0] + b[0], zp[1] + b[1], zp[2] + b[2]];
        let m = v[0].max(v[1]).max(v[2]);
        let e = v.map(|x| exp_neg(x - m));
        let inv = 1.0 / (e[0] + e[1] + e[2]);
        *a0 = e[0] * inv;
        *a1 = e[1] * inv;
        *a2 = e[2] * inv;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slots_read_colours_as_the_nearest_class_colour_does() {
        let size = 4;
        let hw = size * size;
        let mut item = PredictInput {
            pixels: vec![0.0; 3 * hw],
            visible: vec![],
            known: vec![true; hw],
        };
        // Every mix of channel levels, ties included, against the colour rule.
        let levels = [0.0f32, 0.3, 0.5, 0.50001, 1.0];
        let mut combos = Vec::new();
        for &r in &levels {
            for &g in &levels {
                for &b in &levels {
                    combos.push([r, g, b]);
                }
            }
        }
        for chunk in combos.chunks(hw) {
            for (i, rgb) in chunk.iter().enumerate() {
                for (c, &v) in rgb.iter().enumerate() {
                    item.pixels[c * hw + i] = v;
                }
            }
            let table: Vec<Option<usize>> = (0..hw).map(Some).collect();
            let s = slots(&item, &table, size);
            for (i, rgb) in chunk.iter().enumerate() {
                let bytes = rgb.map(|v| (v * 255.0).round() as u8);
                assert_eq!(s[i] as usize, Class::nearest(bytes).slot(), "{rgb:?}");
            }
        }
    }
}
