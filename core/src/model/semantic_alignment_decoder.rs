//! The semantic alignment decoder: a transformer decoder with causal self-attention over point-set
//! tokens and cross-attention to `h_mm`.
//!
//! Token `t` (t = 0..H-1) embeds the N points of step t; its output classifies, for each point, the
//! step-(t+1) flow — the displacement from step t — over `bins_x` horizontal and `bins_y` vertical classes
//! (class k ↔ `k − bins/2` input pixels, the paper's W- and H-class classification of the flow
//! components). Token H is the CLS token; its projection is aligned with the teacher's sentence
//! embedding by `L_sem`. Per-point logits combine the token output with an embedding of the point's
//! own position, so each point gets its own distribution. The layers are [`crate::nn::decoder_layer`]'s.
//!
//! Options beyond the paper (each off in checkpoints that predate it):
//!
//! - **Local image features** ([`Config::local_features`]): the visual tokens of `h_mm` form a
//!   `g × g` grid over the image (patch centres). Each point's feature is that grid sampled bilinearly
//!   at the point's current position ([`bilinear_weights`]: a (T·N, P) matrix of the four corner
//!   weights, multiplied with the visual tokens), so the decoder sees the appearance of the scene where
//!   each point is tracked, not only the attention-pooled summary of its token. The sampled feature is
//!   projected into the per-point set embedding and into the per-point head.
//! - **Affine head** ([`HeadMode::Affine`]): instead of independent classes per point, token t regresses
//!   the step's motion of the whole point set as an affine map about the set's centroid (a translation
//!   and a 2 × 2 matrix applied to each point's offset from the centroid) plus a small per-point
//!   residual from the per-point features. A rigid object's image motion over one step is close to such
//!   a map, so straight motions carry no per-point noise. Trained with an L1 loss on the displacement
//!   in input pixels ([`super::loss::displacement_l1`]).
//! - **Trusted head** ([`Config::trusted_head`], class head only): a second per-point head (its own
//!   token and point projections and output classes, under `trusted.`) for the examples whose arrow
//!   is trusted. With `arrow_anchor` a trusted arrow's classes are positions relative to the arrow's
//!   path and an MLLM arrow's are corrections to its step: two frames of reference. One head serving
//!   both has to answer in both from the same hidden features; with two heads the trunk is shared
//!   and each frame gets its own read-out. Both heads run on every example and the trust flag
//!   selects one per example, so a batch can mix them.
//! - **Instruction features** ([`Config::text_features`]): the text encoder's pooled instruction
//!   vector, projected and added to every point-set token next to the arrow features. Without it the
//!   instruction reaches the decoder only through cross-attention to the 16 text tokens of `h_mm`,
//!   and a model trained without arrows learnt in its short training to ignore it: "push left" and
//!   "push right" gave the same flow. The direct path is what the arrow features already are for the
//!   arrow.

use candle_core::{Result, Tensor, D};
use candle_nn::{linear, Linear, Module, VarBuilder};
use serde::{Deserialize, Serialize};

use crate::nn::activation::gelu;
use crate::nn::decoder_layer::{self, DecoderLayer, LayerCache};
use crate::nn::layer_norm::{layer_norm, LayerNorm};

/// Per-point input features: position, displacement from step 0, offset from the step's centroid.
pub const POINT_FEATURES: usize = 6;
/// Extra per-point features with `anchor_features`: the offset from the arrow's position.
pub const ANCHOR_FEATURES: usize = 2;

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
    /// Sample the visual tokens of `h_mm` at each point (see the module docs).
    #[serde(default)]
    pub local_features: bool,
    /// How the next step's displacements are predicted.
    #[serde(default)]
    pub head: HeadMode,
    /// Two more point features: each point's offset from where the arrow baseline puts it at that
    /// step (its start plus the arrow's progress so far; see [`point_features`]).
    #[serde(default)]
    pub anchor_features: bool,
    /// A second per-point head for trusted arrows (see the module docs). Off in checkpoints that
    /// predate it.
    #[serde(default)]
    pub trusted_head: bool,
    /// Width of the pooled instruction vector added to every point-set token (0: none; otherwise the
    /// text encoder's `d_model`). The instruction reaches the decoder through `h_mm` anyway; like
    /// `prompt_features`, this direct path makes it usable within a short CPU training (see the
    /// module docs).
    #[serde(default)]
    pub text_features: usize,
}

