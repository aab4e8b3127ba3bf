//! Tests of the flow model: shapes, causal masking, learning, checkpoints and resumable training.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};

use super::batch::{make_batch, ArrowChoice, Example};
use super::checkpoint::{self, CheckpointError};
use super::config::{ConfigError, DecodeMode, LilacConfig};
use super::lilac::LilacModel;
use super::semantic_alignment_decoder::{
    self, bilinear_weights, point_features, sample_local, Conditioning, HeadMode,
    SemanticAlignmentDecoder,
};
use super::train::{self, TrainConfig, TrainEvent};
use crate::camera::PinholeCamera;
use crate::flow::{FlowPredictor, FlowQuery};
use crate::format::{DatasetIndex, Episode, PromptRecord};
use crate::rng::Rng;
use crate::scene::RgbImage;
use crate::visual_prompt::{oracle_arrow, Arrow};

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lilac-model-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A 32 px episode: a square at a random place moving left or right by 2 px per step.
fn tiny_episode(i: usize) -> (RgbImage, crate::flow::Tracks, String) {
    let mut rng = Rng::derived(7, i as u64);
    let right = i.is_multiple_of(2);
    let (cx, cy) = (rng.range(12.0, 20.0), rng.range(8.0, 24.0));
    let mut img = RgbImage::from_pixel(32, 32, image::Rgb([40, 40, 40]));
    for y in 0..32u32 {
        for x in 0..32u32 {
            if (x as f64 - cx).abs() < 3.0 && (y as f64 - cy).abs() < 3.0 {
                img.put_pixel(x, y, image::Rgb([220, 30, 30]));
            }
        }
    }
    let step = if right { 1.5 } else { -1.5 };
    let offsets = [[-1.0, -1.0], [1.0, -1.0], [-1.0, 1.0], [1.0, 1.0]];
    let tracks = (0..8)
        .map(|t| {
            offsets
                .iter()
                .map(|o| [cx + o[0] + step * t as f64, cy + o[1]])
                .collect()
        })
        .collect();
    let instruction = if right {
        "move the red block right"
    } else {
        "push the red block to the left"
    };
    (img, tracks, instruction.to_string())
}

fn write_tiny_dataset(root: &Path, n_train: usize, n_val: usize) {
    let mut splits = BTreeMap::new();
    let mut ids_train = Vec::new();
    let mut ids_val = Vec::new();
    for i in 0..n_train + n_val {
        let (img, tracks, instruction) = tiny_episode(i);
        let id = format!("tiny-{i:04}");
        let dir = root.join("episodes").join(&id);
        std::fs::create_dir_all(&dir).unwrap();
        img.save(dir.join("rgb.png")).unwrap();
        let arrow = oracle_arrow(&tracks).unwrap();
        // Built from JSON so fields other parts of the project add stay optional here.
        let ep: Episode = serde_json::from_value(serde_json::json!({
            "format": "robot-flow-episode",
            "version": 1,
            "id": id,
            "source": "test",
            "instruction": instruction,
            "image": "rgb.png",
            "camera": PinholeCamera::centred(32, 32, 30.0),
            "tracks": tracks,
            "visual_prompt": PromptRecord { start: arrow.start, end: arrow.end, source: "test".into() },
            "visual_prompt_error": "ok",
        }))
        .unwrap();
        ep.write(&dir).unwrap();
        if i < n_train {
            ids_train.push(id)
        } else {
            ids_val.push(id)
        }
    }
    splits.insert("train".to_string(), ids_train);
    splits.insert("val".to_string(), ids_val);
    let index = DatasetIndex {
        format: "robot-flow".into(),
        version: 1,
        horizon: 8,
        splits,
    };
    crate::format::Dataset::write_index(root, &index).unwrap();
}

fn tiny_examples(cfg: &LilacConfig, n: usize) -> Vec<Example> {
    (0..n)
        .map(|i| {
            let (img, tracks, instr) = tiny_episode(i);
            let arrow = oracle_arrow(&tracks);
            Example::new(cfg, &img, &instr, i % 2, arrow, arrow, &tracks, None)
        })
        .collect()
}

fn tiny_model() -> (VarMap, LilacModel) {
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let model = LilacModel::new(LilacConfig::tiny(), vb).unwrap();
    (varmap, model)
}

fn fake_teacher(sentences: &[String]) -> Result<Vec<Vec<f32>>, String> {
    Ok(sentences
        .iter()
        .map(|s| {
            let mut rng = Rng::new(s.len() as u64 * 31 + s.bytes().map(u64::from).sum::<u64>());
            let v: Vec<f32> = (0..384).map(|_| rng.normal() as f32).collect();
            let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
            v.into_iter().map(|x| x / n).collect()
        })
        .collect())
}

#[test]
fn forward_train_shapes() {
    let (_, model) = tiny_model();
    let cfg = model.config().clone();
    let exs = tiny_examples(&cfg, 3);
    let refs: Vec<&Example> = exs.iter().collect();
    let mut rng = Rng::new(1);
    let batch = make_batch(
        &cfg,
        &refs,
        &[ArrowChoice::Oracle; 3],
        true,
        0.5,
        &mut rng,
        &Device::Cpu,
    )
    .unwrap();
    assert_eq!(batch.patches.dims3().unwrap(), (3, 16, 8 * 8 * 6));
    let out = model.forward_train(&batch).unwrap();
    assert_eq!(
        out.logits_x.as_ref().unwrap().dims4().unwrap(),
        (3, 7, 4, 32)
    );
    assert_eq!(
        out.logits_y.as_ref().unwrap().dims4().unwrap(),
        (3, 7, 4, 32)
    );
    assert!(out.displacements.is_none());
    assert_eq!(out.cls_sentence.dims2().unwrap(), (3, 384));
    assert_eq!(out.text_sentence.dims2().unwrap(), (3, 384));
    let (tx, _, w) = batch.targets.as_ref().unwrap();
    assert_eq!(tx.dims4().unwrap(), (3, 7, 4, 32));
    let sums = tx
        .sum(3)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    assert!(sums.iter().all(|s| (s - 1.0).abs() < 1e-5));
    assert_eq!(
        w.sum_all().unwrap().to_scalar::<f32>().unwrap(),
        3.0 * 7.0 * 4.0
    );
}

