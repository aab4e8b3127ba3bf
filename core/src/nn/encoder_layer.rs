//! A pre-LayerNorm transformer encoder layer (self-attention + feed-forward), used by the flow model's
//! text encoder and cross-modal adapter.
//!
//! Variables under `vb`: `ln_attn`, `attn` ([`super::attention`]), `ln_ff`, `ff`
//! ([`super::feed_forward`]); [`EncoderLayer::stack`] names the layers of a stack `layer0`, `layer1`, ….

use candle_core::{Result, Tensor};
use candle_nn::{Module, VarBuilder};
use serde::{Deserialize, Serialize};

use super::attention::{self, MultiHeadAttention};
use super::feed_forward::{self, FeedForward};
use super::layer_norm::{layer_norm, LayerNorm};

/// Width, heads and feed-forward width of an encoder layer.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    pub d_model: usize,
    pub heads: usize,
    pub d_ff: usize,
    /// Epsilon of the layer norms ([`super::LAYER_NORM_EPS`] in both models).
    pub layer_norm_eps: f64,
}

/// `x + attn(ln(x)); x + ff(ln(x))`.
#[derive(Clone, Debug)]
pub struct EncoderLayer {
    ln_attn: LayerNorm,
    attn: MultiHeadAttention,
    ln_ff: LayerNorm,
    ff: FeedForward,
}

impl EncoderLayer {
    /// The layer with its weights under `vb`.
    pub fn new(cfg: Config, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            ln_attn: layer_norm(cfg.d_model, cfg.layer_norm_eps, vb.pp("ln_attn"))?,
            attn: MultiHeadAttention::new(
                attention::Config {
                    d_model: cfg.d_model,
                    heads: cfg.heads,
                },
                vb.pp("attn"),
            )?,
            ln_ff: layer_norm(cfg.d_model, cfg.layer_norm_eps, vb.pp("ln_ff"))?,
            ff: FeedForward::new(
                feed_forward::Config {
                    d_model: cfg.d_model,
                    d_ff: cfg.d_ff,
                },
                vb.pp("ff"),
            )?,
        })
    }

    /// `layers` layers named `layer0`, `layer1`, … under `vb`.
    pub fn stack(cfg: Config, layers: usize, vb: &VarBuilder) -> Result<Vec<Self>> {
        (0..layers)
            .map(|i| Self::new(cfg, vb.pp(format!("layer{i}"))))
            .collect()
    }

    /// `xs` (b, n, d), `key_mask` additive, broadcasting to (b, heads, n, n). Returns (b, n, d).
    pub fn forward(&self, xs: &Tensor, key_mask: Option<&Tensor>) -> Result<Tensor> {
        let h = self.ln_attn.forward(xs)?; // (b, n, d)
        let xs = (xs + self.attn.forward(&h, &h, key_mask)?)?; // (b, n, d)
        let h = self.ln_ff.forward(&xs)?; // (b, n, d)
        xs + self.ff.forward(&h)?
    }
}
