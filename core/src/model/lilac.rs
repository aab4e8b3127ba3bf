//! The whole LILAC flow generation module and its [`FlowPredictor`].
//!
//! `h_mm = f_cma(x_img, x_inst, x_vp)`, then the semantic alignment decoder generates the flow
//! autoregressively from the given step-0 points: at step t it reads the point sets of steps 0..t and
//! classifies every point's displacement to step t+1 (or, with the affine head, regresses it; see
//! [`super::semantic_alignment_decoder`]). With local features the decoder also gets the visual
//! tokens of `h_mm` sampled at every point's current position.

use candle_core::{DType, Device, Module, Result, Tensor, D};
use candle_nn::VarBuilder;

use crate::flow::{check_query, FlowError, FlowPredictor, FlowQuery, Tracks};
use crate::rng::Rng;

use super::batch::{make_batch, normalize_coord, ArrowChoice, Batch, Example};
use super::config::{DecodeMode, LilacConfig, LOCAL_DECODE_RADIUS};
use super::cross_modal_adapter::CrossModalAdapter;
use super::image_encoder::ImageEncoder;
use super::semantic_alignment_decoder::{
    point_features, sample_local, Conditioning, HeadMode, SemanticAlignmentDecoder,
};
use super::text_encoder::TextEncoder;

/// The outputs used by the training losses.
#[derive(Debug)]
pub struct TrainOutputs {
    /// (b, H-1, N, bins_x) with the class head (None with the affine head).
    pub logits_x: Option<Tensor>,
    /// (b, H-1, N, bins_y) with the class head.
    pub logits_y: Option<Tensor>,
    /// CLS projection (b, 384).
    pub cls_sentence: Tensor,
    /// The text encoder's sentence vector (b, 384).
    pub text_sentence: Tensor,
    /// The affine head's displacements (b, H-1, N, 2) in input pixels (None with the class head, whose
    /// logits are the output).
    pub displacements: Option<Tensor>,
}

/// What [`LilacModel::encode`] gives the decoder.
#[derive(Debug)]
pub struct Encoded {
    /// `h_mm` (b, P+1+L, d).
    pub h_mm: Tensor,
    /// Its 0/1 key mask (b, P+1+L).
    pub mask: Tensor,
    /// The text encoder's sentence vector (b, 384), distilled to the teacher.
    pub sentence: Tensor,
    /// The text encoder's pooled instruction (b, d_text), with `decoder.text_features` only.
    pub text_pooled: Option<Tensor>,
}

/// The LILAC flow model.
#[derive(Clone, Debug)]
pub struct LilacModel {
    cfg: LilacConfig,
    image_encoder: ImageEncoder,
    text_encoder: TextEncoder,
    adapter: CrossModalAdapter,
    decoder: SemanticAlignmentDecoder,
    device: Device,
}

impl LilacModel {
    pub fn new(cfg: LilacConfig, vb: VarBuilder) -> Result<Self> {
        // Wrapped (not `Error::wrap`): the same text, without a backtrace appended to it.
        cfg.validate()
            .map_err(|e| candle_core::Error::Wrapped(Box::new(e)))?;
        Ok(Self {
            image_encoder: ImageEncoder::new(cfg.image, vb.pp("image_encoder"))?,
            text_encoder: TextEncoder::new(cfg.text, vb.pp("text_encoder"))?,
            adapter: CrossModalAdapter::new(cfg.adapter, vb.pp("cross_modal_adapter"))?,
            decoder: SemanticAlignmentDecoder::new(
                cfg.decoder,
                vb.pp("semantic_alignment_decoder"),
            )?,
            device: vb.device().clone(),
            cfg,
        })
    }

