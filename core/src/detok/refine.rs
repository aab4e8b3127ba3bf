//! Stage 2 of the de-tokenizer: an autoregressive transformer decoder that refines the coarse poses.
//!
//! Token sequence (length 2H): H flow tokens (per-step statistics of the 2D flow and of the rigid fit)
//! followed by H pose tokens (the coarse pose of step t plus the residual chosen for step t−1). Flow
//! tokens see each other; pose token t sees every flow token and pose tokens ≤ t (a prefix-causal
//! mask). Each layer: masked self-attention, cross-attention to the text and image tokens, feed-forward.
//! The head on pose token t gives the residual of step t: position (cm) and a rotation vector applied
//! to the coarse rotation's motion since step 0. Inference is autoregressive: residual t is fed back
//! into pose token t+1.
//!
//! The layers are [`crate::nn::decoder_layer`]'s, shared with the flow model. Checkpoints written before
//! that name some of their variables differently; [`upgrade_legacy_name`] renames them on load.

use std::collections::HashMap;

use candle_core::{DType, Device, Module, Result, Tensor};
use candle_nn::{embedding, linear, Embedding, Init, Linear, VarBuilder};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::PinholeCamera;
use crate::format::EePose;
use crate::hsr::{isometry_from_pose, pose_from_isometry};
use crate::nn::decoder_layer::{self, DecoderLayer};
use crate::nn::layer_norm::{layer_norm, LayerNorm};
use crate::nn::{LAYER_NORM_EPS, MASKED};
use crate::scene::RgbImage;

use super::coarse::CoarseTrajectory;
use super::encoders::{
    hash_words, image_patches, text_batch, HashedTextEncoder, ImageConfig, PatchImageEncoder,
    TextConfig,
};
use super::DetokError;

/// Features of one flow token.
pub const FLOW_FEATURES: usize = 10;
/// Features of one coarse-pose token: absolute position, displacement since step 0 and the motion's
/// rotation (6-D), the step-0 grasp rotation (6-D), and the lifted points' extent in the grasp frame.
pub const POSE_FEATURES: usize = 24;
/// Residual per step: position (cm, 3, in the coarse step-0 grasp frame) and rotation vector
/// (0.1 rad units, 3, camera frame).
pub const RESIDUAL: usize = 6;
/// Residual units: metres → model units, radians → model units.
pub const POSITION_SCALE: f64 = 100.0;
pub const ROTATION_SCALE: f64 = 10.0;

/// Decoder settings (saved next to the weights as JSON).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RefineConfig {
    pub horizon: usize,
    pub d_model: usize,
    pub heads: usize,
    pub layers: usize,
    pub d_ff: usize,
    pub text: TextConfig,
    pub image: ImageConfig,
}

impl RefineConfig {
    /// Bounds every field that sizes a tensor or divides (patch, heads), far above any real model.
    pub fn validate(&self) -> std::result::Result<(), crate::model::ConfigError> {
        use crate::model::config::check_ranges;
        check_ranges(&[
            ("horizon", self.horizon, 1, 1024),
            ("d_model", self.d_model, 1, 8192),
            ("heads", self.heads, 1, 256),
            ("layers", self.layers, 0, 64),
            ("d_ff", self.d_ff, 1, 1 << 16),
            ("text.buckets", self.text.buckets, 2, 1 << 22),
            ("text.max_words", self.text.max_words, 1, 4096),
            ("text.d_model", self.text.d_model, 1, 8192),
            ("image.input_size", self.image.input_size, 1, 1024),
            ("image.patch", self.image.patch, 1, 512),
            ("image.d_model", self.image.d_model, 1, 8192),
        ])?;
        if !self.d_model.is_multiple_of(self.heads) {
            return Err(crate::model::ConfigError::Heads {
                component: "refine",
                d_model: self.d_model,
                heads: self.heads,
            });
        }
        if !self.image.input_size.is_multiple_of(self.image.patch) {
            return Err(crate::model::ConfigError::Patch {
                input_size: self.image.input_size,
                patch: self.image.patch,
            });
        }
        Ok(())
    }
}