impl Config {
    /// Features per point: [`POINT_FEATURES`], plus [`ANCHOR_FEATURES`] with `anchor_features`.
    pub fn point_feature_count(&self) -> usize {
        POINT_FEATURES
            + if self.anchor_features {
                ANCHOR_FEATURES
            } else {
                0
            }
    }
}

/// The output head of the decoder.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeadMode {
    /// The paper's head: per-point classification over `bins_x` + `bins_y` displacement classes.
    #[default]
    Classes,
    /// A per-step affine map of the point set about its centroid plus per-point residuals, regressed
    /// in input pixels.
    Affine,
}

/// Scale of the affine head's translation outputs, input pixels per unit.
pub const AFFINE_TRANSLATION_PX: f64 = 8.0;
/// Scale of the affine head's matrix outputs (the change of the 2 × 2 map per unit).
pub const AFFINE_MATRIX_SCALE: f64 = 0.1;
/// Scale of the affine head's per-point residuals, input pixels per unit.
pub const AFFINE_RESIDUAL_PX: f64 = 1.0;

/// Bilinear sampling weights of a `grid × grid` map of patch centres at `points` (input pixels, any
/// count), for input images of `patch · grid` pixels: `points.len() × grid²` row-major, each row the
/// four corner weights of its point (summing to 1; positions outside the grid are clamped to its edge).
pub fn bilinear_weights(points: &[[f32; 2]], grid: usize, patch: usize) -> Vec<f32> {
    let p = grid * grid;
    let mut w = vec![0f32; points.len() * p];
    if grid == 0 {
        return w;
    }
    let top = (grid - 1) as f32;
    // Patch i covers pixels patch·i .. patch·i + patch − 1; its centre is at patch·i + (patch − 1) / 2.
    let half = (patch as f32 - 1.0) / 2.0;
    for (row, q) in points.iter().enumerate() {
        let g = |v: f32| {
            let u = (v - half) / patch.max(1) as f32;
            if u.is_finite() {
                u.clamp(0.0, top)
            } else {
                0.0
            }
        };
        let (u, v) = (g(q[0]), g(q[1]));
        let (x0, y0) = (u.floor() as usize, v.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(grid - 1), (y0 + 1).min(grid - 1));
        let (fx, fy) = (u - x0 as f32, v - y0 as f32);
        let r = &mut w[row * p..(row + 1) * p];
        r[y0 * grid + x0] += (1.0 - fx) * (1.0 - fy);
        r[y0 * grid + x1] += fx * (1.0 - fy);
        r[y1 * grid + x0] += (1.0 - fx) * fy;
        r[y1 * grid + x1] += fx * fy;
    }
    w
}

