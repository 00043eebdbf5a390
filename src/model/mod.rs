//! The masked-autoencoder core: Hugging Face ViT-MAE checkpoints on candle, with an explicit
//! visible-patch set per image. Knows nothing of HTTP or planning.

pub mod config;
pub mod error;
pub mod fused;
pub mod gelu;
#[cfg(feature = "hub")]
pub mod hub;
pub mod imaging;
pub mod kernels;
pub mod layers;
pub mod mae;
pub mod simd;
pub mod weights;

pub use config::MaeConfig;
pub use error::ModelError;
pub use fused::Cpu;
pub use layers::{Kernels, Mode};
pub use mae::{Latent, Mae, NoiseOutput};
pub use simd::Simd;