impl Default for RefineConfig {
    fn default() -> Self {
        let d = 64;
        Self {
            horizon: crate::DEFAULT_HORIZON,
            d_model: d,
            heads: 4,
            layers: 2,
            d_ff: 128,
            text: TextConfig {
                buckets: 512,
                max_words: 16,
                d_model: d,
            },
            image: ImageConfig {
                input_size: 32,
                patch: 8,
                d_model: d,
            },
        }
    }
}

/// The refinement decoder with its conditioning encoders.
#[derive(Clone, Debug)]
pub struct RefineDecoder {
    cfg: RefineConfig,
    text: HashedTextEncoder,
    image: PatchImageEncoder,
    flow_in: Linear,
    pose_in: Linear,
    residual_in: Linear,
    steps: Embedding,
    layers: Vec<DecoderLayer>,
    norm: LayerNorm,
    head: Linear,
    mask: Tensor,
}

/// The prefix-causal mask (2H × 2H): flow tokens see all flow tokens; pose token t sees all flow
/// tokens and pose tokens ≤ t.
pub fn prefix_causal_mask(h: usize, device: &Device) -> Result<Tensor> {
    let n = 2 * h;
    let mut m = vec![0f32; n * n];
    for i in 0..n {
        for j in 0..n {
            let allowed = if i < h { j < h } else { j < h || j <= i };
            if !allowed {
                m[i * n + j] = MASKED;
            }
        }
    }
    Tensor::from_vec(m, (n, n), device)
}

impl RefineDecoder {
    pub fn new(cfg: RefineConfig, vb: VarBuilder) -> Result<Self> {
        let d = cfg.d_model;
        let text = HashedTextEncoder::new(cfg.text, vb.pp("text"))?;
        let image = PatchImageEncoder::new(cfg.image, vb.pp("image"))?;
        let flow_in = linear(FLOW_FEATURES, d, vb.pp("flow_in"))?;
        let pose_in = linear(POSE_FEATURES, d, vb.pp("pose_in"))?;
        let residual_in = linear(RESIDUAL, d, vb.pp("residual_in"))?;
        let steps = embedding(2 * cfg.horizon, d, vb.pp("steps"))?;
        let layer_cfg = decoder_layer::Config {
            d_model: d,
            heads: cfg.heads,
            d_ff: cfg.d_ff,
            layer_norm_eps: LAYER_NORM_EPS,
        };
        let layers = (0..cfg.layers)
            .map(|i| DecoderLayer::new(layer_cfg, vb.pp(format!("layers.{i}"))))
            .collect::<Result<Vec<_>>>()?;
        let norm = layer_norm(d, LAYER_NORM_EPS, vb.pp("norm"))?;
        // Zero-initialised head: an untrained decoder returns the coarse poses unchanged.
        let hw = vb
            .pp("head")
            .get_with_hints((RESIDUAL, d), "weight", Init::Const(0.0))?;
        let hb = vb
            .pp("head")
            .get_with_hints(RESIDUAL, "bias", Init::Const(0.0))?;
        let head = Linear::new(hw, Some(hb));
        let mask = prefix_causal_mask(cfg.horizon, vb.device())?;
        Ok(Self {
            cfg,
            text,
            image,
            flow_in,
            pose_in,
            residual_in,
            steps,
            layers,
            norm,
            head,
            mask,
        })
    }

    pub fn config(&self) -> &RefineConfig {
        &self.cfg
    }

