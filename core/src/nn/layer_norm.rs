//! Layer normalisation over the last dimension, `(x − mean) / √(var + eps) · weight + bias`, that
//! passes gradients.
//!
//! candle-nn's `LayerNorm` runs a fused CPU kernel for contiguous inputs, and that kernel has no
//! backward pass (`candle_nn::ops::layer_norm` applies it with `apply_op3_no_bwd`): under autograd its
//! output tracks nothing, so no gradient reaches the layer's input, its gain or its bias. In a pre-LN
//! transformer every layer norm then cuts its branch off from what comes before, and an output layer
//! norm (the adapter's `h_mm`, the decoder's output tokens) cuts off everything before it: only the
//! layers after the last layer norm learn. This layer runs the fused kernel only when nothing needs a
//! gradient (inference, with the same values as before) and otherwise the same arithmetic written with
//! differentiable tensor ops (`candle_nn::ops::layer_norm_slow`).
//!
//! Variables under `vb`: `weight` (ones at initialisation) and `bias` (zeros), as candle-nn names them,
//! so checkpoints are unchanged.

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

/// A layer norm with gain and bias over the last dimension.
#[derive(Clone, Debug)]
pub struct LayerNorm {
    inner: candle_nn::LayerNorm,
    eps: f64,
}

/// The layer norm of width `size` with its variables under `vb`.
pub fn layer_norm(size: usize, eps: f64, vb: VarBuilder) -> Result<LayerNorm> {
    Ok(LayerNorm {
        inner: candle_nn::layer_norm(size, eps, vb)?,
        eps,
    })
}

impl Module for LayerNorm {
    /// (..., d) → (..., d)
    fn forward(&self, xs: &Tensor) -> Result<Tensor> {
        let weight = self.inner.weight();
        match self.inner.bias() {
            Some(bias) if xs.track_op() || weight.track_op() || bias.track_op() => {
                candle_nn::ops::layer_norm_slow(xs, weight, bias, self.eps as f32)
            }
            _ => self.inner.forward(xs),
        }
    }
}

/// `softmax` over the last dimension. candle-nn's fused `softmax_last_dim` has no backward pass either
/// (its gradient would be dropped, and with it every attention layer's query and key projections), so
/// under autograd this takes the differentiable form, `exp(x − max) / Σ exp(x − max)`.
pub fn softmax_last_dim(xs: &Tensor) -> Result<Tensor> {
    if xs.track_op() {
        candle_nn::ops::softmax(xs, candle_core::D::Minus1)
    } else {
        candle_nn::ops::softmax_last_dim(xs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device, Var};
    use candle_nn::VarMap;

    #[test]
    fn training_layer_norm_passes_gradients_and_matches_the_fused_kernel() -> Result<()> {
        let dev = Device::Cpu;
        let map = VarMap::new();
        let ln = layer_norm(8, 1e-5, VarBuilder::from_varmap(&map, DType::F32, &dev))?;
        let x = Var::from_tensor(&Tensor::arange(0f32, 24.0, &dev)?.reshape((3, 8))?.sqr()?)?;
        let y = ln.forward(x.as_tensor())?; // the differentiable form
        let fused = candle_nn::ops::layer_norm(
            &x.as_tensor().detach(),
            &ln.inner.weight().detach(),
            &ln.inner.bias().unwrap().detach(),
            1e-5,
        )?;
        let diff = (&y - &fused)?.abs()?.max_all()?.to_scalar::<f32>()?;
        assert!(
            diff < 1e-5,
            "differentiable and fused forms differ by {diff}"
        );
        // A loss that weights the outputs unevenly has a gradient for the input, gain and bias.
        let w = Tensor::arange(0f32, 24.0, &dev)?.reshape((3, 8))?;
        let grads = (y * w)?.sum_all()?.backward()?;
        for (name, t) in [
            ("input", x.as_tensor()),
            ("weight", ln.inner.weight()),
            ("bias", ln.inner.bias().unwrap()),
        ] {
            let g = grads.get(t).map(|g| g.abs()?.sum_all()?.to_scalar::<f32>());
            let g = g.transpose()?;
            assert!(g.is_some_and(|g| g > 0.0), "no gradient for the {name}");
        }
        Ok(())
    }

    #[test]
    fn training_softmax_passes_gradients_and_matches_the_fused_kernel() -> Result<()> {
        let dev = Device::Cpu;
        let x = Var::from_tensor(&Tensor::arange(0f32, 12.0, &dev)?.reshape((2, 6))?)?;
        let y = softmax_last_dim(x.as_tensor())?;
        let fused = candle_nn::ops::softmax_last_dim(&x.as_tensor().detach())?;
        let diff = (&y - &fused)?.abs()?.max_all()?.to_scalar::<f32>()?;
        assert!(
            diff < 1e-6,
            "differentiable and fused forms differ by {diff}"
        );
        let w = Tensor::arange(0f32, 12.0, &dev)?.reshape((2, 6))?;
        let grads = (y * w)?.sum_all()?.backward()?;
        let g = grads
            .get(x.as_tensor())
            .map(|g| g.abs()?.sum_all()?.to_scalar::<f32>())
            .transpose()?;
        assert!(g.is_some_and(|g| g > 0.0), "no gradient for the scores");
        Ok(())
    }
}