    /// A freshly initialised (untrained) model on the CPU, e.g. for benchmarks.
    pub fn fresh(cfg: LilacConfig) -> Result<Self> {
        let varmap = candle_nn::VarMap::new();
        Self::new(
            cfg,
            VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu),
        )
    }

    pub fn config(&self) -> &LilacConfig {
        &self.cfg
    }

    /// Sets the decoding used by [`FlowPredictor::predict`] for every arrow, trusted or not.
    pub fn set_decode(&mut self, mode: DecodeMode) {
        self.cfg.decode = mode;
        self.cfg.decode_trusted = None;
    }

    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Runs the encoders and the cross-modal adapter over a batch.
    pub fn encode(&self, batch: &Batch) -> Result<Encoded> {
        let visual = self.image_encoder.forward(&batch.patches)?; // (b, P, d)
        let (text, pooled, sentence) = self.text_encoder.forward_pooled(&batch.text)?; // (b, L, d), (b, d), (b, 384)
        let (h_mm, mask) = self
            .adapter
            .forward(&visual, &batch.prompt, &text, &batch.text.mask)?;
        Ok(Encoded {
            h_mm,
            mask,
            sentence,
            text_pooled: (self.cfg.decoder.text_features > 0).then_some(pooled),
        })
    }

    /// Teacher-forced forward over a training batch (needs `batch.points`).
    pub fn forward_train(&self, batch: &Batch) -> Result<TrainOutputs> {
        let points = batch
            .points
            .as_ref()
            .ok_or_else(|| candle_core::Error::Msg("batch has no points".into()))?;
        let (_, h, _, _) = points.dims4()?;
        let Encoded {
            h_mm,
            mask: mem_mask,
            sentence: text_sentence,
            text_pooled,
        } = self.encode(batch)?;
        let cond = Conditioning {
            prompt: &batch.prompt,
            text: text_pooled.as_ref(),
        };
        let shift = if self.cfg.decoder.anchor_features {
            Some(batch.arrow_shift.narrow(1, 0, h)?)
        } else {
            None
        };
        let feats = point_features(points, &batch.point_mask, shift.as_ref())?; // (b, H, N, F)
        let local = if self.cfg.decoder.local_features {
            let size = self.cfg.image.input_size;
            let (b, _, n, _) = points.dims4()?;
            let flat = points.flatten_all()?.to_vec1::<f32>()?;
            let px = |v: f32| (v + 1.0) / 2.0 * (size.max(2) - 1) as f32;
            let pts: Vec<Vec<Vec<[f32; 2]>>> = (0..b)
                .map(|i| {
                    (0..h)
                        .map(|t| {
                            (0..n)
                                .map(|k| {
                                    let o = ((i * h + t) * n + k) * 2;
                                    [px(flat[o]), px(flat[o + 1])]
                                })
                                .collect()
                        })
                        .collect()
                })
                .collect();
            Some(self.local_features(&h_mm, &pts)?)
        } else {
            None
        };
        let out = self.decoder.forward(
            &feats,
            &batch.point_mask,
            &h_mm,
            &mem_mask,
            cond,
            local.as_ref(),
            true,
        )?; // (b, H+1, d)
        let steps = out.narrow(1, 0, h - 1)?; // (b, H-1, d)
        let step_feats = feats.narrow(1, 0, h - 1)?;
        let step_local = local.as_ref().map(|l| l.narrow(1, 0, h - 1)).transpose()?;
        let (mut logits_x, mut logits_y, mut displacements) = (None, None, None);
        match self.cfg.decoder.head {
            HeadMode::Classes => {
                let logits = self.decoder.point_logits(
                    &steps,
                    &step_feats,
                    step_local.as_ref(),
                    Some(&batch.trusted),
                )?; // (b, H-1, N, K)
                let (x, y) = self.decoder.split_logits(&logits)?;
                (logits_x, logits_y) = (Some(x), Some(y));
            }
            HeadMode::Affine => {
                displacements = Some(self.decoder.point_displacements(
                    &steps,
                    &step_feats,
                    step_local.as_ref(),
                    self.cfg.image.input_size,
                )?);
            }
        }
        let cls = out.narrow(1, h, 1)?.squeeze(1)?; // (b, d)
        Ok(TrainOutputs {
            logits_x,
            logits_y,
            cls_sentence: self.decoder.sentence(&cls)?,
            text_sentence,
            displacements,
        })
    }

    /// The visual tokens of `h_mm` (b, P+1+L, d) sampled at `points` (b × T × N, input pixels):
    /// (b, T, N, d).
    fn local_features(&self, h_mm: &Tensor, points: &[Vec<Vec<[f32; 2]>>]) -> Result<Tensor> {
        let icfg = &self.cfg.image;
        let visual = h_mm.narrow(1, 0, icfg.num_tokens())?;
        sample_local(&visual, points, icfg.grid(), icfg.patch)
    }

    /// Autoregressive inference for a batch: `steps` steps (including step 0) per example, input pixels,
    /// b × steps × N (padded points included).
    pub fn predict_batch(
        &self,
        batch: &Batch,
        steps: usize,
        mode: DecodeMode,
    ) -> Result<Vec<Vec<Vec<[f32; 2]>>>> {
        let h = self.cfg.decoder.horizon;
        if steps < 1 || steps > h {
            candle_core::bail!("this model predicts up to H = {h} steps, asked for {steps}");
        }
        let size = self.cfg.image.input_size;
        let (bx, by) = (self.cfg.decoder.bins_x, self.cfg.decoder.bins_y);
        let b = batch.start_in.len();
        let n = batch.start_in.first().map_or(0, Vec::len);
        let Encoded {
            h_mm,
            mask: mem_mask,
            text_pooled,
            ..
        } = self.encode(batch)?;
        let cond = Conditioning {
            prompt: &batch.prompt,
            text: text_pooled.as_ref(),
        };
        let mut tracks: Vec<Vec<Vec<[f32; 2]>>> =
            batch.start_in.iter().map(|s| vec![s.clone()]).collect();
        let to_tensor = |rows: &[&Vec<[f32; 2]>]| {
            let flat: Vec<f32> = rows
                .iter()
                .flat_map(|r| {
                    r.iter()
                        .flat_map(|p| [normalize_coord(p[0], size), normalize_coord(p[1], size)])
                })
                .collect();
            Tensor::from_vec(flat, (b, 1, n, 2), &self.device)
        };
        let start = to_tensor(&batch.start_in.iter().collect::<Vec<_>>())?; // (b, 1, N, 2)
        let mut cache = self.decoder.start_incremental(&h_mm, &mem_mask)?;
        for t in 0..steps.saturating_sub(1) {
            // The points at step t, (b, 1, N, 2).
            let current = to_tensor(&tracks.iter().map(|ex| &ex[t]).collect::<Vec<_>>())?;
            // Features need step 0: (b, 2, N, 2); with anchor features, the arrow's shift at
            // steps 0 and t as well.
            let pair = Tensor::cat(&[&start, &current], 1)?;
            let shift = if self.cfg.decoder.anchor_features {
                Some(Tensor::cat(
                    &[
                        &batch.arrow_shift.narrow(1, 0, 1)?,
                        &batch.arrow_shift.narrow(1, t, 1)?,
                    ],
                    1,
                )?) // (b, 2, 1, 2)
            } else {
                None
            };
            let feats =
                point_features(&pair, &batch.point_mask, shift.as_ref())?.narrow(1, 1, 1)?; // (b, 1, N, F)
            let local = if self.cfg.decoder.local_features {
                let pts: Vec<Vec<Vec<[f32; 2]>>> =
                    tracks.iter().map(|ex| vec![ex[t].clone()]).collect();
                Some(self.local_features(&h_mm, &pts)?)
            } else {
                None
            };
            // The step's output token, (b, 1, d).
            let out =
                self.decoder
                    .step(&feats, &batch.point_mask, cond, local.as_ref(), &mut cache)?;
            // Class coordinates (class bins/2 is zero displacement), b × N each.
            let (dx, dy) = match self.cfg.decoder.head {
                HeadMode::Classes => {
                    let logits = self.decoder.point_logits(
                        &out,
                        &feats,
                        local.as_ref(),
                        Some(&batch.trusted),
                    )?; // (b, 1, N, K)
                    let (lx, ly) = self.decoder.split_logits(&logits)?;
                    (
                        decode_classes(&lx.squeeze(1)?, mode)?,
                        decode_classes(&ly.squeeze(1)?, mode)?,
                    )
                }
                HeadMode::Affine => {
                    let d = self
                        .decoder
                        .point_displacements(&out, &feats, local.as_ref(), size)?; // (b, 1, N, 2)
                    let d = d.squeeze(1)?.to_vec3::<f32>()?; // b × N × 2
                    let to_class = |axis: usize, bins: usize| -> Vec<Vec<f32>> {
                        d.iter()
                            .map(|ex| ex.iter().map(|v| v[axis] + (bins / 2) as f32).collect())
                            .collect()
                    };
                    (to_class(0, bx), to_class(1, by))
                }
            };
            for (i, ex) in tracks.iter_mut().enumerate() {
                let offsets = batch.step_offset_in.get(i);
                let offset_at =
                    |s: usize| offsets.and_then(|o| o.get(s)).copied().unwrap_or([0.0; 2]);
                // The reference of the classes: the current point plus the arrow's step, or for an
                // anchored example (a trusted arrow with `arrow_anchor`) the start plus the arrow's
                // progress up to step t + 1.
                let (origin, shift) = if batch.anchored.get(i).copied().unwrap_or(false) {
                    let progress = (0..=t)
                        .map(offset_at)
                        .fold([0f32; 2], |a, o| [a[0] + o[0], a[1] + o[1]]);
                    (0, progress)
                } else {
                    (t, offset_at(t))
                };
                let next = ex[origin]
                    .iter()
                    .enumerate()
                    .map(|(k, p)| {
                        [
                            p[0] + shift[0] + dx[i][k] - (bx / 2) as f32,
                            p[1] + shift[1] + dy[i][k] - (by / 2) as f32,
                        ]
                    })
                    .collect();
                ex.push(next);
            }
        }
        Ok(tracks)
    }
}