    /// `flow`: (b, H, F), `pose`: (b, H, P), `prev_residual`: (b, H, 6) (residual of step t−1 at t),
    /// `text_ids`: (b, L) u32, `patches`: (b, Np, patch_dim) → residuals (b, H, 6).
    pub fn forward(
        &self,
        flow: &Tensor,
        pose: &Tensor,
        prev_residual: &Tensor,
        text_ids: &Tensor,
        patches: &Tensor,
    ) -> Result<Tensor> {
        let h = self.cfg.horizon;
        let memory = Tensor::cat(
            &[self.text.forward(text_ids)?, self.image.forward(patches)?],
            1,
        )?; // (b, M, d)
        let steps = self
            .steps
            .forward(&Tensor::arange(0u32, 2 * h as u32, flow.device())?)?
            .unsqueeze(0)?; // (1, 2H, d)
        let f = self.flow_in.forward(flow)?; // (b, H, d)
        let p = (self.pose_in.forward(pose)? + self.residual_in.forward(prev_residual)?)?; // (b, H, d)
        let mut x = Tensor::cat(&[f, p], 1)?.broadcast_add(&steps)?; // (b, 2H, d)
        for layer in &self.layers {
            // Prefix-causal self-attention; every token sees all of the memory.
            x = layer.forward(&x, Some(&self.mask), &memory, None)?;
        }
        let x = self.norm.forward(&x)?.narrow(1, h, h)?; // (b, H, d)
        self.head.forward(&x)
    }

    /// Loads `path` (safetensors) and its JSON sidecar (`path` with extension `json`); errors name
    /// the file at fault.
    pub fn load(path: &std::path::Path) -> std::result::Result<Self, DetokError> {
        let side = path.with_extension("json");
        let cfg = crate::limits::read_text(&side).map_err(|source| DetokError::Read {
            path: side.clone(),
            source,
        })?;
        // The config first: a corrupt config is named as such even when the weights are bad too.
        let parsed: RefineConfig = serde_json::from_str(&cfg).map_err(|e| DetokError::File {
            path: side.clone(),
            source: Box::new(DetokError::ConfigJson(e)),
        })?;
        parsed.validate().map_err(|e| DetokError::File {
            path: side.clone(),
            source: Box::new(DetokError::BadConfig(e)),
        })?;
        let weights =
            crate::limits::read_capped(path, crate::model::checkpoint::MAX_CHECKPOINT_BYTES)
                .map_err(|source| DetokError::Read {
                    path: path.to_path_buf(),
                    source,
                })?;
        Self::from_bytes(&weights, &cfg).map_err(|e| DetokError::File {
            path: path.to_path_buf(),
            source: Box::new(e),
        })
    }

    /// Loads weights (safetensors bytes) and the JSON config; no filesystem access (wasm-safe).
    /// Checkpoints with the variable names of before the shared layers load too
    /// ([`upgrade_legacy_names`]).
    pub fn from_bytes(
        safetensors: &[u8],
        config_json: &str,
    ) -> std::result::Result<Self, DetokError> {
        let cfg: RefineConfig =
            serde_json::from_str(config_json).map_err(DetokError::ConfigJson)?;
        cfg.validate().map_err(DetokError::BadConfig)?;
        let device = Device::Cpu;
        let tensors = candle_core::safetensors::load_buffer(safetensors, &device)
            .map_err(DetokError::NotSafetensors)?;
        let vb = VarBuilder::from_tensors(upgrade_legacy_names(tensors), DType::F32, &device);
        RefineDecoder::new(cfg, vb).map_err(DetokError::Weights)
    }

    /// Autoregressive refinement of one trajectory.
    pub fn refine(
        &self,
        input: &RefineInput,
        coarse: &[EePose],
    ) -> std::result::Result<Vec<EePose>, DetokError> {
        let h = self.cfg.horizon;
        if input.flow.len() != h || input.pose.len() != h || coarse.len() != h {
            return Err(DetokError::Shape(format!(
                "the refinement decoder was trained for H = {h}, got {} steps",
                coarse.len()
            )));
        }
        let dev = Device::Cpu;
        let flow = Tensor::from_vec(
            input.flow.iter().flatten().copied().collect::<Vec<f32>>(),
            (1, h, FLOW_FEATURES),
            &dev,
        )?;
        let pose = Tensor::from_vec(
            input.pose.iter().flatten().copied().collect::<Vec<f32>>(),
            (1, h, POSE_FEATURES),
            &dev,
        )?;
        let text = text_batch(&self.cfg.text, std::slice::from_ref(&input.text_ids), &dev)?;
        let np = self.cfg.image.num_patches();
        let patches = Tensor::from_vec(
            input.patches.clone(),
            (1, np, self.cfg.image.patch_dim()),
            &dev,
        )?;
        let residuals =
            crate::compute::run_inline(|| self.decode_residuals(&flow, &pose, &text, &patches))?;
        Ok(apply_residuals(coarse, &residuals))
    }

