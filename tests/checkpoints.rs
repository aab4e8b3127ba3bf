//! Checkpoints load and give the outputs recorded in `tests/fixtures/checkpoint_reference.json`: the
//! first bundled flow model (`tests/fixtures/lilac-small-v1.safetensors`, the paper's class head, kept
//! so that checkpoints written before the local features and the affine head existed stay loadable and
//! exact) and the refinement decoder trained on ground-truth tracks
//! (`assets/models/detok-ground-truth.safetensors`, the shipped decoder when the reference was recorded). The shipped flow
//! model (`assets/models/lilac-small.safetensors`) must load from its bytes and predict finite tracks.
//!
//! The reference was recorded with the code before the transformer layers of the two models were
//! merged into `lilac_core::nn` (commit 635e62e, where the refiner had its own attention with an `o`
//! output projection and `norm_*` layer norms): a forward pass of each model on a fixed input. A layer
//! refactor must reproduce it to float noise (1e-6 relative); do not re-record it to make a change pass.
//! To record one for comparison, run with `LILAC_RECORD_REFERENCE=<path.json>`.

use std::collections::BTreeMap;

use lilac_core::detok::encoders::{hash_words, image_patches};
use lilac_core::detok::refine::{
    ground_truth_refiner, RefineInput, FLOW_FEATURES, POSE_FEATURES, RESIDUAL,
};
use lilac_core::format::EePose;
use lilac_core::model::batch::{make_batch, ArrowChoice, Example};
use lilac_core::model::{DecodeMode, LilacModel};
use lilac_core::rng::Rng;
use lilac_core::visual_prompt::Arrow;

use candle_core::{Device, Tensor};

type Reference = BTreeMap<String, Vec<f64>>;

/// A deterministic test image with some structure (gradients and a block).
fn image(w: u32, h: u32) -> image::RgbImage {
    image::RgbImage::from_fn(w, h, |x, y| {
        let inside = (w / 3..w / 2).contains(&x) && (h / 2..2 * h / 3).contains(&y);
        if inside {
            image::Rgb([210, 30, 40])
        } else {
            image::Rgb([
                (x * 255 / w.max(1)) as u8,
                (y * 255 / h.max(1)) as u8,
                ((x + y) % 97) as u8,
            ])
        }
    })
}

/// Every `stride`-th value of a tensor, as f64.
fn sample(t: &Tensor, stride: usize) -> Vec<f64> {
    let v: Vec<f32> = t.flatten_all().unwrap().to_vec1().unwrap();
    v.iter().step_by(stride).map(|x| *x as f64).collect()
}

