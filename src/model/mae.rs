//! The ViT-MAE forward pass with an explicit visible-patch set per image.
//!
//! The output depends only on the *set* of visible patches (positions are added before the
//! gather, the encoder is permutation-equivariant, and the decoder restores patch order), so
//! the caller names the set and we never need HF's random `noise`; [`Mae::forward_noise`]
//! reproduces the noise interface for parity checks.

use super::config::MaeConfig;
use super::error::{ModelError, Result};
use super::fused::{Cpu, View};
use super::layers::{get, normal_init, Block, Kernels, LayerNorm, Linear, Mode, Span};
use super::weights::sincos_table;
use candle_core::{DType, Device, Tensor};
use candle_nn::{Init, VarBuilder};
use std::path::Path;

/// A loaded masked autoencoder (encoder + pixel decoder).
#[derive(Debug, Clone)]
pub struct Mae {
    cfg: MaeConfig,
    device: Device,
    kernels: Kernels,
    patch_embed: Linear,
    cls_token: Tensor,
    pos_embed: Tensor,
    encoder: Vec<Block>,
    encoder_norm: LayerNorm,
    decoder_embed: Linear,
    mask_token: Tensor,
    decoder_pos_embed: Tensor,
    decoder: Vec<Block>,
    decoder_norm: LayerNorm,
    decoder_pred: Linear,
}

/// What a forward returns besides the logits, for HF parity.
#[derive(Debug, Clone)]
pub struct NoiseOutput {
    /// (B, L, p*p*C) per-patch pixels in ImageNet-normalised space.
    pub logits: Tensor,
    /// (B, L) 1 = removed, 0 = kept.
    pub mask: Vec<Vec<f32>>,
    /// Inverse of the ascending argsort of the noise, per image.
    pub ids_restore: Vec<Vec<usize>>,
}

impl Mae {
    /// Loads `config.json` + `model.safetensors` (memory-mapped) from a directory.
    pub fn load_dir(dir: &Path, device: &Device) -> Result<Self> {
        let cfg = MaeConfig::from_file(&dir.join("config.json"))?;
        let weights = dir.join("model.safetensors");
        if !weights.is_file() {
            return Err(ModelError::Io {
                path: weights,
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"),
            });
        }
        // SAFETY: the file is memory-mapped read-only; it must not be modified while the
        // model is alive (the same contract as every mmap-based checkpoint loader).
        let vb = unsafe { VarBuilder::from_mmaped_safetensors(&[weights], DType::F32, device)? };
        Self::new(cfg, vb, Mode::Inference)
    }

    /// Builds the model from any VarBuilder: a checkpoint, or a VarMap for training (which then
    /// creates the tensors with the ViT-MAE initialisation).
    pub fn new(cfg: MaeConfig, vb: VarBuilder, mode: Mode) -> Result<Self> {
        cfg.validate().map_err(ModelError::Invalid)?;
        let d = cfg.hidden_size;
        let dd = cfg.decoder_hidden_size;
        let l1 = cfg.num_patches() + 1;
        let device = vb.device().clone();
        let eps = cfg.layer_norm_eps;

        let emb = vb.pp("vit").pp("embeddings");
        let proj = emb.pp("patch_embeddings").pp("projection");
        let (c, p) = (cfg.num_channels, cfg.patch_size);
        let bound = (6.0 / (c * p * p + d) as f64).sqrt();
        let conv_w = get(
            &proj,
            &[d, c, p, p],
            "weight",
            Init::Uniform {
                lo: -bound,
                up: bound,
            },
        )?;
        let conv_b = get(&proj, &[d], "bias", Init::Const(0.0))?;
        // Conv2d with stride = kernel is one matmul over (c, i, j)-ordered patch vectors.
        let patch_embed = Linear::from_parts(conv_w.reshape((d, c * p * p))?, conv_b);
        let cls_token = get(&emb, &[1, 1, d], "cls_token", normal_init())?.reshape((1, d))?;
        let pos_embed = fixed_table(&emb, "position_embeddings", l1, d, cfg.grid(), &device)?;

        let enc = vb.pp("vit").pp("encoder").pp("layer");
        let encoder = (0..cfg.num_hidden_layers)
            .map(|i| {
                Block::load(
                    &enc.pp(i),
                    d,
                    cfg.num_attention_heads,
                    cfg.intermediate_size,
                    eps,
                )
            })
            .collect::<Result<Vec<_>>>()?;
        let encoder_norm = LayerNorm::load(&vb.pp("vit").pp("layernorm"), d, eps)?;

        let dec = vb.pp("decoder");
        let decoder_embed = Linear::load(&dec.pp("decoder_embed"), d, dd)?;
        let mask_token = get(&dec, &[1, 1, dd], "mask_token", normal_init())?.reshape((1, dd))?;
        let decoder_pos_embed =
            fixed_table(&dec, "decoder_pos_embed", l1, dd, cfg.grid(), &device)?;
        let layers = dec.pp("decoder_layers");
        let decoder = (0..cfg.decoder_num_hidden_layers)
            .map(|i| {
                Block::load(
                    &layers.pp(i),
                    dd,
                    cfg.decoder_num_attention_heads,
                    cfg.decoder_intermediate_size,
                    eps,
                )
            })
            .collect::<Result<Vec<_>>>()?;
        let decoder_norm = LayerNorm::load(&dec.pp("decoder_norm"), dd, eps)?;
        let decoder_pred = Linear::load(&dec.pp("decoder_pred"), dd, cfg.patch_dim())?;
        Ok(Mae {
            kernels: Kernels::select(mode, &device),
            cfg,
            device,
            patch_embed,
            cls_token,
            pos_embed,
            encoder,
            encoder_norm,
            decoder_embed,
            mask_token,
            decoder_pos_embed,
            decoder,
            decoder_norm,
            decoder_pred,
        })
    }

