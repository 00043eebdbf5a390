//! The trainer: the MAE objective on map data with the masks robots produce, AdamW with warm-up
//! and cosine decay, exact checkpoint/resume, and export to the Hugging Face ViT-MAE layout the
//! server loads. The `mapmae-train` client is a thin command line over [`Trainer`].

pub mod augment;
pub mod data;
pub mod error;
pub mod fused;
pub mod loss;
pub mod masks;
pub mod optim;
pub mod params;
pub mod prefetch;
pub mod schedule;
pub mod trainer;

pub use data::{Generator, TrainData};
pub use error::TrainError;
pub use masks::{FootprintWalk, MaskMix, MaskScheme};
pub use trainer::{find_checkpoint, Backend, LossLog, Start, StepStats, TrainConfig, Trainer};