    /// The autoregressive loop of [`Self::refine`]: one residual per step.
    fn decode_residuals(
        &self,
        flow: &Tensor,
        pose: &Tensor,
        text: &Tensor,
        patches: &Tensor,
    ) -> Result<Vec<[f32; RESIDUAL]>> {
        let h = self.cfg.horizon;
        let dev = Device::Cpu;
        let mut residuals = vec![[0f32; RESIDUAL]; h];
        for t in 0..h {
            // Pose token s carries the residual already chosen for step s−1 (none for step 0).
            let mut prev = vec![0f32; h * RESIDUAL];
            for s in 1..=t {
                prev[s * RESIDUAL..(s + 1) * RESIDUAL].copy_from_slice(&residuals[s - 1]);
            }
            let prev = Tensor::from_vec(prev, (1, h, RESIDUAL), &dev)?;
            let out = self.forward(flow, pose, &prev, text, patches)?; // (1, H, 6)
            let row: Vec<f32> = out.narrow(1, t, 1)?.flatten_all()?.to_vec1()?;
            for (k, v) in row.iter().enumerate().take(RESIDUAL) {
                residuals[t][k] = *v;
            }
        }
        Ok(residuals)
    }
}

/// The variables of a decoder layer whose names changed when the refiner's own layers were replaced by
/// [`crate::nn::decoder_layer`] (which kept the flow model's names), as (old, new) name prefixes
/// inside `layers.<i>.`. The arithmetic did not change (same masks, `1/√d_head` scaling, layer-norm
/// eps and GELU), only the names.
pub const LEGACY_LAYER_NAMES: [(&str, &str); 5] = [
    ("norm_self.", "ln_self."),
    ("norm_cross.", "ln_cross."),
    ("norm_ff.", "ln_ff."),
    ("self_attn.o.", "self_attn.out."),
    ("cross_attn.o.", "cross_attn.out."),
];

/// The current name of a variable saved under a legacy name (e.g. `layers.0.self_attn.o.weight` →
/// `layers.0.self_attn.out.weight`), or `None` when `name` is not a legacy name.
pub fn upgrade_legacy_name(name: &str) -> Option<String> {
    let rest = name.strip_prefix("layers.")?;
    let (index, inner) = rest.split_once('.')?;
    if index.is_empty() || !index.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    LEGACY_LAYER_NAMES.iter().find_map(|(old, new)| {
        inner
            .strip_prefix(old)
            .map(|tail| format!("layers.{index}.{new}{tail}"))
    })
}

/// A checkpoint's tensors with legacy names ([`upgrade_legacy_name`]) renamed; others unchanged.
pub fn upgrade_legacy_names(tensors: HashMap<String, Tensor>) -> HashMap<String, Tensor> {
    tensors
        .into_iter()
        .map(|(name, t)| match upgrade_legacy_name(&name) {
            Some(new) => (new, t),
            None => (name, t),
        })
        .collect()
}

/// The shipped checkpoint (`assets/models/detok.safetensors` + `.json`, trained by `lilac train-detok
/// --flow-model` on the bundled flow model's predictions with MLLM and trusted arrows, on the
/// synthetic benchmark; the app's trajectories always come from predicted flow), embedded so the
/// web build needs no filesystem. It is embedded as
/// byte planes (`core/build.rs`, [`crate::byte_planes`]), which compress better in the web
/// download; [`default_weights`] gives the file's exact bytes.
const DEFAULT_WEIGHTS_PLANES: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/detok.safetensors.planes"));
/// Bytes per element of the refiner's weights (f32), the planes of [`DEFAULT_WEIGHTS_PLANES`].
const DEFAULT_WEIGHTS_PLANE_COUNT: usize = 4;

/// The shipped checkpoint's safetensors bytes (joined from its byte planes once).
pub fn default_weights() -> &'static [u8] {
    static WEIGHTS: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    WEIGHTS.get_or_init(|| {
        crate::byte_planes::join_safetensors(DEFAULT_WEIGHTS_PLANES, DEFAULT_WEIGHTS_PLANE_COUNT)
    })
}
pub const DEFAULT_CONFIG: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../assets/models/detok.json"
));

