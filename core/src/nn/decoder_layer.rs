//! A pre-LayerNorm transformer decoder layer: masked self-attention, cross-attention to a memory, then
//! feed-forward, each added to the residual stream. The flow model's semantic alignment decoder (causal
//! self-attention over point-set tokens, cross-attention to `h_mm` with a key mask) and the
//! de-tokenizer's refinement decoder (prefix-causal self-attention, unmasked cross-attention to the
//! text and image tokens) are stacks of it.
//!
//! Variables under `vb`: `ln_self`, `self_attn`, `ln_cross`, `cross_attn` ([`super::attention`]),
//! `ln_ff`, `ff` ([`super::feed_forward`]); [`DecoderLayer::stack`] names the layers of a stack
//! `layer0`, `layer1`, ….
//!
//! [`DecoderLayer::step`] decodes one token at a time with cached keys and values ([`LayerCache`]),
//! giving the same output as [`DecoderLayer::forward`] under a causal mask.

use candle_core::{Result, Tensor};
use candle_nn::{Module, VarBuilder};
use serde::{Deserialize, Serialize};

use super::attention::{self, MultiHeadAttention};
use super::feed_forward::{self, FeedForward};
use super::layer_norm::{layer_norm, LayerNorm};

/// Width, heads and feed-forward width of a decoder layer.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    pub d_model: usize,
    pub heads: usize,
    pub d_ff: usize,
    /// Epsilon of the layer norms ([`super::LAYER_NORM_EPS`] in both models).
    pub layer_norm_eps: f64,
}

/// `x + self_attn(ln(x), mask); x + cross_attn(ln(x), memory, memory_mask); x + ff(ln(x))`.
#[derive(Clone, Debug)]
pub struct DecoderLayer {
    ln_self: LayerNorm,
    self_attn: MultiHeadAttention,
    ln_cross: LayerNorm,
    cross_attn: MultiHeadAttention,
    ln_ff: LayerNorm,
    ff: FeedForward,
}

/// Cached keys and values of one decoder layer for incremental decoding.
#[derive(Clone, Debug)]
pub struct LayerCache {
    /// Self-attention keys and values of the tokens so far, (b, heads, t, hd) each.
    self_kv: Option<(Tensor, Tensor)>,
    /// Cross-attention keys and values of the memory, (b, heads, M, hd) each.
    memory_kv: (Tensor, Tensor),
}

impl DecoderLayer {
    /// The layer with its weights under `vb`.
    pub fn new(cfg: Config, vb: VarBuilder) -> Result<Self> {
        let a = attention::Config {
            d_model: cfg.d_model,
            heads: cfg.heads,
        };
        let eps = cfg.layer_norm_eps;
        Ok(Self {
            ln_self: layer_norm(cfg.d_model, eps, vb.pp("ln_self"))?,
            self_attn: MultiHeadAttention::new(a, vb.pp("self_attn"))?,
            ln_cross: layer_norm(cfg.d_model, eps, vb.pp("ln_cross"))?,
            cross_attn: MultiHeadAttention::new(a, vb.pp("cross_attn"))?,
            ln_ff: layer_norm(cfg.d_model, eps, vb.pp("ln_ff"))?,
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

    /// `xs` (b, T, d) attends to itself under `self_mask` and to `memory` (b, M, d) under
    /// `memory_mask`; both masks are additive and broadcast to (b, heads, T, T) and (b, heads, T, M),
    /// e.g. a causal (T, T) and a key mask (b, 1, 1, M). Returns (b, T, d).
    pub fn forward(
        &self,
        xs: &Tensor,
        self_mask: Option<&Tensor>,
        memory: &Tensor,
        memory_mask: Option<&Tensor>,
    ) -> Result<Tensor> {
        let h = self.ln_self.forward(xs)?; // (b, T, d)
        let xs = (xs + self.self_attn.forward(&h, &h, self_mask)?)?; // (b, T, d)
        let h = self.ln_cross.forward(&xs)?; // (b, T, d)
        let xs = (&xs + self.cross_attn.forward(&h, memory, memory_mask)?)?; // (b, T, d)
        let h = self.ln_ff.forward(&xs)?; // (b, T, d)
        xs + self.ff.forward(&h)?
    }

    /// Starts incremental decoding over `memory` (b, M, d): its cross-attention keys and values are
    /// computed once here instead of at every step.
    pub fn start_cache(&self, memory: &Tensor) -> Result<LayerCache> {
        Ok(LayerCache {
            self_kv: None,
            memory_kv: self.cross_attn.keys_values(memory)?,
        })
    }

    /// One incremental step: the newest token `x` (b, 1, d) attends to the cached self-attention keys
    /// and values of all earlier tokens (extended here) and to the memory's under `memory_mask` (as in
    /// [`Self::forward`]). Equal to [`Self::forward`]'s output for that token under a causal mask.
    pub fn step(
        &self,
        x: &Tensor,
        cache: &mut LayerCache,
        memory_mask: Option<&Tensor>,
    ) -> Result<Tensor> {
        let h = self.ln_self.forward(x)?; // (b, 1, d)
        let (k, v) = self.self_attn.keys_values(&h)?; // (b, heads, 1, hd)
        let (k, v) = match cache.self_kv.take() {
            Some((pk, pv)) => (Tensor::cat(&[&pk, &k], 2)?, Tensor::cat(&[&pv, &v], 2)?),
            None => (k, v),
        }; // (b, heads, t + 1, hd)
        let xs = (x + self.self_attn.attend(&h, &k, &v, None)?)?; // (b, 1, d)
        cache.self_kv = Some((k, v));
        let h = self.ln_cross.forward(&xs)?; // (b, 1, d)
        let (mk, mv) = &cache.memory_kv;
        let xs = (&xs + self.cross_attn.attend(&h, mk, mv, memory_mask)?)?; // (b, 1, d)
        let h = self.ln_ff.forward(&xs)?; // (b, 1, d)
        xs + self.ff.forward(&h)?
    }
}
