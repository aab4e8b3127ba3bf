//! Multi-head scaled dot-product attention, used for self- and cross-attention by every transformer
//! layer of the flow model and of the refinement decoder.
//!
//! Variables under `vb`: `q`, `k`, `v` (input projections) and `out` (output projection), each a
//! `d_model × d_model` linear layer with bias. Scores are `q kᵀ / √d_head` plus an optional additive
//! mask ([`super::MASKED`] = may not attend). Keys and values can be projected once and reused
//! ([`MultiHeadAttention::keys_values`], [`MultiHeadAttention::attend`]) for incremental decoding.

use candle_core::{Result, Tensor};
use candle_nn::{linear, Linear, Module, VarBuilder};
use serde::{Deserialize, Serialize};

/// Width and head count of an attention block.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    pub d_model: usize,
    pub heads: usize,
}

/// `softmax(q kᵀ / √d_h + mask) v` over `heads` heads, with input and output projections.
#[derive(Clone, Debug)]
pub struct MultiHeadAttention {
    q: Linear,
    k: Linear,
    v: Linear,
    out: Linear,
    heads: usize,
    head_dim: usize,
}

impl MultiHeadAttention {
    pub fn new(cfg: Config, vb: VarBuilder) -> Result<Self> {
        if cfg.heads == 0 || !cfg.d_model.is_multiple_of(cfg.heads) {
            candle_core::bail!(
                "d_model {} is not divisible by {} heads",
                cfg.d_model,
                cfg.heads
            );
        }
        Ok(Self {
            q: linear(cfg.d_model, cfg.d_model, vb.pp("q"))?,
            k: linear(cfg.d_model, cfg.d_model, vb.pp("k"))?,
            v: linear(cfg.d_model, cfg.d_model, vb.pp("v"))?,
            out: linear(cfg.d_model, cfg.d_model, vb.pp("out"))?,
            heads: cfg.heads,
            head_dim: cfg.d_model / cfg.heads,
        })
    }

    fn split_heads(&self, x: &Tensor) -> Result<Tensor> {
        let (b, n, _) = x.dims3()?;
        // (b, n, d) -> (b, heads, n, head_dim)
        x.reshape((b, n, self.heads, self.head_dim))?
            .transpose(1, 2)?
            .contiguous()
    }

    /// Projected keys and values of `x` (b, n, d), split into heads: two (b, heads, n, head_dim).
    pub fn keys_values(&self, x: &Tensor) -> Result<(Tensor, Tensor)> {
        Ok((
            self.split_heads(&self.k.forward(x)?)?,
            self.split_heads(&self.v.forward(x)?)?,
        ))
    }

    /// `queries` (b, nq, d) attend to already projected `keys`, `values` (b, heads, nk, head_dim);
    /// `mask` as in [`Self::forward`]. Returns (b, nq, d).
    pub fn attend(
        &self,
        queries: &Tensor,
        keys: &Tensor,
        values: &Tensor,
        mask: Option<&Tensor>,
    ) -> Result<Tensor> {
        let (b, nq, d) = queries.dims3()?;
        let q = self.split_heads(&self.q.forward(queries)?)?; // (b, h, nq, hd)
        let scale = 1.0 / (self.head_dim as f64).sqrt();
        let mut scores = (q.matmul(&keys.t()?)? * scale)?; // (b, h, nq, nk)
        if let Some(m) = mask {
            scores = scores.broadcast_add(m)?;
        }
        let weights = super::layer_norm::softmax_last_dim(&scores)?; // (b, h, nq, nk)
        let ctx = weights.matmul(values)?; // (b, h, nq, hd)
        let ctx = ctx.transpose(1, 2)?.reshape((b, nq, d))?; // (b, nq, d)
        self.out.forward(&ctx)
    }

    /// `queries` (b, nq, d) attend to `keys_values` (b, nk, d); `mask` is additive and broadcasts to
    /// (b, heads, nq, nk) (0 = may attend, [`super::MASKED`] = may not): e.g. (nq, nk) for one mask of
    /// all examples, or (b, 1, 1, nk) for per-example key masks. Returns (b, nq, d).
    pub fn forward(
        &self,
        queries: &Tensor,
        keys_values: &Tensor,
        mask: Option<&Tensor>,
    ) -> Result<Tensor> {
        let (k, v) = self.keys_values(keys_values)?; // (b, h, nk, hd) each
        self.attend(queries, &k, &v, mask)
    }
}
