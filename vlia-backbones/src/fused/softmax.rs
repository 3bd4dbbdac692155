//! Softmax over the last dimension, fused: one pass forward (max, exponentials and their
//! sum, normalisation, per row) and one backward, `dx = y * (dy - sum(dy * y))`.

use burn::prelude::*;

use super::{FusedUnary, Saved, apply};

#[derive(Clone, Copy, Debug)]
struct SoftmaxLast;

impl FusedUnary for SoftmaxLast {
    const SAVES: Saved = Saved::Output;

    fn row_len(shape: &[usize]) -> usize {
        shape.last().copied().unwrap_or(1)
    }

    fn forward(&self, _row: usize, x: &[f32], out: &mut Vec<f32>) {
        // Clamped as Burn's attention does, so that a row masked everywhere with -inf
        // gives zeros rather than NaN.
        let max = x.iter().fold(f32::MIN, |m, &v| m.max(v));
        let start = out.len();
        out.extend(x.iter().map(|&v| (v - max).exp()));
        let row = &mut out[start..];
        let inv = 1.0 / row.iter().sum::<f32>().max(f32::MIN_POSITIVE);
        for o in row {
            *o *= inv;
        }
    }

    fn backward(&self, _row: usize, y: &[f32], grad: &[f32], out: &mut Vec<f32>) {
        let dot: f32 = y.iter().zip(grad).map(|(y, g)| y * g).sum();
        out.extend(y.iter().zip(grad).map(|(&y, &g)| y * (g - dot)));
    }
}

/// Softmax over the last dimension (fused on flex, see [`super`]).
pub fn softmax_last<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    apply(SoftmaxLast, x, |x| {
        burn::tensor::activation::softmax(x, D - 1)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::{max_abs_difference, value_and_grad};
    use burn::tensor::Distribution;

    #[test]
    fn matches_burns_softmax_and_its_gradient() {
        let device = Device::flex().autodiff();
        let x = Tensor::<3>::random([3, 5, 76], Distribution::Normal(0.0, 4.0), &device);
        // Masked scores as attention writes them: a very negative finite value.
        let masked = Tensor::<3, Bool>::from_bool(
            TensorData::new((0..3 * 5 * 76).map(|i| i % 7 == 3).collect(), [3, 5, 76]),
            &device,
        );
        let x = x.mask_fill(masked, f32::MIN);
        let w = Tensor::<3>::random([3, 5, 76], Distribution::Normal(0.0, 1.0), &device);
        let (ours, our_grad) = value_and_grad(softmax_last, &x, &w);
        let (burns, burn_grad) =
            value_and_grad(|x| burn::tensor::activation::softmax(x, 2), &x, &w);
        let (value_error, grad_error) = (
            max_abs_difference(&ours, &burns),
            max_abs_difference(&our_grad, &burn_grad),
        );
        println!(
            "max |difference| to Burn's softmax: values {value_error:e}, gradients {grad_error:e}"
        );
        assert!(value_error < 1e-6 && grad_error < 1e-6);
        // Rows sum to one; masked entries get exactly zero.
        for (i, row) in ours.chunks(76).enumerate() {
            let sum: f32 = row.iter().sum();
            assert!((sum - 1.0).abs() < 1e-5, "row {i} sums to {sum}");
        }
        assert!(
            ours.iter()
                .enumerate()
                .all(|(i, &p)| i % 7 != 3 || p == 0.0)
        );
    }

    #[test]
    fn the_inference_path_agrees_and_fully_masked_rows_are_zero() {
        let device = Device::flex();
        let x = Tensor::<2>::from_floats(
            [
                [1.0, 2.0, 3.0],
                [f32::NEG_INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY],
            ],
            &device,
        );
        let y: Vec<f32> = softmax_last(x).into_data().try_to_vec().unwrap();
        let e = [1.0f32.exp(), 2.0f32.exp(), 3.0f32.exp()];
        let s: f32 = e.iter().sum();
        assert!(
            max_abs_difference(&y[..3], &[e[0] / s, e[1] / s, e[2] / s]) < 1e-6,
            "{y:?}"
        );
        assert_eq!(&y[3..], &[0.0, 0.0, 0.0]);
    }
}
