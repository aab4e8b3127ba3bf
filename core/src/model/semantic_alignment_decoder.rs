//! The semantic alignment decoder: a transformer decoder with causal self-attention over point-set
//! tokens and cross-attention to `h_mm`.
//!
//! Token `t` (t = 0..H-1) embeds the N points of step t; its output classifies, for each point, the
//! step-(t+1) flow — the displacement from step t — over `bins_x` horizontal and `bins_y` vertical classes
//! (class k ↔ `k − bins/2` input pixels, the paper's W- and H-class classification of the flow
//! components). Token H is the CLS token; its projection is aligned with the teacher's sentence
//! embedding by `L_sem`. Per-point logits combine the token output with an embedding of the point's
//! own position, so each point gets its own distribution. The layers are [`crate::nn::decoder_layer`]'s.

use candle_core::{Result, Tensor, D};
use candle_nn::{layer_norm, linear, LayerNorm, Linear, Module, VarBuilder};
use serde::{Deserialize, Serialize};

use crate::nn::activation::gelu;
use crate::nn::decoder_layer::{self, DecoderLayer, LayerCache};

/// Per-point input features: position, displacement from step 0, offset from the step's centroid.
pub const POINT_FEATURES: usize = 6;

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    pub d_model: usize,
    pub layers: usize,
    pub heads: usize,
    pub d_ff: usize,
    /// Steps H (token H is the CLS token).
    pub horizon: usize,
    /// Horizontal classes (the input width).
    pub bins_x: usize,
    /// Vertical classes (the input height).
    pub bins_y: usize,
    /// Width of the CLS projection (the teacher's, 384).
    pub sentence_dim: usize,
    /// Arrow features added to every point-set token (0: none). The arrow reaches the decoder through
    /// `h_mm` anyway; this direct path makes it usable within a short CPU training.
    #[serde(default)]
    pub prompt_features: usize,
}

/// The state of incremental decoding: per-layer caches, the memory mask and the next position.
#[derive(Clone, Debug)]
pub struct DecoderCache {
    layers: Vec<LayerCache>,
    /// Additive memory mask (b, 1, 1, M).
    memory_mask: Tensor,
    /// Tokens decoded so far.
    pub len: usize,
}

/// Additive causal mask (n, n): position i may attend to j ≤ i.
pub fn causal_mask(n: usize, device: &candle_core::Device) -> Result<Tensor> {
    let v: Vec<f32> = (0..n)
        .flat_map(|i| (0..n).map(move |j| if j <= i { 0.0 } else { crate::nn::MASKED }))
        .collect();
    Tensor::from_vec(v, (n, n), device)
}

/// Per-point features (b, T, N, 6) from points (b, T, N, 2) in `[-1, 1]` and a point mask (b, N).
pub fn point_features(points: &Tensor, point_mask: &Tensor) -> Result<Tensor> {
    let points = &points.contiguous()?;
    let (b, t, n, _) = points.dims4()?;
    let m = point_mask.reshape((b, 1, n, 1))?; // (b, 1, N, 1)
    let count = m.sum(2)?.clamp(1.0, f64::MAX)?; // (b, 1, 1)
    let centroid = points
        .broadcast_mul(&m)?
        .sum(2)?
        .broadcast_div(&count)?
        .unsqueeze(2)?; // (b, T, 1, 2)
    let start = points.narrow(1, 0, 1)?; // (b, 1, N, 2)
    let from_start = (points.broadcast_sub(&start)? * 4.0)?; // (b, T, N, 2)
    let from_centroid = (points.broadcast_sub(&centroid)? * 4.0)?; // (b, T, N, 2)
    let f = Tensor::cat(&[points, &from_start, &from_centroid], 3)?; // (b, T, N, 6)
    debug_assert_eq!(f.dims4()?, (b, t, n, POINT_FEATURES));
    Ok(f)
}

