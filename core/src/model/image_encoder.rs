//! Patch embedding of the image and its visual prompt.
//!
//! `x_img` and `x_vp` (the same image with the arrow drawn on it) are resized to
//! `input_size × input_size` and stacked channel-wise into 6 channels, so the visual token count stays
//! `(input_size / patch)²` (64 at 128 px, patch 16) — the token count is the main cost on a CPU. Without
//! a visual prompt (the `--no-vp` ablation, or no arrow at all) the vp channels repeat the plain image,
//! so the model sees "no arrow" exactly as an image with nothing drawn on it.

use candle_core::{Result, Tensor};
use candle_nn::{layer_norm, linear, LayerNorm, Linear, Module, VarBuilder};
use serde::{Deserialize, Serialize};

use crate::scene::RgbImage;

/// Channels of the fused input: RGB of `x_img` then RGB of `x_vp`.
pub const FUSED_CHANNELS: usize = 6;

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    /// Side of the square model input, pixels.
    pub input_size: usize,
    /// Side of a square patch, pixels.
    pub patch: usize,
    pub d_model: usize,
}

impl Config {
    /// Patches per side.
    pub fn grid(&self) -> usize {
        self.input_size / self.patch
    }

    /// Number of visual tokens P.
    pub fn num_tokens(&self) -> usize {
        self.grid() * self.grid()
    }

    /// Values in one flattened patch: `patch² × 6`.
    pub fn patch_dim(&self) -> usize {
        self.patch * self.patch * FUSED_CHANNELS
    }
}

/// Flattens `img` and `vp` (both `input_size²`) into (P, patch_dim) row-major values, normalised to
/// roughly zero mean and unit spread. Patches are in raster order, values within a patch as (y, x, c).
pub fn patchify(cfg: &Config, img: &RgbImage, vp: &RgbImage) -> Vec<f32> {
    let (g, p) = (cfg.grid(), cfg.patch);
    let mut out = Vec::with_capacity(cfg.num_tokens() * cfg.patch_dim());
    for gy in 0..g {
        for gx in 0..g {
            for y in 0..p {
                for x in 0..p {
                    let (px, py) = ((gx * p + x) as u32, (gy * p + y) as u32);
                    let a = img.get_pixel(px, py).0;
                    let b = vp.get_pixel(px, py).0;
                    for v in a.iter().chain(b.iter()) {
                        out.push((*v as f32 / 255.0 - 0.5) * 4.0);
                    }
                }
            }
        }
    }
    out
}

/// Linear patch embedding plus a learned position per patch.
#[derive(Clone, Debug)]
pub struct ImageEncoder {
    proj: Linear,
    pos: Tensor,
    ln: LayerNorm,
}

impl ImageEncoder {
    pub fn new(cfg: Config, vb: VarBuilder) -> Result<Self> {
        if cfg.patch == 0 || cfg.input_size % cfg.patch != 0 {
            candle_core::bail!("input_size {} is not a multiple of patch {}", cfg.input_size, cfg.patch);
        }
        let pos = vb.get_with_hints(
            (cfg.num_tokens(), cfg.d_model),
            "pos",
            candle_nn::Init::Randn { mean: 0.0, stdev: 0.02 },
        )?;
        Ok(Self {
            proj: linear(cfg.patch_dim(), cfg.d_model, vb.pp("proj"))?,
            pos,
            ln: layer_norm(cfg.d_model, 1e-5, vb.pp("ln"))?,
        })
    }
}

impl Module for ImageEncoder {
    /// `patches` (b, P, patch_dim) -> visual tokens (b, P, d).
    fn forward(&self, patches: &Tensor) -> Result<Tensor> {
        let x = self.proj.forward(patches)?.broadcast_add(&self.pos)?; // (b, P, d)
        self.ln.forward(&x)
    }
}