/// Class coordinates from logits (b, N, K): b × N.
pub(super) fn decode_classes(logits: &Tensor, mode: DecodeMode) -> Result<Vec<Vec<f32>>> {
    let logits = &logits.contiguous()?;
    match mode {
        DecodeMode::Argmax => {
            let idx = logits.argmax(D::Minus1)?.to_dtype(DType::F32)?; // (b, N)
            idx.to_vec2::<f32>()
        }
        DecodeMode::Expected => {
            let k = logits.dim(D::Minus1)?;
            let p = candle_nn::ops::softmax_last_dim(logits)?; // (b, N, K)
            let classes = Tensor::arange(0f32, k as f32, logits.device())?; // (K,)
            p.broadcast_mul(&classes)?.sum(D::Minus1)?.to_vec2::<f32>() // (b, N)
        }
        DecodeMode::LocalExpected => {
            let p = candle_nn::ops::softmax_last_dim(logits)?.to_vec3::<f32>()?; // b × N × K
            Ok(p.iter()
                .map(|rows| rows.iter().map(|row| local_expectation(row)).collect())
                .collect())
        }
    }
}

/// The expectation of the class within ±[`LOCAL_DECODE_RADIUS`] of the most likely class.
fn local_expectation(p: &[f32]) -> f32 {
    let Some(best) = p
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map(|(k, _)| k)
    else {
        return 0.0;
    };
    let lo = best.saturating_sub(LOCAL_DECODE_RADIUS);
    let hi = (best + LOCAL_DECODE_RADIUS).min(p.len() - 1);
    let (mut mass, mut moment) = (0f64, 0f64);
    for (k, &pk) in p.iter().enumerate().take(hi + 1).skip(lo) {
        mass += pk as f64;
        moment += pk as f64 * k as f64;
    }
    if mass > 0.0 {
        (moment / mass) as f32
    } else {
        best as f32
    }
}

