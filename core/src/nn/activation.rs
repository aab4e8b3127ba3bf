//! GELU (tanh approximation) as a candle custom op with a vectorisable CPU kernel.
//!
//! candle's own `Tensor::gelu` evaluates `f32::tanh` element by element (libm's `tanhf` +
//! `expm1f`); in a batch-1 forward of the flow model that was about a quarter of the time. This op
//! computes the same function, `0.5 x (1 + tanh(√(2/π) (x + 0.044715 x³)))`, with a rational `tanh`
//! approximation (the one Eigen uses, a few ulp from `tanhf`) over contiguous slices the compiler
//! vectorises. It has a backward pass, so training uses it too. Non-CPU devices and other dtypes fall
//! back to candle's `gelu`. Every GELU of the flow model and of the refinement decoder is this one.

use candle_core::{CpuStorage, CustomOp1, DType, Layout, Result, Shape, Tensor};

const SQRT_TWO_OVER_PI: f32 = 0.797_884_6;
const CUBIC: f32 = 0.044_715;

/// `tanh(x)` for f32 by a 13/6 rational approximation on [-9, 9] (Eigen's `ptanh`); exact to a few
/// ulp, saturating to ±1 outside.
#[inline(always)]
pub fn fast_tanh(x: f32) -> f32 {
    let x = x.clamp(-9.0, 9.0);
    let x2 = x * x;
    let mut p = -2.760_768_5e-16_f32;
    p = p * x2 + 2.000_188e-13;
    p = p * x2 - 8.604_672e-11;
    p = p * x2 + 5.122_297e-8;
    p = p * x2 + 1.485_722_4e-5;
    p = p * x2 + 6.372_619_3e-4;
    p = p * x2 + 4.893_524_6e-3;
    p *= x;
    let mut q = 1.198_258_4e-6_f32;
    q = q * x2 + 1.185_347e-4;
    q = q * x2 + 2.268_434_6e-3;
    q = q * x2 + 4.893_525e-3;
    (p / q).clamp(-1.0, 1.0)
}

#[inline(always)]
fn gelu_value(x: f32) -> f32 {
    0.5 * x * (1.0 + fast_tanh(SQRT_TWO_OVER_PI * x * (1.0 + CUBIC * x * x)))
}

#[inline(always)]
fn gelu_derivative(x: f32) -> f32 {
    let t = fast_tanh(SQRT_TWO_OVER_PI * x * (1.0 + CUBIC * x * x));
    0.5 * (1.0 + t) + 0.5 * x * (1.0 - t * t) * SQRT_TWO_OVER_PI * (1.0 + 3.0 * CUBIC * x * x)
}

/// The contiguous f32 values of a CPU storage, or `None` for another dtype or a strided layout.
fn contiguous_f32<'a>(storage: &'a CpuStorage, layout: &Layout) -> Option<&'a [f32]> {
    let (start, end) = layout.contiguous_offsets()?;
    match storage {
        CpuStorage::F32(v) => v.get(start..end),
        _ => None,
    }
}

struct Gelu;

impl CustomOp1 for Gelu {
    fn name(&self) -> &'static str {
        "lilac-gelu"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let xs = contiguous_f32(storage, layout)
            .ok_or_else(|| candle_core::Error::Msg("lilac-gelu needs contiguous f32".into()))?;
        let out: Vec<f32> = xs.iter().map(|&x| gelu_value(x)).collect();
        Ok((CpuStorage::F32(out), layout.shape().clone()))
    }

    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad_res: &Tensor) -> Result<Option<Tensor>> {
        let d = arg.apply_op1_no_bwd(&GeluDerivative)?;
        Ok(Some(grad_res.mul(&d)?))
    }
}

/// d gelu / dx, used by [`Gelu`]'s backward pass.
struct GeluDerivative;

impl CustomOp1 for GeluDerivative {
    fn name(&self) -> &'static str {
        "lilac-gelu-derivative"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let xs = contiguous_f32(storage, layout).ok_or_else(|| {
            candle_core::Error::Msg("lilac-gelu-derivative needs contiguous f32".into())
        })?;
        let out: Vec<f32> = xs.iter().map(|&x| gelu_derivative(x)).collect();
        Ok((CpuStorage::F32(out), layout.shape().clone()))
    }
}

/// GELU with the tanh approximation (the function of candle's `Tensor::gelu`), fast on the CPU.
pub fn gelu(xs: &Tensor) -> Result<Tensor> {
    if !xs.device().is_cpu() || xs.dtype() != DType::F32 {
        return xs.gelu();
    }
    xs.contiguous()?.apply_op1(Gelu)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    fn values() -> Vec<f32> {
        (-2000..=2000).map(|i| i as f32 * 0.006).collect() // [-12, 12]
    }

    #[test]
    fn fast_tanh_matches_libm() {
        for x in values() {
            assert!((fast_tanh(x) - x.tanh()).abs() < 1e-6, "tanh({x})");
        }
        assert_eq!(fast_tanh(40.0), 1.0);
        assert_eq!(fast_tanh(-40.0), -1.0);
    }

    #[test]
    fn gelu_matches_candle_forward_and_backward() -> Result<()> {
        let v = values();
        let n = v.len();
        let x = Var::from_vec(v, (n / 3, 3), &Device::Cpu)?;
        let ours = gelu(x.as_tensor())?;
        let theirs = x.as_tensor().gelu()?;
        let diff = (&ours - &theirs)?.abs()?.max_all()?.to_scalar::<f32>()?;
        assert!(diff < 1e-6, "forward differs by {diff}");

        let g_ours = ours.sum_all()?.backward()?;
        let g_theirs = theirs.sum_all()?.backward()?;
        let (a, b) = (
            g_ours
                .get(x.as_tensor())
                .ok_or(candle_core::Error::Msg("no grad".into()))?,
            g_theirs
                .get(x.as_tensor())
                .ok_or(candle_core::Error::Msg("no grad".into()))?,
        );
        // candle's own backward uses constants rounded to six digits, hence the looser bound there.
        let diff = (a - b)?.abs()?.max_all()?.to_scalar::<f32>()?;
        assert!(diff < 1e-4, "gradient differs from candle's by {diff}");
        // Against the exact derivative in f64.
        for (x, g) in values().iter().zip(a.flatten_all()?.to_vec1::<f32>()?) {
            let x = *x as f64;
            let c = (2.0 / std::f64::consts::PI).sqrt();
            let t = (c * (x + 0.044715 * x * x * x)).tanh();
            let exact =
                0.5 * (1.0 + t) + 0.5 * x * (1.0 - t * t) * c * (1.0 + 3.0 * 0.044715 * x * x);
            assert!(
                (g as f64 - exact).abs() < 1e-5,
                "d gelu({x}): {g} vs {exact}"
            );
        }
        Ok(())
    }

    #[test]
    fn strided_input_is_handled() -> Result<()> {
        let x = Tensor::arange(0f32, 12.0, &Device::Cpu)?.reshape((3, 4))?;
        let t = x.t()?; // strided
        let diff = (gelu(&t)? - t.gelu()?)?
            .abs()?
            .max_all()?
            .to_scalar::<f32>()?;
        assert!(diff < 1e-5);
        Ok(())
    }
}
