//! From episodes and queries to model inputs: resizing into the model's input frame, arrow rendering,
//! patchifying, tokenizing, and the soft class targets of `L_flow`.

use candle_core::{Device, Result, Tensor};

use crate::rng::Rng;
use crate::scene::RgbImage;
use crate::visual_prompt::{render_arrow_with_thickness, Arrow};

use super::config::LilacConfig;
use super::cross_modal_adapter::{prompt_features, PROMPT_FEATURES};
use super::image_encoder::{self, patchify};
use super::loss::two_hot;
use super::text_encoder::{tokenize, TextBatch, TokenizedText};

/// The map between an image's pixels and the square model input (pixel-centre convention).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InputFrame {
    /// `input_size / width`.
    pub scale_x: f64,
    /// `input_size / height`.
    pub scale_y: f64,
}

impl InputFrame {
    pub fn new(width: u32, height: u32, input_size: usize) -> Self {
        Self {
            scale_x: input_size as f64 / width.max(1) as f64,
            scale_y: input_size as f64 / height.max(1) as f64,
        }
    }

    /// Image pixel → input pixel.
    pub fn input_from_image(&self, p: [f64; 2]) -> [f64; 2] {
        [
            (p[0] + 0.5) * self.scale_x - 0.5,
            (p[1] + 0.5) * self.scale_y - 0.5,
        ]
    }

    /// Input pixel → image pixel.
    pub fn image_from_input(&self, p: [f64; 2]) -> [f64; 2] {
        [
            (p[0] + 0.5) / self.scale_x - 0.5,
            (p[1] + 0.5) / self.scale_y - 0.5,
        ]
    }

    /// An arrow in image pixels → input pixels.
    pub fn arrow_to_input(&self, a: &Arrow) -> Arrow {
        Arrow::new(self.input_from_image(a.start), self.input_from_image(a.end))
    }
}

/// `rgb` resized to the square model input (a no-op copy when it already has that size).
pub fn resize_to_input(rgb: &RgbImage, input_size: usize) -> RgbImage {
    crate::scene::resize_square(rgb, input_size as u32)
}

/// One example in the model's input frame.
#[derive(Clone, Debug)]
pub struct Example {
    /// The image resized to `input_size²`.
    pub image: RgbImage,
    pub frame: InputFrame,
    pub text: TokenizedText,
    /// Index of the instruction in the teacher-embedding table.
    pub instruction_index: usize,
    /// The MLLM's arrow, input pixels.
    pub mllm_arrow: Option<Arrow>,
    /// The error-free arrow from the ground truth, input pixels.
    pub oracle_arrow: Option<Arrow>,
    /// Ground truth H × N, input pixels (training) — or only step 0 (inference).
    pub tracks_in: Vec<Vec<[f32; 2]>>,
    /// H × N visibility (all true at inference).
    pub visibility: Vec<Vec<bool>>,
}

impl Example {
    /// Builds an example from an image, its instruction, arrows and tracks (all in image pixels).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        cfg: &LilacConfig,
        rgb: &RgbImage,
        instruction: &str,
        instruction_index: usize,
        mllm_arrow: Option<Arrow>,
        oracle_arrow: Option<Arrow>,
        tracks: &[Vec<[f64; 2]>],
        visibility: Option<&Vec<Vec<bool>>>,
    ) -> Self {
        let size = cfg.image.input_size;
        let frame = InputFrame::new(rgb.width(), rgb.height(), size);
        let tracks_in: Vec<Vec<[f32; 2]>> = tracks
            .iter()
            .map(|step| {
                step.iter()
                    .map(|p| {
                        let q = frame.input_from_image(*p);
                        [q[0] as f32, q[1] as f32]
                    })
                    .collect()
            })
            .collect();
        let visibility = match visibility {
            Some(v) if v.len() == tracks.len() => v.clone(),
            _ => tracks.iter().map(|s| vec![true; s.len()]).collect(),
        };
        Self {
            image: resize_to_input(rgb, size),
            frame,
            text: tokenize(&cfg.text, instruction),
            instruction_index,
            mllm_arrow: mllm_arrow
                .filter(Arrow::is_finite)
                .map(|a| frame.arrow_to_input(&a)),
            oracle_arrow: oracle_arrow
                .filter(Arrow::is_finite)
                .map(|a| frame.arrow_to_input(&a)),
            tracks_in,
            visibility,
        }
    }

    /// Number of points N.
    pub fn num_points(&self) -> usize {
        self.tracks_in.first().map_or(0, Vec::len)
    }
}