fn flow_model_outputs(out: &mut Reference) {
    let bytes = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/fixtures/lilac-small-v1.safetensors"
    ))
    .unwrap();
    let model = LilacModel::from_bytes(&bytes).unwrap();
    let cfg = model.config().clone();
    let rgb = image(160, 120);
    let arrow = Arrow::new([50.0, 70.0], [95.0, 60.0]);
    let h = cfg.decoder.horizon;
    let tracks: lilac_core::flow::Tracks = (0..h)
        .map(|t| {
            (0..6)
                .map(|k| {
                    let (x, y) = (48.0 + 4.0 * k as f64, 66.0 + 2.0 * (k % 3) as f64);
                    [x + 5.0 * t as f64, y - 1.5 * t as f64]
                })
                .collect()
        })
        .collect();
    let ex = Example::new(
        &cfg,
        &rgb,
        "push the red block to the right",
        0,
        Some(arrow),
        Some(arrow),
        &tracks,
        None,
    );
    let dev = Device::Cpu;

    // Teacher-forced forward (the training path: the full decoder, the CLS token).
    let mut rng = Rng::new(0);
    let batch = make_batch(
        &cfg,
        &[&ex],
        &[ArrowChoice::Mllm],
        true,
        0.0,
        &mut rng,
        &dev,
    )
    .unwrap();
    let encoded = model.encode(&batch).unwrap();
    out.insert("flow.h_mm".into(), sample(&encoded.h_mm, 151));
    out.insert("flow.text_sentence".into(), sample(&encoded.sentence, 16));
    let train = model.forward_train(&batch).unwrap();
    out.insert(
        "flow.train.logits_x".into(),
        sample(train.logits_x.as_ref().unwrap(), 97),
    );
    out.insert(
        "flow.train.logits_y".into(),
        sample(train.logits_y.as_ref().unwrap(), 89),
    );
    out.insert(
        "flow.train.cls_sentence".into(),
        sample(&train.cls_sentence, 16),
    );

    // Autoregressive inference (the incremental decoder), both decodings.
    let query = Example::new(
        &cfg,
        &rgb,
        "push the red block to the right",
        0,
        Some(arrow),
        Some(arrow),
        &tracks[..1],
        None,
    );
    let batch = make_batch(
        &cfg,
        &[&query],
        &[ArrowChoice::Mllm],
        false,
        0.0,
        &mut rng,
        &dev,
    )
    .unwrap();
    for (name, mode) in [
        ("expected", DecodeMode::Expected),
        ("argmax", DecodeMode::Argmax),
    ] {
        let pred = model.predict_batch(&batch, h, mode).unwrap();
        let flat: Vec<f64> = pred[0]
            .iter()
            .flatten()
            .flat_map(|p| [p[0] as f64, p[1] as f64])
            .collect();
        out.insert(format!("flow.predict.{name}"), flat);
    }
}

fn refiner_input(i: usize) -> RefineInput {
    let m = ground_truth_refiner().unwrap();
    let cfg = *m.config();
    let h = cfg.horizon;
    let s = i as f32 + 1.0;
    RefineInput {
        flow: (0..h)
            .map(|t| std::array::from_fn(|k| (0.3 * s * (t as f32 + 1.0) + 0.1 * k as f32).sin()))
            .collect(),
        pose: (0..h)
            .map(|t| std::array::from_fn(|k| 0.2 * (0.7 * s * t as f32 - 0.3 * k as f32).cos()))
            .collect(),
        text_ids: hash_words(
            &cfg.text,
            ["pick up the red block", "open the drawer"][i % 2],
        ),
        patches: image_patches(&cfg.image, &image(64 + 16 * i as u32, 48)),
    }
}

fn refiner_outputs(out: &mut Reference) {
    let m = ground_truth_refiner().unwrap();
    let cfg = *m.config();
    let h = cfg.horizon;
    let dev = Device::Cpu;
    let inputs = [refiner_input(0), refiner_input(1)];
    let stack = |f: &dyn Fn(&RefineInput) -> Vec<f32>, width: usize| {
        let v: Vec<f32> = inputs.iter().flat_map(f).collect();
        Tensor::from_vec(v, (inputs.len(), h, width), &dev).unwrap()
    };
    let flow = stack(
        &|x| x.flow.iter().flatten().copied().collect(),
        FLOW_FEATURES,
    );
    let pose = stack(
        &|x| x.pose.iter().flatten().copied().collect(),
        POSE_FEATURES,
    );
    let prev = stack(
        &|_| {
            (0..h * RESIDUAL)
                .map(|j| 0.05 * (j as f32 * 0.37).sin())
                .collect()
        },
        RESIDUAL,
    );
    let ids: Vec<u32> = inputs.iter().flat_map(|x| x.text_ids.clone()).collect();
    let text = Tensor::from_vec(ids, (inputs.len(), cfg.text.max_words), &dev).unwrap();
    let patches: Vec<f32> = inputs.iter().flat_map(|x| x.patches.clone()).collect();
    let patches = Tensor::from_vec(
        patches,
        (inputs.len(), cfg.image.num_patches(), cfg.image.patch_dim()),
        &dev,
    )
    .unwrap();
    let residuals = m.forward(&flow, &pose, &prev, &text, &patches).unwrap();
    out.insert("refine.forward".into(), sample(&residuals, 1));

    // The autoregressive refinement of one trajectory.
    let coarse: Vec<EePose> = (0..h)
        .map(|t| EePose {
            position: [0.02 * t as f64, 0.1, 0.6 - 0.01 * t as f64],
            rotation: [0.0, 0.0, 0.0, 1.0],
        })
        .collect();
    let refined = m.refine(&inputs[0], &coarse).unwrap();
    out.insert(
        "refine.poses".into(),
        refined
            .iter()
            .flat_map(|p| p.position.into_iter().chain(p.rotation))
            .collect(),
    );
}