/// The shipped refinement decoder, for predicted flow.
pub fn default_refiner() -> std::result::Result<RefineDecoder, DetokError> {
    RefineDecoder::from_bytes(default_weights(), DEFAULT_CONFIG)
}

/// The decoder trained on ground-truth tracks (`assets/models/detok-ground-truth.safetensors`), for
/// evaluating the de-tokenizer on an episode's own tracks; on predicted flow it does little. Native
/// builds only (the web build converts predicted flow alone and stays within its download budget).
#[cfg(not(target_arch = "wasm32"))]
pub const GROUND_TRUTH_WEIGHTS: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../assets/models/detok-ground-truth.safetensors"
));
#[cfg(not(target_arch = "wasm32"))]
pub const GROUND_TRUTH_CONFIG: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../assets/models/detok-ground-truth.json"
));

/// The shipped decoder for ground-truth tracks ([`GROUND_TRUTH_WEIGHTS`]).
#[cfg(not(target_arch = "wasm32"))]
pub fn ground_truth_refiner() -> std::result::Result<RefineDecoder, DetokError> {
    RefineDecoder::from_bytes(GROUND_TRUTH_WEIGHTS, GROUND_TRUTH_CONFIG)
}

/// What the decoder reads for one trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct RefineInput {
    pub flow: Vec<[f32; FLOW_FEATURES]>,
    pub pose: Vec<[f32; POSE_FEATURES]>,
    pub text_ids: Vec<u32>,
    pub patches: Vec<f32>,
}

fn rot6(r: &UnitQuaternion<f64>) -> [f64; 6] {
    let m = r.to_rotation_matrix();
    let m = m.matrix();
    [
        m[(0, 0)],
        m[(1, 0)],
        m[(2, 0)],
        m[(0, 1)],
        m[(1, 1)],
        m[(2, 1)],
    ]
}

/// Builds the decoder input from the coarse stage, the flow, the instruction and the image.
pub fn refine_input(
    cfg: &RefineConfig,
    coarse: &CoarseTrajectory,
    tracks: &[Vec<[f64; 2]>],
    visibility: Option<&[Vec<bool>]>,
    camera: &PinholeCamera,
    instruction: &str,
    rgb: &RgbImage,
) -> RefineInput {
    let (w, hgt) = (camera.width as f64, camera.height as f64);
    let scale = w.max(hgt);
    let first = tracks.first().cloned().unwrap_or_default();
    let flow = tracks
        .iter()
        .enumerate()
        .map(|(t, step)| {
            let mut n = 0.0;
            let (mut sx, mut sy, mut sxx, mut syy, mut px, mut py) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
            for (k, (u, u0)) in step.iter().zip(&first).enumerate() {
                let vis = visibility
                    .and_then(|v| v.get(t))
                    .and_then(|r| r.get(k))
                    .copied()
                    .unwrap_or(true);
                if !vis {
                    continue;
                }
                let (dx, dy) = ((u[0] - u0[0]) / scale, (u[1] - u0[1]) / scale);
                n += 1.0;
                sx += dx;
                sy += dy;
                sxx += dx * dx;
                syy += dy * dy;
                px += u[0] / w - 0.5;
                py += u[1] / hgt - 0.5;
            }
            let nn: f64 = if n > 0.0 { n } else { 1.0 };
            let (mx, my) = (sx / nn, sy / nn);
            let fit = coarse.fits.get(t);
            let inl = fit.map_or(0.0, |f| {
                f.inlier_count as f64 / f.usable_count.max(1) as f64
            });
            let rms = fit.map_or(0.0, |f| f.rms_px / 5.0);
            [
                (10.0 * mx) as f32,
                (10.0 * my) as f32,
                (10.0 * (sxx / nn - mx * mx).max(0.0).sqrt()) as f32,
                (10.0 * (syy / nn - my * my).max(0.0).sqrt()) as f32,
                (px / nn) as f32,
                (py / nn) as f32,
                (n / step.len().max(1) as f64) as f32,
                inl as f32,
                rms as f32,
                (t as f64 / (tracks.len().max(2) - 1) as f64) as f32,
            ]
        })
        .collect();
    let p0 = coarse
        .poses
        .first()
        .map(isometry_from_pose)
        .unwrap_or_else(Isometry3::identity);
    let g0 = rot6(&p0.rotation);
    // Extent of the lifted points in the step-0 grasp frame (dm).
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for q in coarse.lifted.points_in_camera.iter().flatten() {
        let v = p0.inverse_transform_point(&nalgebra::Point3::new(q[0], q[1], q[2]));
        for k in 0..3 {
            lo[k] = lo[k].min(v[k] * 10.0);
            hi[k] = hi[k].max(v[k] * 10.0);
        }
    }
    let ext: Vec<f64> = lo
        .iter()
        .chain(&hi)
        .map(|v| if v.is_finite() { *v } else { 0.0 })
        .collect();
    let pose = coarse
        .poses
        .iter()
        .map(|p| {
            let t = isometry_from_pose(p);
            let d = (t.translation.vector - p0.translation.vector) * 10.0;
            let r = rot6(&(t.rotation * p0.rotation.inverse()));
            let a = t.translation.vector;
            let mut f = [0f32; POSE_FEATURES];
            let vals = [a.x, a.y, a.z, d.x, d.y, d.z]
                .into_iter()
                .chain(r)
                .chain(g0)
                .chain(ext.iter().copied());
            for (slot, v) in f.iter_mut().zip(vals) {
                *slot = v as f32;
            }
            f
        })
        .collect();
    RefineInput {
        flow,
        pose,
        text_ids: hash_words(&cfg.text, instruction),
        patches: image_patches(&cfg.image, rgb),
    }
}

