//! Patch embedding of the image and its visual prompt.
//!
//! `x_img` and `x_vp` (the same image with the arrow drawn on it) are resized to
//! `input_size × input_size` and stacked channel-wise into 6 channels, so the visual token count stays
//! `(input_size / patch)²` (64 at 128 px, patch 16) — the token count is the main cost on a CPU. Without
//! a visual prompt (the `--no-vp` ablation, or no arrow at all) the vp channels repeat the plain image,
//! so the model sees "no arrow" exactly as an image with nothing drawn on it.

use candle_core::{Result, Tensor};
use candle_nn::{linear, Linear, Module, VarBuilder};
use serde::{Deserialize, Serialize};

use crate::nn::layer_norm::{layer_norm, LayerNorm};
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

/// Fixed features of each patch centre (P, [`COORD_FEATURES`]): its coordinates in `[-1, 1]` and
/// sines and cosines of them, so tokens carry their position linearly (arrow geometry is easy to read).
pub const COORD_FEATURES: usize = 10;

fn patch_coordinates(cfg: &Config, device: &candle_core::Device) -> Result<Tensor> {
    let g = cfg.grid();
    let mut v = Vec::with_capacity(g * g * COORD_FEATURES);
    for gy in 0..g {
        for gx in 0..g {
            let c = |i: usize| ((i as f64 + 0.5) / g as f64 * 2.0 - 1.0) as f32;
            let (x, y) = (c(gx), c(gy));
            let pi = std::f32::consts::PI;
            v.extend([
                x,
                y,
                (pi * x).sin(),
                (pi * x).cos(),
                (pi * y).sin(),
                (pi * y).cos(),
            ]);
            v.extend([
                (2.0 * pi * x).sin(),
                (2.0 * pi * x).cos(),
                (2.0 * pi * y).sin(),
                (2.0 * pi * y).cos(),
            ]);
        }
    }
    Tensor::from_vec(v, (g * g, COORD_FEATURES), device)
}

/// Linear patch embedding plus a learned position per patch and a projection of its fixed coordinates.
#[derive(Clone, Debug)]
pub struct ImageEncoder {
    proj: Linear,
    pos: Tensor,
    coords: Tensor,
    coord_proj: Linear,
    ln: LayerNorm,
}

impl ImageEncoder {
    pub fn new(cfg: Config, vb: VarBuilder) -> Result<Self> {
        if cfg.patch == 0 || !cfg.input_size.is_multiple_of(cfg.patch) {
            candle_core::bail!(
                "input_size {} is not a multiple of patch {}",
                cfg.input_size,
                cfg.patch
            );
        }
        let pos = vb.get_with_hints(
            (cfg.num_tokens(), cfg.d_model),
            "pos",
            candle_nn::Init::Randn {
                mean: 0.0,
                stdev: 0.02,
            },
        )?;
        Ok(Self {
            proj: linear(cfg.patch_dim(), cfg.d_model, vb.pp("proj"))?,
            pos,
            coords: patch_coordinates(&cfg, vb.device())?,
            coord_proj: linear(COORD_FEATURES, cfg.d_model, vb.pp("coord_proj"))?,
            ln: layer_norm(cfg.d_model, crate::nn::LAYER_NORM_EPS, vb.pp("ln"))?,
        })
    }
}

impl Module for ImageEncoder {
    /// `patches` (b, P, patch_dim) -> visual tokens (b, P, d).
    fn forward(&self, patches: &Tensor) -> Result<Tensor> {
        let pos = (&self.pos + self.coord_proj.forward(&self.coords)?)?; // (P, d)
        let x = self.proj.forward(patches)?.broadcast_add(&pos)?; // (b, P, d)
        self.ln.forward(&x)
    }
}