    pub fn config(&self) -> &MaeConfig {
        &self.cfg
    }

    pub fn device(&self) -> &Device {
        &self.device
    }

    pub fn kernels(&self) -> Kernels {
        self.kernels
    }

    /// The same weights run by other kernels, e.g. [`Kernels::candle`] as the reference the
    /// fused CPU kernels are checked against.
    pub fn with_kernels(mut self, kernels: Kernels) -> Self {
        self.kernels = kernels;
        self
    }

    /// Checks one visible set and returns it sorted.
    fn check_visible(&self, visible: &[usize]) -> Result<Vec<usize>> {
        let n = self.cfg.num_patches();
        let mut v = visible.to_vec();
        v.sort_unstable();
        for w in v.windows(2) {
            if w[0] == w[1] {
                return Err(ModelError::VisibleRepeated { index: w[0] });
            }
        }
        if let Some(&bad) = v.iter().find(|&&i| i >= n) {
            return Err(ModelError::VisibleOutOfRange {
                index: bad,
                num_patches: n,
            });
        }
        Ok(v)
    }

    fn check_input(&self, pixel_values: &Tensor, sets: usize) -> Result<usize> {
        let dims = pixel_values.dims();
        let (c, s) = (self.cfg.num_channels, self.cfg.image_size);
        if dims.len() != 4 || dims[1] != c || dims[2] != s || dims[3] != s {
            return Err(ModelError::InputShape {
                actual: dims.to_vec(),
                channels: c,
                size: s,
            });
        }
        if dims[0] != sets {
            return Err(ModelError::BatchMismatch {
                got: dims[0],
                visible: sets,
            });
        }
        Ok(dims[0])
    }

    /// Per-patch predictions (B, L, p*p*C) in normalised pixel space for every patch, given
    /// normalised `pixel_values` (B, C, H, W) and the visible patch set of each image. Images
    /// with different visible counts batch together; the result equals one-at-a-time calls.
    pub fn forward(&self, pixel_values: &Tensor, visible: &[Vec<usize>]) -> Result<Tensor> {
        let latent = self.encode(pixel_values, visible)?;
        self.decode(&latent)
    }

