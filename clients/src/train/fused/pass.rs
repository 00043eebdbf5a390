//! The forward and backward of the whole MAE over one shard of a batch: patch embedding,
//! encoder, decoder, the prediction head on the hidden patches only (the loss never reads the
//! visible ones), the loss, and back. The token layout is the inference path's: per sample,
//! its cls row then its visible patches in ascending order for the encoder, and cls then all
//! patches for the decoder.

use mapmae::model::layers::Span;
use mapmae::model::Simd;

use super::super::error::Result;
use super::batch::Prepared;
use super::block::{grown, linear, linear_backward, BlockActs, NormActs, Scratch};
use super::kernels::{add, class_nll, weighted_sq};
use super::layout::Layout;
use super::objective::Targets;

/// The weights a pass reads: the trained buffer and the fixed position tables.
pub struct Weights<'a> {
    pub layout: &'a Layout,
    pub params: &'a [f32],
    pub enc_pos: &'a [f32],
    pub dec_pos: &'a [f32],
    /// The prior's weight per distance band.
    pub prior: &'a [f32],
    pub simd: Simd,
}

/// One shard's activations, scratch and gradient buffer, all reused across steps.
#[derive(Default)]
pub struct Shard {
    patches: Vec<f32>,
    emb: Vec<f32>,
    x: Vec<f32>,
    enc: Vec<BlockActs>,
    enc_norm: NormActs,
    y: Vec<f32>,
    z: Vec<f32>,
    dec: Vec<BlockActs>,
    dec_norm: NormActs,
    head_in: Vec<f32>,
    logits: Vec<f32>,
    dlogits: Vec<f32>,
    dhead: Vec<f32>,
    prior_row: Vec<f32>,
    dhn: Vec<f32>,
    dz: Vec<f32>,
    dy: Vec<f32>,
    dlatent: Vec<f32>,
    dx: Vec<f32>,
    demb: Vec<f32>,
    scratch: Scratch,
    /// The loss targets of this shard's samples, in its order.
    targets: Vec<Targets>,
    /// This shard's share of the parameter gradient, in the layout of the parameters.
    pub grads: Vec<f32>,
}

fn spans(lens: impl Iterator<Item = usize>) -> Vec<Span> {
    let mut offset = 0;
    lens.map(|len| {
        let s = Span { offset, len };
        offset += len;
        s
    })
    .collect()
}