fn outputs() -> Reference {
    let mut out = Reference::new();
    flow_model_outputs(&mut out);
    refiner_outputs(&mut out);
    out
}

#[test]
fn shipped_checkpoints_give_the_recorded_outputs() {
    let got = outputs();
    if let Ok(path) = std::env::var("LILAC_RECORD_REFERENCE") {
        std::fs::write(&path, serde_json::to_string_pretty(&got).unwrap()).unwrap();
        eprintln!("recorded {path}");
        return;
    }
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/fixtures/checkpoint_reference.json"
    ))
    .unwrap();
    let want: Reference = serde_json::from_str(&text).unwrap();
    assert_eq!(
        got.keys().collect::<Vec<_>>(),
        want.keys().collect::<Vec<_>>()
    );
    let mut worst = (0.0f64, String::new());
    let (mut same, mut total) = (0usize, 0usize);
    for (name, w) in &want {
        let g = &got[name];
        assert_eq!(g.len(), w.len(), "{name}: length");
        for (i, (a, b)) in g.iter().zip(w).enumerate() {
            let err = (a - b).abs() / b.abs().max(1.0);
            // f32 kernels sum in a CPU-dependent order (SIMD width, FMA), which moves outputs by
            // about 1e-6; a mis-loaded or renamed weight moves them by orders of magnitude more.
            assert!(err <= 1e-5, "{name}[{i}]: {a} vs recorded {b}");
            total += 1;
            same += usize::from((*a as f32).to_bits() == (*b as f32).to_bits());
            if err > worst.0 {
                worst = (err, format!("{name}[{i}]"));
            }
        }
    }
    // (serde_json's float parsing may be one f64 ulp off; the f32 count is exact.)
    eprintln!(
        "{same} of {total} values identical at f32 precision; largest relative difference {:e} ({})",
        worst.0, worst.1
    );
}

#[test]
fn the_shipped_flow_model_loads_and_predicts_finite_tracks() {
    use lilac_core::flow::{FlowPredictor, FlowQuery};
    let bytes = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../assets/models/lilac-small.safetensors"
    ))
    .unwrap();
    let model = LilacModel::from_bytes(&bytes).unwrap();
    let h = model.config().decoder.horizon;
    let rgb = image(160, 120);
    let camera = lilac_core::camera::PinholeCamera::centred(160, 120, 150.0);
    let points: Vec<[f64; 2]> = (0..6).map(|k| [48.0 + 4.0 * k as f64, 66.0]).collect();
    let q = FlowQuery {
        rgb: &rgb,
        camera: &camera,
        instruction: "push the red block to the right",
        arrow: Some(Arrow::new([50.0, 70.0], [95.0, 60.0])),
        query_points: &points,
        horizon: h,
        arrow_trusted: false,
    };
    let tracks = model.predict(&q).unwrap();
    assert_eq!(tracks.len(), h);
    assert_eq!(tracks[0], points);
    assert!(
        tracks
            .iter()
            .all(|s| s.len() == points.len()
                && s.iter().all(|p| p[0].is_finite() && p[1].is_finite()))
    );
    // It follows the arrow's direction (right): the mean x moves right over the horizon.
    let mean_x = |s: &Vec<[f64; 2]>| s.iter().map(|p| p[0]).sum::<f64>() / s.len() as f64;
    assert!(mean_x(&tracks[h - 1]) > mean_x(&tracks[0]) + 10.0);
}