/// Applies model-unit residuals to coarse poses: `p += R₀ Δp / 100` (R₀ the step-0 grasp rotation),
/// `R = exp(δr / 10) · R`.
pub fn apply_residuals(coarse: &[EePose], residuals: &[[f32; RESIDUAL]]) -> Vec<EePose> {
    let r0 = coarse
        .first()
        .map_or_else(UnitQuaternion::identity, |p| isometry_from_pose(p).rotation);
    coarse
        .iter()
        .zip(residuals)
        .map(|(c, r)| {
            let t = isometry_from_pose(c);
            let dp = r0 * Vector3::new(r[0] as f64, r[1] as f64, r[2] as f64) / POSITION_SCALE;
            let dr = Vector3::new(r[3] as f64, r[4] as f64, r[5] as f64) / ROTATION_SCALE;
            let rot = UnitQuaternion::from_scaled_axis(dr) * t.rotation;
            pose_from_isometry(&Isometry3::from_parts(
                Translation3::from(t.translation.vector + dp),
                rot,
            ))
        })
        .collect()
}

/// The residuals (model units) that turn `coarse` into `truth`: position in full, rotation as the
/// difference of the motions since step 0 (the grasp's roll about the approach axis is a convention).
pub fn target_residuals(coarse: &[EePose], truth: &[EePose]) -> Vec<[f32; RESIDUAL]> {
    let (Some(c0), Some(g0)) = (coarse.first(), truth.first()) else {
        return Vec::new();
    };
    let (c0, g0) = (
        isometry_from_pose(c0).rotation,
        isometry_from_pose(g0).rotation,
    );
    coarse
        .iter()
        .zip(truth)
        .map(|(c, g)| {
            let (c, g) = (isometry_from_pose(c), isometry_from_pose(g));
            let dp = c0.inverse() * (g.translation.vector - c.translation.vector) * POSITION_SCALE;
            let dr = ((g.rotation * g0.inverse()) * (c.rotation * c0.inverse()).inverse())
                .scaled_axis()
                * ROTATION_SCALE;
            [
                dp.x as f32,
                dp.y as f32,
                dp.z as f32,
                dr.x as f32,
                dr.y as f32,
                dr.z as f32,
            ]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_nn::VarMap;

    fn pose(x: f64, yaw: f64) -> EePose {
        pose_from_isometry(&Isometry3::from_parts(
            Translation3::new(x, 0.1, 0.6),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.2, yaw)),
        ))
    }

    #[test]
    fn residuals_round_trip_positions_and_motions() {
        let coarse: Vec<EePose> = (0..8)
            .map(|t| pose(0.01 * t as f64, 0.05 * t as f64))
            .collect();
        let truth: Vec<EePose> = (0..8)
            .map(|t| pose(0.012 * t as f64 + 0.003, 0.06 * t as f64 + 0.4))
            .collect();
        let r = target_residuals(&coarse, &truth);
        let back = apply_residuals(&coarse, &r);
        for t in 0..8 {
            let (a, b) = (isometry_from_pose(&back[t]), isometry_from_pose(&truth[t]));
            assert!((a.translation.vector - b.translation.vector).norm() < 1e-6);
            let e = crate::detok::coarse::relative_rotation_error(&back, &truth, t).unwrap();
            assert!(e < 1e-5, "{e}");
        }
        // Step 0 keeps the coarse grasp orientation (the roll about the approach is a convention).
        assert!(r[0][3..].iter().all(|v| v.abs() < 1e-6));
    }

    #[test]
    fn the_shipped_checkpoint_loads_and_refines() {
        let m = default_refiner().unwrap();
        assert_eq!(m.config().horizon, 8);
        let cfg = *m.config();
        let coarse: Vec<EePose> = (0..8).map(|t| pose(0.01 * t as f64, 0.0)).collect();
        let rgb = RgbImage::from_pixel(64, 64, image::Rgb([200, 40, 40]));
        let input = RefineInput {
            flow: vec![[0.0; FLOW_FEATURES]; 8],
            pose: vec![[0.1; POSE_FEATURES]; 8],
            text_ids: hash_words(&cfg.text, "pick up the red block"),
            patches: image_patches(&cfg.image, &rgb),
        };
        let out = m.refine(&input, &coarse).unwrap();
        // A trained residual: small (centimetres), finite, not zero.
        let moved: f64 = out
            .iter()
            .zip(&coarse)
            .map(|(a, b)| crate::detok::coarse::pose_error(a, b).0)
            .sum();
        assert!(moved > 1e-5 && moved < 0.8, "{moved}");
    }

    #[test]
    fn legacy_names_are_upgraded_and_others_kept() {
        let up = |n: &str| upgrade_legacy_name(n);
        assert_eq!(
            up("layers.0.self_attn.o.weight").as_deref(),
            Some("layers.0.self_attn.out.weight")
        );
        assert_eq!(
            up("layers.12.cross_attn.o.bias").as_deref(),
            Some("layers.12.cross_attn.out.bias")
        );
        assert_eq!(
            up("layers.1.norm_self.weight").as_deref(),
            Some("layers.1.ln_self.weight")
        );
        assert_eq!(
            up("layers.1.norm_cross.bias").as_deref(),
            Some("layers.1.ln_cross.bias")
        );
        assert_eq!(
            up("layers.1.norm_ff.weight").as_deref(),
            Some("layers.1.ln_ff.weight")
        );
        for kept in [
            "layers.0.self_attn.q.weight",
            "layers.0.self_attn.out.weight",
            "layers.0.ln_self.weight",
            "layers.0.ff.up.weight",
            "norm.weight",
            "image.norm.weight",
            "layers.x.norm_self.weight",
            "layers..norm_self.weight",
            "head.weight",
        ] {
            assert_eq!(up(kept), None, "{kept}");
        }
    }

    #[test]
    fn the_embedded_byte_planes_join_to_the_checkpoint_file_exactly() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../assets/models/detok.safetensors"
        );
        let file = std::fs::read(path).unwrap();
        assert_eq!(default_weights(), file.as_slice());
        // The embedded bytes are reordered (else the planes would not be in use).
        assert_ne!(DEFAULT_WEIGHTS_PLANES, file.as_slice());
    }

    #[test]
    fn the_ground_truth_checkpoint_has_legacy_names_and_upgrades_to_exactly_the_decoders_variables()
    {
        let tensors =
            candle_core::safetensors::load_buffer(GROUND_TRUTH_WEIGHTS, &Device::Cpu).unwrap();
        let legacy = tensors
            .keys()
            .filter(|k| upgrade_legacy_name(k).is_some())
            .count();
        let cfg: RefineConfig = serde_json::from_str(GROUND_TRUTH_CONFIG).unwrap();
        // Per layer: 3 layer norms and 2 output projections, weight and bias each.
        assert_eq!(legacy, cfg.layers * 10);
        let mut upgraded: Vec<String> = upgrade_legacy_names(tensors).into_keys().collect();
        upgraded.sort();
        let varmap = VarMap::new();
        RefineDecoder::new(
            cfg,
            VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu),
        )
        .unwrap();
        let mut wanted: Vec<String> = varmap.data().lock().unwrap().keys().cloned().collect();
        wanted.sort();
        assert_eq!(upgraded, wanted);
    }

    #[test]
    fn prefix_causal_mask_lets_poses_see_flow_and_the_past_only() {
        let m: Vec<Vec<f32>> = prefix_causal_mask(3, &Device::Cpu)
            .unwrap()
            .to_vec2()
            .unwrap();
        assert_eq!(m[0][2], 0.0); // flow sees flow
        assert!(m[0][3] < -1e8); // flow does not see poses
        assert_eq!(m[4][0], 0.0); // pose 1 sees flow
        assert_eq!(m[4][3], 0.0); // and pose 0
        assert!(m[4][5] < -1e8); // not pose 2
    }

    #[test]
    fn untrained_decoder_is_the_identity_and_checkpoints_load_from_bytes() {
        let cfg = RefineConfig {
            layers: 1,
            ..Default::default()
        };
        let varmap = VarMap::new();
        let model = RefineDecoder::new(
            cfg,
            VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu),
        )
        .unwrap();
        let coarse: Vec<EePose> = (0..8).map(|t| pose(0.01 * t as f64, 0.0)).collect();
        let rgb = RgbImage::from_pixel(40, 30, image::Rgb([120, 30, 200]));
        let input = RefineInput {
            flow: vec![[0.1; FLOW_FEATURES]; 8],
            pose: vec![[0.2; POSE_FEATURES]; 8],
            text_ids: hash_words(&cfg.text, "pick up the red block"),
            patches: image_patches(&cfg.image, &rgb),
        };
        let out = model.refine(&input, &coarse).unwrap();
        for (a, b) in out.iter().zip(&coarse) {
            let (et, er) = crate::detok::coarse::pose_error(a, b);
            assert!(et < 1e-9 && er < 1e-6);
        }
        // Save, load from bytes, same answer; garbage is a clear error.
        let dir = std::env::temp_dir().join(format!("lilac-detok-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("m.safetensors");
        let cfg_path = crate::detok::train::save_checkpoint(&varmap, &cfg, &path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let json = std::fs::read_to_string(&cfg_path).unwrap();
        let loaded = RefineDecoder::from_bytes(&bytes, &json).unwrap();
        assert_eq!(loaded.refine(&input, &coarse).unwrap(), out);
        let e = RefineDecoder::from_bytes(b"not safetensors", &json).unwrap_err();
        assert!(e.to_string().contains("safetensors"), "{e}");
        assert!(matches!(e, DetokError::NotSafetensors(_)), "{e:?}");
        assert!(std::error::Error::source(&e).is_some());
        let e = RefineDecoder::from_bytes(&bytes, "{").unwrap_err();
        assert!(matches!(e, DetokError::ConfigJson(_)), "{e:?}");
        assert!(e
            .to_string()
            .starts_with("refinement model: refinement config is not valid JSON: "));
        let wrong = serde_json::to_string(&RefineConfig { layers: 3, ..cfg }).unwrap();
        let e = RefineDecoder::from_bytes(&bytes, &wrong).unwrap_err();
        assert!(matches!(e, DetokError::Weights(_)), "{e:?}");
        let short = model.refine(&input, &coarse[..5]).unwrap_err();
        assert!(short.to_string().contains("H = 8"), "{short}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
