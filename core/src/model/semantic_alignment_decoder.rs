//! The semantic alignment decoder: a transformer decoder with causal self-attention over point-set
//! tokens and cross-attention to `h_mm`.
//!
//! Token `t` (t = 0..H-1) embeds the N points of step t; its output classifies, for each point, the
//! step-(t+1) flow — the displacement from step t — over `bins_x` horizontal and `bins_y` vertical classes
//! (class k ↔ `k − bins/2` input pixels, the paper's W- and H-class classification of the flow
//! components). Token H is the CLS token; its projection is aligned with the teacher's sentence
//! embedding by `L_sem`. Per-point logits combine the token output with an embedding of the point's
//! own position, so each point gets its own distribution.

use candle_core::{Result, Tensor, D};
use candle_nn::{layer_norm, linear, LayerNorm, Linear, Module, VarBuilder};
use serde::{Deserialize, Serialize};

use super::activation::gelu;
use super::attention::{self, MultiHeadAttention};
use super::feed_forward::{self, FeedForward};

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

/// Self-attention (causal) → cross-attention to `h_mm` → feed-forward, pre-LayerNorm.
#[derive(Clone, Debug)]
pub struct DecoderLayer {
    ln_self: LayerNorm,
    self_attn: MultiHeadAttention,
    ln_cross: LayerNorm,
    cross_attn: MultiHeadAttention,
    ln_ff: LayerNorm,
    ff: FeedForward,
}

impl DecoderLayer {
    pub fn new(cfg: Config, vb: VarBuilder) -> Result<Self> {
        let a = attention::Config {
            d_model: cfg.d_model,
            heads: cfg.heads,
        };
        Ok(Self {
            ln_self: layer_norm(cfg.d_model, 1e-5, vb.pp("ln_self"))?,
            self_attn: MultiHeadAttention::new(a, vb.pp("self_attn"))?,
            ln_cross: layer_norm(cfg.d_model, 1e-5, vb.pp("ln_cross"))?,
            cross_attn: MultiHeadAttention::new(a, vb.pp("cross_attn"))?,
            ln_ff: layer_norm(cfg.d_model, 1e-5, vb.pp("ln_ff"))?,
            ff: FeedForward::new(
                feed_forward::Config {
                    d_model: cfg.d_model,
                    d_ff: cfg.d_ff,
                },
                vb.pp("ff"),
            )?,
        })
    }

    /// `xs` (b, T, d), `causal` (T, T) additive, `memory` (b, M, d), `memory_mask` additive (b, 1, 1, M).
    pub fn forward(
        &self,
        xs: &Tensor,
        causal: &Tensor,
        memory: &Tensor,
        memory_mask: &Tensor,
    ) -> Result<Tensor> {
        let h = self.ln_self.forward(xs)?;
        let xs = (xs + self.self_attn.forward(&h, &h, Some(causal))?)?;
        let h = self.ln_cross.forward(&xs)?;
        let xs = (&xs + self.cross_attn.forward(&h, memory, Some(memory_mask))?)?;
        let h = self.ln_ff.forward(&xs)?;
        xs + self.ff.forward(&h)?
    }

    /// One incremental step: the newest token `x` (b, 1, d) attends to the cached self-attention keys
    /// and values of all earlier tokens (extended here) and to the precomputed memory keys and values.
    /// Equal to [`Self::forward`]'s output for that token.
    pub fn step(&self, x: &Tensor, cache: &mut LayerCache, memory_mask: &Tensor) -> Result<Tensor> {
        let h = self.ln_self.forward(x)?;
        let (k, v) = self.self_attn.keys_values(&h)?; // (b, heads, 1, hd)
        let (k, v) = match cache.self_kv.take() {
            Some((pk, pv)) => (Tensor::cat(&[&pk, &k], 2)?, Tensor::cat(&[&pv, &v], 2)?),
            None => (k, v),
        };
        let xs = (x + self.self_attn.attend(&h, &k, &v, None)?)?;
        cache.self_kv = Some((k, v));
        let h = self.ln_cross.forward(&xs)?;
        let (mk, mv) = &cache.memory_kv;
        let xs = (&xs + self.cross_attn.attend(&h, mk, mv, Some(memory_mask))?)?;
        let h = self.ln_ff.forward(&xs)?;
        xs + self.ff.forward(&h)?
    }
}

/// Cached keys and values of one decoder layer for incremental decoding.
#[derive(Clone, Debug)]
pub struct LayerCache {
    /// Self-attention keys and values of the tokens so far, (b, heads, t, hd) each.
    self_kv: Option<(Tensor, Tensor)>,
    /// Cross-attention keys and values of `h_mm`, (b, heads, M, hd) each.
    memory_kv: (Tensor, Tensor),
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
        .flat_map(|i| (0..n).map(move |j| if j <= i { 0.0 } else { super::MASKED }))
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
        let layers = (0..cfg.layers)
            .map(|i| DecoderLayer::new(cfg, vb.pp(format!("layer{i}"))))
            .collect::<Result<Vec<_>>>()?;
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
            ln: layer_norm(d, 1e-5, vb.pp("ln"))?,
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
            x = layer.forward(&x, &causal, memory, &mm)?;
        }
        self.ln.forward(&x)
    }

    /// Starts incremental decoding over `memory` = `h_mm` (b, M, d) with its 0/1 mask (b, M): the
    /// cross-attention keys and values are computed once here instead of at every step.
    pub fn start_incremental(&self, memory: &Tensor, memory_mask: &Tensor) -> Result<DecoderCache> {
        let layers = self
            .layers
            .iter()
            .map(|l| {
                Ok(LayerCache {
                    self_kv: None,
                    memory_kv: l.cross_attn.keys_values(memory)?,
                })
            })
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
            x = layer.step(&x, lc, &cache.memory_mask)?;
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