#[test]
fn decoder_is_causal() {
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let cfg = LilacConfig::tiny().decoder;
    let dec = SemanticAlignmentDecoder::new(cfg, vb).unwrap();
    let dev = Device::Cpu;
    let points = Tensor::randn(0f32, 0.5, (2, 5, 4, 2), &dev).unwrap();
    let mask = Tensor::ones((2, 4), DType::F32, &dev).unwrap();
    let memory = Tensor::randn(0f32, 1.0, (2, 6, cfg.d_model), &dev).unwrap();
    let mem_mask = Tensor::ones((2, 6), DType::F32, &dev).unwrap();
    let prompt = Tensor::randn(0f32, 1.0, (2, cfg.prompt_features), &dev).unwrap();
    let run = |p: &Tensor| {
        let f = point_features(p, &mask, None).unwrap();
        let cond = Conditioning {
            prompt: &prompt,
            text: None,
        };
        dec.forward(&f, &mask, &memory, &mem_mask, cond, None, true)
            .unwrap()
    };
    let a = run(&points);
    // Change only the last step's points (step 0 stays, so displacement features of earlier steps stay).
    let changed = Tensor::cat(
        &[
            &points.narrow(1, 0, 4).unwrap(),
            &(points.narrow(1, 4, 1).unwrap() + 0.7).unwrap(),
        ],
        1,
    )
    .unwrap();
    let b = run(&changed);
    let diff = (&a - &b).unwrap().abs().unwrap();
    let early = diff
        .narrow(1, 0, 4)
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    let late = diff
        .narrow(1, 4, 2)
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    assert!(early < 1e-5, "earlier outputs changed by {early}");
    assert!(
        late > 1e-3,
        "the changed token (and the CLS after it) must change, got {late}"
    );
}

