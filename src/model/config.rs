//! The ViT-MAE configuration, read from a Hugging Face `config.json` so that the hub checkpoints,
//! our own trained maps model and random benchmark weights all go through one code path.

use super::error::{ModelError, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

fn default_eps() -> f64 {
    1e-12
}
fn default_true() -> bool {
    true
}
fn default_mask_ratio() -> f64 {
    0.75
}
fn default_act() -> String {
    "gelu".to_string()
}
fn default_channels() -> usize {
    3
}

/// Field names are the Hugging Face ones, so a `config.json` from the hub deserialises as is;
/// unknown fields (architectures, torch_dtype, ...) are ignored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MaeConfig {
    pub hidden_size: usize,
    pub num_hidden_layers: usize,
    pub num_attention_heads: usize,
    pub intermediate_size: usize,
    pub decoder_hidden_size: usize,
    pub decoder_num_hidden_layers: usize,
    pub decoder_num_attention_heads: usize,
    pub decoder_intermediate_size: usize,
    pub patch_size: usize,
    pub image_size: usize,
    #[serde(default = "default_channels")]
    pub num_channels: usize,
    #[serde(default = "default_eps")]
    pub layer_norm_eps: f64,
    #[serde(default = "default_act")]
    pub hidden_act: String,
    #[serde(default = "default_true")]
    pub qkv_bias: bool,
    #[serde(default)]
    pub norm_pix_loss: bool,
    #[serde(default = "default_mask_ratio")]
    pub mask_ratio: f64,
    /// How the decoder's p*p*3 outputs per patch are read. Not a Hugging Face field (the hub
    /// ignores it, so `transformers` still loads the file); absent means RGB regression, which
    /// keeps the hub checkpoints and the first map models on their original path.
    #[serde(
        default,
        rename = "mapmae_output",
        skip_serializing_if = "OutputKind::is_rgb_regression"
    )]
    pub output: OutputKind,
    /// Logit added to the class of the nearest observed pixel before the softmax (class-logit
    /// models only; 0: none). With it the decoder learns corrections to the nearest-known fill
    /// rather than a whole map: a fresh model already scores as the fill does, and thin walls
    /// that cross into the hidden area are continued unless the model has a reason not to.
    /// Not a Hugging Face field: `transformers` loads the file and returns the raw logits.
    #[serde(
        default,
        rename = "mapmae_nearest_prior",
        skip_serializing_if = "is_zero"
    )]
    pub nearest_prior: f32,
    /// Distance bands of the prior (upper edges in pixels, ascending; the last band is open)
    /// with one weight each in [`MaeConfig::prior_weights`], which then replace
    /// `nearest_prior`. Why: the nearest known pixel's class is nearly certain next to the
    /// known region and a weak guess far from it, so one weight either drowns the decoder
    /// near the edge or does not help it far away; trained per band, the weights let the
    /// decoder take over where the fill stops being right.
    #[serde(
        default,
        rename = "mapmae_prior_edges",
        skip_serializing_if = "Vec::is_empty"
    )]
    pub prior_edges: Vec<f32>,
    #[serde(
        default,
        rename = "mapmae_prior_weights",
        skip_serializing_if = "Vec::is_empty"
    )]
    pub prior_weights: Vec<f32>,
}

fn is_zero(v: &f32) -> bool {
    *v == 0.0
}

impl MaeConfig {
    /// Whether the model adds a nearest-known prior.
    pub fn has_prior(&self) -> bool {
        self.nearest_prior != 0.0 || !self.prior_weights.is_empty()
    }

    /// The prior's bands: upper edges (px) and one weight per band (a single open band of
    /// `nearest_prior` without bands).
    pub fn prior_table(&self) -> (&[f32], Vec<f32>) {
        if self.prior_weights.is_empty() {
            (&[], vec![self.nearest_prior])
        } else {
            (&self.prior_edges, self.prior_weights.clone())
        }
    }

    /// The band of a pixel `distance` px from the nearest known one.
    pub fn prior_band(&self, distance: f32) -> usize {
        self.prior_edges
            .iter()
            .take_while(|&&e| distance >= e)
            .count()
    }

    /// The prior's weight `distance` px from the nearest known pixel.
    pub fn prior_weight(&self, distance: f32) -> f32 {
        match self.prior_weights.get(self.prior_band(distance)) {
            Some(&w) => w,
            None => self.nearest_prior,
        }
    }
}

/// What the three channel slots of each output pixel mean.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutputKind {
    /// ImageNet-normalised RGB, MAE's own objective: a colour that still has to be labelled.
    #[default]
    RgbRegression,
    /// Three class logits per pixel, one per channel slot in colour order: slot 0 (red) is
    /// occupied, slot 1 (green) free, slot 2 (blue) outside, so the arg-max slot is the class's
    /// colour and a softmax over the slots gives class probabilities.
    ClassLogits,
}