    /// The encoder: returns the final-norm latent of every image, flattened.
    pub fn encode(&self, pixel_values: &Tensor, visible: &[Vec<usize>]) -> Result<Latent> {
        let b = self.check_input(pixel_values, visible.len())?;
        let sets = visible
            .iter()
            .map(|v| self.check_visible(v))
            .collect::<Result<Vec<_>>>()?;
        if let Some(cpu) = self.kernels.cpu() {
            return self.encode_cpu(cpu, pixel_values, sets);
        }
        let l = self.cfg.num_patches();
        let d = self.cfg.hidden_size;

        // Visible patch vectors only: the encoder never looks at the masked ones.
        let patches = conv_patches(pixel_values, self.cfg.patch_size)?; // (B*L, C*p*p)
        let flat: Vec<u32> = sets
            .iter()
            .enumerate()
            .flat_map(|(bi, s)| s.iter().map(move |&j| (bi * l + j) as u32))
            .collect();
        let total_vis = flat.len();
        // Token matrix: per image, cls then its visible patches (ascending patch index).
        let spans = encoder_spans(&sets);
        let mut order: Vec<u32> = Vec::with_capacity(total_vis + b);
        let mut k = 0u32;
        for s in &sets {
            order.push(total_vis as u32); // the cls row
            for _ in s {
                order.push(k);
                k += 1;
            }
        }
        let cls = (&self.cls_token + self.pos_embed.narrow(0, 0, 1)?)?;
        let src = if total_vis > 0 {
            let idx = Tensor::from_vec(flat, total_vis, &self.device)?;
            let pos_idx: Vec<u32> = sets
                .iter()
                .flat_map(|s| s.iter().map(|&j| (j + 1) as u32))
                .collect();
            let pos_idx = Tensor::from_vec(pos_idx, total_vis, &self.device)?;
            let emb = self.patch_embed.forward(&patches.index_select(&idx, 0)?)?;
            let emb = (emb + self.pos_embed.index_select(&pos_idx, 0)?)?;
            Tensor::cat(&[&emb, &cls], 0)?
        } else {
            cls
        };
        let n = order.len();
        let order = Tensor::from_vec(order, n, &self.device)?;
        let mut x = src.index_select(&order, 0)?; // (tokens, D)
        for block in &self.encoder {
            x = block.forward(&x, &spans, self.kernels.mode())?;
        }
        let x = self.encoder_norm.forward(&x, self.kernels.mode())?;
        debug_assert_eq!(x.dims(), &[n, d]);
        Ok(Latent {
            tokens: x,
            spans,
            visible: sets,
        })
    }

    /// The decoder: mask tokens at hidden patches, then per-patch pixel predictions (B, L, p*p*C).
    pub fn decode(&self, latent: &Latent) -> Result<Tensor> {
        if let Some(cpu) = self.kernels.cpu() {
            return self.decode_cpu(cpu, latent);
        }
        let l = self.cfg.num_patches();
        let dd = self.cfg.decoder_hidden_size;
        let b = latent.spans.len();
        let y = self.decoder_embed.forward(&latent.tokens)?; // (tokens, Dd)
        let mask_row = y.dim(0)? as u32;
        let src = Tensor::cat(&[&y, &self.mask_token], 0)?;
        let idx = decoder_rows(latent, l, mask_row as usize);
        let idx: Vec<u32> = idx.into_iter().map(|i| i as u32).collect();
        let idx = Tensor::from_vec(idx, b * (l + 1), &self.device)?;
        let x = src.index_select(&idx, 0)?.reshape((b, l + 1, dd))?;
        let x = x.broadcast_add(&self.decoder_pos_embed.unsqueeze(0)?)?;
        let mut x = x.reshape((b * (l + 1), dd))?;
        let spans = decoder_spans(b, l);
        for block in &self.decoder {
            x = block.forward(&x, &spans, self.kernels.mode())?;
        }
        let x = self.decoder_norm.forward(&x, self.kernels.mode())?;
        let x = self.decoder_pred.forward(&x)?; // (B*(L+1), p*p*C)
        let x = x.reshape((b, l + 1, self.cfg.patch_dim()))?;
        Ok(x.narrow(1, 1, l)?.contiguous()?)
    }

