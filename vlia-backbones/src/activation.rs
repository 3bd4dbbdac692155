//! The tanh-approximate GELU of SigLIP and Gemma (`gelu_pytorch_tanh`), written as
//! `x * sigmoid(2 * sqrt(2/pi) * (x + 0.044715 x^3))`. On flex it runs as one fused kernel
//! ([`crate::fused::gelu`]); elsewhere as composed here.
//!
//! That is the same function as Burn's `gelu_approximate` (`0.5 x (1 + tanh(u)) =
//! x sigmoid(2u)`), with fewer, cheaper operations: on flex, Burn's version spends about
//! 17% of a `tiny` training step in libm's scalar `tanhf` and `powf` (perf, the lab notebook,
//! 2026-12-15), while `sigmoid` is one fused pass over `expf` with a backward that reuses
//! its output, and `x^3` is two multiplications.

use burn::prelude::*;
use burn::tensor::activation::sigmoid;

/// `2 * sqrt(2 / pi)`.
pub(crate) const TWO_SQRT_2_OVER_PI: f64 =
    2.0 * core::f64::consts::FRAC_2_SQRT_PI * core::f64::consts::FRAC_1_SQRT_2;
/// The cubic coefficient of the approximation.
pub(crate) const CUBIC: f64 = 0.044715;

/// Tanh-approximate GELU, elementwise, from Burn's operations (the backends without the
/// fused kernel).
pub fn gelu_tanh_composed<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    let square = x.clone() * x.clone();
    let u2 = x.clone() * (square * (CUBIC * TWO_SQRT_2_OVER_PI) + TWO_SQRT_2_OVER_PI);
    x * sigmoid(u2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fused::gelu::gelu_tanh;
    use burn::tensor::activation::gelu_approximate;

    /// The function and its derivative in f64.
    fn reference(x: f64) -> (f64, f64) {
        let c = TWO_SQRT_2_OVER_PI / 2.0;
        let t = (c * (x + CUBIC * x * x * x)).tanh();
        let value = 0.5 * x * (1.0 + t);
        let slope = 0.5 * (1.0 + t) + 0.5 * x * (1.0 - t * t) * c * (1.0 + 3.0 * CUBIC * x * x);
        (value, slope)
    }

    /// Largest absolute errors of `f`'s values and gradients against [`reference`].
    fn errors(f: fn(Tensor<1>) -> Tensor<1>, values: &[f32]) -> (f64, f64) {
        let device = Device::flex().autodiff();
        let x = Tensor::<1>::from_floats(values, &device).require_grad();
        let y = f(x.clone());
        let grad: Vec<f32> = x
            .grad(&y.clone().sum().backward())
            .unwrap()
            .into_data()
            .try_to_vec()
            .unwrap();
        let y: Vec<f32> = y.into_data().try_to_vec().unwrap();
        let mut worst = (0.0f64, 0.0f64);
        for ((&x, &y), &g) in values.iter().zip(&y).zip(&grad) {
            let (value, slope) = reference(f64::from(x));
            worst.0 = worst.0.max((f64::from(y) - value).abs());
            worst.1 = worst.1.max((f64::from(g) - slope).abs());
        }
        worst
    }

    #[test]
    fn matches_the_f64_function_within_f32_rounding() {
        let values: Vec<f32> = (-400..=400).map(|i| i as f32 * 0.025).collect();
        let fused = errors(gelu_tanh, &values);
        let composed = errors(gelu_tanh_composed, &values);
        let burns = errors(gelu_approximate, &values);
        println!(
            "max |error| on |x| <= 10, value / gradient: fused {fused:?}, composed {composed:?}, Burn's {burns:?}"
        );
        // Values to Burn's accuracy; slopes to ~2e-6 (Burn's 5e-7): sigmoid's `1 - s`
        // rounds where s is near 1. All far below what f32 matmuls add.
        for (name, e) in [("fused", fused), ("composed", composed), ("Burn's", burns)] {
            assert!(e.0 < 1e-6, "{name} values: {e:?}");
        }
        assert!(fused.1 < 4e-6, "fused gradients: {fused:?}");
        assert!(composed.1 < 4e-6, "composed gradients: {composed:?}");
    }

    #[test]
    fn keeps_extremes_finite_and_nan_as_nan() {
        let device = Device::flex();
        let x = Tensor::<1>::from_floats([-1e4, -50.0, 50.0, 1e4, f32::NAN], &device);
        for f in [gelu_tanh, gelu_tanh_composed] {
            let y: Vec<f32> = f(x.clone()).into_data().try_to_vec().unwrap();
            assert_eq!(&y[..4], &[0.0, 0.0, 50.0, 1e4]);
            assert!(y[4].is_nan());
        }
    }
}
