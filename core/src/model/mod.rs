//! The LILAC flow generation module in candle, one component per file:
//! [`image_encoder`] (patch embedding of `x_img` ⊕ `x_vp`), [`text_encoder`] (the in-checkpoint
//! instruction encoder distilled from MiniLM), [`cross_modal_adapter`] (`f_cma` → `h_mm`),
//! [`semantic_alignment_decoder`] (autoregressive point-set tokens + the CLS token), [`loss`],
//! [`config`] (what defines a model), [`lilac`] (the whole model and its [`crate::flow::FlowPredictor`]),
//! [`batch`] (model inputs), [`checkpoint`] and [`train`]. The transformer layers are [`crate::nn`]'s.

pub mod augment;
pub mod batch;
pub mod checkpoint;
pub mod config;
pub mod cross_modal_adapter;
pub mod image_encoder;
pub mod lilac;
pub mod loss;
pub mod semantic_alignment_decoder;
pub mod text_encoder;
pub mod train;

pub use checkpoint::CheckpointError;
pub use config::{ConfigError, DecodeMode, LilacConfig};
pub use lilac::{InferenceProfile, LilacModel};
pub use semantic_alignment_decoder::HeadMode;

#[cfg(test)]
mod tests;
