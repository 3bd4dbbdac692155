//! RMS normalisation over the last dimension, fused: `y = x r` with
//! `r = 1 / sqrt(mean(x^2) + eps)`, and `dx = r (dy - y mean(dy y))`, one pass each way
//! per row (the composed form is a square, a mean, an add, a square root and a broadcast
//! division forward, about twice as many passes backward).

use burn::prelude::*;

use super::{FusedUnary, Saved, apply, lanes};

#[derive(Clone, Copy, Debug)]
struct RmsNormalize {
    epsilon: f32,
}

impl RmsNormalize {
    /// `1 / rms` of one row.
    #[inline(always)]
    fn inverse_rms(&self, x: &[f32]) -> f32 {
        let mean_square = lanes::sum_of(x, |v| v * v) / x.len() as f32;
        1.0 / (mean_square + self.epsilon).sqrt()
    }
}

impl FusedUnary for RmsNormalize {
    // `r` cannot be recovered from `y` alone; it is recomputed from `x` (one more
    // reduction per row, cheaper than a second saved tensor).
    const SAVES: Saved = Saved::Input;

    fn row_len(shape: &[usize]) -> usize {
        shape.last().copied().unwrap_or(1)
    }

    #[inline(always)]
    fn forward(&self, _row: usize, x: &[f32], out: &mut [f32]) {
        let r = self.inverse_rms(x);
        lanes::map_into(out, x, |v| v * r);
    }

    #[inline(always)]
    fn backward(&self, _row: usize, x: &[f32], grad: &[f32], out: &mut [f32]) {
        let r = self.inverse_rms(x);
        let n = x.len() as f32;
        // mean(dy * y) with y = x r.
        let projection = r * lanes::sum_of_pairs(x, grad, |x, g| x * g) / n;
        lanes::map_pairs_into(out, x, grad, |x, g| r * (g - x * r * projection));
    }
}

/// `x / sqrt(mean(x^2) + epsilon)` over the last dimension, composed from Burn's
/// operations (the fallback of [`rms_normalize`]).
pub fn rms_normalize_composed<const D: usize>(x: Tensor<D>, epsilon: f64) -> Tensor<D> {
    let rms = (x.clone().powf_scalar(2.0).mean_dim(D - 1) + epsilon).sqrt();
    x.div(rms)
}

/// `x / sqrt(mean(x^2) + epsilon)` over the last dimension (fused on flex, see
/// [`super`]).
pub fn rms_normalize<const D: usize>(x: Tensor<D>, epsilon: f64) -> Tensor<D> {
    let kernel = RmsNormalize {
        epsilon: epsilon as f32,
    };
    apply(kernel, x, |x| rms_normalize_composed(x, epsilon))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::{max_abs_difference, value_and_grad};
    use burn::tensor::Distribution;

    #[test]
    fn matches_the_composed_norm_and_its_gradient() {
        let device = Device::flex().autodiff();
        let x = Tensor::<3>::random([3, 7, 96], Distribution::Normal(0.5, 3.0), &device);
        // One all-zero row: y = 0, dy/dx = 1 / sqrt(eps) there.
        let x = x.slice_assign([0..1, 0..1, 0..96], Tensor::zeros([1, 1, 96], &device));
        let w = Tensor::<3>::random([3, 7, 96], Distribution::Normal(0.0, 1.0), &device);
        let (ours, our_grad) = value_and_grad(|x| rms_normalize(x, 1e-6), &x, &w);
        let (composed, composed_grad) = value_and_grad(|x| rms_normalize_composed(x, 1e-6), &x, &w);
        let (value_error, grad_error) = (
            max_abs_difference(&ours, &composed),
            max_abs_difference(&our_grad, &composed_grad),
        );
        println!(
            "max |difference| to the composed norm: values {value_error:e}, gradients {grad_error:e}"
        );
        assert!(value_error < 1e-5, "values differ by {value_error}");
        // The zero row's gradient is ~1e3 * w; relative to that scale.
        let scale = composed_grad.iter().fold(1.0f32, |m, g| m.max(g.abs()));
        assert!(
            grad_error / scale < 1e-5,
            "gradients differ by {grad_error} (scale {scale})"
        );
        // Rows of unit RMS, computed in f64.
        for row in ours.chunks(96).skip(1) {
            let ms = row.iter().map(|&v| f64::from(v).powi(2)).sum::<f64>() / 96.0;
            assert!((ms - 1.0).abs() < 1e-5, "mean square {ms}");
        }
    }

    #[test]
    fn the_avx2_build_gives_the_baseline_bits() {
        let x = super::super::spread_values(37 * 5, 6.0);
        let grad = super::super::spread_values(37 * 5, 1.0);
        let kernel = RmsNormalize { epsilon: 1e-6 };
        super::super::assert_dispatch_matches_baseline(&kernel, &x, &grad, 37);
    }

    #[test]
    fn the_inference_path_agrees() {
        let device = Device::flex();
        let x = Tensor::<2>::from_floats([[3.0, -4.0], [0.0, 0.0]], &device);
        let y: Vec<f32> = rms_normalize(x, 0.0).into_data().try_to_vec().unwrap();
        // rms([3, -4]) = sqrt(12.5); the zero row with eps 0 is 0 * inf = NaN, as composed.
        let r = 12.5f32.sqrt();
        assert!(
            max_abs_difference(&y[..2], &[3.0 / r, -4.0 / r]) < 1e-6,
            "{y:?}"
        );
        assert!(y[2].is_nan() && y[3].is_nan());
    }
}