    /// [`Mae::encode`] on the CPU kernels: the same token layout, built on plain buffers.
    fn encode_cpu(&self, cpu: Cpu, pixel_values: &Tensor, sets: Vec<Vec<usize>>) -> Result<Latent> {
        let (c, s, p) = (
            self.cfg.num_channels,
            self.cfg.image_size,
            self.cfg.patch_size,
        );
        let (g, d, cpp) = (s / p, self.cfg.hidden_size, self.cfg.num_channels * p * p);
        let spans = encoder_spans(&sets);
        let n = spans.last().map_or(0, |sp| sp.offset + sp.len);
        let pixels = pixel_values.contiguous()?;
        let pixels = View::of(&pixels)?;
        let pixels = pixels.slice();
        // Visible patch vectors only, in the conv weight's (c, i, j) order: the encoder never
        // looks at the masked ones.
        let total_vis = n - sets.len();
        let mut patches = vec![0f32; total_vis * cpp];
        let mut rows = patches.chunks_exact_mut(cpp);
        for (bi, set) in sets.iter().enumerate() {
            for (&j, row) in set.iter().zip(&mut rows) {
                let (pr, pc) = (j / g, j % g);
                for ch in 0..c {
                    for i in 0..p {
                        let src = ((bi * c + ch) * s + pr * p + i) * s + pc * p;
                        let dst = (ch * p + i) * p;
                        row[dst..dst + p].copy_from_slice(&pixels[src..src + p]);
                    }
                }
            }
        }
        let emb = cpu.linear(&self.patch_embed, &patches, false)?;
        drop(patches);
        let (cls, pos) = (View::of(&self.cls_token)?, View::of(&self.pos_embed)?);
        let (cls, pos) = (cls.slice(), pos.slice());
        let mut x = vec![0f32; n * d];
        let mut e = emb.chunks_exact(d);
        for (span, set) in spans.iter().zip(&sets) {
            let rows = &mut x[span.offset * d..(span.offset + span.len) * d];
            let (head, rest) = rows.split_at_mut(d);
            add_into(head, cls, &pos[..d]);
            for ((&j, row), er) in set.iter().zip(rest.chunks_exact_mut(d)).zip(&mut e) {
                add_into(row, er, &pos[(j + 1) * d..(j + 2) * d]);
            }
        }
        drop(emb);
        for block in &self.encoder {
            cpu.block(block, &mut x, &spans)?;
        }
        let x = cpu.layer_norm(&self.encoder_norm, &x)?;
        Ok(Latent {
            tokens: Tensor::from_vec(x, (n, d), &self.device)?,
            spans,
            visible: sets,
        })
    }

    /// [`Mae::decode`] on the CPU kernels. The prediction head skips the cls rows, which the
    /// output drops anyway.
    fn decode_cpu(&self, cpu: Cpu, latent: &Latent) -> Result<Tensor> {
        let l = self.cfg.num_patches();
        let (d, dd, pd) = (
            self.cfg.hidden_size,
            self.cfg.decoder_hidden_size,
            self.cfg.patch_dim(),
        );
        let b = latent.spans.len();
        let tokens = latent.tokens.contiguous()?;
        let n = tokens.dim(0)?;
        if tokens.dims() != [n, d] || latent.visible.len() != b {
            return Err(ModelError::Invalid(format!(
                "latent of shape {:?} with {b} spans does not fit a {d}-wide encoder",
                tokens.dims()
            )));
        }
        let tokens = View::of(&tokens)?;
        let y = cpu.linear(&self.decoder_embed, tokens.slice(), false)?;
        let (mask, pos) = (
            View::of(&self.mask_token)?,
            View::of(&self.decoder_pos_embed)?,
        );
        let (mask, pos) = (mask.slice(), pos.slice());
        let rows = decoder_rows(latent, l, n);
        let mut x = vec![0f32; b * (l + 1) * dd];
        for (i, (row, &src)) in x.chunks_exact_mut(dd).zip(&rows).enumerate() {
            let from = if src == n {
                mask
            } else {
                &y[src * dd..(src + 1) * dd]
            };
            let j = i % (l + 1);
            add_into(row, from, &pos[j * dd..(j + 1) * dd]);
        }
        drop(y);
        let spans = decoder_spans(b, l);
        for block in &self.decoder {
            cpu.block(block, &mut x, &spans)?;
        }
        let h = cpu.layer_norm(&self.decoder_norm, &x)?;
        drop(x);
        let patch_rows: Vec<f32> = h
            .chunks_exact((l + 1) * dd)
            .flat_map(|img| &img[dd..])
            .copied()
            .collect();
        drop(h);
        let out = cpu.linear(&self.decoder_pred, &patch_rows, false)?;
        Ok(Tensor::from_vec(out, (b, l, pd), &self.device)?)
    }