/// Which arrow an example is shown with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ArrowChoice {
    None,
    Mllm,
    Oracle,
}

/// The shaft thickness of the arrow drawn into the model input: `input_size / 32` (4 px at 128 px),
/// twice [`crate::visual_prompt::render_arrow`]'s default so the arrow survives 16 px patches clearly.
pub fn model_arrow_thickness_px(input_size: usize) -> f64 {
    (input_size as f64 / 32.0).max(1.0)
}

/// The fused patches (P × patch_dim values) of an example shown with `arrow` (input pixels).
pub fn example_patches(
    cfg: &image_encoder::Config,
    image: &RgbImage,
    arrow: Option<&Arrow>,
) -> Vec<f32> {
    match arrow {
        Some(a) => patchify(
            cfg,
            image,
            &render_arrow_with_thickness(image, a, model_arrow_thickness_px(cfg.input_size)),
        ),
        None => patchify(cfg, image, image),
    }
}

/// Model inputs for a batch of examples.
#[derive(Clone, Debug)]
pub struct Batch {
    /// (b, P, patch_dim)
    pub patches: Tensor,
    /// Arrow features (b, PROMPT_FEATURES), all zero without an arrow; with the trust input one more
    /// column, 1 for a trusted arrow.
    pub prompt: Tensor,
    pub text: TextBatch,
    /// (b, N) 1 for real points (examples with fewer points are padded).
    pub point_mask: Tensor,
    /// Step-0 points, input pixels, b × N (padded with the last real point).
    pub start_in: Vec<Vec<[f32; 2]>>,
    /// Teacher-forcing inputs (b, H, N, 2) in `[-1, 1]` (training only).
    pub points: Option<Tensor>,
    /// Soft targets (b, H-1, N, bins_x), (b, H-1, N, bins_y) and weights (b, H-1, N) (training only).
    pub targets: Option<(Tensor, Tensor, Tensor)>,
    /// Instruction indices, for teacher embeddings.
    pub instruction_indices: Vec<usize>,
    /// Per example and step t → t + 1, the displacement (input pixels) the classes are relative to:
    /// with `arrow_residual` the arrow baseline's step under `arrow_profile` (the arrow's vector
    /// times the progress made in that step), else zero. b × (H − 1).
    pub step_offset_in: Vec<Vec<[f32; 2]>>,
    /// The arrow baseline's displacement from step 0 to each step t, in `[-1, 1]` units
    /// (b, H, 1, 2): the running sum of `step_offset_in`, for the anchor features.
    pub arrow_shift: Tensor,
    /// Per example, whether its classes are anchored to the arrow's position at each step (a
    /// trusted arrow with `arrow_anchor`) rather than relative to the current point.
    pub anchored: Vec<bool>,
    /// (b,) 1 for an example whose arrow is trusted (the error-free arrow in training, an arrow a
    /// person drew or checked in the app), else 0: selects the trusted head with `trusted_head`.
    pub trusted: Tensor,
}

/// The arrow baseline's displacement for each step t → t + 1 (input pixels), the offsets the
/// classes are relative to with `arrow_residual`; zeros without it or without a finite arrow.
pub fn arrow_step_offsets(
    cfg: &LilacConfig,
    arrow: Option<&Arrow>,
    horizon: usize,
) -> Vec<[f32; 2]> {
    let steps = horizon.saturating_sub(1);
    match arrow.filter(|a| cfg.arrow_residual && a.is_finite()) {
        Some(a) => (0..steps)
            .map(|t| {
                let ds = cfg.arrow_profile.progress_at(t + 1, horizon)
                    - cfg.arrow_profile.progress_at(t, horizon);
                [
                    ((a.end[0] - a.start[0]) * ds) as f32,
                    ((a.end[1] - a.start[1]) * ds) as f32,
                ]
            })
            .collect(),
        None => vec![[0.0; 2]; steps],
    }
}

