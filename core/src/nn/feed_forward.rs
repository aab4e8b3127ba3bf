//! The position-wise feed-forward block of a transformer layer: `W2 gelu(W1 x)` with the tanh GELU of
//! [`super::activation`]. Variables under `vb`: `up` (`d_model → d_ff`) and `down` (`d_ff → d_model`).

use candle_core::{Result, Tensor};
use candle_nn::{linear, Linear, Module, VarBuilder};
use serde::{Deserialize, Serialize};

use super::activation::gelu;

/// Width and hidden width of a feed-forward block.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    pub d_model: usize,
    pub d_ff: usize,
}

/// `W2 gelu(W1 x)`.
#[derive(Clone, Debug)]
pub struct FeedForward {
    up: Linear,
    down: Linear,
}

impl FeedForward {
    /// The block with its weights under `vb`.
    pub fn new(cfg: Config, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            up: linear(cfg.d_model, cfg.d_ff, vb.pp("up"))?,
            down: linear(cfg.d_ff, cfg.d_model, vb.pp("down"))?,
        })
    }
}

impl Module for FeedForward {
    /// (..., d) -> (..., d)
    fn forward(&self, xs: &Tensor) -> Result<Tensor> {
        let h = gelu(&self.up.forward(xs)?)?; // (..., d_ff)
        self.down.forward(&h)
    }
}