impl OutputKind {
    pub fn is_rgb_regression(&self) -> bool {
        *self == OutputKind::RgbRegression
    }

    pub fn is_class_logits(&self) -> bool {
        *self == OutputKind::ClassLogits
    }
}

impl MaeConfig {
    /// `facebook/vit-mae-base`.
    pub fn vit_base() -> Self {
        Self::vit(768, 12, 12, 3072)
    }

    /// `facebook/vit-mae-large`, the paper's model.
    pub fn vit_large() -> Self {
        Self::vit(1024, 24, 16, 4096)
    }

    fn vit(hidden: usize, layers: usize, heads: usize, mlp: usize) -> Self {
        MaeConfig {
            hidden_size: hidden,
            num_hidden_layers: layers,
            num_attention_heads: heads,
            intermediate_size: mlp,
            decoder_hidden_size: 512,
            decoder_num_hidden_layers: 8,
            decoder_num_attention_heads: 16,
            decoder_intermediate_size: 2048,
            patch_size: 16,
            image_size: 224,
            num_channels: 3,
            layer_norm_eps: 1e-12,
            hidden_act: "gelu".into(),
            qkv_bias: true,
            norm_pix_loss: false,
            mask_ratio: 0.75,
            output: OutputKind::RgbRegression,
            nearest_prior: 0.0,
            prior_edges: Vec::new(),
            prior_weights: Vec::new(),
        }
    }

    /// The "small map model" of the README's serving benchmark (encoder 192 wide, 6 layers,
    /// 3 heads; decoder 128 wide, 2 layers), and of the first shipped map model.
    pub fn small_map() -> Self {
        MaeConfig {
            hidden_size: 192,
            num_hidden_layers: 6,
            num_attention_heads: 3,
            intermediate_size: 768,
            decoder_hidden_size: 128,
            decoder_num_hidden_layers: 2,
            decoder_num_attention_heads: 4,
            decoder_intermediate_size: 512,
            ..Self::vit_base()
        }
    }

    /// The shipped default (`weights/mapmae-small`): encoder 128 wide, 4 layers, 2 heads;
    /// decoder 96 wide, 2 layers, 3 heads; 1.25 M parameters. Why this size: of six
    /// candidates it was the only one whose batch-1 forward with all 196 patches visible
    /// stays under 20 ms on 2 cores, and at a fixed 90-minute CPU training budget it sees
    /// 4.4x the samples of [`MaeConfig::small_map`], which the first shipped model showed to be
    /// under-trained rather than short of capacity.
    pub fn compact_map() -> Self {
        MaeConfig {
            hidden_size: 128,
            num_hidden_layers: 4,
            num_attention_heads: 2,
            intermediate_size: 512,
            decoder_hidden_size: 96,
            decoder_num_hidden_layers: 2,
            decoder_num_attention_heads: 3,
            decoder_intermediate_size: 384,
            ..Self::vit_base()
        }
    }

    /// A minute model with the service geometry (224 px maps, 16 px patches), for tests of
    /// everything around the model and for the untrained placeholder.
    pub fn tiny_service() -> Self {
        MaeConfig {
            hidden_size: 32,
            num_hidden_layers: 1,
            num_attention_heads: 2,
            intermediate_size: 64,
            decoder_hidden_size: 32,
            decoder_num_hidden_layers: 1,
            decoder_num_attention_heads: 2,
            decoder_intermediate_size: 64,
            ..Self::small_map()
        }
    }