/// The decoder with its point-set embedding, the per-point flow head and the CLS projection.
#[derive(Clone, Debug)]
pub struct SemanticAlignmentDecoder {
    cfg: Config,
    set_in: Linear,
    set_out: Linear,
    prompt: Option<Linear>,
    pos: Tensor,
    cls: Tensor,
    layers: Vec<DecoderLayer>,
    ln: LayerNorm,
    head_token: Linear,
    head_point: Linear,
    head_out: Linear,
    sem: Linear,
}

impl SemanticAlignmentDecoder {
    pub fn new(cfg: Config, vb: VarBuilder) -> Result<Self> {
        let d = cfg.d_model;
        let layer_cfg = decoder_layer::Config {
            d_model: cfg.d_model,
            heads: cfg.heads,
            d_ff: cfg.d_ff,
            layer_norm_eps: crate::nn::LAYER_NORM_EPS,
        };
        let layers = DecoderLayer::stack(layer_cfg, cfg.layers, &vb)?;
        let init = candle_nn::Init::Randn {
            mean: 0.0,
            stdev: 0.02,
        };
        Ok(Self {
            cfg,
            set_in: linear(POINT_FEATURES, d, vb.pp("set_in"))?,
            set_out: linear(d, d, vb.pp("set_out"))?,
            prompt: if cfg.prompt_features > 0 {
                Some(linear(cfg.prompt_features, d, vb.pp("prompt"))?)
            } else {
                None
            },
            pos: vb.get_with_hints((cfg.horizon + 1, d), "pos", init)?,
            cls: vb.get_with_hints((1, 1, d), "cls", init)?,
            layers,
            ln: layer_norm(d, crate::nn::LAYER_NORM_EPS, vb.pp("ln"))?,
            head_token: linear(d, d, vb.pp("head_token"))?,
            head_point: linear(POINT_FEATURES, d, vb.pp("head_point"))?,
            head_out: linear(d, cfg.bins_x + cfg.bins_y, vb.pp("head_out"))?,
            sem: linear(d, cfg.sentence_dim, vb.pp("sem"))?,
        })
    }

    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// Runs the decoder over the point sets of steps `0..T` (T ≤ H), plus the CLS token when `with_cls`.
    ///
    /// `features` (b, T, N, 6) from [`point_features`], `point_mask` (b, N), `memory` = `h_mm` (b, M, d),
    /// `memory_mask` (b, M) 0/1, `prompt` the arrow features (b, prompt_features). Returns the output
    /// tokens (b, T (+1), d).
    pub fn forward(
        &self,
        features: &Tensor,
        point_mask: &Tensor,
        memory: &Tensor,
        memory_mask: &Tensor,
        prompt: &Tensor,
        with_cls: bool,
    ) -> Result<Tensor> {
        let features = &features.contiguous()?;
        let (b, t, n, _) = features.dims4()?;
        if t > self.cfg.horizon {
            candle_core::bail!(
                "decoder got {t} steps but was built for H = {}",
                self.cfg.horizon
            );
        }
        let m = point_mask.reshape((b, 1, n, 1))?; // (b, 1, N, 1)
        let per_point = gelu(&self.set_in.forward(features)?)?; // (b, T, N, d)
        let pooled = per_point
            .broadcast_mul(&m)?
            .sum(2)?
            .broadcast_div(&m.sum(2)?.clamp(1.0, f64::MAX)?)?; // (b, T, d)
        let mut x = self
            .set_out
            .forward(&pooled)?
            .broadcast_add(&self.pos.narrow(0, 0, t)?)?; // (b, T, d)
        x = self.add_prompt(x, prompt)?;
        if with_cls {
            let cls = self
                .cls
                .broadcast_add(&self.pos.narrow(0, self.cfg.horizon, 1)?)?; // (1, 1, d)
            let d = self.cfg.d_model;
            x = Tensor::cat(&[&x, &cls.broadcast_as((b, 1, d))?.contiguous()?], 1)?;
            // (b, T+1, d)
        }
        let len = x.dim(1)?;
        let causal = causal_mask(len, x.device())?; // (T', T')
        let mm = super::text_encoder::key_mask(memory_mask)?; // (b, 1, 1, M)
        for layer in &self.layers {
            x = layer.forward(&x, Some(&causal), memory, Some(&mm))?;
        }
        self.ln.forward(&x)
    }