    /// Hugging Face's interface: keep the `floor(L * (1 - mask_ratio))` patches with the
    /// smallest noise (ties broken by patch index, where torch's order is unspecified).
    pub fn forward_noise(
        &self,
        pixel_values: &Tensor,
        noise: &[Vec<f32>],
        mask_ratio: f64,
    ) -> Result<NoiseOutput> {
        let l = self.cfg.num_patches();
        if !(0.0..=1.0).contains(&mask_ratio) {
            return Err(ModelError::Invalid(format!(
                "mask_ratio {mask_ratio} is not in [0, 1]"
            )));
        }
        let keep = (l as f64 * (1.0 - mask_ratio)).floor() as usize;
        let mut visible = Vec::new();
        let mut masks = Vec::new();
        let mut restores = Vec::new();
        for row in noise {
            if row.len() != l || row.iter().any(|v| !v.is_finite()) {
                return Err(ModelError::Invalid(format!(
                    "noise rows must hold {l} finite values"
                )));
            }
            let mut shuffle: Vec<usize> = (0..l).collect();
            shuffle.sort_by(|&a, &b| row[a].total_cmp(&row[b]).then(a.cmp(&b)));
            let mut restore = vec![0usize; l];
            for (rank, &p) in shuffle.iter().enumerate() {
                restore[p] = rank;
            }
            masks.push(
                restore
                    .iter()
                    .map(|&r| if r >= keep { 1.0 } else { 0.0 })
                    .collect(),
            );
            visible.push(shuffle[..keep].to_vec());
            restores.push(restore);
        }
        let logits = self.forward(pixel_values, &visible)?;
        Ok(NoiseOutput {
            logits,
            mask: masks,
            ids_restore: restores,
        })
    }
}

/// Encoder output: tokens of all images (cls first, then visible patches in ascending index).
#[derive(Debug, Clone)]
pub struct Latent {
    pub tokens: Tensor,
    pub spans: Vec<Span>,
    pub visible: Vec<Vec<usize>>,
}

/// (B, C, H, W) -> (B*L, C*p*p) with each patch vector in the conv weight's (c, i, j) order.
fn conv_patches(x: &Tensor, p: usize) -> Result<Tensor> {
    let (b, c, h, w) = x.dims4()?;
    let (gh, gw) = (h / p, w / p);
    Ok(x.reshape((b, c, gh, p, gw, p))?
        .permute((0, 2, 4, 1, 3, 5))?
        .contiguous()?
        .reshape((b * gh * gw, c * p * p))?)
}

/// Position tables are fixed sin-cos in MAE; hub checkpoints store them (zero cls row). A
/// VarMap builder (training from scratch) gets the table computed here.
fn fixed_table(
    vb: &VarBuilder,
    name: &str,
    rows: usize,
    dim: usize,
    grid: usize,
    device: &Device,
) -> Result<Tensor> {
    let table = sincos_table(dim, grid);
    let init = Init::Const(0.0);
    let t = get(vb, &[1, rows, dim], name, init)?;
    // A freshly created table is all zeros; a stored one never is (rows 1.. hold cos(0) = 1).
    let stored = t.abs()?.sum_all()?.to_scalar::<f32>()? > 0.0;
    if stored {
        Ok(t.reshape((rows, dim))?)
    } else {
        Ok(Tensor::from_vec(table, (rows, dim), device)?)
    }
}

/// Encoder sequences: per image, its cls row then its visible patches.
fn encoder_spans(sets: &[Vec<usize>]) -> Vec<Span> {
    let mut offset = 0;
    sets.iter()
        .map(|s| {
            let span = Span {
                offset,
                len: s.len() + 1,
            };
            offset += span.len;
            span
        })
        .collect()
}

/// Decoder sequences: every image has all `l` patches plus cls.
fn decoder_spans(b: usize, l: usize) -> Vec<Span> {
    (0..b)
        .map(|i| Span {
            offset: i * (l + 1),
            len: l + 1,
        })
        .collect()
}

/// For each decoder row (per image: cls, then patches 0..l), the latent row it starts from,
/// or `mask_row` for a hidden patch (the mask token).
fn decoder_rows(latent: &Latent, l: usize, mask_row: usize) -> Vec<usize> {
    let mut idx = Vec::with_capacity(latent.spans.len() * (l + 1));
    for (span, set) in latent.spans.iter().zip(&latent.visible) {
        idx.push(span.offset);
        let mut next = set.iter().peekable();
        let mut k = 0;
        for j in 0..l {
            if next.peek() == Some(&&j) {
                next.next();
                k += 1;
                idx.push(span.offset + k);
            } else {
                idx.push(mask_row);
            }
        }
    }
    idx
}

/// `dst = a + b`, elementwise.
fn add_into(dst: &mut [f32], a: &[f32], b: &[f32]) {
    for ((d, &x), &y) in dst.iter_mut().zip(a).zip(b) {
        *d = x + y;
    }
}