impl Shard {
    /// Loss numerator of `samples` (indices into `batch`), with their parameter gradient,
    /// scaled by the batch's `1 / denominator`, written into `self.grads` (zeroed first).
    pub fn run(&mut self, wt: &Weights, batch: &Prepared, samples: &[usize]) -> Result<f64> {
        let lay = wt.layout;
        let cfg = &lay.cfg;
        let (l, d, dd) = (cfg.num_patches(), cfg.hidden_size, cfg.decoder_hidden_size);
        let pd = cfg.patch_dim();
        let eps = cfg.layer_norm_eps as f32;
        let (simd, p) = (wt.simd, wt.params);
        let grads = grown(&mut self.grads, lay.total);
        grads.fill(0.0);
        if samples.is_empty() {
            return Ok(0.0);
        }
        self.targets.resize_with(samples.len(), Default::default);
        for (t, &b) in self.targets.iter_mut().zip(samples) {
            batch
                .objective
                .targets(cfg, batch.sample(b), &batch.visible[b], t)?;
        }

        // Encoder input: cls + pos[0], then each visible patch's embedding + its position.
        let vis: Vec<&[usize]> = samples
            .iter()
            .map(|&b| batch.visible[b].as_slice())
            .collect();
        let nv: usize = vis.iter().map(|v| v.len()).sum();
        let enc_spans = spans(vis.iter().map(|v| v.len() + 1));
        let ne = nv + samples.len();
        let patches = grown(&mut self.patches, nv * pd);
        let mut k = 0;
        for (&b, v) in samples.iter().zip(&vis) {
            for &j in v.iter() {
                batch.patch_vector(b, j, &mut patches[k * pd..(k + 1) * pd]);
                k += 1;
            }
        }
        let emb = grown(&mut self.emb, nv * d);
        linear(simd, p, lay.patch, patches, emb);
        let x = grown(&mut self.x, ne * d);
        let cls = &p[lay.cls..lay.cls + d];
        let mut e = 0;
        for (s, v) in enc_spans.iter().zip(&vis) {
            sum_into(
                &mut x[s.offset * d..(s.offset + 1) * d],
                cls,
                &wt.enc_pos[..d],
            );
            for (i, &j) in v.iter().enumerate() {
                let row = &mut x[(s.offset + 1 + i) * d..(s.offset + 2 + i) * d];
                sum_into(
                    row,
                    &emb[e * d..(e + 1) * d],
                    &wt.enc_pos[(j + 1) * d..(j + 2) * d],
                );
                e += 1;
            }
        }
        self.enc.resize_with(lay.encoder.len(), Default::default);
        for (acts, at) in self.enc.iter_mut().zip(&lay.encoder) {
            acts.forward(simd, p, at, x, &enc_spans, eps);
        }
        self.enc_norm.forward(simd, p, lay.encoder_norm, x, eps);
        let latent = self.enc_norm.output(ne * d);

        // Decoder input: every patch, from its latent row when visible, else the mask token.
        let y = grown(&mut self.y, ne * dd);
        linear(simd, p, lay.decoder_embed, latent, y);
        let nd = samples.len() * (l + 1);
        let dec_spans = spans(samples.iter().map(|_| l + 1));
        let z = grown(&mut self.z, nd * dd);
        let mask = &p[lay.mask_token..lay.mask_token + dd];
        let mut hidden_rows = Vec::new();
        for ((s, es), v) in dec_spans.iter().zip(&enc_spans).zip(&vis) {
            let mut next = v.iter().peekable();
            let mut src = es.offset;
            for j in 0..=l {
                let from = if j == 0 {
                    Some(src)
                } else if next.peek() == Some(&&(j - 1)) {
                    next.next();
                    src += 1;
                    Some(src)
                } else {
                    hidden_rows.push((s.offset + j, j - 1));
                    None
                };
                let row = &mut z[(s.offset + j) * dd..(s.offset + j + 1) * dd];
                let base = from.map_or(mask, |r| &y[r * dd..(r + 1) * dd]);
                sum_into(row, base, &wt.dec_pos[j * dd..(j + 1) * dd]);
            }
        }
        self.dec.resize_with(lay.decoder.len(), Default::default);
        for (acts, at) in self.dec.iter_mut().zip(&lay.decoder) {
            acts.forward(simd, p, at, z, &dec_spans, eps);
        }
        self.dec_norm.forward(simd, p, lay.decoder_norm, z, eps);
        let hn = self.dec_norm.output(nd * dd);

        // The head and the loss on the hidden patches.
        let r = hidden_rows.len();
        let head_in = grown(&mut self.head_in, r * dd);
        for (i, &(row, _)) in hidden_rows.iter().enumerate() {
            head_in[i * dd..(i + 1) * dd].copy_from_slice(&hn[row * dd..(row + 1) * dd]);
        }
        let logits = grown(&mut self.logits, r * pd);
        linear(simd, p, lay.pred, head_in, logits);
        let dlogits = grown(&mut self.dlogits, r * pd);
        let mut loss = 0f64;
        let scale = batch.scale;
        for (i, &(row, j)) in hidden_rows.iter().enumerate() {
            let t = &self.targets[row / (l + 1)];
            let (zr, dzr) = (
                &logits[i * pd..(i + 1) * pd],
                &mut dlogits[i * pd..(i + 1) * pd],
            );
            loss += if cfg.output.is_class_logits() {
                let pp = pd / 3;
                let (near, bands) = if t.near_slot.is_empty() {
                    (&[][..], &[][..])
                } else {
                    (
                        &t.near_slot[j * pp..(j + 1) * pp],
                        &t.band[j * pp..(j + 1) * pp],
                    )
                };
                let prior = grown(&mut self.prior_row, pd);
                prior.fill(0.0);
                for ((cell, &n), &b) in prior.chunks_exact_mut(3).zip(near).zip(bands) {
                    if n != u8::MAX {
                        cell[n as usize] = wt.prior[b as usize];
                    }
                }
                let slots = &t.slots[j * pp..(j + 1) * pp];
                let w = &batch.objective.class_weights;
                let l = class_nll(simd, zr, prior, slots, w, scale, dzr) as f64;
                if let Some((at, _)) = lay.prior {
                    // The prior adds its band's weight to the nearest class's logit, so that
                    // weight's gradient is the sum of those logits' gradients.
                    for ((g, &n), &b) in dzr.chunks_exact(3).zip(near).zip(bands) {
                        if n != u8::MAX {
                            grads[at + b as usize] += g[n as usize];
                        }
                    }
                }
                l
            } else {
                let (v, w) = (
                    &t.values[j * pd..(j + 1) * pd],
                    &t.weights[j * pd..(j + 1) * pd],
                );
                weighted_sq(simd, zr, v, w, scale, dzr) as f64
            };
        }

        // Backward, in reverse.
        let dhead = grown(&mut self.dhead, r * dd);
        linear_backward(simd, p, grads, lay.pred, head_in, dlogits, Some(dhead));
        let dhn = grown(&mut self.dhn, nd * dd);
        dhn.fill(0.0);
        for (i, &(row, _)) in hidden_rows.iter().enumerate() {
            dhn[row * dd..(row + 1) * dd].copy_from_slice(&dhead[i * dd..(i + 1) * dd]);
        }
        let dz = grown(&mut self.dz, nd * dd);
        dz.fill(0.0);
        self.dec_norm
            .backward(simd, p, grads, lay.decoder_norm, dhn, dz);
        for (acts, at) in self.dec.iter().zip(&lay.decoder).rev() {
            acts.backward(simd, p, grads, at, dz, &dec_spans, &mut self.scratch);
        }
        let dy = grown(&mut self.dy, ne * dd);
        let dmask = &mut grads[lay.mask_token..lay.mask_token + dd];
        for ((s, es), v) in dec_spans.iter().zip(&enc_spans).zip(&vis) {
            let mut next = v.iter().peekable();
            let mut dst = es.offset;
            for j in 0..=l {
                let src = &dz[(s.offset + j) * dd..(s.offset + j + 1) * dd];
                if j == 0 || next.peek() == Some(&&(j - 1)) {
                    if j > 0 {
                        next.next();
                        dst += 1;
                    }
                    dy[dst * dd..(dst + 1) * dd].copy_from_slice(src);
                } else {
                    add(simd, dmask, src);
                }
            }
        }
        let dlatent = grown(&mut self.dlatent, ne * d);
        linear_backward(simd, p, grads, lay.decoder_embed, latent, dy, Some(dlatent));
        let dx = grown(&mut self.dx, ne * d);
        dx.fill(0.0);
        self.enc_norm
            .backward(simd, p, grads, lay.encoder_norm, dlatent, dx);
        for (acts, at) in self.enc.iter().zip(&lay.encoder).rev() {
            acts.backward(simd, p, grads, at, dx, &enc_spans, &mut self.scratch);
        }
        let demb = grown(&mut self.demb, nv * d);
        let mut e = 0;
        for (s, v) in enc_spans.iter().zip(&vis) {
            add(
                simd,
                &mut grads[lay.cls..lay.cls + d],
                &dx[s.offset * d..(s.offset + 1) * d],
            );
            for i in 0..v.len() {
                let src = &dx[(s.offset + 1 + i) * d..(s.offset + 2 + i) * d];
                demb[e * d..(e + 1) * d].copy_from_slice(src);
                e += 1;
            }
        }
        linear_backward(simd, p, grads, lay.patch, patches, demb, None);
        Ok(loss)
    }
}

/// `dst = a + b`.
fn sum_into(dst: &mut [f32], a: &[f32], b: &[f32]) {
    for ((d, &x), &y) in dst.iter_mut().zip(a).zip(b) {
        *d = x + y;
    }
}
