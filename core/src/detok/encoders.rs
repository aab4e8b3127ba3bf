//! Cheap conditioning encoders for the refinement decoder: hashed-word text tokens and a tiny patch
//! embedding of the image (plus one pooled token). Kept separate from the flow model's encoders so
//! the de-tokenizer's checkpoint stands alone and stays small.

use candle_core::{Device, Result, Tensor};
use candle_nn::{embedding, linear, Embedding, Linear, Module, VarBuilder};
use serde::{Deserialize, Serialize};

use crate::nn::layer_norm::{layer_norm, LayerNorm};
use crate::scene::RgbImage;

/// Text encoder settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TextConfig {
    /// Hash buckets (id 0 is padding).
    pub buckets: usize,
    pub max_words: usize,
    pub d_model: usize,
}

/// Lower-case words of `text`, hashed (FNV-1a) into `1..buckets`, padded with 0 to `max_words`.
pub fn hash_words(cfg: &TextConfig, text: &str) -> Vec<u32> {
    let mut ids: Vec<u32> = text
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .take(cfg.max_words)
        .map(|w| {
            let mut h: u64 = 0xcbf2_9ce4_8422_2325;
            for b in w.to_lowercase().bytes() {
                h ^= b as u64;
                h = h.wrapping_mul(0x0100_0000_01b3);
            }
            1 + (h % (cfg.buckets.max(2) as u64 - 1)) as u32
        })
        .collect();
    ids.resize(cfg.max_words, 0);
    ids
}

/// Hashed-word embedding plus a learned position per word.
#[derive(Clone, Debug)]
pub struct HashedTextEncoder {
    cfg: TextConfig,
    words: Embedding,
    positions: Embedding,
}

impl HashedTextEncoder {
    pub fn new(cfg: TextConfig, vb: VarBuilder) -> Result<Self> {
        let words = embedding(cfg.buckets, cfg.d_model, vb.pp("words"))?;
        let positions = embedding(cfg.max_words, cfg.d_model, vb.pp("positions"))?;
        Ok(Self {
            cfg,
            words,
            positions,
        })
    }

    /// `ids`: (b, max_words) u32 → (b, max_words, d).
    pub fn forward(&self, ids: &Tensor) -> Result<Tensor> {
        let pos = Tensor::arange(0u32, self.cfg.max_words as u32, ids.device())?;
        let p = self.positions.forward(&pos)?.unsqueeze(0)?; // (1, L, d)
        self.words.forward(ids)?.broadcast_add(&p)
    }
}

/// Image encoder settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImageConfig {
    /// Side of the square input the image is resized to.
    pub input_size: usize,
    pub patch: usize,
    pub d_model: usize,
}

impl ImageConfig {
    pub fn num_patches(&self) -> usize {
        (self.input_size / self.patch).pow(2)
    }

    /// Values of one flattened RGB patch.
    pub fn patch_dim(&self) -> usize {
        self.patch * self.patch * 3
    }
}

/// The image as flattened patches, `(num_patches × patch_dim)` values in 0..1, row-major patches.
pub fn image_patches(cfg: &ImageConfig, rgb: &RgbImage) -> Vec<f32> {
    let s = cfg.input_size as u32;
    let small = crate::scene::resize_square(rgb, s);
    let g = cfg.input_size / cfg.patch;
    let mut out = Vec::with_capacity(cfg.num_patches() * cfg.patch_dim());
    for py in 0..g {
        for px in 0..g {
            for y in 0..cfg.patch {
                for x in 0..cfg.patch {
                    let p =
                        small.get_pixel((px * cfg.patch + x) as u32, (py * cfg.patch + y) as u32);
                    out.extend(p.0.iter().map(|v| *v as f32 / 255.0));
                }
            }
        }
    }
    out
}

/// Linear patch embedding with positions, followed by a pooled (mean) token: P + 1 tokens.
#[derive(Clone, Debug)]
pub struct PatchImageEncoder {
    cfg: ImageConfig,
    proj: Linear,
    positions: Embedding,
    norm: LayerNorm,
}

impl PatchImageEncoder {
    pub fn new(cfg: ImageConfig, vb: VarBuilder) -> Result<Self> {
        let proj = linear(cfg.patch_dim(), cfg.d_model, vb.pp("proj"))?;
        let positions = embedding(cfg.num_patches(), cfg.d_model, vb.pp("positions"))?;
        let norm = layer_norm(cfg.d_model, crate::nn::LAYER_NORM_EPS, vb.pp("norm"))?;
        Ok(Self {
            cfg,
            proj,
            positions,
            norm,
        })
    }

    /// `patches`: (b, P, patch_dim) → (b, P + 1, d).
    pub fn forward(&self, patches: &Tensor) -> Result<Tensor> {
        let pos = Tensor::arange(0u32, self.cfg.num_patches() as u32, patches.device())?;
        let x = self
            .proj
            .forward(patches)?
            .broadcast_add(&self.positions.forward(&pos)?.unsqueeze(0)?)?; // (b, P, d)
        let pooled = x.mean_keepdim(1)?; // (b, 1, d)
        self.norm.forward(&Tensor::cat(&[x, pooled], 1)?)
    }
}

/// Text ids of several instructions as a (b, max_words) tensor.
pub fn text_batch(cfg: &TextConfig, ids: &[Vec<u32>], device: &Device) -> Result<Tensor> {
    let flat: Vec<u32> = ids.iter().flat_map(|v| v.iter().copied()).collect();
    Tensor::from_vec(flat, (ids.len(), cfg.max_words), device)
}
