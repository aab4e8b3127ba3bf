//! The transformer layers in candle, one component per file, shared by the flow model
//! ([`crate::model`]: text encoder, cross-modal adapter, semantic alignment decoder) and the
//! de-tokenizer's refinement decoder ([`crate::detok::refine`]):
//!
//! - [`activation`]: GELU (tanh form) as a fast CPU custom op,
//! - [`attention`]: multi-head scaled dot-product attention (self and cross),
//! - [`feed_forward`]: the position-wise `W2 gelu(W1 x)` block,
//! - [`layer_norm`]: layer norm (and softmax) that pass gradients, which candle-nn's fused CPU
//!   kernels do not,
//! - [`encoder_layer`]: pre-LayerNorm self-attention + feed-forward,
//! - [`decoder_layer`]: pre-LayerNorm masked self-attention + cross-attention + feed-forward, with
//!   incremental (key/value-cached) decoding.
//!
//! Each component has a `Config` and `new(cfg, vb)`; its variable names under `vb` are part of the
//! checkpoint format of both models (`q`, `k`, `v`, `out` in attention; `up`, `down` in the
//! feed-forward; `ln_*` layer norms). Both models used the same arithmetic before the layers were
//! shared: additive masks ([`MASKED`] = may not attend), scores scaled by `1/√d_head`, layer norms with
//! eps [`LAYER_NORM_EPS`], the tanh GELU. The refiner's checkpoints written before then name some of
//! these differently; [`crate::detok::refine::upgrade_legacy_name`] renames them on load.

pub mod activation;
pub mod attention;
pub mod decoder_layer;
pub mod encoder_layer;
pub mod feed_forward;
pub mod layer_norm;

/// Additive attention mask value for "may not attend".
pub const MASKED: f32 = -1e9;

/// The epsilon of every layer norm of both models.
pub const LAYER_NORM_EPS: f64 = 1e-5;
