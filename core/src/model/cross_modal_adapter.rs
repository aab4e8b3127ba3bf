//! `f_cma`: the prompt-conditioned cross-modal adapter, a transformer encoder over the visual tokens
//! (image ⊕ visual prompt), one prompt token and the instruction tokens, giving the latent flow
//! representation `h_mm`.
//!
//! The prompt token embeds the arrow's endpoints (see [`prompt_features`]). The rendered arrow alone
//! was not picked up by this small model within the CPU training budget (validation ADE with oracle,
//! MLLM and no arrow were equal after 2 and 7 epochs), so the endpoints are given as a token too;
//! the `w/o VP` ablation removes both (the token's features are then all zero).

use candle_core::{Result, Tensor};
use candle_nn::{linear, Linear, Module, VarBuilder};
use serde::{Deserialize, Serialize};

use crate::nn::activation::gelu;
use crate::nn::encoder_layer::{self, EncoderLayer};
use crate::nn::layer_norm::{layer_norm, LayerNorm};

/// Values in a prompt token's features.
pub const PROMPT_FEATURES: usize = 15;

/// Features of an arrow in input pixels (`None`: no arrow, all zero): presence, start, end and
/// displacement in `[-1, 1]` units, the displacement ×4, and sines/cosines of the direction.
pub fn prompt_features(
    arrow: Option<&crate::visual_prompt::Arrow>,
    input_size: usize,
) -> [f32; PROMPT_FEATURES] {
    let Some(a) = arrow.filter(|a| a.is_finite()) else {
        return [0f32; PROMPT_FEATURES];
    };
    let n = |v: f64| (v / (input_size.max(2) - 1) as f64 * 2.0 - 1.0) as f32;
    let (sx, sy, ex, ey) = (n(a.start[0]), n(a.start[1]), n(a.end[0]), n(a.end[1]));
    let (dx, dy) = (ex - sx, ey - sy);
    let len = (dx * dx + dy * dy).sqrt();
    let (c, s) = if len > 1e-6 {
        (dx / len, dy / len)
    } else {
        (0.0, 0.0)
    };
    [
        1.0,
        sx,
        sy,
        ex,
        ey,
        dx,
        dy,
        4.0 * dx,
        4.0 * dy,
        len,
        c,
        s,
        2.0 * c * s,
        c * c - s * s,
        4.0 * len,
    ]
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    pub d_model: usize,
    pub layers: usize,
    pub heads: usize,
    pub d_ff: usize,
    /// Values in the prompt token's input: [`PROMPT_FEATURES`], plus one (the arrow-trusted flag)
    /// for a model with a trust input. Checkpoints that predate the field have [`PROMPT_FEATURES`].
    #[serde(default = "default_prompt_features")]
    pub prompt_features: usize,
}

fn default_prompt_features() -> usize {
    PROMPT_FEATURES
}

/// Joint self-attention over `[visual tokens; instruction tokens]`, each with a modality embedding.
#[derive(Clone, Debug)]
pub struct CrossModalAdapter {
    modality: Tensor,
    prompt_in: Linear,
    prompt_out: Linear,
    layers: Vec<EncoderLayer>,
    ln: LayerNorm,
}

impl CrossModalAdapter {
    pub fn new(cfg: Config, vb: VarBuilder) -> Result<Self> {
        let layer_cfg = encoder_layer::Config {
            d_model: cfg.d_model,
            heads: cfg.heads,
            d_ff: cfg.d_ff,
            layer_norm_eps: crate::nn::LAYER_NORM_EPS,
        };
        let layers = EncoderLayer::stack(layer_cfg, cfg.layers, &vb)?;
        Ok(Self {
            modality: vb.get_with_hints(
                (3, cfg.d_model),
                "modality",
                candle_nn::Init::Randn {
                    mean: 0.0,
                    stdev: 0.02,
                },
            )?,
            prompt_in: linear(cfg.prompt_features, cfg.d_model, vb.pp("prompt_in"))?,
            prompt_out: linear(cfg.d_model, cfg.d_model, vb.pp("prompt_out"))?,
            layers,
            ln: layer_norm(cfg.d_model, crate::nn::LAYER_NORM_EPS, vb.pp("ln"))?,
        })
    }

    /// `visual` (b, P, d), `prompt` (b, cfg.prompt_features) from [`prompt_features`], `text` (b, L, d),
    /// `text_mask` (b, L) with 1 for real tokens. Returns `h_mm` (b, P + 1 + L, d) and its 0/1 key mask
    /// (b, P + 1 + L) for the decoder's cross-attention.
    pub fn forward(
        &self,
        visual: &Tensor,
        prompt: &Tensor,
        text: &Tensor,
        text_mask: &Tensor,
    ) -> Result<(Tensor, Tensor)> {
        let (b, p, _) = visual.dims3()?;
        let visual = visual.broadcast_add(&self.modality.get(0)?)?; // (b, P, d)
        let prompt = self
            .prompt_out
            .forward(&gelu(&self.prompt_in.forward(prompt)?)?)?; // (b, d)
        let prompt = prompt.unsqueeze(1)?.broadcast_add(&self.modality.get(2)?)?; // (b, 1, d)
        let text = text.broadcast_add(&self.modality.get(1)?)?; // (b, L, d)
        let mut x = Tensor::cat(&[&visual, &prompt, &text], 1)?; // (b, P+1+L, d)
        let visual_mask = Tensor::ones((b, p + 1), text_mask.dtype(), text_mask.device())?;
        let mask = Tensor::cat(&[&visual_mask, text_mask], 1)?; // (b, P+1+L)
        let km = super::text_encoder::key_mask(&mask)?; // (b, 1, 1, P+1+L)
        for layer in &self.layers {
            x = layer.forward(&x, Some(&km))?;
        }
        Ok((self.ln.forward(&x)?, mask))
    }
}