    /// Starts incremental decoding over `memory` = `h_mm` (b, M, d) with its 0/1 mask (b, M): the
    /// cross-attention keys and values are computed once here instead of at every step.
    pub fn start_incremental(&self, memory: &Tensor, memory_mask: &Tensor) -> Result<DecoderCache> {
        let layers = self
            .layers
            .iter()
            .map(|l| l.start_cache(memory))
            .collect::<Result<Vec<_>>>()?;
        Ok(DecoderCache {
            layers,
            memory_mask: super::text_encoder::key_mask(memory_mask)?,
            len: 0,
        })
    }

    /// Decodes the next point-set token incrementally: `features` (b, 1, N, 6) of step `cache.len`,
    /// `point_mask` (b, N). Returns its output token (b, 1, d), equal to [`Self::forward`]'s.
    pub fn step(
        &self,
        features: &Tensor,
        point_mask: &Tensor,
        prompt: &Tensor,
        cache: &mut DecoderCache,
    ) -> Result<Tensor> {
        let features = &features.contiguous()?;
        let (b, _, n, _) = features.dims4()?;
        let t = cache.len;
        if t >= self.cfg.horizon {
            candle_core::bail!("decoder was built for H = {} steps", self.cfg.horizon);
        }
        let m = point_mask.reshape((b, 1, n, 1))?; // (b, 1, N, 1)
        let per_point = gelu(&self.set_in.forward(features)?)?; // (b, 1, N, d)
        let pooled = per_point
            .broadcast_mul(&m)?
            .sum(2)?
            .broadcast_div(&m.sum(2)?.clamp(1.0, f64::MAX)?)?; // (b, 1, d)
        let mut x = self
            .set_out
            .forward(&pooled)?
            .broadcast_add(&self.pos.narrow(0, t, 1)?)?; // (b, 1, d)
        x = self.add_prompt(x, prompt)?;
        for (layer, lc) in self.layers.iter().zip(cache.layers.iter_mut()) {
            x = layer.step(&x, lc, Some(&cache.memory_mask))?;
        }
        cache.len += 1;
        self.ln.forward(&x)
    }

    /// `x` (b, T, d) plus the projected arrow features (b, prompt_features) when configured.
    fn add_prompt(&self, x: Tensor, prompt: &Tensor) -> Result<Tensor> {
        match &self.prompt {
            Some(p) => x.broadcast_add(&p.forward(prompt)?.unsqueeze(1)?),
            None => Ok(x),
        }
    }

    /// Per-point flow logits for the next step: `tokens` (b, T, d), `features` (b, T, N, 6) →
    /// (b, T, N, bins_x + bins_y) (the first `bins_x` are horizontal classes).
    pub fn point_logits(&self, tokens: &Tensor, features: &Tensor) -> Result<Tensor> {
        let (tokens, features) = (&tokens.contiguous()?, &features.contiguous()?);
        let tok = self.head_token.forward(tokens)?.unsqueeze(2)?; // (b, T, 1, d)
        let pt = self.head_point.forward(features)?; // (b, T, N, d)
        let z = gelu(&pt.broadcast_add(&tok)?)?; // (b, T, N, d)
        self.head_out.forward(&z)
    }

    /// The CLS projection (b, sentence_dim) from the CLS output token (b, d).
    pub fn sentence(&self, cls: &Tensor) -> Result<Tensor> {
        self.sem.forward(cls)
    }

    /// Splits logits (..., bins_x + bins_y) into (horizontal, vertical).
    pub fn split_logits(&self, logits: &Tensor) -> Result<(Tensor, Tensor)> {
        let x = logits.narrow(D::Minus1, 0, self.cfg.bins_x)?.contiguous()?;
        let y = logits
            .narrow(D::Minus1, self.cfg.bins_x, self.cfg.bins_y)?
            .contiguous()?;
        Ok((x, y))
    }
}
