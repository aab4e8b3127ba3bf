//! The position-wise feed-forward block of a transformer layer.

use candle_core::{Result, Tensor};
use candle_nn::{linear, Linear, Module, VarBuilder};
use serde::{Deserialize, Serialize};

use super::activation::gelu;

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
        self.down.forward(&gelu(&self.up.forward(xs)?)?)
    }
}
