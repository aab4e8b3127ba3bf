//! `f_cma`: the prompt-conditioned cross-modal adapter, a transformer encoder over the visual tokens
//! (image ⊕ visual prompt) and the instruction tokens, giving the latent flow representation `h_mm`.

use candle_core::{Result, Tensor};
use candle_nn::{layer_norm, LayerNorm, Module, VarBuilder};
use serde::{Deserialize, Serialize};

use super::encoder_layer::{self, EncoderLayer};

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    pub d_model: usize,
    pub layers: usize,
    pub heads: usize,
    pub d_ff: usize,
}

/// Joint self-attention over `[visual tokens; instruction tokens]`, each with a modality embedding.
#[derive(Clone, Debug)]
pub struct CrossModalAdapter {
    modality: Tensor,
    layers: Vec<EncoderLayer>,
    ln: LayerNorm,
}

impl CrossModalAdapter {
    pub fn new(cfg: Config, vb: VarBuilder) -> Result<Self> {
        let layer_cfg = encoder_layer::Config { d_model: cfg.d_model, heads: cfg.heads, d_ff: cfg.d_ff };
        let layers = (0..cfg.layers)
            .map(|i| EncoderLayer::new(layer_cfg, vb.pp(format!("layer{i}"))))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            modality: vb.get_with_hints((2, cfg.d_model), "modality", candle_nn::Init::Randn { mean: 0.0, stdev: 0.02 })?,
            layers,
            ln: layer_norm(cfg.d_model, 1e-5, vb.pp("ln"))?,
        })
    }

    /// `visual` (b, P, d), `text` (b, L, d), `text_mask` (b, L) with 1 for real tokens.
    /// Returns `h_mm` (b, P + L, d) and its 0/1 key mask (b, P + L) for the decoder's cross-attention.
    pub fn forward(&self, visual: &Tensor, text: &Tensor, text_mask: &Tensor) -> Result<(Tensor, Tensor)> {
        let (b, p, _) = visual.dims3()?;
        let visual = visual.broadcast_add(&self.modality.get(0)?)?; // (b, P, d)
        let text = text.broadcast_add(&self.modality.get(1)?)?; // (b, L, d)
        let mut x = Tensor::cat(&[&visual, &text], 1)?; // (b, P+L, d)
        let visual_mask = Tensor::ones((b, p), text_mask.dtype(), text_mask.device())?;
        let mask = Tensor::cat(&[&visual_mask, text_mask], 1)?; // (b, P+L)
        let km = super::text_encoder::key_mask(&mask)?; // (b, 1, 1, P+L)
        for layer in &self.layers {
            x = layer.forward(&x, Some(&km))?;
        }
        Ok((self.ln.forward(&x)?, mask))
    }
}