#[test]
fn training_reduces_loss_resumes_and_checkpoints_round_trip() {
    let root = temp_dir("train");
    let data = root.join("data");
    write_tiny_dataset(&data, 8, 4);
    let out = root.join("ckpt").join("tiny.safetensors");
    std::fs::create_dir_all(out.parent().unwrap()).unwrap();
    let mut cfg = TrainConfig::new(LilacConfig::tiny());
    cfg.epochs = 10;
    cfg.batch_size = 4;
    cfg.lr = 1e-2;
    cfg.point_noise_px = 0.0;
    cfg.warmup_steps = 2;
    let mut losses = Vec::new();
    let stop_after = 3usize;
    // First run: stop after 3 epochs by asking for only 3.
    let mut first = cfg.clone();
    first.epochs = stop_after;
    let rep = train::train(&data, &out, &first, &mut fake_teacher, &mut |e| {
        if let TrainEvent::Step { losses: l, .. } = e {
            losses.push(l.flow)
        }
    })
    .unwrap();
    assert_eq!(rep.epochs_done, 3);
    // Resume to 10 epochs: continues at epoch 3.
    let mut started_at = None;
    let rep = train::train(&data, &out, &cfg, &mut fake_teacher, &mut |e| match e {
        TrainEvent::Started { start_epoch, .. } => started_at = Some(start_epoch),
        TrainEvent::Step { losses: l, .. } => losses.push(l.flow),
        _ => {}
    })
    .unwrap();
    assert_eq!(started_at, Some(stop_after));
    assert_eq!(rep.epochs_done, 10);
    assert_eq!(rep.history.len(), 10);
    assert_eq!(losses.len(), 20);
    let head: f64 = losses[..2].iter().sum::<f64>() / 2.0;
    let tail: f64 = losses[18..].iter().sum::<f64>() / 2.0;
    assert!(
        tail < 0.7 * head,
        "flow loss did not fall: {head} -> {tail}"
    );
    assert!(train::state_dir(&out).join("teacher_cache.json").is_file());

    // The best checkpoint loads, from a path and from bytes, and predicts identically.
    let a = LilacModel::load(&out).unwrap();
    let b = LilacModel::from_bytes(&std::fs::read(&out).unwrap()).unwrap();
    let (img, tracks, instr) = tiny_episode(1);
    let cam = PinholeCamera::centred(32, 32, 30.0);
    let q = FlowQuery {
        rgb: &img,
        camera: &cam,
        instruction: &instr,
        arrow: oracle_arrow(&tracks),
        query_points: &tracks[0],
        horizon: 8,
        arrow_trusted: false,
    };
    let pa = a.predict(&q).unwrap();
    let pb = b.predict(&q).unwrap();
    assert_eq!(pa, pb);
    assert_eq!(pa.len(), 8);
    assert_eq!(pa[0], tracks[0]);
    assert!(pa
        .iter()
        .flatten()
        .all(|p| p[0].is_finite() && p[1].is_finite()));
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn checkpoint_round_trip_gives_identical_predictions_at_any_image_size() {
    let root = temp_dir("ckpt");
    let (varmap, model) = tiny_model();
    let path = root.join("m.safetensors");
    checkpoint::save(&varmap, model.config(), &path).unwrap();
    assert!(path.with_extension("json").is_file());
    let loaded = LilacModel::from_bytes(&std::fs::read(&path).unwrap()).unwrap();
    // A 64×48 image: resized to the 32 px input, coordinates mapped back.
    let img = RgbImage::from_pixel(64, 48, image::Rgb([10, 200, 30]));
    let cam = PinholeCamera::centred(64, 48, 50.0);
    let pts = [[10.0, 10.0], [40.0, 30.0], [63.0, 47.0]];
    for arrow in [None, Some(Arrow::new([10.0, 10.0], [40.0, 20.0]))] {
        let q = FlowQuery {
            rgb: &img,
            camera: &cam,
            instruction: "move it",
            arrow,
            query_points: &pts,
            horizon: 5,
            arrow_trusted: false,
        };
        let a = model.predict(&q).unwrap();
        let b = loaded.predict(&q).unwrap();
        // The model built on variables takes the differentiable layer norm and softmax
        // (`nn::layer_norm`), the loaded one the fused kernels: the same arithmetic summed in
        // another order, so equal to float rounding.
        let worst = a
            .iter()
            .flatten()
            .zip(b.iter().flatten())
            .map(|(p, q)| (p[0] - q[0]).abs().max((p[1] - q[1]).abs()))
            .fold(0.0, f64::max);
        assert!(
            worst < 1e-3,
            "predictions differ by {worst} px after the round trip"
        );
        assert_eq!(a.len(), 5);
        assert_eq!(b.len(), 5);
        assert!(a.iter().all(|s| s.len() == 3));
    }
    let mut m2 = loaded.clone();
    m2.set_decode(DecodeMode::Argmax);
    let q = FlowQuery {
        rgb: &img,
        camera: &cam,
        instruction: "",
        arrow: None,
        query_points: &pts,
        horizon: 8,
        arrow_trusted: false,
    };
    assert_eq!(m2.predict(&q).unwrap().len(), 8);
    let too_long = FlowQuery { horizon: 9, ..q };
    assert!(m2.predict(&too_long).is_err());
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn wrong_or_truncated_checkpoints_give_clear_errors() {
    let root = temp_dir("bad");
    let (varmap, model) = tiny_model();
    let path = root.join("m.safetensors");
    checkpoint::save(&varmap, model.config(), &path).unwrap();
    let bytes = std::fs::read(&path).unwrap();

    let truncated = LilacModel::from_bytes(&bytes[..bytes.len() / 2]).unwrap_err();
    assert!(
        matches!(truncated, CheckpointError::NotSafetensors(_)),
        "{truncated}"
    );
    let garbage = LilacModel::from_bytes(b"definitely not a checkpoint").unwrap_err();
    assert!(
        matches!(garbage, CheckpointError::NotSafetensors(_)),
        "{garbage}"
    );

    // A safetensors file that is not a LILAC checkpoint.
    let other = root.join("other.safetensors");
    let t = Tensor::zeros((2, 2), DType::F32, &Device::Cpu).unwrap();
    candle_core::safetensors::save(
        &std::collections::HashMap::from([("x".to_string(), t)]),
        &other,
    )
    .unwrap();
    let e = LilacModel::load(&other).unwrap_err();
    assert!(
        e.to_string().contains("other.safetensors")
            && e.to_string().contains("not a LILAC checkpoint"),
        "{e}"
    );

    // Weights that do not fit the config (a bigger preset's config with tiny weights).
    let mut tensors = checkpoint::checkpoint_tensors(&varmap, model.config()).unwrap();
    let mut cfg = LilacConfig::tiny();
    cfg.image.d_model = 32;
    cfg.text.d_model = 32;
    cfg.adapter.d_model = 32;
    cfg.decoder.d_model = 32;
    let json = serde_json::to_vec(&cfg).unwrap();
    let n = json.len();
    tensors.insert(
        checkpoint::CONFIG_TENSOR.into(),
        Tensor::from_vec(json, n, &Device::Cpu).unwrap(),
    );
    let wrong = root.join("wrong.safetensors");
    candle_core::safetensors::save(&tensors, &wrong).unwrap();
    let e = LilacModel::load(&wrong).unwrap_err();
    assert!(e.to_string().contains("do not fit its config"), "{e}");

    // A config whose parts disagree: the error keeps the typed cause and the message.
    let mut cfg = LilacConfig::tiny();
    cfg.decoder.heads = 3;
    let json = serde_json::to_vec(&cfg).unwrap();
    let n = json.len();
    tensors.insert(
        checkpoint::CONFIG_TENSOR.into(),
        Tensor::from_vec(json, n, &Device::Cpu).unwrap(),
    );
    let invalid = root.join("invalid.safetensors");
    candle_core::safetensors::save(&tensors, &invalid).unwrap();
    let e = LilacModel::from_bytes(&std::fs::read(&invalid).unwrap()).unwrap_err();
    assert!(
        matches!(
            e,
            CheckpointError::InvalidConfig(ConfigError::Heads {
                component: "decoder",
                heads: 3,
                ..
            })
        ),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        "the checkpoint's config is invalid: decoder: d_model 16 is not divisible by 3 heads"
    );
    assert!(std::error::Error::source(&e).is_some());
    // Building a model from it fails with the same text (and no backtrace appended).
    let e = LilacModel::fresh(cfg).unwrap_err();
    assert_eq!(
        e.to_string(),
        "decoder: d_model 16 is not divisible by 3 heads"
    );

    let missing = LilacModel::load(&root.join("nope.safetensors")).unwrap_err();
    assert!(
        missing.to_string().contains("nope.safetensors"),
        "{missing}"
    );
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn incremental_decoding_equals_the_full_decoder() {
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let tiny = LilacConfig::tiny();
    // With the pooled instruction as well, so both conditioning paths are checked.
    let cfg = semantic_alignment_decoder::Config {
        text_features: tiny.text.d_model,
        ..tiny.decoder
    };
    let dec = SemanticAlignmentDecoder::new(cfg, vb).unwrap();
    let dev = Device::Cpu;
    let points = Tensor::randn(0f32, 0.5, (2, 5, 4, 2), &dev).unwrap();
    let mask = Tensor::new(&[[1f32, 1.0, 1.0, 0.0], [1.0, 1.0, 1.0, 1.0]], &dev).unwrap();
    let memory = Tensor::randn(0f32, 1.0, (2, 6, cfg.d_model), &dev).unwrap();
    let mem_mask = Tensor::new(&[[1f32, 1.0, 1.0, 1.0, 0.0, 0.0], [1.0; 6]], &dev).unwrap();
    let prompt = Tensor::randn(0f32, 1.0, (2, cfg.prompt_features), &dev).unwrap();
    let text = Tensor::randn(0f32, 1.0, (2, cfg.text_features), &dev).unwrap();
    let cond = Conditioning {
        prompt: &prompt,
        text: Some(&text),
    };
    let feats = point_features(&points, &mask, None).unwrap();
    let full = dec
        .forward(&feats, &mask, &memory, &mem_mask, cond, None, false)
        .unwrap(); // (2, 5, d)
    let without_text = Conditioning { text: None, ..cond };
    assert!(
        dec.forward(&feats, &mask, &memory, &mem_mask, without_text, None, false)
            .is_err(),
        "a decoder built with text_features needs the pooled instruction"
    );
    let mut cache = dec.start_incremental(&memory, &mem_mask).unwrap();
    for t in 0..5 {
        let out = dec
            .step(
                &feats.narrow(1, t, 1).unwrap(),
                &mask,
                cond,
                None,
                &mut cache,
            )
            .unwrap();
        let diff = (out - full.narrow(1, t, 1).unwrap())
            .unwrap()
            .abs()
            .unwrap()
            .max_all()
            .unwrap();
        let diff = diff.to_scalar::<f32>().unwrap();
        assert!(diff < 1e-4, "step {t}: incremental differs by {diff}");
    }
}

#[test]
fn f16_conversion_halves_the_file_and_predicts_nearly_the_same() {
    let root = temp_dir("f16");
    let (varmap, model) = tiny_model();
    let path = root.join("m.safetensors");
    checkpoint::save(&varmap, model.config(), &path).unwrap();
    let half = root.join("m-f16.safetensors");
    checkpoint::convert(&path, &half, DType::F16).unwrap();
    let (full_len, half_len) = (
        std::fs::metadata(&path).unwrap().len(),
        std::fs::metadata(&half).unwrap().len(),
    );
    assert!(half_len * 10 < full_len * 6, "{full_len} -> {half_len}");
    // The shipped copy leaves out the layers only training uses, and loads without them.
    let tensors = candle_core::safetensors::load(&half, &Device::Cpu).unwrap();
    for (name, _) in checkpoint::training_only_tensors(model.config()) {
        assert!(!tensors.contains_key(&name), "{name} is shipped");
    }
    let loaded = LilacModel::load(&half).unwrap();
    let (img, tracks, instr) = tiny_episode(3);
    let cam = PinholeCamera::centred(32, 32, 30.0);
    let q = FlowQuery {
        rgb: &img,
        camera: &cam,
        instruction: &instr,
        arrow: oracle_arrow(&tracks),
        query_points: &tracks[0],
        horizon: 8,
        arrow_trusted: false,
    };
    let (a, b) = (model.predict(&q).unwrap(), loaded.predict(&q).unwrap());
    let mut diffs: Vec<f64> = a
        .iter()
        .flatten()
        .zip(b.iter().flatten())
        .map(|(p, q)| (p[0] - q[0]).abs().max((p[1] - q[1]).abs()))
        .collect();
    diffs.sort_by(f64::total_cmp);
    // The model is randomly initialised: f16 rounding may now and then tip one point's most likely
    // class at one step (about a pixel, carried to its later steps), so the check is on the bulk,
    // which a broken conversion would move.
    let median = diffs[diffs.len() / 2];
    let within = diffs.iter().filter(|d| **d < 0.5).count() as f64 / diffs.len() as f64;
    eprintln!(
        "f16 vs f32: median {median:.4} px, {:.1} % within 0.5 px",
        100.0 * within
    );
    assert!(
        median < 0.2,
        "f16 predictions differ by {median} px (median)"
    );
    assert!(
        within >= 0.9,
        "only {within} of the f16 positions within 0.5 px"
    );
    let _ = std::fs::remove_dir_all(&root);
}

/// Targets of a batch, as the expected class (the coordinate) per step and point: (b, H-1, N) each.
/// A training batch of one "push" example whose MLLM and error-free arrows are both `arrow`, shown
/// as `choice`, with `noise_px` of teacher-forcing noise.
fn push_batch(
    cfg: &LilacConfig,
    img: &RgbImage,
    tracks: &crate::flow::Tracks,
    arrow: Arrow,
    choice: ArrowChoice,
    noise_px: f32,
) -> super::batch::Batch {
    let ex = Example::new(cfg, img, "push", 0, Some(arrow), Some(arrow), tracks, None);
    let mut rng = Rng::new(3);
    make_batch(
        cfg,
        &[&ex],
        &[choice],
        true,
        noise_px,
        &mut rng,
        &Device::Cpu,
    )
    .unwrap()
}

fn target_classes(batch: &super::batch::Batch) -> (Vec<f32>, Vec<f32>) {
    let (tx, ty, _) = batch.targets.as_ref().unwrap();
    let expect = |t: &Tensor| {
        let k = t.dim(3).unwrap();
        let classes = Tensor::arange(0f32, k as f32, &Device::Cpu).unwrap();
        t.broadcast_mul(&classes)
            .unwrap()
            .sum(3)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
    };
    (expect(tx), expect(ty))
}

#[test]
fn arrow_residual_targets_are_zero_when_the_tracks_follow_the_arrow() {
    let mut cfg = LilacConfig::tiny();
    let size = cfg.image.input_size;
    let h = cfg.decoder.horizon;
    let (bx, by) = (cfg.decoder.bins_x as f32, cfg.decoder.bins_y as f32);
    // Image = model input size, so pixels need no scaling; every point moves (0.5, -0.25) px a step.
    let img = RgbImage::new(size as u32, size as u32);
    let start: Vec<[f64; 2]> = (0..5).map(|k| [8.0 + k as f64, 12.0]).collect();
    let tracks: crate::flow::Tracks = (0..h)
        .map(|t| {
            start
                .iter()
                .map(|p| [p[0] + 0.5 * t as f64, p[1] - 0.25 * t as f64])
                .collect()
        })
        .collect();
    let arrow = Arrow::new(
        [10.0, 12.0],
        [10.0 + 0.5 * (h - 1) as f64, 12.0 - 0.25 * (h - 1) as f64],
    );
    for residual in [false, true] {
        cfg.arrow_residual = residual;
        let batch = push_batch(&cfg, &img, &tracks, arrow, ArrowChoice::Oracle, 0.0);
        let (cx, cy) = target_classes(&batch);
        let (want_x, want_y) = if residual {
            (bx / 2.0, by / 2.0)
        } else {
            (bx / 2.0 + 0.5, by / 2.0 - 0.25)
        };
        assert!(
            cx.iter().all(|c| (c - want_x).abs() < 1e-4),
            "{residual}: {cx:?}"
        );
        assert!(
            cy.iter().all(|c| (c - want_y).abs() < 1e-4),
            "{residual}: {cy:?}"
        );
        // Inference adds the same offset back to the decoded classes.
        let want = if residual { [0.5, -0.25] } else { [0.0, 0.0] };
        assert_eq!(batch.step_offset_in[0], vec![want; h - 1]);
    }
}

#[test]
fn anchored_targets_are_relative_to_the_arrows_position_and_ignore_the_input_noise() {
    let mut cfg = LilacConfig::tiny();
    cfg.arrow_residual = true;
    cfg.set_trust_input(true);
    cfg.arrow_anchor = true;
    assert_eq!(cfg.validate(), Ok(()));
    let size = cfg.image.input_size;
    let h = cfg.decoder.horizon;
    let (bx, by) = (cfg.decoder.bins_x as f32, cfg.decoder.bins_y as f32);
    let img = RgbImage::new(size as u32, size as u32);
    // The tracks follow the arrow at constant speed, then stop 1 px right of its end at the last step.
    let start: Vec<[f64; 2]> = (0..5).map(|k| [8.0 + k as f64, 12.0]).collect();
    let tracks: crate::flow::Tracks = (0..h)
        .map(|t| {
            let extra = if t == h - 1 { 1.0 } else { 0.0 };
            start
                .iter()
                .map(|p| [p[0] + 0.5 * t as f64 + extra, p[1] - 0.25 * t as f64])
                .collect()
        })
        .collect();
    let arrow = Arrow::new(
        [10.0, 12.0],
        [10.0 + 0.5 * (h - 1) as f64, 12.0 - 0.25 * (h - 1) as f64],
    );
    // Anchored: the trusted (oracle) arrow; the MLLM's arrow keeps step-relative classes.
    let targets = |choice: ArrowChoice, noise_px: f32| {
        let batch = push_batch(&cfg, &img, &tracks, arrow, choice, noise_px);
        assert_eq!(batch.anchored, vec![choice == ArrowChoice::Oracle]);
        target_classes(&batch)
    };
    let n = 5;
    for noise_px in [0.0, 2.0] {
        let (cx, cy) = targets(ArrowChoice::Oracle, noise_px);
        for (i, (x, y)) in cx.iter().zip(&cy).enumerate() {
            let last = i / n == h - 2;
            let want_x = bx / 2.0 + if last { 1.0 } else { 0.0 };
            assert!((x - want_x).abs() < 1e-4, "noise {noise_px}, row {i}: {x}");
            assert!(
                (y - by / 2.0).abs() < 1e-4,
                "noise {noise_px}, row {i}: {y}"
            );
        }
    }
    // Unanchored classes are relative to the noisy input, so they change with it.
    let (plain, _) = targets(ArrowChoice::Mllm, 2.0);
    assert!(plain.iter().any(|x| (x - bx / 2.0).abs() > 0.1));
    // The anchor needs the trust input (it anchors trusted arrows only).
    let mut no_trust = cfg.clone();
    no_trust.set_trust_input(false);
    assert_eq!(no_trust.validate(), Err(ConfigError::Anchor));
}

#[test]
fn anchor_features_are_each_points_offset_from_the_arrows_position_at_its_step() {
    let mut cfg = LilacConfig::tiny();
    cfg.arrow_residual = true;
    cfg.decoder.anchor_features = true;
    assert_eq!(cfg.decoder.point_feature_count(), 8);
    let size = cfg.image.input_size;
    let h = cfg.decoder.horizon;
    let img = RgbImage::new(size as u32, size as u32);
    let start: Vec<[f64; 2]> = (0..3).map(|k| [8.0 + k as f64, 12.0]).collect();
    let tracks: crate::flow::Tracks = (0..h).map(|_| start.clone()).collect();
    // The arrow moves 0.5 px right a step at constant speed.
    let arrow = Arrow::new([9.0, 12.0], [9.0 + 0.5 * (h - 1) as f64, 12.0]);
    let batch = push_batch(&cfg, &img, &tracks, arrow, ArrowChoice::Oracle, 0.0);
    let unit = 2.0 / (size - 1) as f32; // one input pixel in [-1, 1] units
    let shift = batch
        .arrow_shift
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    for t in 0..h {
        assert!(
            (shift[2 * t] - 0.5 * t as f32 * unit).abs() < 1e-6,
            "{shift:?}"
        );
        assert_eq!(shift[2 * t + 1], 0.0);
    }
    // The points stay put, so at step t each is 0.5 t px left of the arrow's position.
    let points = batch.points.as_ref().unwrap();
    let f = point_features(points, &batch.point_mask, Some(&batch.arrow_shift)).unwrap();
    assert_eq!(f.dims4().unwrap(), (1, h, 3, 8));
    let f = f.squeeze(0).unwrap().to_vec3::<f32>().unwrap(); // H × N × 8
    for (t, step) in f.iter().enumerate() {
        for p in step {
            assert!(
                (p[6] + 4.0 * 0.5 * t as f32 * unit).abs() < 1e-5,
                "step {t}: {p:?}"
            );
            assert!(p[7].abs() < 1e-6);
        }
    }
    // A model with anchor features trains and predicts with them.
    let model = LilacModel::fresh(cfg.clone()).unwrap();
    assert!(model.forward_train(&batch).is_ok());
    let pred = model
        .predict_batch(&batch, h, DecodeMode::Expected)
        .unwrap();
    assert_eq!(pred[0].len(), h);
    // Older configs load without them.
    let mut old = serde_json::to_value(&cfg).unwrap();
    old["decoder"]
        .as_object_mut()
        .unwrap()
        .remove("anchor_features");
    let back: LilacConfig = serde_json::from_value(old).unwrap();
    assert!(!back.decoder.anchor_features);
}

#[test]
fn the_trust_input_marks_the_error_free_arrow_and_sizes_the_prompt_layers() {
    let mut cfg = LilacConfig::tiny();
    cfg.set_trust_input(true);
    assert_eq!(cfg.validate(), Ok(()));
    let exs = tiny_examples(&cfg, 3);
    let refs: Vec<&Example> = exs.iter().collect();
    let mut rng = Rng::new(0);
    let choices = [ArrowChoice::Oracle, ArrowChoice::Mllm, ArrowChoice::None];
    let batch = make_batch(&cfg, &refs, &choices, false, 0.0, &mut rng, &Device::Cpu).unwrap();
    let prompt = batch.prompt.to_vec2::<f32>().unwrap();
    let n = super::cross_modal_adapter::PROMPT_FEATURES;
    assert!(prompt.iter().all(|row| row.len() == n + 1));
    assert_eq!(
        prompt.iter().map(|row| row[n]).collect::<Vec<_>>(),
        vec![1.0, 0.0, 0.0]
    );
    // A model with the trust input runs on such a batch.
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let model = LilacModel::new(cfg.clone(), vb).unwrap();
    let pred = model
        .predict_batch(&batch, cfg.decoder.horizon, DecodeMode::LocalExpected)
        .unwrap();
    assert_eq!(pred.len(), 3);
    // A config whose prompt layers disagree with the flag is refused, not a shape error later.
    let mut bad = cfg.clone();
    bad.trust_input = false;
    assert!(matches!(
        bad.validate(),
        Err(ConfigError::PromptFeatures { .. })
    ));
    // Configs written before the field load without the trust input.
    let mut old = serde_json::to_value(LilacConfig::tiny()).unwrap();
    old.as_object_mut().unwrap().remove("trust_input");
    old["adapter"]
        .as_object_mut()
        .unwrap()
        .remove("prompt_features");
    let back: LilacConfig = serde_json::from_value(old).unwrap();
    assert!(!back.trust_input);
    assert_eq!(back.validate(), Ok(()));
}

#[test]
fn local_expected_decoding_commits_to_the_stronger_of_two_modes() {
    // Classes 0..16; 65 % of the mass around class 4 (peak 0.45), 35 % at class 12. Expected
    // decoding lands in between; the local expectation stays at the stronger mode.
    let mut p = [0f32; 16];
    p[3] = 0.1;
    p[4] = 0.45;
    p[5] = 0.1;
    p[12] = 0.35;
    let logits: Vec<f32> = p.iter().map(|v| (v + 1e-9).ln()).collect();
    let t = Tensor::from_vec(logits, (1, 1, 16), &Device::Cpu).unwrap();
    let local = super::lilac::decode_classes(&t, DecodeMode::LocalExpected).unwrap()[0][0];
    let expected = super::lilac::decode_classes(&t, DecodeMode::Expected).unwrap()[0][0];
    assert!((local - 4.0).abs() < 1e-3, "{local}");
    assert!((expected - 6.8).abs() < 1e-3, "{expected}");
}

#[test]
fn eased_arrow_offsets_start_and_stop_slowly_and_add_up_to_the_arrow() {
    let mut cfg = LilacConfig::tiny();
    cfg.arrow_residual = true;
    cfg.arrow_profile = crate::baselines::ArrowProfile::Smoothstep;
    let h = cfg.decoder.horizon;
    let arrow = Arrow::new([2.0, 3.0], [16.0, -4.0]);
    let off = super::batch::arrow_step_offsets(&cfg, Some(&arrow), h);
    assert_eq!(off.len(), h - 1);
    let sum = off
        .iter()
        .fold([0f32; 2], |s, o| [s[0] + o[0], s[1] + o[1]]);
    assert!(
        (sum[0] - 14.0).abs() < 1e-4 && (sum[1] + 7.0).abs() < 1e-4,
        "{sum:?}"
    );
    // Rest to rest: the first and last steps are the shortest, the middle ones the longest, and the
    // profile is symmetric.
    let linear = 14.0 / (h - 1) as f32;
    assert!(
        off[0][0] < 0.5 * linear && off[h - 2][0] < 0.5 * linear,
        "{off:?}"
    );
    assert!(off[(h - 1) / 2][0] > linear, "{off:?}");
    assert!((off[0][0] - off[h - 2][0]).abs() < 1e-5);
    // Without the residual, or without an arrow, the classes are relative to zero.
    assert!(super::batch::arrow_step_offsets(&cfg, None, h)
        .iter()
        .all(|o| *o == [0.0, 0.0]));
    cfg.arrow_residual = false;
    assert!(super::batch::arrow_step_offsets(&cfg, Some(&arrow), h)
        .iter()
        .all(|o| *o == [0.0, 0.0]));
}

#[test]
fn bilinear_weights_pick_the_patch_at_its_centre_and_interpolate_between() {
    // A 2 × 2 grid of 4 px patches (8 px input): centres at 1.5 and 5.5 px.
    let w = bilinear_weights(&[[1.5, 1.5], [5.5, 1.5], [3.5, 5.5], [-10.0, 100.0]], 2, 4);
    assert_eq!(&w[0..4], &[1.0, 0.0, 0.0, 0.0]);
    assert_eq!(&w[4..8], &[0.0, 1.0, 0.0, 0.0]);
    assert_eq!(&w[8..12], &[0.0, 0.0, 0.5, 0.5]);
    // Outside the grid: clamped to the nearest edge patch (bottom left).
    assert_eq!(&w[12..16], &[0.0, 0.0, 1.0, 0.0]);
    for row in w.chunks(4) {
        assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-6);
    }
    let dev = Device::Cpu;
    let visual = Tensor::new(
        &[[[1f32, 10.0], [2.0, 20.0], [3.0, 30.0], [4.0, 40.0]]],
        &dev,
    )
    .unwrap();
    let pts = vec![vec![vec![[5.5f32, 1.5], [3.5, 3.5]]]];
    let local = sample_local(&visual, &pts, 2, 4).unwrap(); // (1, 1, 2, 2)
    let v = local.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    assert_eq!(&v[0..2], &[2.0, 20.0]);
    assert!(
        (v[2] - 2.5).abs() < 1e-6 && (v[3] - 25.0).abs() < 1e-5,
        "{v:?}"
    );
}

fn local_affine_model() -> (VarMap, LilacModel) {
    let mut cfg = LilacConfig::tiny();
    cfg.decoder.local_features = true;
    cfg.decoder.head = HeadMode::Affine;
    cfg.arrow_residual = true;
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let model = LilacModel::new(cfg, vb).unwrap();
    (varmap, model)
}

#[test]
fn affine_head_with_local_features_predicts_what_it_is_trained_on() {
    let (_, model) = local_affine_model();
    let cfg = model.config().clone();
    let exs = tiny_examples(&cfg, 2);
    let refs: Vec<&Example> = exs.iter().collect();
    let mut rng = Rng::new(1);
    let dev = Device::Cpu;
    let batch = make_batch(
        &cfg,
        &refs,
        &[ArrowChoice::Oracle; 2],
        true,
        0.0,
        &mut rng,
        &dev,
    )
    .unwrap();
    let out = model.forward_train(&batch).unwrap();
    assert!(out.logits_x.is_none() && out.logits_y.is_none());
    let d = out.displacements.unwrap();
    assert_eq!(d.dims4().unwrap(), (2, 7, 4, 2));
    // The first autoregressive step sees exactly the teacher-forced step 0 (the given points), so it
    // moves each point by its teacher-forced step-0 displacement (plus the arrow's step).
    let pred = model
        .predict_batch(&batch, 2, DecodeMode::Expected)
        .unwrap();
    let d0 = d
        .narrow(1, 0, 1)
        .unwrap()
        .squeeze(1)
        .unwrap()
        .to_vec3::<f32>()
        .unwrap();
    for (i, ex) in pred.iter().enumerate() {
        let off = batch.step_offset_in[i][0];
        for k in 0..4 {
            for a in 0..2 {
                let moved = ex[1][k][a] - ex[0][k][a] - off[a];
                assert!(
                    (moved - d0[i][k][a]).abs() < 1e-4,
                    "{moved} vs {}",
                    d0[i][k][a]
                );
            }
        }
    }
    // The configuration travels in the checkpoint, and older configs (without the fields) load as
    // the paper's class head without local features.
    let json = serde_json::to_value(&cfg).unwrap();
    assert_eq!(json["decoder"]["head"], "affine");
    assert_eq!(json["decoder"]["local_features"], true);
    let mut old = serde_json::to_value(LilacConfig::tiny()).unwrap();
    let dec = old["decoder"].as_object_mut().unwrap();
    dec.remove("head");
    dec.remove("local_features");
    let back: LilacConfig = serde_json::from_value(old).unwrap();
    assert_eq!(back.decoder.head, HeadMode::Classes);
    assert!(!back.decoder.local_features);
}

#[test]
fn a_training_state_written_before_photometric_augmentation_loads_without_it() {
    let cfg = TrainConfig::new(LilacConfig::tiny());
    let mut old = serde_json::to_value(&cfg).unwrap();
    old.as_object_mut().unwrap().remove("photometric");
    old.as_object_mut()
        .unwrap()
        .remove("trusted_arrow_jitter_px");
    let back: TrainConfig = serde_json::from_value(old).unwrap();
    assert_eq!(back.photometric, None);
    assert_eq!(back.trusted_arrow_jitter_px, 0.0);
    assert_eq!(back, cfg);
}

#[test]
fn affine_head_training_reduces_its_pixel_loss() {
    let root = temp_dir("train-affine");
    let data = root.join("data");
    write_tiny_dataset(&data, 8, 4);
    let out = root.join("ckpt").join("tiny.safetensors");
    std::fs::create_dir_all(out.parent().unwrap()).unwrap();
    let mut model = LilacConfig::tiny();
    model.decoder.local_features = true;
    model.decoder.head = HeadMode::Affine;
    let mut cfg = TrainConfig::new(model);
    cfg.epochs = 10;
    cfg.batch_size = 4;
    cfg.lr = 1e-2;
    cfg.point_noise_px = 0.0;
    cfg.warmup_steps = 2;
    // The augmented path of the training loop: the images change, the targets do not; the trusted
    // arrows are jittered.
    cfg.photometric = Some(crate::model::augment::PhotometricAugment::default());
    cfg.trusted_arrow_jitter_px = 1.0;
    let mut losses = Vec::new();
    let rep = train::train(&data, &out, &cfg, &mut fake_teacher, &mut |e| {
        if let TrainEvent::Step { losses: l, .. } = e {
            losses.push(l.flow)
        }
    })
    .unwrap();
    assert_eq!(rep.epochs_done, 10);
    let head: f64 = losses[..2].iter().sum::<f64>() / 2.0;
    let tail: f64 = losses[losses.len() - 2..].iter().sum::<f64>() / 2.0;
    assert!(tail < 0.5 * head, "L1 did not fall: {head} -> {tail}");
    // The checkpoint carries the head and predicts finite tracks.
    let m = LilacModel::load(&out).unwrap();
    assert_eq!(m.config().decoder.head, HeadMode::Affine);
    let (img, tracks, instr) = tiny_episode(3);
    let cam = PinholeCamera::centred(32, 32, 30.0);
    let q = FlowQuery {
        rgb: &img,
        camera: &cam,
        instruction: &instr,
        arrow: oracle_arrow(&tracks),
        query_points: &tracks[0],
        horizon: 8,
        arrow_trusted: false,
    };
    let p = m.predict(&q).unwrap();
    assert_eq!(p.len(), 8);
    assert!(p
        .iter()
        .flatten()
        .all(|v| v[0].is_finite() && v[1].is_finite()));
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_trusted_arrow_gets_its_own_decoding_where_the_config_names_one() {
    let mut cfg = LilacConfig::tiny();
    assert_eq!(cfg.decode_for(true), cfg.decode);
    cfg.decode = DecodeMode::Expected;
    cfg.decode_trusted = Some(DecodeMode::LocalExpected);
    assert_eq!(cfg.decode_for(true), DecodeMode::LocalExpected);
    assert_eq!(cfg.decode_for(false), DecodeMode::Expected);
    // Configs without it load as one decoding for every arrow; with it, it round-trips.
    let json = serde_json::to_value(&cfg).unwrap();
    assert_eq!(json["decode_trusted"], "local_expected");
    let back: LilacConfig = serde_json::from_value(json.clone()).unwrap();
    assert_eq!(back, cfg);
    let mut old = json;
    old.as_object_mut().unwrap().remove("decode_trusted");
    let back: LilacConfig = serde_json::from_value(old).unwrap();
    assert_eq!(back.decode_trusted, None);
    // Forcing a decoding (`lilac eval --decode`) applies it to every arrow.
    let mut model = LilacModel::fresh(cfg).unwrap();
    model.set_decode(DecodeMode::Argmax);
    assert_eq!(model.config().decode_for(true), DecodeMode::Argmax);
}

#[test]
fn the_trusted_head_gives_the_logits_of_trusted_examples_only() {
    let mut cfg = LilacConfig::tiny();
    cfg.arrow_residual = true;
    cfg.set_trust_input(true);
    cfg.decoder.trusted_head = true;
    assert_eq!(cfg.validate(), Ok(()));
    let dcfg = cfg.decoder;
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let dec = SemanticAlignmentDecoder::new(dcfg, vb).unwrap();
    // The second head has its own weights under `trusted.`.
    let names: Vec<String> = varmap.data().lock().unwrap().keys().cloned().collect();
    assert!(
        names.iter().any(|n| n == "trusted.head_out.weight"),
        "{names:?}"
    );
    assert!(names.iter().any(|n| n == "head_out.weight"));
    let dev = Device::Cpu;
    let tokens = Tensor::randn(0f32, 1.0, (2, 3, dcfg.d_model), &dev).unwrap();
    let points = Tensor::randn(0f32, 0.5, (2, 3, 4, 2), &dev).unwrap();
    let mask = Tensor::ones((2, 4), DType::F32, &dev).unwrap();
    let feats = point_features(&points, &mask, None).unwrap();
    let logits = |flags: &[f32]| {
        let flags = Tensor::new(flags, &dev).unwrap();
        dec.point_logits(&tokens, &feats, None, Some(&flags))
            .unwrap()
    };
    let row = |t: &Tensor, i: usize| -> Vec<f32> {
        t.get(i)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
    };
    let (mixed, all_trusted, none_trusted) = (
        logits(&[1.0, 0.0]),
        logits(&[1.0, 1.0]),
        logits(&[0.0, 0.0]),
    );
    assert_eq!(row(&mixed, 0), row(&all_trusted, 0));
    assert_eq!(row(&mixed, 1), row(&none_trusted, 1));
    let diff: f32 = row(&all_trusted, 0)
        .iter()
        .zip(row(&none_trusted, 0))
        .map(|(a, b)| (a - b).abs())
        .sum();
    assert!(diff > 1e-3, "the two heads gave the same logits");
    // Without the flags the decoder refuses rather than guessing a head.
    assert!(dec.point_logits(&tokens, &feats, None, None).is_err());
    // A model with the trusted head trains and predicts on a batch of both kinds.
    let size = cfg.image.input_size;
    let h = dcfg.horizon;
    let img = RgbImage::new(size as u32, size as u32);
    let start: Vec<[f64; 2]> = (0..3).map(|k| [8.0 + k as f64, 12.0]).collect();
    let tracks: crate::flow::Tracks = (0..h).map(|_| start.clone()).collect();
    let arrow = Arrow::new([9.0, 12.0], [12.0, 12.0]);
    let ex = Example::new(
        &cfg,
        &img,
        "push",
        0,
        Some(arrow),
        Some(arrow),
        &tracks,
        None,
    );
    let mut rng = Rng::new(3);
    let batch = make_batch(
        &cfg,
        &[&ex, &ex],
        &[ArrowChoice::Oracle, ArrowChoice::Mllm],
        true,
        0.0,
        &mut rng,
        &dev,
    )
    .unwrap();
    assert_eq!(batch.trusted.to_vec1::<f32>().unwrap(), vec![1.0, 0.0]);
    let model = LilacModel::fresh(cfg.clone()).unwrap();
    assert!(model.forward_train(&batch).is_ok());
    let pred = model
        .predict_batch(&batch, h, DecodeMode::Expected)
        .unwrap();
    assert_eq!(pred.len(), 2);
    // It needs the trust input; older configs load without it.
    let mut no_trust = cfg.clone();
    no_trust.set_trust_input(false);
    assert_eq!(no_trust.validate(), Err(ConfigError::TrustedHead));
    let mut old = serde_json::to_value(&cfg).unwrap();
    old["decoder"]
        .as_object_mut()
        .unwrap()
        .remove("trusted_head");
    let back: LilacConfig = serde_json::from_value(old).unwrap();
    assert!(!back.decoder.trusted_head);
}

#[test]
fn text_features_give_the_decoder_the_pooled_instruction() {
    let mut cfg = LilacConfig::tiny();
    cfg.decoder.text_features = cfg.text.d_model;
    assert_eq!(cfg.validate(), Ok(()));
    let size = cfg.image.input_size;
    let h = cfg.decoder.horizon;
    let img = RgbImage::new(size as u32, size as u32);
    let start: Vec<[f64; 2]> = (0..3).map(|k| [8.0 + k as f64, 12.0]).collect();
    let tracks: crate::flow::Tracks = (0..h).map(|_| start.clone()).collect();
    let dev = Device::Cpu;
    let model = LilacModel::fresh(cfg.clone()).unwrap();
    let encoded = |text: &str| {
        let ex = Example::new(&cfg, &img, text, 0, None, None, &tracks, None);
        let mut rng = Rng::new(3);
        let batch = make_batch(
            &cfg,
            &[&ex],
            &[ArrowChoice::None],
            true,
            0.0,
            &mut rng,
            &dev,
        )
        .unwrap();
        (model.encode(&batch).unwrap(), batch)
    };
    let (left, batch) = encoded("push the cup left");
    let (right, _) = encoded("push the cup right");
    let (pl, pr) = (left.text_pooled.unwrap(), right.text_pooled.unwrap());
    assert_eq!(pl.dims2().unwrap(), (1, cfg.text.d_model));
    // The decoder's tokens change with the instruction even over the same h_mm: the direct path.
    let dec = SemanticAlignmentDecoder::new(
        cfg.decoder,
        VarBuilder::from_varmap(&VarMap::new(), DType::F32, &dev),
    )
    .unwrap();
    let points = batch.points.clone().unwrap();
    let feats = point_features(&points, &batch.point_mask, None).unwrap();
    let run = |text: &Tensor| {
        let cond = Conditioning {
            prompt: &batch.prompt,
            text: Some(text),
        };
        dec.forward(
            &feats,
            &batch.point_mask,
            &left.h_mm,
            &left.mask,
            cond,
            None,
            false,
        )
        .unwrap()
    };
    let diff = (run(&pl) - run(&pr))
        .unwrap()
        .abs()
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    assert!(
        diff > 1e-4,
        "the pooled instruction did not reach the tokens"
    );
    // Only the text encoder's width is accepted; older configs load without the field.
    let mut wrong = cfg.clone();
    wrong.decoder.text_features = cfg.text.d_model + 1;
    assert!(matches!(
        wrong.validate(),
        Err(ConfigError::TextFeatures { .. })
    ));
    let mut old = serde_json::to_value(&cfg).unwrap();
    old["decoder"]
        .as_object_mut()
        .unwrap()
        .remove("text_features");
    let back: LilacConfig = serde_json::from_value(old).unwrap();
    assert_eq!(back.decoder.text_features, 0);
    assert!(LilacModel::fresh(back)
        .unwrap()
        .encode(&batch)
        .unwrap()
        .text_pooled
        .is_none());
}

#[test]
fn every_layer_of_the_flow_model_gets_a_gradient_from_the_training_loss() {
    // The layers that only a trusted or only an untrusted arrow uses get gradients from a batch
    // with both. A variable without a gradient is never trained: fused CPU kernels without a
    // backward pass (layer norm, softmax) once cut off everything before the last layer norm.
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let mut cfg = LilacConfig::tiny();
    cfg.decoder.local_features = true;
    cfg.decoder.trusted_head = true;
    cfg.set_trust_input(true);
    cfg.arrow_residual = true;
    cfg.arrow_anchor = true;
    let model = LilacModel::new(cfg.clone(), vb).unwrap();
    let exs = tiny_examples(&cfg, 4);
    let refs: Vec<&Example> = exs.iter().collect();
    let choices = [
        ArrowChoice::Oracle,
        ArrowChoice::Mllm,
        ArrowChoice::Oracle,
        ArrowChoice::Mllm,
    ];
    let mut rng = Rng::new(3);
    let batch = make_batch(&cfg, &refs, &choices, true, 0.5, &mut rng, &Device::Cpu).unwrap();
    let out = model.forward_train(&batch).unwrap();
    let (tx, ty, w) = batch.targets.as_ref().unwrap();
    let flow = super::loss::flow_loss(
        out.logits_x.as_ref().unwrap(),
        out.logits_y.as_ref().unwrap(),
        tx,
        ty,
        w,
    )
    .unwrap();
    let sentences: Vec<String> = exs.iter().map(|_| "push it".to_string()).collect();
    let teacher: Vec<f32> = fake_teacher(&sentences).unwrap().concat();
    let teacher = Tensor::from_vec(teacher, (exs.len(), 384), &Device::Cpu).unwrap();
    let sem = super::loss::semantic_loss(&out.cls_sentence, &teacher).unwrap();
    let distill = super::loss::distillation_loss(&out.text_sentence, &teacher).unwrap();
    let total = ((flow + sem).unwrap() + distill).unwrap();
    let grads = total.backward().unwrap();
    let vars = varmap.data().lock().unwrap();
    let mut missing: Vec<&str> = vars
        .iter()
        .filter(|(_, v)| {
            grads
                .get(v.as_tensor())
                .map(|g| {
                    g.abs()
                        .unwrap()
                        .sum_all()
                        .unwrap()
                        .to_scalar::<f32>()
                        .unwrap()
                })
                .is_none_or(|s| s == 0.0)
        })
        .map(|(name, _)| name.as_str())
        .collect();
    missing.sort_unstable();
    assert!(
        missing.is_empty(),
        "{} of {} variables get no gradient: {missing:?}",
        missing.len(),
        vars.len()
    );
}