/// Local features (b, T, N, d): the visual tokens `visual` (b, P = grid², d) sampled bilinearly at
/// `points`, b × T × N positions in input pixels.
pub fn sample_local(
    visual: &Tensor,
    points: &[Vec<Vec<[f32; 2]>>],
    grid: usize,
    patch: usize,
) -> Result<Tensor> {
    let (b, p, d) = visual.dims3()?;
    let t = points.first().map_or(0, Vec::len);
    let n = points.first().and_then(|e| e.first()).map_or(0, Vec::len);
    let mut w = Vec::with_capacity(b * t * n * p);
    for ex in points {
        for step in ex {
            if step.len() != n {
                candle_core::bail!("local features: steps have {} and {n} points", step.len());
            }
            w.extend(bilinear_weights(step, grid, patch));
        }
    }
    if points.len() != b || w.len() != b * t * n * p {
        candle_core::bail!("local features: points do not match the batch of {b} examples");
    }
    let w = Tensor::from_vec(w, (b, t * n, p), visual.device())?;
    w.matmul(&visual.contiguous()?)?.reshape((b, t, n, d))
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

/// Per-point features (b, T, N, 6) from points (b, T, N, 2) in `[-1, 1]` and a point mask (b, N):
/// the point, its offset from its step-0 position and from the set's centroid.
///
/// With `arrow_shift` (b, T, 1, 2), the arrow baseline's displacement of every point from step 0
/// to step t (in the same `[-1, 1]` units), two more features (b, T, N, 8): the point's offset from
/// where the arrow baseline puts it at step t. A point that has drifted from a trusted arrow sees
/// exactly how far, so the next step can take it back; without these features the drift is the
/// difference of two inputs the network would have to learn to subtract at the arrow's own timing.
pub fn point_features(
    points: &Tensor,
    point_mask: &Tensor,
    arrow_shift: Option<&Tensor>,
) -> Result<Tensor> {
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
    match arrow_shift {
        Some(shift) => {
            let from_anchor = from_start.broadcast_sub(&(shift * 4.0)?)?; // (b, T, N, 2)
            Tensor::cat(&[&f, &from_anchor], 3) // (b, T, N, 8)
        }
        None => Ok(f),
    }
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
    /// The per-point head; with `trusted_head`, the one for untrusted arrows.
    head: PointHead,
    /// The per-point head for trusted arrows (with `trusted_head`).
    trusted: Option<PointHead>,
    sem: Linear,
    /// The pooled instruction into every point-set token (with `text_features`).
    text_in: Option<Linear>,
    /// Local features into the set embedding (with `local_features`).
    local_in: Option<Linear>,
    /// The affine head's per-step map (6 values) and per-point residual (2 values).
    affine: Option<(Linear, Linear)>,
}

/// What every point-set token is conditioned on besides `h_mm`.
#[derive(Clone, Copy, Debug)]
pub struct Conditioning<'a> {
    /// The arrow features (b, prompt_features).
    pub prompt: &'a Tensor,
    /// The pooled instruction (b, text_features), needed with `text_features`.
    pub text: Option<&'a Tensor>,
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
            set_in: linear(cfg.point_feature_count(), d, vb.pp("set_in"))?,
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
            head: PointHead::new(&cfg, vb.clone())?,
            trusted: if cfg.trusted_head {
                Some(PointHead::new(&cfg, vb.pp("trusted"))?)
            } else {
                None
            },
            sem: linear(d, cfg.sentence_dim, vb.pp("sem"))?,
            text_in: if cfg.text_features > 0 {
                Some(linear(cfg.text_features, d, vb.pp("text_in"))?)
            } else {
                None
            },
            local_in: if cfg.local_features {
                Some(linear(d, d, vb.pp("local_in"))?)
            } else {
                None
            },
            affine: match cfg.head {
                HeadMode::Classes => None,
                HeadMode::Affine => Some((
                    linear(d, 6, vb.pp("affine_map"))?,
                    linear(d, 2, vb.pp("affine_residual"))?,
                )),
            },
        })
    }

    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// Runs the decoder over the point sets of steps `0..T` (T ≤ H), plus the CLS token when `with_cls`.
    ///
    /// `features` (b, T, N, 6) from [`point_features`], `point_mask` (b, N), `memory` = `h_mm` (b, M, d),
    /// `memory_mask` (b, M) 0/1, `cond` the arrow features and the pooled instruction ([`Conditioning`]),
    /// `local` the points' local features (b, T, N, d) from [`sample_local`] (used with
    /// `local_features`). Returns the output tokens (b, T (+1), d).
    #[allow(clippy::too_many_arguments)]
    pub fn forward(
        &self,
        features: &Tensor,
        point_mask: &Tensor,
        memory: &Tensor,
        memory_mask: &Tensor,
        cond: Conditioning<'_>,
        local: Option<&Tensor>,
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
        let per_point = gelu(&self.point_embedding(features, local)?)?; // (b, T, N, d)
        let pooled = per_point
            .broadcast_mul(&m)?
            .sum(2)?
            .broadcast_div(&m.sum(2)?.clamp(1.0, f64::MAX)?)?; // (b, T, d)
        let mut x = self
            .set_out
            .forward(&pooled)?
            .broadcast_add(&self.pos.narrow(0, 0, t)?)?; // (b, T, d)
        x = self.add_conditioning(x, cond)?;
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
    /// `point_mask` (b, N), `local` (b, 1, N, d) as in [`Self::forward`]. Returns its output token
    /// (b, 1, d), equal to [`Self::forward`]'s.
    pub fn step(
        &self,
        features: &Tensor,
        point_mask: &Tensor,
        cond: Conditioning<'_>,
        local: Option<&Tensor>,
        cache: &mut DecoderCache,
    ) -> Result<Tensor> {
        let features = &features.contiguous()?;
        let (b, _, n, _) = features.dims4()?;
        let t = cache.len;
        if t >= self.cfg.horizon {
            candle_core::bail!("decoder was built for H = {} steps", self.cfg.horizon);
        }
        let m = point_mask.reshape((b, 1, n, 1))?; // (b, 1, N, 1)
        let per_point = gelu(&self.point_embedding(features, local)?)?; // (b, 1, N, d)
        let pooled = per_point
            .broadcast_mul(&m)?
            .sum(2)?
            .broadcast_div(&m.sum(2)?.clamp(1.0, f64::MAX)?)?; // (b, 1, d)
        let mut x = self
            .set_out
            .forward(&pooled)?
            .broadcast_add(&self.pos.narrow(0, t, 1)?)?; // (b, 1, d)
        x = self.add_conditioning(x, cond)?;
        for (layer, lc) in self.layers.iter().zip(cache.layers.iter_mut()) {
            x = layer.step(&x, lc, Some(&cache.memory_mask))?;
        }
        cache.len += 1;
        self.ln.forward(&x)
    }

    /// `x` (b, T, d) plus the projected arrow features (b, prompt_features) and the projected pooled
    /// instruction (b, text_features), each when configured.
    fn add_conditioning(&self, x: Tensor, cond: Conditioning<'_>) -> Result<Tensor> {
        let x = match &self.prompt {
            Some(p) => x.broadcast_add(&p.forward(cond.prompt)?.unsqueeze(1)?)?,
            None => x,
        };
        match (&self.text_in, cond.text) {
            (Some(t), Some(text)) => x.broadcast_add(&t.forward(text)?.unsqueeze(1)?),
            (Some(_), None) => candle_core::bail!("this decoder needs the pooled instruction"),
            (None, _) => Ok(x),
        }
    }

    /// The per-point set embedding (b, T, N, d) before its activation: the point features, plus the
    /// projected local features with `local_features`.
    fn point_embedding(&self, features: &Tensor, local: Option<&Tensor>) -> Result<Tensor> {
        let x = self.set_in.forward(features)?;
        match (&self.local_in, local) {
            (Some(l), Some(local)) => x + l.forward(&local.contiguous()?)?,
            (Some(_), None) => candle_core::bail!("this decoder needs local features"),
            (None, _) => Ok(x),
        }
    }

    /// Per-point flow logits for the next step: `tokens` (b, T, d), `features` (b, T, N, 6), `local`
    /// as in [`Self::forward`] → (b, T, N, bins_x + bins_y) (the first `bins_x` are horizontal classes).
    /// `trusted` (b,) is 1 for the examples whose arrow is trusted: with `trusted_head` their logits
    /// come from the trusted head (ignored without it). A head that no example uses is not run, so
    /// batch-1 inference runs one head.
    pub fn point_logits(
        &self,
        tokens: &Tensor,
        features: &Tensor,
        local: Option<&Tensor>,
        trusted: Option<&Tensor>,
    ) -> Result<Tensor> {
        let (head, flag) = match (&self.trusted, trusted) {
            (Some(head), Some(flag)) => (head, flag),
            (Some(_), None) => candle_core::bail!("this decoder needs the examples' trust flags"),
            (None, _) => return self.head.logits(tokens, features, local), // (b, T, N, K)
        };
        let flags = flag.to_vec1::<f32>()?; // b values, 0 or 1
        if flags.iter().all(|&f| f == 1.0) {
            return head.logits(tokens, features, local);
        }
        let plain = self.head.logits(tokens, features, local)?; // (b, T, N, K)
        if flags.iter().all(|&f| f == 0.0) {
            return Ok(plain);
        }
        let m = flag.reshape((flags.len(), 1, 1, 1))?; // (b, 1, 1, 1)
        let own = head.logits(tokens, features, local)?; // (b, T, N, K)
        own.broadcast_mul(&m)? + plain.broadcast_mul(&(1.0 - &m)?)?
    }

    /// The affine head's displacements to the next step (b, T, N, 2) in input pixels (before the
    /// arrow offset of `arrow_residual`): `tokens` (b, T, d), `features` (b, T, N, 6) of points in
    /// `[-1, 1]` for an input of `input_size` pixels, `local` as in [`Self::forward`]. Fails for a
    /// decoder built with the class head.
    pub fn point_displacements(
        &self,
        tokens: &Tensor,
        features: &Tensor,
        local: Option<&Tensor>,
        input_size: usize,
    ) -> Result<Tensor> {
        let Some((map, residual)) = &self.affine else {
            candle_core::bail!("this decoder has the class head, not the affine head");
        };
        let features = &features.contiguous()?;
        let (b, t, _, _) = features.dims4()?;
        let params = map.forward(&tokens.contiguous()?)?; // (b, T, 6)
        let translation = (params.narrow(2, 0, 2)? * AFFINE_TRANSLATION_PX)?.unsqueeze(2)?; // (b, T, 1, 2)
        let matrix = (params.narrow(2, 2, 4)? * AFFINE_MATRIX_SCALE)?.reshape((b, t, 1, 2, 2))?;
        // Offsets from the centroid in input pixels: `point_features` stores them × 4 in [-1, 1] units.
        let px_per_unit = (input_size.max(2) - 1) as f64 / 2.0;
        let rel = (features.narrow(3, 4, 2)? * (px_per_unit / 4.0))?; // (b, T, N, 2)
        let mapped = matrix
            .broadcast_mul(&rel.unsqueeze(3)?)? // (b, T, N, 2, 2): row i, column j
            .sum(4)?; // (b, T, N, 2)
        let hidden = self.head.hidden(tokens, features, local)?;
        let res = (residual.forward(&hidden)? * AFFINE_RESIDUAL_PX)?; // (b, T, N, 2)
        mapped.broadcast_add(&translation)? + res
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

/// A per-point head: each point's hidden features from its step's token, its own features and (with
/// `local_features`) its local image feature, then its flow classes.
#[derive(Clone, Debug)]
struct PointHead {
    token: Linear,
    point: Linear,
    local: Option<Linear>,
    out: Linear,
}

impl PointHead {
    fn new(cfg: &Config, vb: VarBuilder) -> Result<Self> {
        let d = cfg.d_model;
        Ok(Self {
            token: linear(d, d, vb.pp("head_token"))?,
            point: linear(cfg.point_feature_count(), d, vb.pp("head_point"))?,
            local: if cfg.local_features {
                Some(linear(d, d, vb.pp("local_head"))?)
            } else {
                None
            },
            out: linear(d, cfg.bins_x + cfg.bins_y, vb.pp("head_out"))?,
        })
    }

    /// Hidden features (b, T, N, d) from `tokens` (b, T, d), `features` (b, T, N, F) and `local`
    /// (b, T, N, d, with `local_features`).
    fn hidden(&self, tokens: &Tensor, features: &Tensor, local: Option<&Tensor>) -> Result<Tensor> {
        let (tokens, features) = (&tokens.contiguous()?, &features.contiguous()?);
        let tok = self.token.forward(tokens)?.unsqueeze(2)?; // (b, T, 1, d)
        let mut pt = self.point.forward(features)?; // (b, T, N, d)
        match (&self.local, local) {
            (Some(l), Some(local)) => pt = (pt + l.forward(&local.contiguous()?)?)?,
            (Some(_), None) => candle_core::bail!("this decoder needs local features"),
            (None, _) => {}
        }
        gelu(&pt.broadcast_add(&tok)?) // (b, T, N, d)
    }

    /// Logits (b, T, N, bins_x + bins_y).
    fn logits(&self, tokens: &Tensor, features: &Tensor, local: Option<&Tensor>) -> Result<Tensor> {
        self.out.forward(&self.hidden(tokens, features, local)?)
    }
}