/// Wall time of the parts of one query, milliseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct InferenceProfile {
    /// Resize, arrow rendering, patchify, tokenize.
    pub prepare_ms: f64,
    /// Image and text encoders and the cross-modal adapter.
    pub encode_ms: f64,
    /// Encode plus the autoregressive decode of all steps.
    pub total_model_ms: f64,
}

impl LilacModel {
    fn query_batch(
        &self,
        query: &FlowQuery<'_>,
    ) -> std::result::Result<(Example, Batch), FlowError> {
        let start: crate::flow::Tracks = vec![query.query_points.to_vec()];
        let ex = Example::new(
            &self.cfg,
            query.rgb,
            query.instruction,
            0,
            query.arrow,
            query.arrow,
            &start,
            None,
        );
        // A trusted arrow is shown as the error-free one (the trust input says so, where the model
        // has it); both arrows of the example are the query's.
        let choice = match (query.arrow.is_some(), query.arrow_trusted) {
            (false, _) => ArrowChoice::None,
            (true, true) => ArrowChoice::Oracle,
            (true, false) => ArrowChoice::Mllm,
        };
        let mut rng = Rng::new(0);
        let batch = make_batch(
            &self.cfg,
            &[&ex],
            &[choice],
            false,
            0.0,
            &mut rng,
            &self.device,
        )?;
        Ok((ex, batch))
    }

