//! The training losses: `L_flow` (cross-entropy over flow classes), `L_sem` (L1 between the CLS
//! projection and the teacher's sentence embedding) and the text encoder's distillation loss.

use candle_core::{Result, Tensor, D};

/// Cross-entropy with soft targets, weighted per point:
/// `Σ w · (−Σ_k q_k log p_k) / Σ w`. `logits`, `targets` (b, T, N, K) (targets sum to 1 over K),
/// `weights` (b, T, N) (0 for invisible or padded points).
pub fn flow_cross_entropy(logits: &Tensor, targets: &Tensor, weights: &Tensor) -> Result<Tensor> {
    let log_p = candle_nn::ops::log_softmax(logits, D::Minus1)?; // (b, T, N, K)
    let nll = (targets * log_p)?.sum(D::Minus1)?.neg()?; // (b, T, N)
    let total = weights.sum_all()?.clamp(1e-6, f64::MAX)?;
    (nll * weights)?.sum_all()?.div(&total)
}

/// `L_flow`: horizontal plus vertical cross-entropy.
pub fn flow_loss(
    logits_x: &Tensor,
    logits_y: &Tensor,
    targets_x: &Tensor,
    targets_y: &Tensor,
    weights: &Tensor,
) -> Result<Tensor> {
    flow_cross_entropy(logits_x, targets_x, weights)?
        + flow_cross_entropy(logits_y, targets_y, weights)?
}

/// The affine head's `L_flow`: the visibility-weighted mean L1 distance (input pixels, x plus y)
/// between predicted displacements `pred` (b, T, N, 2) and the targets' expected displacements.
/// `targets_x` (b, T, N, bins_x), `targets_y` (b, T, N, bins_y) are the two-hot class targets (class
/// bins/2 is zero displacement; a two-hot target's expectation is its continuous value), `weights`
/// (b, T, N).
pub fn displacement_l1(
    pred: &Tensor,
    targets_x: &Tensor,
    targets_y: &Tensor,
    weights: &Tensor,
) -> Result<Tensor> {
    let expect = |t: &Tensor| -> Result<Tensor> {
        let bins = t.dim(D::Minus1)?;
        let classes = Tensor::arange(0f32, bins as f32, t.device())?;
        t.broadcast_mul(&classes)?.sum(D::Minus1)? - (bins / 2) as f64 // (b, T, N)
    };
    let target = Tensor::stack(&[expect(targets_x)?, expect(targets_y)?], 3)?; // (b, T, N, 2)
    let err = (pred - target)?.abs()?.sum(D::Minus1)?; // (b, T, N)
    let total = weights.sum_all()?.clamp(1e-6, f64::MAX)?;
    (err * weights)?.sum_all()?.div(&total)
}

/// `L_sem`: mean absolute difference between the CLS projection (b, D) and the teacher embedding (b, D).
pub fn semantic_loss(cls_sentence: &Tensor, teacher: &Tensor) -> Result<Tensor> {
    (cls_sentence - teacher)?.abs()?.mean_all()
}

/// Rows scaled to unit L2 norm: (b, D) -> (b, D).
pub fn l2_normalize(x: &Tensor) -> Result<Tensor> {
    let norm = x
        .sqr()?
        .sum_keepdim(D::Minus1)?
        .sqrt()?
        .clamp(1e-8, f64::MAX)?;
    x.broadcast_div(&norm)
}

/// Distillation of the text encoder's sentence vector (b, D) towards the unit teacher embedding (b, D):
/// `(1 − cos) + mean |normalize(student) − teacher|` (the mean over dimensions and batch).
pub fn distillation_loss(student: &Tensor, teacher: &Tensor) -> Result<Tensor> {
    let s = l2_normalize(student)?;
    let cos = (&s * teacher)?.sum(D::Minus1)?.mean_all()?; // scalar
    let l1 = (&s - teacher)?.abs()?.mean_all()?; // scalar
    (cos.neg()? + 1.0)? + l1
}

/// Soft "two-hot" class targets for a continuous class coordinate `c` over `bins` classes: the weight
/// is split between the two neighbouring classes so the expected class equals `c` (clamped to range).
pub fn two_hot(c: f32, bins: usize, out: &mut [f32]) {
    out.iter_mut().for_each(|v| *v = 0.0);
    if bins == 0 {
        return;
    }
    let c = if c.is_finite() {
        c.clamp(0.0, (bins - 1) as f32)
    } else {
        (bins / 2) as f32
    };
    let lo = c.floor() as usize;
    let frac = c - lo as f32;
    out[lo] += 1.0 - frac;
    if lo + 1 < bins {
        out[lo + 1] += frac;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn two_hot_expectation_is_the_coordinate() {
        let mut v = vec![0.0; 8];
        two_hot(2.25, 8, &mut v);
        let e: f32 = v.iter().enumerate().map(|(k, p)| k as f32 * p).sum();
        assert!((e - 2.25).abs() < 1e-6);
        assert!((v.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        two_hot(100.0, 8, &mut v);
        assert_eq!(v[7], 1.0);
    }

    #[test]
    fn displacement_l1_is_the_pixel_distance_to_the_two_hot_value() -> Result<()> {
        let dev = Device::Cpu;
        let bins = 8;
        let (mut tx, mut ty) = (vec![0f32; bins], vec![0f32; bins]);
        two_hot(4.0 + 1.5, bins, &mut tx); // +1.5 px
        two_hot(4.0 - 2.0, bins, &mut ty); // −2 px
        let tx = Tensor::from_vec(tx, (1, 1, 1, bins), &dev)?;
        let ty = Tensor::from_vec(ty, (1, 1, 1, bins), &dev)?;
        let w = Tensor::new(&[[[1f32]]], &dev)?;
        let exact = Tensor::new(&[[[[1.5f32, -2.0]]]], &dev)?;
        let off = Tensor::new(&[[[[1.0f32, -1.0]]]], &dev)?;
        assert!(
            displacement_l1(&exact, &tx, &ty, &w)?
                .to_scalar::<f32>()?
                .abs()
                < 1e-6
        );
        let l = displacement_l1(&off, &tx, &ty, &w)?.to_scalar::<f32>()?;
        assert!((l - 1.5).abs() < 1e-5, "{l}");
        Ok(())
    }

    #[test]
    fn cross_entropy_prefers_the_target_and_ignores_zero_weights() -> Result<()> {
        let dev = Device::Cpu;
        let target = Tensor::new(&[[[[0f32, 1.0, 0.0]]]], &dev)?; // (1,1,1,3)
        let good = Tensor::new(&[[[[0f32, 5.0, 0.0]]]], &dev)?;
        let bad = Tensor::new(&[[[[5f32, 0.0, 0.0]]]], &dev)?;
        let w = Tensor::new(&[[[1f32]]], &dev)?;
        let lg = flow_cross_entropy(&good, &target, &w)?.to_scalar::<f32>()?;
        let lb = flow_cross_entropy(&bad, &target, &w)?.to_scalar::<f32>()?;
        assert!(lg < 0.05 && lb > 4.0, "{lg} {lb}");
        let zero = Tensor::new(&[[[0f32]]], &dev)?;
        assert_eq!(
            flow_cross_entropy(&bad, &target, &zero)?.to_scalar::<f32>()?,
            0.0
        );
        let t = l2_normalize(&Tensor::new(&[[3f32, 4.0]], &dev)?)?;
        assert!(
            distillation_loss(&Tensor::new(&[[6f32, 8.0]], &dev)?, &t)?
                .to_scalar::<f32>()?
                .abs()
                < 1e-6
        );
        Ok(())
    }
}