    /// A minute model for tests: 32 px images, 8 px patches.
    pub fn tiny_test() -> Self {
        MaeConfig {
            hidden_size: 64,
            num_hidden_layers: 2,
            num_attention_heads: 4,
            intermediate_size: 128,
            decoder_hidden_size: 32,
            decoder_num_hidden_layers: 2,
            decoder_num_attention_heads: 4,
            decoder_intermediate_size: 64,
            patch_size: 8,
            image_size: 32,
            ..Self::vit_base()
        }
    }

    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let cfg: MaeConfig = serde_json::from_str(&text).map_err(|e| ModelError::Config {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        cfg.validate().map_err(|message| ModelError::Config {
            path: path.to_path_buf(),
            message,
        })?;
        Ok(cfg)
    }

    /// Checks what the forward pass relies on, so that a bad config fails at load, not mid-request.
    pub fn validate(&self) -> std::result::Result<(), String> {
        let nonzero = [
            ("hidden_size", self.hidden_size),
            ("num_attention_heads", self.num_attention_heads),
            ("intermediate_size", self.intermediate_size),
            ("decoder_hidden_size", self.decoder_hidden_size),
            (
                "decoder_num_attention_heads",
                self.decoder_num_attention_heads,
            ),
            ("decoder_intermediate_size", self.decoder_intermediate_size),
            ("patch_size", self.patch_size),
            ("image_size", self.image_size),
            ("num_channels", self.num_channels),
        ];
        for (name, v) in nonzero {
            if v == 0 {
                return Err(format!("{name} must be positive"));
            }
        }
        if !self.hidden_size.is_multiple_of(self.num_attention_heads) {
            return Err("hidden_size must be divisible by num_attention_heads".into());
        }
        if !self
            .decoder_hidden_size
            .is_multiple_of(self.decoder_num_attention_heads)
        {
            return Err(
                "decoder_hidden_size must be divisible by decoder_num_attention_heads".into(),
            );
        }
        if !self.hidden_size.is_multiple_of(4) || !self.decoder_hidden_size.is_multiple_of(4) {
            return Err("hidden sizes must be divisible by 4 (2-D sin-cos positions)".into());
        }
        if !self.image_size.is_multiple_of(self.patch_size) {
            return Err("image_size must be a multiple of patch_size".into());
        }
        if self.hidden_act != "gelu" {
            return Err(format!(
                "hidden_act `{}` is not supported (only the exact-erf `gelu`)",
                self.hidden_act
            ));
        }
        if !(self.layer_norm_eps.is_finite() && self.layer_norm_eps > 0.0) {
            return Err("layer_norm_eps must be positive".into());
        }
        if self.output.is_class_logits() && (self.num_channels != 3 || self.norm_pix_loss) {
            return Err(
                "mapmae_output `class_logits` needs num_channels 3 (one slot per class) and \
                 norm_pix_loss false (logits are not standardised pixels)"
                    .into(),
            );
        }
        if !(self.nearest_prior.is_finite() && self.nearest_prior >= 0.0) {
            return Err("mapmae_nearest_prior must be a finite number >= 0".into());
        }
        if self.has_prior() && !self.output.is_class_logits() {
            return Err(
                "mapmae_nearest_prior is a logit offset: it needs mapmae_output `class_logits`"
                    .into(),
            );
        }
        let edges_ok = self.prior_edges.iter().all(|e| e.is_finite() && *e > 0.0)
            && self.prior_edges.windows(2).all(|w| w[0] < w[1]);
        if !edges_ok {
            return Err("mapmae_prior_edges must be positive and ascending".into());
        }
        let bands = self.prior_edges.len() + 1;
        if !self.prior_weights.is_empty() && self.prior_weights.len() != bands {
            return Err(format!(
                "mapmae_prior_weights needs one weight per band: {bands} for {} edges, not {}",
                self.prior_edges.len(),
                self.prior_weights.len()
            ));
        }
        if self.prior_weights.is_empty() && !self.prior_edges.is_empty() {
            return Err("mapmae_prior_edges without mapmae_prior_weights".into());
        }
        if self.prior_weights.iter().any(|w| !w.is_finite()) {
            return Err("mapmae_prior_weights must be finite".into());
        }
        Ok(())
    }

    /// Patches per side.
    pub fn grid(&self) -> usize {
        self.image_size / self.patch_size
    }

    pub fn num_patches(&self) -> usize {
        self.grid() * self.grid()
    }

    /// Length of one patch vector: p * p * C.
    pub fn patch_dim(&self) -> usize {
        self.patch_size * self.patch_size * self.num_channels
    }

    /// Total parameter count, for `/info` and the model card.
    pub fn parameter_count(&self) -> usize {
        let block = |d: usize, f: usize| 4 * (d * d + d) + 2 * d * f + f + d + 4 * d;
        let (d, dd) = (self.hidden_size, self.decoder_hidden_size);
        let l1 = self.num_patches() + 1;
        let enc = d * self.num_channels * self.patch_size * self.patch_size
            + d
            + d
            + l1 * d
            + self.num_hidden_layers * block(d, self.intermediate_size)
            + 2 * d;
        let dec = dd * d
            + dd
            + dd
            + l1 * dd
            + self.decoder_num_hidden_layers * block(dd, self.decoder_intermediate_size)
            + 2 * dd
            + self.patch_dim() * dd
            + self.patch_dim();
        enc + dec
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parameter_counts_match_the_hub_models() {
        // The hub checkpoints' sizes: 111.91 M for base, 329.54 M for large.
        let base = MaeConfig::vit_base().parameter_count() as f64 / 1e6;
        let large = MaeConfig::vit_large().parameter_count() as f64 / 1e6;
        assert!((base - 111.91).abs() < 0.01, "base {base}");
        assert!((large - 329.54).abs() < 0.01, "large {large}");
    }

    #[test]
    fn validation_rejects_bad_shapes() {
        let mut c = MaeConfig::tiny_test();
        assert!(c.validate().is_ok());
        c.num_attention_heads = 5;
        assert!(c.validate().unwrap_err().contains("divisible"));
        let mut c = MaeConfig::tiny_test();
        c.hidden_act = "relu".into();
        assert!(c.validate().is_err());
        let mut c = MaeConfig::tiny_test();
        c.image_size = 30;
        assert!(c.validate().is_err());
    }

    #[test]
    fn hub_config_json_parses() {
        let text = r#"{"architectures":["ViTMAEForPreTraining"],"attention_probs_dropout_prob":0.0,
          "decoder_hidden_size":512,"decoder_intermediate_size":2048,"decoder_num_attention_heads":16,
          "decoder_num_hidden_layers":8,"hidden_act":"gelu","hidden_dropout_prob":0.0,"hidden_size":1024,
          "image_size":224,"initializer_range":0.02,"intermediate_size":4096,"layer_norm_eps":1e-12,
          "mask_ratio":0.75,"model_type":"vit_mae","norm_pix_loss":false,"num_attention_heads":16,
          "num_channels":3,"num_hidden_layers":24,"patch_size":16,"qkv_bias":true,"torch_dtype":"float32"}"#;
        let c: MaeConfig = serde_json::from_str(text).unwrap();
        assert_eq!(c, MaeConfig::vit_large());
        assert_eq!(c.output, OutputKind::RgbRegression);
    }

    #[test]
    fn the_output_kind_is_read_written_and_checked() {
        let mut c = MaeConfig::compact_map();
        let rgb = serde_json::to_string(&c).unwrap();
        assert!(!rgb.contains("mapmae_output"), "{rgb}");
        c.output = OutputKind::ClassLogits;
        let text = serde_json::to_string(&c).unwrap();
        assert!(text.contains(r#""mapmae_output":"class_logits""#), "{text}");
        let back: MaeConfig = serde_json::from_str(&text).unwrap();
        assert_eq!(back.output, OutputKind::ClassLogits);
        assert!(back.validate().is_ok());
        let bad = text.replace("class_logits", "probabilities");
        assert!(serde_json::from_str::<MaeConfig>(&bad).is_err());
        assert!(!text.contains("mapmae_nearest_prior"), "{text}");
        c.nearest_prior = 2.0;
        let text = serde_json::to_string(&c).unwrap();
        assert!(text.contains(r#""mapmae_nearest_prior":2.0"#), "{text}");
        let back: MaeConfig = serde_json::from_str(&text).unwrap();
        assert_eq!((back.nearest_prior, back.validate()), (2.0, Ok(())));
        let mut neg = back.clone();
        neg.nearest_prior = -1.0;
        assert!(neg.validate().unwrap_err().contains("nearest_prior"));
        let mut rgb = back.clone();
        rgb.output = OutputKind::RgbRegression;
        assert!(rgb.validate().unwrap_err().contains("class_logits"));
        c.num_channels = 1;
        assert!(c.validate().unwrap_err().contains("class_logits"));
    }

    #[test]
    fn prior_bands_are_read_checked_and_looked_up() {
        let mut c = MaeConfig::compact_map();
        c.output = OutputKind::ClassLogits;
        c.nearest_prior = 2.0;
        assert_eq!((c.prior_weight(0.0), c.prior_weight(1e6)), (2.0, 2.0));
        c.prior_edges = vec![2.0, 8.0];
        c.prior_weights = vec![3.0, 1.5, 0.5];
        assert!(c.validate().is_ok());
        let w: Vec<f32> = [0.0, 1.9, 2.0, 7.9, 8.0, 100.0]
            .map(|d| c.prior_weight(d))
            .to_vec();
        assert_eq!(w, vec![3.0, 3.0, 1.5, 1.5, 0.5, 0.5]);
        let text = serde_json::to_string(&c).unwrap();
        assert!(text.contains(r#""mapmae_prior_edges":[2.0,8.0]"#), "{text}");
        let back: MaeConfig = serde_json::from_str(&text).unwrap();
        assert_eq!(back, c);
        let mut bad = c.clone();
        bad.prior_weights.pop();
        assert!(bad.validate().unwrap_err().contains("one weight per band"));
        let mut bad = c.clone();
        bad.prior_edges = vec![8.0, 2.0];
        assert!(bad.validate().unwrap_err().contains("ascending"));
        let mut bad = c.clone();
        bad.output = OutputKind::RgbRegression;
        bad.nearest_prior = 0.0;
        assert!(bad.validate().is_err(), "bands on an RGB model");
    }
}