    /// Times the parts of one query (for `lilac bench infer`).
    pub fn profile(
        &self,
        query: &FlowQuery<'_>,
    ) -> std::result::Result<InferenceProfile, FlowError> {
        check_query(query)?;
        crate::compute::run_inline(|| self.profile_inline(query))
    }

    fn profile_inline(
        &self,
        query: &FlowQuery<'_>,
    ) -> std::result::Result<InferenceProfile, FlowError> {
        let t0 = web_time::Instant::now();
        let (_, batch) = self.query_batch(query)?;
        let prepare_ms = t0.elapsed().as_secs_f64() * 1e3;
        let t1 = web_time::Instant::now();
        let h_mm = self.encode(&batch)?.h_mm;
        h_mm.flatten_all()
            .and_then(|t| t.sum_all())
            .and_then(|t| t.to_scalar::<f32>())?;
        let encode_ms = t1.elapsed().as_secs_f64() * 1e3;
        let t2 = web_time::Instant::now();
        let mode = self
            .cfg
            .decode_for(query.arrow_trusted && query.arrow.is_some());
        self.predict_batch(&batch, query.horizon, mode)?;
        let total_model_ms = t2.elapsed().as_secs_f64() * 1e3;
        Ok(InferenceProfile {
            prepare_ms,
            encode_ms,
            total_model_ms,
        })
    }
}

impl FlowPredictor for LilacModel {
    fn name(&self) -> String {
        "lilac".to_string()
    }

    fn predict(&self, query: &FlowQuery<'_>) -> std::result::Result<Tracks, FlowError> {
        check_query(query)?;
        let (ex, batch) = self.query_batch(query)?;
        let mode = self
            .cfg
            .decode_for(query.arrow_trusted && query.arrow.is_some());
        let pred = crate::compute::run_inline(|| self.predict_batch(&batch, query.horizon, mode))?;
        let n = query.query_points.len();
        let tracks = pred
            .into_iter()
            .next()
            .unwrap_or_default()
            .into_iter()
            .enumerate()
            .map(|(t, step)| {
                if t == 0 {
                    return query.query_points.to_vec();
                }
                step.into_iter()
                    .take(n)
                    .map(|p| ex.frame.image_from_input([p[0] as f64, p[1] as f64]))
                    .collect()
            })
            .collect();
        Ok(tracks)
    }
}