/// Input pixels → `[-1, 1]`.
pub fn normalize_coord(v: f32, input_size: usize) -> f32 {
    v / (input_size.max(2) - 1) as f32 * 2.0 - 1.0
}

/// Builds a batch. With `train`, teacher-forcing inputs (perturbed by `point_noise_px` Gaussian noise
/// for steps ≥ 1) and soft targets relative to those inputs are built too; every example must then
/// have `cfg.decoder.horizon` steps.
pub fn make_batch(
    cfg: &LilacConfig,
    examples: &[&Example],
    arrows: &[ArrowChoice],
    train: bool,
    point_noise_px: f32,
    rng: &mut Rng,
    device: &Device,
) -> Result<Batch> {
    let b = examples.len();
    let icfg = &cfg.image;
    let size = icfg.input_size;
    let mut patches = Vec::with_capacity(b * icfg.num_tokens() * icfg.patch_dim());
    let mut prompt = Vec::with_capacity(b * (PROMPT_FEATURES + 1));
    let mut step_offset_in = Vec::with_capacity(b);
    let mut anchored = Vec::with_capacity(b);
    let mut trusted_flags = Vec::with_capacity(b);
    let horizon = cfg.decoder.horizon;
    for (ex, choice) in examples.iter().zip(arrows) {
        let arrow = match (cfg.use_vp, choice) {
            (false, _) | (_, ArrowChoice::None) => None,
            (true, ArrowChoice::Mllm) => ex.mllm_arrow.as_ref(),
            (true, ArrowChoice::Oracle) => ex.oracle_arrow.as_ref(),
        };
        patches.extend(example_patches(icfg, &ex.image, arrow));
        prompt.extend(prompt_features(arrow, size));
        // Trusted: the error-free arrow (in training) or an arrow a person drew or checked.
        let trusted = arrow.is_some() && *choice == ArrowChoice::Oracle;
        let trust_flag = if trusted { 1f32 } else { 0.0 };
        if cfg.trust_input {
            prompt.push(trust_flag);
        }
        anchored.push(cfg.arrow_anchor && cfg.trust_input && cfg.arrow_residual && trusted);
        trusted_flags.push(trust_flag);
        step_offset_in.push(arrow_step_offsets(cfg, arrow, horizon));
    }
    let mut shift = Vec::with_capacity(b * horizon * 2);
    for offsets in &step_offset_in {
        let mut sum = [0f32; 2];
        for t in 0..horizon {
            shift.extend(sum.map(|v| v * 2.0 / (size.max(2) - 1) as f32));
            if let Some(o) = offsets.get(t) {
                sum = [sum[0] + o[0], sum[1] + o[1]];
            }
        }
    }
    let arrow_shift = Tensor::from_vec(shift, (b, horizon, 1, 2), device)?;
    let prompt_len = PROMPT_FEATURES + usize::from(cfg.trust_input);
    let prompt = Tensor::from_vec(prompt, (b, prompt_len), device)?;
    let patches = Tensor::from_vec(patches, (b, icfg.num_tokens(), icfg.patch_dim()), device)?;
    let texts: Vec<&TokenizedText> = examples.iter().map(|e| &e.text).collect();
    let text = TextBatch::new(&cfg.text, &texts, device)?;
    let n = examples
        .iter()
        .map(|e| e.num_points())
        .max()
        .unwrap_or(0)
        .max(1);
    let mut mask = vec![0f32; b * n];
    let mut start_in = Vec::with_capacity(b);
    for (i, ex) in examples.iter().enumerate() {
        let first = ex.tracks_in.first().cloned().unwrap_or_default();
        let pad = first.last().copied().unwrap_or([size as f32 / 2.0; 2]);
        let mut row = first.clone();
        row.resize(n, pad);
        for m in mask.iter_mut().skip(i * n).take(first.len()) {
            *m = 1.0;
        }
        start_in.push(row);
    }
    let point_mask = Tensor::from_vec(mask.clone(), (b, n), device)?;
    let (mut points, mut targets) = (None, None);
    if train {
        let h = cfg.decoder.horizon;
        let (bx, by) = (cfg.decoder.bins_x, cfg.decoder.bins_y);
        let mut pts = vec![0f32; b * h * n * 2];
        let mut tx = vec![0f32; b * (h - 1) * n * bx];
        let mut ty = vec![0f32; b * (h - 1) * n * by];
        let mut w = vec![0f32; b * (h - 1) * n];
        for (i, ex) in examples.iter().enumerate() {
            let offsets = &step_offset_in[i];
            if ex.tracks_in.len() != h {
                candle_core::bail!(
                    "training example has {} steps, the model expects H = {h}",
                    ex.tracks_in.len()
                );
            }
            let real = ex.num_points();
            // Inputs: ground truth, steps ≥ 1 perturbed.
            let mut inp = vec![[0f32; 2]; h * n];
            for t in 0..h {
                for k in 0..n {
                    let src = ex.tracks_in[t]
                        .get(k.min(real.saturating_sub(1)))
                        .copied()
                        .unwrap_or([0.0; 2]);
                    let noise = if t > 0 && point_noise_px > 0.0 {
                        [
                            rng.normal() as f32 * point_noise_px,
                            rng.normal() as f32 * point_noise_px,
                        ]
                    } else {
                        [0.0, 0.0]
                    };
                    inp[t * n + k] = [src[0] + noise[0], src[1] + noise[1]];
                    let o = ((i * h + t) * n + k) * 2;
                    pts[o] = normalize_coord(inp[t * n + k][0], size);
                    pts[o + 1] = normalize_coord(inp[t * n + k][1], size);
                }
            }
            // With `arrow_anchor` the classes are relative to the arrow baseline's position of the
            // point at step t + 1 (exact start + the arrow's progress), not to the noisy input.
            let mut progress = [0f32; 2];
            for t in 0..h - 1 {
                let offset = offsets.get(t).copied().unwrap_or([0.0; 2]);
                progress = [progress[0] + offset[0], progress[1] + offset[1]];
                for k in 0..real {
                    let next = ex.tracks_in[t + 1][k];
                    let base = if anchored[i] {
                        let s = ex.tracks_in[0][k];
                        [s[0] + progress[0], s[1] + progress[1]]
                    } else {
                        let cur = inp[t * n + k];
                        [cur[0] + offset[0], cur[1] + offset[1]]
                    };
                    let row = (i * (h - 1) + t) * n + k;
                    two_hot(
                        next[0] - base[0] + (bx / 2) as f32,
                        bx,
                        &mut tx[row * bx..(row + 1) * bx],
                    );
                    two_hot(
                        next[1] - base[1] + (by / 2) as f32,
                        by,
                        &mut ty[row * by..(row + 1) * by],
                    );
                    let visible = ex
                        .visibility
                        .get(t + 1)
                        .and_then(|v| v.get(k))
                        .copied()
                        .unwrap_or(true);
                    w[row] = if visible { 1.0 } else { 0.0 };
                }
            }
        }
        points = Some(Tensor::from_vec(pts, (b, h, n, 2), device)?);
        targets = Some((
            Tensor::from_vec(tx, (b, h - 1, n, bx), device)?,
            Tensor::from_vec(ty, (b, h - 1, n, by), device)?,
            Tensor::from_vec(w, (b, h - 1, n), device)?,
        ));
    }
    Ok(Batch {
        patches,
        prompt,
        text,
        point_mask,
        start_in,
        points,
        targets,
        instruction_indices: examples.iter().map(|e| e.instruction_index).collect(),
        step_offset_in,
        arrow_shift,
        anchored,
        trusted: Tensor::from_vec(trusted_flags, b, device)?,
    })
}
